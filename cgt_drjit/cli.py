"""``cgt-render``: load particles, build the grid, render, report timings.

SCENE is a file (.npz, LAMMPS dump, XYZ/extended XYZ) or a built-in dataset
name (cylinder, jp8, bullet, thunder, foam, bullettorso; ``--scale``,
``--seed``). Bad input ends with a one-line message and exit code 2 (a
traceback only with ``--debug``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

EXIT_BAD_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cgt-render",
        description="Ray trace particles with coherent grid traversal (Dr.Jit LLVM backend).",
    )
    p.add_argument("scene", help="particle file (.npz, LAMMPS dump, .xyz) or built-in dataset")
    p.add_argument("--scale", type=float, default=1.0, help="built-in dataset size factor")
    p.add_argument("--seed", type=int, default=0, help="built-in dataset seed")
    p.add_argument("--step", type=int, default=None, help="time step of a multi-step file")
    p.add_argument("--camera", type=Path, help="camera JSON (else auto-framed)")
    p.add_argument("--view", type=float, nargs=2, metavar=("AZIMUTH", "ELEVATION"),
                   default=(45.0, 30.0), help="auto-framing direction in degrees")  # fmt: skip
    p.add_argument("--width", type=int, default=1024)
    p.add_argument("--height", type=int, default=1024)
    p.add_argument("--fov", type=float, default=40.0, help="auto-framing field of view")
    p.add_argument("--out", type=Path, help="output image (.png 8-bit sRGB, .exr float + AOVs)")
    p.add_argument("--method", choices=("cgt", "single", "standard"), default="cgt")
    p.add_argument("--packet", type=int, default=2, help="packet edge P (P x P rays)")
    p.add_argument("--unroll", type=int, default=None,
                   help="mapping: U x U rays unrolled per lane (1 = a lane per ray; "
                        "default 2 for even packets, else 1)")  # fmt: skip
    p.add_argument("--flat-loop", action="store_true",
                   help="one flat traversal loop instead of nested loops")  # fmt: skip
    p.add_argument("--attr", help="colour particles by this attribute")
    p.add_argument("--colormap", default="viridis", help="colour map for --attr")
    p.add_argument("--range", type=float, nargs=2, metavar=("LO", "HI"), dest="value_range",
                   help="colour map range (default: the attribute min/max)")  # fmt: skip
    p.add_argument("--light", help="light JSON (point, directional, rectangle), or 'auto' "
                   "(an area light above the data); default: a headlight")  # fmt: skip
    p.add_argument("--ambient", type=float, default=0.15, help="ambient term (0..1)")
    p.add_argument("--background", type=float, nargs=3, default=(1.0, 1.0, 1.0),
                   metavar=("R", "G", "B"), help="colour of pixels that hit nothing")  # fmt: skip
    p.add_argument("--shadows", type=int, default=0, metavar="N",
                   help="shadow rays per hit: N x N samples of a rectangle light (1: hard), "
                        "one for a point/directional light; 0: no shadows")  # fmt: skip
    p.add_argument("--cull", action="append", default=[], metavar="NAME:LO:HI",
                   help="keep particles whose attribute NAME lies in [LO, HI] (repeatable, "
                        "up to 4 attributes; applied during traversal, no rebuild)")  # fmt: skip
    p.add_argument("--no-culling", action="store_true", help="disable the frustum cull mask")
    p.add_argument("--lambda", dest="lambda_", type=float, default=1.0, help="cells per particle")
    p.add_argument("--macrocell", type=int, default=6, help="macrocell edge in cells")
    p.add_argument("--repeat", type=int, default=1, help="timed frames after the warm-up")
    p.add_argument("--timing-json", action="store_true", help="print one JSON timing object")
    p.add_argument("--stats", action="store_true", help="collect traversal statistics")
    p.add_argument("--frames", help="play a time series: steps a:b[:step] (b exclusive; "
                   "':' = all); --out then takes a pattern such as frames/%%04d.png")  # fmt: skip
    p.add_argument("--video", type=Path, help="also write the frames as out.mp4 or out.gif")
    p.add_argument("--camera-per-frame", action="store_true",
                   help="auto-frame every step (default: the first step's camera)")  # fmt: skip
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    return p


def load_particles(args: argparse.Namespace):
    """A ParticleSet from a file or a built-in dataset name."""
    from .datasets import DATASETS, make_dataset
    from .io import load_scene

    path = Path(args.scene)
    if path.exists():
        return load_scene(path, step=args.step)
    if args.scene.lower() in DATASETS:
        if not args.scale > 0:
            raise ValueError(f"--scale must be > 0, got {args.scale}")
        return make_dataset(args.scene, scale=args.scale, seed=args.seed)
    raise ValueError(
        f"{args.scene}: no such file, and not a built-in dataset ({', '.join(DATASETS)})"
    )


def make_camera(args: argparse.Namespace, particles):
    from .camera import Camera

    lo, hi = particles.bounds
    if args.camera is not None:
        camera = Camera.load(args.camera)
    else:
        camera = Camera.auto_frame(lo, hi, args.width, args.height, fov=args.fov,
                                   azimuth=args.view[0], elevation=args.view[1])  # fmt: skip
    camera.check_sees(lo, hi)
    if camera.inside(lo, hi):
        print(
            f"cgt-render: note: the camera at {camera.origin} is inside the data", file=sys.stderr
        )
    return camera


def run(args: argparse.Namespace) -> dict[str, Any]:
    import drjit as dr

    from .image_io import write_exr, write_png
    from .progress import progress
    from .render import Settings, grid_for_method, render

    if args.repeat < 1:
        raise ValueError(f"--repeat must be >= 1, got {args.repeat}")
    if args.out is not None and args.out.suffix.lower() not in (".png", ".exr"):
        raise ValueError(f"{args.out}: unknown image extension; use .png or .exr")
    with progress(f"cgt-render: loading {args.scene}"):
        t0 = time.perf_counter()
        particles = load_particles(args)
        load_ms = (time.perf_counter() - t0) * 1e3
    camera = make_camera(args, particles)
    settings = make_settings(args, particles, camera)
    unroll = settings.unroll

    grid_type = grid_for_method(args.method)
    # The first build compiles the build kernels (compile time read off the kernel history);
    # the grid that is used is built a second time, so build_ms is run time only.
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    with progress("cgt-render: building the grid"):
        dr.kernel_history()
        grid_type.build(particles, args.lambda_, args.macrocell)
        build_compile_ms = _compile_ms(dr.kernel_history((dr.KernelType.JIT,)))
        grid = grid_type.build(particles, args.lambda_, args.macrocell)
    # Warm-up frame: compiles the render kernels.
    dr.kernel_history()
    frame = render(grid, camera, settings)
    compile_ms = _compile_ms(dr.kernel_history((dr.KernelType.JIT,)))
    warmup_ms = frame.render_ms
    times = []
    for _ in range(args.repeat):
        frame = render(grid, camera, settings)
        times.append(frame.render_ms)
    later = dr.kernel_history((dr.KernelType.JIT,))
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    recompiled = sum(1 for k in later if not k.get("cache_hit") or k.get("cache_disk"))
    stats: dict[str, int] = {}
    if args.stats or args.timing_json:
        stats = render(grid, camera, Settings(**{**vars(settings), "stats": True})).stats

    if args.out is not None:
        if args.out.suffix.lower() == ".png":
            write_png(args.out, frame.rgb)
        else:
            write_exr(args.out, frame.rgb, frame.hit.astype("float32"), frame.depth,
                      frame.normal, frame.ids)  # fmt: skip
    summary = grid.summary()
    return {
        "scene": str(args.scene),
        "particles": particles.n,
        "method": args.method,
        "packet": args.packet,
        "unroll": unroll,
        "culling": settings.culling,
        "width": camera.width,
        "height": camera.height,
        "rays": camera.width * camera.height,
        "load_ms": load_ms,
        "build_ms": grid.build_ms,
        "build_phase_ms": grid.phase_ms,
        "build_compile_ms": build_compile_ms,
        "compile_ms": compile_ms,
        "warmup_ms": warmup_ms,
        "render_ms": statistics.median(times),
        "render_ms_all": times,
        "kernels_compiled_after_warmup": recompiled,
        "hit_pixels": int(frame.hit.sum()),
        "grid": summary,
        "memory_bytes": summary["memory_bytes"],
        "stats": stats,
        "threads": dr.thread_count(),
        "out": str(args.out) if args.out else None,
    }


def make_settings(args: argparse.Namespace, particles, camera):
    """The render Settings the flags describe (the light may be placed from the data)."""
    from .render import Settings
    from .shading import auto_rectangle_light, load_light

    unroll = args.unroll if args.unroll is not None else (2 if args.packet % 2 == 0 else 1)
    if args.light == "auto":
        light = auto_rectangle_light(*particles.bounds, camera.origin, camera.up)
    else:
        light = load_light(args.light) if args.light is not None else None
    return Settings(method=args.method, packet=args.packet, unroll=unroll,
                    culling=not args.no_culling, flat=args.flat_loop,
                    cull=tuple(parse_cull(text) for text in args.cull),
                    attribute=args.attr, colormap=args.colormap,
                    value_range=tuple(args.value_range) if args.value_range else None,
                    light=light, shadows=args.shadows, ambient=args.ambient,
                    background=tuple(args.background))  # fmt: skip


def load_series(args: argparse.Namespace):
    """A TimeSeries from a path (npz folder, LAMMPS dump, XYZ) or the built-in JP8 series."""
    from .datasets import DATASETS, jp8_series
    from .io import load_series as load_series_file

    path = Path(args.scene)
    if path.exists():
        return load_series_file(path)
    if args.scene.lower() == "jp8":
        if not args.scale > 0:
            raise ValueError(f"--scale must be > 0, got {args.scale}")
        return jp8_series(scale=args.scale, seed=args.seed)
    if args.scene.lower() in DATASETS:
        raise ValueError(f"{args.scene}: a single step; of the built-in datasets only jp8 is a "
                         "time series")  # fmt: skip
    raise ValueError(f"{args.scene}: no such file or folder, and not the built-in series jp8")


def run_series(args: argparse.Namespace) -> dict[str, Any]:
    """Play --frames of a time series: rebuild, render and write every step."""
    from .image_io import write_exr, write_png
    from .playback import parse_frames, play
    from .progress import progress

    if args.method != "cgt":
        raise ValueError("time series render with --method cgt (the grid is rebuilt per step)")
    pattern = str(args.out) if args.out is not None else None
    if pattern is not None:
        if "%" not in pattern:
            raise ValueError(f"--out {pattern!r}: a series needs a pattern such as frames/%04d.png")
        if Path(pattern).suffix.lower() not in (".png", ".exr"):
            raise ValueError(f"--out {pattern!r}: unknown image extension; use .png or .exr")
        Path(pattern % 0).parent.mkdir(parents=True, exist_ok=True)
    writer = _video_writer(args.video) if args.video is not None else None
    series = load_series(args)
    steps = parse_frames(args.frames or ":", len(series))
    first = series[steps[0]]
    camera = make_camera(args, first)
    settings = make_settings(args, first, camera)

    def per_frame_camera(particles):
        return make_camera(args, particles)

    frames, wall = [], []
    try:
        with progress(f"cgt-render: {len(steps)} frames of {args.scene}", len(steps)) as bar:
            for item in play(series, settings, per_frame_camera if args.camera_per_frame
                             else camera, steps, args.lambda_, args.macrocell):  # fmt: skip
                if pattern is not None:
                    target = Path(pattern % item.step)
                    if target.suffix.lower() == ".png":
                        write_png(target, item.frame.rgb)
                    else:
                        f = item.frame
                        write_exr(target, f.rgb, f.hit.astype("float32"), f.depth, f.normal,
                                  f.ids)  # fmt: skip
                if writer is not None:
                    from .image_io import linear_to_srgb8

                    writer.append_data(linear_to_srgb8(item.frame.rgb))
                frames.append({"step": item.step, "time": item.time, "particles": item.particles,
                               "load_wait_ms": item.load_ms, "build_ms": item.build_ms,
                               "render_ms": item.render_ms, "frame_ms": item.frame_ms})  # fmt: skip
                wall.append(time.perf_counter())
                bar.advance()
    finally:
        if writer is not None:
            writer.close()
    later = frames[2:] or frames
    frame_ms = statistics.median(f["frame_ms"] for f in later)
    build_ms = statistics.median(f["build_ms"] for f in later)
    return {
        "scene": str(args.scene),
        "series": True,
        "steps": [f["step"] for f in frames],
        "frames": frames,
        "width": camera.width,
        "height": camera.height,
        "frame_ms": frame_ms,
        "build_ms": build_ms,
        "render_ms": statistics.median(f["render_ms"] for f in later),
        "frames_per_s": 1e3 / frame_ms,
        # Wall clock from frame 3 on: loading, build, render and writing, as a viewer sees it.
        "wall_frames_per_s": (len(wall) - 3) / (wall[-1] - wall[2]) if len(wall) > 3 else None,
        "build_share": build_ms / frame_ms,
        "out": pattern,
        "video": str(args.video) if args.video else None,
    }


def _video_writer(path: Path):
    """An imageio writer for .mp4 (imageio-ffmpeg) or .gif, or a clear error."""
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"--video {path}: unknown video extension; use .mp4 or .gif")
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise ValueError("--video needs imageio: pip install 'cgt_drjit[video]'") from None
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError("--video .mp4 needs imageio-ffmpeg: pip install 'cgt_drjit[video]' "
                             "(or write a .gif)") from None  # fmt: skip
        return imageio.get_writer(str(path), fps=24, macro_block_size=1)
    return imageio.get_writer(str(path), duration=1 / 12, loop=0)


def parse_cull(text: str) -> tuple[str, float, float]:
    """``NAME:LO:HI`` of --cull as (name, lo, hi)."""
    name, sep, rest = text.rpartition(":")
    name, sep2, lo = name.rpartition(":")
    try:
        if not (sep and sep2 and name):
            raise ValueError
        return name, float(lo), float(rest)
    except ValueError:
        raise ValueError(
            f"--cull {text!r}: expected NAME:LO:HI, e.g. temperature:300:900"
        ) from None


def _compile_ms(history: list[dict]) -> float:
    """JIT code generation + LLVM compile ms of the kernels in a history."""
    return sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0) for k in history)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        report = run_series(args) if args.frames or args.video else run(args)
    except (ValueError, KeyError, OSError, TypeError) as exc:
        if args.debug:
            raise
        print(f"cgt-render: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.timing_json:
        print(json.dumps(report))
    elif report.get("series"):
        print(
            f"{report['scene']}: {len(report['steps'])} frames, {report['frames_per_s']:.1f} "
            f"frames/s (build {report['build_ms']:.1f} ms + render {report['render_ms']:.1f} ms "
            f"a frame)"
            + (f" -> {report['out']}" if report["out"] else "")
            + (f", {report['video']}" if report["video"] else "")
        )
    else:
        print(
            f"{report['scene']}: {report['particles']:,} particles, grid "
            f"{'x'.join(map(str, report['grid']['dims']))} ({report['memory_bytes'] / 2**20:.1f} "
            f"MiB), build {report['build_ms']:.1f} ms, render {report['render_ms']:.1f} ms "
            f"({report['method']}, {args.packet}x{args.packet} packets), "
            f"{report['hit_pixels']:,} pixels hit"
            + (f" -> {report['out']}" if report["out"] else "")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
