"""Option checks of ``cgt-render``: values that cannot work are refused before loading."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from .parser import (
    IMAGE_SUFFIXES,
    MAX_IMAGE_SIDE,
    MAX_LAMBDA,
    MAX_SHADOW_SAMPLES,
    VIDEO_SUFFIXES,
    UsageError,
)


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
    from ..framing import VIEWS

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
    from ..categories import parse_type_radius
    from ..colormaps import colormap_names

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


def check_grid(grid_type, particles, args: argparse.Namespace) -> None:
    """Refuse a --lambda / --macrocell that gives no valid grid for these particles."""
    from ..grid.layout import resolution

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
