"""``cgt-render``: load particles, build the grid, render, report timings.

SCENE is a file (.npz, LAMMPS dump, XYZ/extended XYZ) or a built-in dataset
name (cylinder, jp8, bullet, thunder, foam, bullettorso; ``--scale``,
``--seed``). Bad input (an option's value, a file, a camera or light JSON, a
step, an attribute) ends with a one-line message naming the problem and exit
code 2, like argparse's own errors (a traceback only with ``--debug``). Any
other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

EXIT_BAD_INPUT = 2
MAX_IMAGE_SIDE = 16384  # pixels, --width / --height / a camera file's size
MAX_SHADOW_SAMPLES = 64  # --shadows N: at most 64 x 64 shadow rays a hit
MAX_RAYS = 1 << 31  # primary or shadow rays of one frame (32-bit ray indices)
MAX_LAMBDA = 1000.0  # cells per particle
IMAGE_SUFFIXES = (".png", ".exr")
VIDEO_SUFFIXES = (".mp4", ".gif")


class UsageError(ValueError):
    """An input the user must fix (an option's value, a file's content): one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with its errors raised as UsageError: one line, not usage + message."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(f"{message} (see {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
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


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise UsageError(message)


def check_args(args: argparse.Namespace) -> None:
    """Refuse option values that cannot work, before anything is loaded (one line each)."""
    _require(
        math.isfinite(args.scale) and args.scale > 0,
        f"--scale must be a finite number > 0, got {args.scale}",
    )
    _require(args.seed >= 0, f"--seed must be >= 0, got {args.seed}")
    _require(
        all(map(math.isfinite, args.view)) and -90.0 < args.view[1] < 90.0,
        f"--view {args.view[0]} {args.view[1]}: expected a finite azimuth and an "
        "elevation in (-90, 90) degrees",
    )
    for name in ("width", "height"):
        size = getattr(args, name)
        _require(
            1 <= size <= MAX_IMAGE_SIDE, f"--{name} must be in 1..{MAX_IMAGE_SIDE}, got {size}"
        )
    _require(0.0 < args.fov < 180.0, f"--fov must be in (0, 180) degrees, got {args.fov}")
    _require(1 <= args.packet <= 64, f"--packet must be in 1..64, got {args.packet}")
    _require(
        args.unroll is None or args.unroll in (1, 2, 4),
        f"--unroll must be 1, 2 or 4, got {args.unroll}",
    )
    if args.value_range is not None:
        _require(
            all(map(math.isfinite, args.value_range)),
            f"--range must be two finite numbers, got {list(args.value_range)}",
        )
    _require(0.0 <= args.ambient <= 1.0, f"--ambient must be in 0..1, got {args.ambient}")
    _require(
        all(math.isfinite(c) and c >= 0 for c in args.background),
        f"--background must be three finite numbers >= 0, got {list(args.background)}",
    )
    _require(
        0 <= args.shadows <= MAX_SHADOW_SAMPLES,
        f"--shadows must be in 0..{MAX_SHADOW_SAMPLES}, got {args.shadows}",
    )
    _require(
        math.isfinite(args.lambda_) and 0 < args.lambda_ <= MAX_LAMBDA,
        f"--lambda must be in (0, {MAX_LAMBDA:g}], got {args.lambda_}",
    )
    _require(args.macrocell >= 1, f"--macrocell must be >= 1, got {args.macrocell}")
    _require(args.repeat >= 1, f"--repeat must be >= 1, got {args.repeat}")
    for text in args.cull:
        parse_cull(text)
    for option in ("scene", "camera", "light", "out", "video"):
        value = getattr(args, option)
        _require(value is None or "\x00" not in str(value),
                 f"{option if option == 'scene' else '--' + option}: a path cannot hold a NUL "
                 "character")  # fmt: skip
    series = bool(args.frames or args.video)
    if args.out is not None:
        suffix = Path(str(args.out)).suffix.lower()
        _require(
            suffix in IMAGE_SUFFIXES, f"--out {args.out}: unknown image extension; use .png or .exr"
        )
        if not series:
            parent = args.out.parent
            _require(parent.is_dir(), f"--out {args.out}: the folder {parent} does not exist")
    if args.video is not None:
        _require(
            args.video.suffix.lower() in VIDEO_SUFFIXES,
            f"--video {args.video}: unknown video extension; use .mp4 or .gif",
        )
        _require(
            args.video.parent.is_dir(),
            f"--video {args.video}: the folder {args.video.parent} does not exist",
        )


def load_particles(args: argparse.Namespace):
    """A ParticleSet from a file or a built-in dataset name."""
    from .datasets import DATASETS, make_dataset
    from .io import load_scene

    path = Path(args.scene)
    if path.exists():
        try:
            return load_scene(path, step=args.step)
        except IndexError as exc:  # the step is out of range; the message names the file
            raise UsageError(f"--step {args.step}: {exc}") from exc
    if args.scene.lower() in DATASETS:
        if args.step not in (None, 0, -1):
            raise UsageError(f"--step {args.step}: the built-in dataset {args.scene} has one step")
        return make_dataset(args.scene, scale=args.scale, seed=args.seed)
    raise UsageError(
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
    try:
        camera.check_sees(lo, hi)
    except ValueError as exc:  # the camera looks away from the data
        raise UsageError(str(exc)) from exc
    side = max(camera.width, camera.height)
    if side > MAX_IMAGE_SIDE:
        raise UsageError(f"{camera.source}: an image side of {side} pixels; at most "
                         f"{MAX_IMAGE_SIDE}")  # fmt: skip
    per_hit = args.shadows**2 if args.shadows else 1
    if camera.width * camera.height * (-(-per_hit // 4) * 4) > MAX_RAYS:
        raise UsageError(f"{camera.width} x {camera.height} pixels with --shadows {args.shadows} "
                         f"are more than {MAX_RAYS} rays")  # fmt: skip
    return camera


def note_camera_inside(camera, particles) -> None:
    """A one-line note (not an error) when the eye lies inside the data's bounding box;
    printed once the input is known to be good, so that an error stays the only line."""
    if camera.inside(*particles.bounds):
        print(
            f"cgt-render: note: the camera at {camera.origin} is inside the data", file=sys.stderr
        )


def run(args: argparse.Namespace) -> dict[str, Any]:
    import drjit as dr

    from .image_io import write_exr, write_png
    from .progress import progress
    from .render import Settings, grid_for_method, render

    with progress(f"cgt-render: loading {args.scene}"):
        t0 = time.perf_counter()
        particles = load_particles(args)
        load_ms = (time.perf_counter() - t0) * 1e3
    camera = make_camera(args, particles)
    settings = make_settings(args, particles, camera)
    unroll = settings.unroll

    grid_type = grid_for_method(args.method)
    check_grid(grid_type, particles, args)
    note_camera_inside(camera, particles)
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


def check_grid(grid_type, particles, args: argparse.Namespace) -> None:
    """Refuse a --lambda / --macrocell that gives no valid grid for these particles."""
    from .grid.layout import resolution

    lo, hi = grid_type.domain(particles)
    try:
        resolution(lo, hi, particles.n, args.lambda_, args.macrocell, particles.r_max)
    except ValueError as exc:  # too many cells
        raise UsageError(f"--lambda {args.lambda_}, --macrocell {args.macrocell}: {exc}") from exc


def check_attributes(args: argparse.Namespace, particles) -> None:
    """--attr and --cull must name attributes of the data (each --cull one at most once)."""
    names = list(particles.attribute_names)
    if args.attr is not None and args.attr not in names:
        raise UsageError(f"--attr {args.attr!r}: no such attribute; the data has {names}")
    culled = [parse_cull(text)[0] for text in args.cull]
    for name in culled:
        if name not in names:
            raise UsageError(f"--cull {name!r}: no such attribute; the data has {names}")
        if culled.count(name) > 1:
            raise UsageError(f"--cull {name!r} given twice")
    if culled and args.method == "single":
        raise UsageError("--cull (range culling) is not available with --method single")


def make_settings(args: argparse.Namespace, particles, camera):
    """The render Settings the flags describe (the light may be placed from the data)."""
    from .shading import auto_rectangle_light, load_light

    check_attributes(args, particles)
    unroll = args.unroll if args.unroll is not None else (2 if args.packet % 2 == 0 else 1)
    if args.light == "auto":
        light = auto_rectangle_light(*particles.bounds, camera.origin, camera.up)
    else:
        light = load_light(args.light) if args.light is not None else None
    try:
        return _settings(args, unroll, light)
    except ValueError as exc:  # Settings checks the combination (unroll vs packet, ...)
        raise UsageError(str(exc).removeprefix("settings: ")) from exc


def _settings(args: argparse.Namespace, unroll: int, light):
    from .render import Settings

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
        return jp8_series(scale=args.scale, seed=args.seed)
    if args.scene.lower() in DATASETS:
        raise UsageError(f"{args.scene}: a single step; of the built-in datasets only jp8 is a "
                         "time series")  # fmt: skip
    raise UsageError(f"{args.scene}: no such file or folder, and not the built-in series jp8")


def run_series(args: argparse.Namespace) -> dict[str, Any]:
    """Play --frames of a time series: rebuild, render and write every step."""
    from .grid import SphereCenterGrid
    from .image_io import write_exr, write_png
    from .playback import parse_frames, play
    from .progress import progress

    if args.method != "cgt":
        raise UsageError("time series render with --method cgt (the grid is rebuilt per step)")
    pattern = str(args.out) if args.out is not None else None
    if pattern is not None:
        try:
            first_name = pattern % 0
        except (TypeError, ValueError) as exc:  # not exactly one integer field
            raise UsageError(f"--out {pattern!r}: a series needs a pattern with one integer "
                             f"field such as frames/%04d.png ({exc})") from exc  # fmt: skip
        if "\x00" in first_name:  # %c
            raise UsageError(f"--out {pattern!r}: the pattern makes file names with a NUL")
        Path(first_name).parent.mkdir(parents=True, exist_ok=True)
    series = load_series(args)
    try:
        steps = parse_frames(args.frames or ":", len(series))
    except ValueError as exc:  # the message names --frames
        raise UsageError(str(exc)) from exc
    first = series[steps[0]]
    camera = make_camera(args, first)
    settings = make_settings(args, first, camera)

    check_grid(SphereCenterGrid, first, args)
    note_camera_inside(camera, first)

    def per_frame_camera(particles):
        camera = make_camera(args, particles)
        note_camera_inside(camera, particles)
        return camera

    writer = _video_writer(args.video) if args.video is not None else None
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
    if suffix not in VIDEO_SUFFIXES:
        raise UsageError(f"--video {path}: unknown video extension; use .mp4 or .gif")
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise UsageError("--video needs imageio: pip install 'cgt_drjit[video]'") from None
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise UsageError("--video .mp4 needs imageio-ffmpeg: pip install 'cgt_drjit[video]' "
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
        bounds = float(lo), float(rest)
    except ValueError:
        raise UsageError(
            f"--cull {text!r}: expected NAME:LO:HI, e.g. temperature:300:900"
        ) from None
    if any(math.isnan(b) for b in bounds) or bounds[0] > bounds[1]:
        raise UsageError(f"--cull {text!r}: expected numbers LO <= HI")
    return name, *bounds


def _compile_ms(history: list[dict]) -> float:
    """JIT code generation + LLVM compile ms of the kernels in a history."""
    return sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0) for k in history)


def user_errors() -> tuple[type[Exception], ...]:
    """The exceptions that report bad input, not a bug: each names the file or the field."""
    from .camera import CameraError
    from .image_io import ImageWriteError
    from .io.errors import FormatError
    from .particles import ParticleDataError
    from .shading import LightError

    return UsageError, CameraError, LightError, FormatError, ParticleDataError, ImageWriteError


def _error_line(exc: BaseException) -> str:
    """One line naming the problem (an OSError as 'file: reason')."""
    if isinstance(exc, OSError) and exc.strerror:
        names = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        text = f"{names}: {exc.strerror}" if names else exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    return "cgt-render: error: " + " ".join(text.split())


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        check_args(args)
    except UsageError as exc:
        print(_error_line(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else 0
    try:
        report = run_series(args) if args.frames or args.video else run(args)
    except (*user_errors(), OSError) as exc:  # files that cannot be read or written
        if args.debug:
            raise
        print(_error_line(exc), file=sys.stderr)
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
