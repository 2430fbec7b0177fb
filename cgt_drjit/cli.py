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

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        return super().parse_known_args(_join_view(args), namespace)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _join_view(args: list[str] | None) -> list[str]:
    """``--view AZ EL`` as one token, so that --view takes one value (a preset name or
    the two angles) and never swallows the scene that may follow it."""
    args = list(sys.argv[1:] if args is None else args)
    out, i = [], 0
    while i < len(args):
        if args[i] == "--view":
            pair = args[i + 1 : i + 3]
            if len(pair) == 2 and all(map(_is_number, pair)):
                out.append(f"--view={pair[0]} {pair[1]}")
                i += 3
                continue
        out.append(args[i])
        i += 1
    return out


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help that shows every default (none for flags and options without one)."""

    def _get_help_string(self, action):  # type: ignore[override]
        text = action.help or ""
        default = action.default
        if default is None or default is False or default == [] or "default" in text:
            return text
        return super()._get_help_string(action)


def _size(text: str) -> tuple[int, int]:
    """``--size WxH`` as (W, H)."""
    w, sep, h = text.lower().partition("x")
    try:
        if not sep:
            raise ValueError
        return int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT, e.g. 1920x1080, got {text!r}"
        ) from None


def build_parser() -> argparse.ArgumentParser:
    from .camera import DEFAULT_SIZE, VIEWS
    from .colormaps import colormap_names

    p = _Parser(
        prog="cgt-render",
        description="Ray trace particles with coherent grid traversal (Dr.Jit LLVM backend). "
        "Renders SCENE once and writes a PNG (default: the scene's name .png in the current "
        "folder); --repeat / --timing-json add a warm-up and timed frames.",
        formatter_class=_HelpFormatter,
    )
    p.add_argument("scene", help="particle file (.npz, LAMMPS dump, .xyz, each text format also "
                   ".gz) or built-in dataset (cylinder, jp8, bullet, thunder, foam, "
                   "bullettorso)")  # fmt: skip
    p.add_argument("--out", type=Path, help="output image (.png 8-bit sRGB, .exr float + AOVs); "
                   "default SCENE.png (not written with --timing-json)")  # fmt: skip
    p.add_argument("--debug", action="store_true", help="show tracebacks")

    data = p.add_argument_group("data")
    data.add_argument("--list-columns", action="store_true",
                      help="print the columns SCENE holds (and which can be --attr/--cull) "
                           "and exit")  # fmt: skip
    data.add_argument(
        "--step",
        type=int,
        default=None,
        help="index of the time step of a multi-step file (0 = first, -1 = last)",
    )
    data.add_argument(
        "--timestep",
        type=int,
        default=None,
        metavar="T",
        help="the step whose LAMMPS TIMESTEP is T (instead of --step)",
    )
    data.add_argument("--reader", choices=("ase", "ovito"),
                      help="read SCENE with ase.io or OVITO's import_file (any format they "
                           "know; pip install 'cgt_drjit[interop]')")  # fmt: skip
    data.add_argument("--scale", type=float, default=1.0, help="built-in dataset size factor")
    data.add_argument("--seed", type=int, default=0, help="built-in dataset seed")
    data.add_argument("--radius", type=float, default=None, metavar="R",
                      help="radius of every particle of a file without a radius column "
                           "(default 0.5)")  # fmt: skip
    data.add_argument("--type-radius", metavar="T:R,...",
                      help="radius per particle type, e.g. 1:0.5,2:1.2 (LAMMPS type) or "
                           "C:0.7,H:0.3 (XYZ species)")  # fmt: skip
    data.add_argument(
        "--element-radii",
        choices=("covalent", "vdw"),
        help="radii of elements (XYZ species) from ase.data",
    )
    data.add_argument(
        "--radius-scale", type=float, default=1.0, metavar="S", help="multiply every radius by S"
    )

    cam = p.add_argument_group("camera")
    cam.add_argument(
        "--camera",
        type=Path,
        help="camera JSON (else auto-framed); --width/--height override its size",
    )
    cam.add_argument("--view", metavar="AZ EL|NAME", default="45 30",
                     help=f"auto-framing direction: AZIMUTH ELEVATION in degrees (elevation "
                          f"-90..90; default 45 30) or one of {', '.join(VIEWS)}")  # fmt: skip
    cam.add_argument(
        "--width",
        type=int,
        default=None,
        help=f"image width (default {DEFAULT_SIZE}, or the camera file's)",
    )
    cam.add_argument(
        "--height",
        type=int,
        default=None,
        help=f"image height (default {DEFAULT_SIZE}, or the camera file's)",
    )
    cam.add_argument("--size", type=_size, metavar="WxH", help="--width and --height at once")
    cam.add_argument(
        "--fov",
        type=float,
        default=40.0,
        help="auto-framing field of view in degrees (of the smaller side)",
    )
    cam.add_argument("--ortho", action="store_true",
                     help="orthographic auto-framed camera (parallel rays; CGT packets of "
                          "one lane: --packet equal to --unroll)")  # fmt: skip
    cam.add_argument(
        "--save-camera",
        type=Path,
        metavar="CAM.json",
        help="write the camera used (auto-framed or not) as JSON",
    )

    look = p.add_argument_group("colour and light")
    look.add_argument("--attr", help="colour particles by this column; a type column (type, "
                      "species_id) gets one colour per type")  # fmt: skip
    look.add_argument("--colormap", default="viridis", type=str.lower,
                      help=f"colour map for --attr: {', '.join(colormap_names())} "
                           "(any letter case)")  # fmt: skip
    look.add_argument("--range", type=float, nargs=2, metavar=("LO", "HI"), dest="value_range",
                      help="colour map range (default: the attribute min/max)")  # fmt: skip
    look.add_argument("--colorbar", action="store_true",
                      help="draw the colour bar (or the type legend) beside the image "
                           "(needs matplotlib)")  # fmt: skip
    look.add_argument("--light", help="light JSON (point, directional, rectangle), or 'auto' "
                      "(an area light above the data); default: a headlight")  # fmt: skip
    look.add_argument("--ambient", type=float, default=0.15, help="ambient term (0..1)")
    look.add_argument("--background", type=float, nargs=3, default=(1.0, 1.0, 1.0),
                      metavar=("R", "G", "B"),
                      help="colour of pixels that hit nothing (default: 1 1 1, white)")  # fmt: skip
    look.add_argument(
        "--transparent", action="store_true", help="PNG with alpha 0 where nothing is hit"
    )
    look.add_argument("--shadows", type=int, default=0, metavar="N",
                      help="shadow rays per hit: N x N samples of a rectangle light (1: hard), "
                           "one for a point/directional light; 0: no shadows")  # fmt: skip
    look.add_argument("--ao", type=int, default=0, metavar="N",
                      help="ambient occlusion: N x N cosine-weighted rays per hit (0: off)",
                      )  # fmt: skip
    look.add_argument("--ao-distance", type=float, default=None, metavar="D",
                      help="reach of the AO rays, world units (default: 4 mean radii)",
                      )  # fmt: skip
    look.add_argument("--cull", action="append", default=[], metavar="NAME:LO:HI",
                      help="keep particles whose column NAME lies in [LO, HI] (repeatable, up "
                           "to 4 columns; applied during traversal, no rebuild)")  # fmt: skip

    run = p.add_argument_group("timing and series")
    run.add_argument(
        "--repeat",
        type=int,
        default=None,
        metavar="R",
        help="warm-up, then R timed frames (default: render once)",
    )
    run.add_argument(
        "--timing-json",
        action="store_true",
        help="print one JSON timing object (implies a warm-up and timed frames)",
    )
    run.add_argument("--stats", action="store_true", help="collect traversal statistics")
    run.add_argument("--frames", help="play a time series: steps a:b[:step] (b exclusive; "
                     "':' = all); --out then takes a pattern such as frames/%%04d.png")  # fmt: skip
    run.add_argument("--video", type=Path, help="also write the frames as out.mp4 or out.gif")
    run.add_argument("--camera-per-frame", action="store_true",
                     help="auto-frame every step (default: the first step's camera)")  # fmt: skip

    expert = p.add_argument_group("expert (traversal and grid)")
    expert.add_argument("--method", choices=("cgt", "single", "standard"), default="cgt",
                        help="cgt: coherent grid traversal; standard: CGT over the standard "
                             "grid; single: per-ray 3D-DDA")  # fmt: skip
    expert.add_argument(
        "--packet",
        type=int,
        default=None,
        help="packet edge P (P x P rays share a frustum; default 2)",
    )
    expert.add_argument("--unroll", type=int, default=None,
                        help="mapping: U x U rays unrolled per lane (1 = a lane per ray; "
                             "default 2 for even packets, else 1)")  # fmt: skip
    expert.add_argument("--flat-loop", action="store_true",
                        help="one flat traversal loop instead of nested loops")  # fmt: skip
    expert.add_argument("--no-culling", action="store_true", help="disable the frustum cull mask")
    expert.add_argument(
        "--lambda",
        dest="lambda_",
        type=float,
        default=1.0,
        metavar="L",
        help="grid cells per particle",
    )
    expert.add_argument("--macrocell", type=int, default=6, help="macrocell edge in cells")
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
    args.view_angles = parse_view(args.view)
    if args.size is not None:
        _require(args.width is None and args.height is None,
                 "--size WxH replaces --width and --height; give one or the other")  # fmt: skip
        args.width, args.height = args.size
    for name in ("width", "height"):
        size = getattr(args, name)
        _require(size is None or 1 <= size <= MAX_IMAGE_SIDE,
                 f"--{name} must be in 1..{MAX_IMAGE_SIDE}, got {size}")  # fmt: skip
    _require(0.0 < args.fov < 180.0, f"--fov must be in (0, 180) degrees, got {args.fov}")
    _require(args.packet is None or 1 <= args.packet <= 64,
             f"--packet must be in 1..64, got {args.packet}")  # fmt: skip
    check_data_args(args)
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
    _require(0 <= args.ao <= MAX_SHADOW_SAMPLES,
             f"--ao must be in 0..{MAX_SHADOW_SAMPLES}, got {args.ao}")  # fmt: skip
    _require(args.ao_distance is None or (math.isfinite(args.ao_distance)
                                          and args.ao_distance > 0),
             f"--ao-distance must be a finite number > 0, got {args.ao_distance}")  # fmt: skip
    _require(
        math.isfinite(args.lambda_) and 0 < args.lambda_ <= MAX_LAMBDA,
        f"--lambda must be in (0, {MAX_LAMBDA:g}], got {args.lambda_}",
    )
    _require(args.macrocell >= 1, f"--macrocell must be >= 1, got {args.macrocell}")
    _require(args.repeat is None or args.repeat >= 1, f"--repeat must be >= 1, got {args.repeat}")
    for text in args.cull:
        parse_cull(text)
    for option in ("scene", "camera", "light", "out", "video", "save_camera"):
        value = getattr(args, option)
        _require(value is None or "\x00" not in str(value),
                 f"{option if option == 'scene' else '--' + option.replace('_', '-')}: a path "
                 "cannot hold a NUL character")  # fmt: skip
    series = bool(args.frames or args.video)
    if args.out is not None:
        suffix = Path(str(args.out)).suffix.lower()
        _require(
            suffix in IMAGE_SUFFIXES, f"--out {args.out}: unknown image extension; use .png or .exr"
        )
        if not series:
            parent = args.out.parent
            _require(parent.is_dir(), f"--out {args.out}: the folder {parent} does not exist")
        _require(not (args.colorbar and suffix == ".exr"),
                 f"--colorbar draws into a PNG; --out {args.out} is an EXR")  # fmt: skip
    if args.save_camera is not None:
        _require(args.save_camera.parent.is_dir(), f"--save-camera {args.save_camera}: the "
                 f"folder {args.save_camera.parent} does not exist")  # fmt: skip
    if args.video is not None:
        _require(
            args.video.suffix.lower() in VIDEO_SUFFIXES,
            f"--video {args.video}: unknown video extension; use .mp4 or .gif",
        )
        _require(
            args.video.parent.is_dir(),
            f"--video {args.video}: the folder {args.video.parent} does not exist",
        )


def parse_view(text: str) -> tuple[float, float]:
    """``--view AZ EL`` (joined into one token by the parser, or written ``AZ,EL``) or
    ``--view top|front|side|iso|...`` as (azimuth, elevation)."""
    from .camera import VIEWS

    view = text.replace(",", " ").split()
    if len(view) == 1 and view[0].lower() in VIEWS:
        return VIEWS[view[0].lower()]
    try:
        if len(view) != 2:
            raise ValueError
        az, el = float(view[0]), float(view[1])
    except ValueError:
        raise UsageError(f"--view {text}: expected AZIMUTH ELEVATION in degrees or "
                         f"one of {', '.join(VIEWS)}") from None  # fmt: skip
    _require(math.isfinite(az) and math.isfinite(el) and -90.0 <= el <= 90.0,
             f"--view {text}: expected a finite azimuth and an elevation in "
             "[-90, 90] degrees")  # fmt: skip
    return az, el


def check_data_args(args: argparse.Namespace) -> None:
    """The data and colour options (radii, types, steps, colour map), one line each."""
    from .categories import parse_type_radius
    from .colormaps import colormap_names

    _require(args.radius is None or (math.isfinite(args.radius) and args.radius > 0),
             f"--radius must be a finite number > 0, got {args.radius}")  # fmt: skip
    _require(math.isfinite(args.radius_scale) and args.radius_scale > 0,
             f"--radius-scale must be a finite number > 0, got {args.radius_scale}")  # fmt: skip
    if args.type_radius is not None:
        try:
            parse_type_radius(args.type_radius)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    _require(args.step is None or args.timestep is None,
             "--step (an index) and --timestep (a LAMMPS TIMESTEP) pick the same thing; "
             "give one")  # fmt: skip
    _require(
        args.colormap in colormap_names(),
        f"--colormap {args.colormap!r}: expected one of {', '.join(colormap_names())}",
    )


def _step_of_timestep(path: Path, timestep: int) -> int:
    """The index of the dump step whose TIMESTEP is ``timestep``."""
    from .io import detect_format, scan_lammps_dump

    if detect_format(path) != "lammps":
        raise UsageError(f"--timestep {timestep}: {path} is not a LAMMPS dump (use --step)")
    steps = scan_lammps_dump(path)
    for s in steps:
        if s.timestep == timestep:
            return s.index
    shown = ", ".join(str(s.timestep) for s in steps[:8]) + (", ..." if len(steps) > 8 else "")
    raise UsageError(f"--timestep {timestep}: {path} has no such step (its timesteps: {shown})")


def load_particles(args: argparse.Namespace):
    """A ParticleSet from a file or a built-in dataset name, with the radius options."""
    from .categories import type_attribute
    from .datasets import DATASETS, make_dataset
    from .io import load_scene
    from .scene_options import apply_radii, file_attributes, requested_attributes

    path = Path(args.scene)
    if path.exists():
        type_column = None
        if args.type_radius or args.element_radii:
            foreign = {"ase": ["species_id"], "ovito": ["type"]}
            names = foreign[args.reader] if args.reader else file_attributes(path)
            type_column = type_attribute(names)
        try:
            wanted = requested_attributes(args.attr, [parse_cull(t)[0] for t in args.cull],
                                          type_column)  # fmt: skip
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        if args.timestep is not None and args.reader:
            raise UsageError("--timestep reads LAMMPS dumps itself; with --reader use --step")
        step = args.step if args.timestep is None else _step_of_timestep(path, args.timestep)
        radius = 0.5 if args.radius is None else args.radius
        try:
            particles = load_scene(path, step=step, attributes=wanted, default_radius=radius,
                                   reader=args.reader)  # fmt: skip
        except IndexError as exc:  # the step is out of range; the message names the file
            raise UsageError(f"--step {args.step}: {exc}") from exc
        except ImportError as exc:  # the interop extra is missing
            raise UsageError(f"--reader {args.reader}: {exc}") from None
    elif args.scene.lower() in DATASETS:
        if args.step not in (None, 0, -1) or args.timestep is not None:
            raise UsageError(f"--step/--timestep: the built-in dataset {args.scene} has one step")
        particles = make_dataset(args.scene, scale=args.scale, seed=args.seed)
    else:
        raise UsageError(
            f"{args.scene}: no such file, and not a built-in dataset ({', '.join(DATASETS)})"
        )
    try:
        return apply_radii(particles, args.type_radius, args.element_radii, args.radius_scale)
    except ValueError as exc:  # no type column, an unknown type, no element radius
        raise UsageError(str(exc)) from None


def make_camera(args: argparse.Namespace, particles):
    from .camera import DEFAULT_SIZE, Camera

    lo, hi = particles.bounds
    if args.camera is not None:
        camera = Camera.load(args.camera, width=args.width, height=args.height)
    else:
        azimuth, elevation = args.view_angles
        projection = "orthographic" if args.ortho else "perspective"
        size = args.width or DEFAULT_SIZE, args.height or DEFAULT_SIZE
        camera = Camera.auto_frame(lo, hi, *size, fov=args.fov, azimuth=azimuth,
                                   elevation=elevation, projection=projection)  # fmt: skip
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
    if camera.width * camera.height * (-(-(args.ao**2) // 4) * 4) > MAX_RAYS:
        raise UsageError(f"{camera.width} x {camera.height} pixels with --ao {args.ao} "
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
    """Load, build, render and write one image.

    By default everything happens once: one grid build and one frame, JIT compilation
    included (its share is read off Dr.Jit's kernel history). ``--repeat R`` or
    ``--timing-json`` measure instead: the grid is built twice (the first compiles) and
    a warm-up frame precedes R timed ones, so build_ms and render_ms are run time only.
    """
    import drjit as dr

    from .progress import progress
    from .render import Settings, grid_for_method, render

    with progress(f"cgt-render: loading {args.scene}"):
        t0 = time.perf_counter()
        particles = load_particles(args)
        load_ms = (time.perf_counter() - t0) * 1e3
    camera = make_camera(args, particles)
    settings = make_settings(args, particles, camera)
    if args.save_camera is not None:
        camera.save(args.save_camera)
    timed = args.timing_json or args.repeat is not None

    grid_type = grid_for_method(args.method)
    check_grid(grid_type, particles, args)
    note_camera_inside(camera, particles)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    with progress("cgt-render: building the grid"):
        dr.kernel_history()
        grid = grid_type.build(particles, args.lambda_, args.macrocell)
        build_compile_ms = _compile_ms(dr.kernel_history((dr.KernelType.JIT,)))
        if timed:  # the first build compiled the kernels; time a second one
            grid = grid_type.build(particles, args.lambda_, args.macrocell)
    dr.kernel_history()
    frame = render(grid, camera, settings)  # the warm-up when timed, else the frame
    compile_ms = _compile_ms(dr.kernel_history((dr.KernelType.JIT,)))
    first_ms = frame.render_ms
    times = [first_ms]
    if timed:
        times = []
        for _ in range(args.repeat or 1):
            frame = render(grid, camera, settings)
            times.append(frame.render_ms)
    later = dr.kernel_history((dr.KernelType.JIT,))
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    recompiled = sum(1 for k in later if not k.get("cache_hit") or k.get("cache_disk"))
    stats: dict[str, int] = {}
    if args.stats or args.timing_json:
        stats = render(grid, camera, Settings(**{**vars(settings), "stats": True})).stats

    hit_pixels = int(frame.hit.sum())
    if hit_pixels == 0:
        from .scene_options import nothing_hit_reason

        print(f"cgt-render: warning: 0 of {camera.width * camera.height:,} pixels hit a "
              f"particle: {nothing_hit_reason(particles, camera, settings.cull)}",
              file=sys.stderr)  # fmt: skip
    out = args.out
    if out is None and not args.timing_json:
        from .scene_options import default_output

        out = default_output(args.scene)
    if out is not None:
        write_image(out, frame, args, particles, settings)
    summary = grid.summary()
    return {
        "scene": str(args.scene),
        "particles": particles.n,
        "method": args.method,
        "packet": settings.packet,
        "unroll": settings.unroll,
        "projection": camera.projection,
        "culling": settings.culling,
        "ao": settings.ao,
        "width": camera.width,
        "height": camera.height,
        "rays": camera.width * camera.height,
        "timed": bool(timed),
        "load_ms": load_ms,
        "build_ms": grid.build_ms,
        "build_phase_ms": grid.phase_ms,
        "build_compile_ms": build_compile_ms,
        "compile_ms": compile_ms,
        "warmup_ms": first_ms if timed else None,
        "render_ms": statistics.median(times),
        "render_ms_all": times,
        "kernels_compiled_after_warmup": recompiled if timed else None,
        "hit_pixels": hit_pixels,
        "grid": summary,
        "memory_bytes": summary["memory_bytes"],
        "stats": stats,
        "threads": dr.thread_count(),
        "out": str(out) if out else None,
    }


def write_image(out: Path, frame, args: argparse.Namespace, particles, settings) -> None:
    """The frame as PNG (alpha with --transparent, a key with --colorbar) or EXR."""
    from .image_io import srgb8_pixels, write_exr, write_png8

    if out.suffix.lower() != ".png":
        write_exr(out, frame.rgb, frame.hit.astype("float32"), frame.depth, frame.normal,
                  frame.ids, ao=frame.ao)  # fmt: skip
        return
    pixels = srgb8_pixels(frame.rgb, frame.hit if args.transparent else None)
    if args.colorbar:
        import numpy as np

        from .legend import LegendError, attach
        from .scene_options import key_strip

        if settings.attribute is None:
            print("cgt-render: note: --colorbar without --attr: there is nothing to explain",
                  file=sys.stderr)  # fmt: skip
        else:
            try:
                strip = key_strip(particles, settings.attribute, settings.colormap,
                                  settings.value_range, pixels.shape[0])  # fmt: skip
            except LegendError as exc:
                raise UsageError(str(exc)) from None
            if pixels.shape[2] == 3:
                pixels = np.concatenate(
                    [pixels, np.full((*pixels.shape[:2], 1), 255, np.uint8)], axis=-1
                )
            pixels = attach(pixels, strip, args.transparent)
    write_png8(out, pixels)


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
    from .categories import categories, is_categorical
    from .shading import auto_rectangle_light, load_light

    check_attributes(args, particles)
    packet = args.packet if args.packet is not None else 2
    unroll = args.unroll if args.unroll is not None else (2 if packet % 2 == 0 else 1)
    if camera.orthographic and packet != unroll and args.method != "single":
        raise UsageError(f"--packet {packet} --unroll {unroll}: an orthographic camera's rays "
                         "share no origin, so CGT packets of several lanes have no frustum; "
                         "use --packet equal to --unroll (2 and 2, the default) or --method "
                         "single")  # fmt: skip
    if args.light == "auto":
        light = auto_rectangle_light(*particles.bounds, camera.origin, camera.up)
    else:
        light = load_light(args.light) if args.light is not None else None
    palette, value_range = None, tuple(args.value_range) if args.value_range else None
    if is_categorical(particles, args.attr):  # one colour per type
        try:
            cats = categories(particles, args.attr)
        except ValueError as exc:  # not integers, too many kinds
            raise UsageError(f"--attr {args.attr}: {exc}") from None
        palette, value_range = cats.table, (float(cats.base), float(max(cats.values)))
    try:
        return _settings(args, packet, unroll, light, palette, value_range)
    except ValueError as exc:  # Settings checks the combination (unroll vs packet, ...)
        raise UsageError(str(exc).removeprefix("settings: ")) from exc


def _settings(args: argparse.Namespace, packet: int, unroll: int, light, palette, value_range):
    from .render import Settings

    return Settings(method=args.method, packet=packet, unroll=unroll,
                    culling=not args.no_culling, flat=args.flat_loop,
                    cull=tuple(parse_cull(text) for text in args.cull),
                    attribute=args.attr, colormap=args.colormap, value_range=value_range,
                    palette=palette, light=light, shadows=args.shadows, ambient=args.ambient,
                    background=tuple(args.background), ao=args.ao,
                    ao_distance=args.ao_distance)  # fmt: skip


def load_series(args: argparse.Namespace):
    """A TimeSeries from a path (npz folder, LAMMPS dump, XYZ) or the built-in JP8 series."""
    from functools import partial

    from .categories import type_attribute
    from .datasets import DATASETS, jp8_series
    from .io import load_series as load_series_file
    from .particles import TimeSeries
    from .scene_options import apply_radii, file_attributes, requested_attributes

    path = Path(args.scene)
    if path.exists():
        type_column = None
        if args.type_radius or args.element_radii:
            type_column = type_attribute(file_attributes(path))
        try:
            wanted = requested_attributes(args.attr, [parse_cull(t)[0] for t in args.cull],
                                          type_column)  # fmt: skip
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        radius = 0.5 if args.radius is None else args.radius
        series = load_series_file(path, attributes=wanted, default_radius=radius)
        if not (args.type_radius or args.element_radii or args.radius_scale != 1.0):
            return series

        def step(k: int):
            try:
                return apply_radii(series[k], args.type_radius, args.element_radii,
                                   args.radius_scale)  # fmt: skip
            except ValueError as exc:
                raise UsageError(str(exc)) from None

        loaders = [partial(step, k) for k in range(len(series))]
        return TimeSeries(loaders, series.times, source=series.source)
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
    from .particles import EmptyStepError

    first = None
    for k in steps:  # the first step with particles frames the camera
        try:
            first = series[k]
            break
        except EmptyStepError:
            continue
    if first is None:
        raise UsageError(f"{args.scene}: none of the {len(steps)} steps holds particles")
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
                                  f.ids, ao=f.ao)  # fmt: skip
                if writer is not None:
                    from .image_io import linear_to_srgb8

                    writer.append_data(linear_to_srgb8(item.frame.rgb))
                if item.note:
                    print(f"cgt-render: note: {item.note}; rendered as background",
                          file=sys.stderr)  # fmt: skip
                frames.append({"step": item.step, "time": item.time, "particles": item.particles,
                               "load_wait_ms": item.load_ms, "build_ms": item.build_ms,
                               "render_ms": item.render_ms, "frame_ms": item.frame_ms})  # fmt: skip
                wall.append(time.perf_counter())
                bar.advance()
    finally:
        if writer is not None:
            writer.close()
    full = [f for f in frames if f["particles"]] or frames  # empty steps cost nothing
    later = full[2:] or full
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
        if args.list_columns:
            from .scene_options import columns_table

            if not Path(args.scene).exists():
                raise UsageError(f"--list-columns: {args.scene}: no such file")
            print(columns_table(args.scene))
            return 0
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
            f"a frame"
            + (
                f"; wall clock with loading and writing {report['wall_frames_per_s']:.1f} frames/s"
                if report["wall_frames_per_s"]
                else ""
            )
            + ")"
            + (f" -> {report['out']}" if report["out"] else "")
            + (f", {report['video']}" if report["video"] else "")
        )
    else:
        print(
            f"{report['scene']}: {report['particles']:,} particles, grid "
            f"{'x'.join(map(str, report['grid']['dims']))} ({report['memory_bytes'] / 2**20:.1f} "
            f"MiB), build {report['build_ms']:.1f} ms, render {report['render_ms']:.1f} ms "
            f"({report['method']}, {report['packet']}x{report['packet']} packets"
            + (
                ""
                if report["timed"]
                else f"; JIT compile {report['compile_ms']:.0f} ms "
                "included, --repeat times without it"
            )
            + f"), {report['hit_pixels']:,} pixels hit"
            + (f" -> {report['out']}" if report["out"] else "")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
