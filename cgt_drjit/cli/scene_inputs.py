"""What ``cgt-render``'s options describe: the particles, the series, the camera, the Settings."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..particles import DEFAULT_RADIUS
from .checks import check_attributes, parse_cull
from .parser import MAX_IMAGE_SIDE, MAX_RAYS, UsageError


def _step_of_timestep(path: Path, timestep: int) -> int:
    """The index of the dump step whose TIMESTEP is ``timestep``."""
    from ..io import detect_format, scan_lammps_dump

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
    from ..categories import type_attribute
    from ..datasets import DATASETS, make_dataset
    from ..io import load_scene
    from ..scene_options import apply_radii, file_attributes, requested_attributes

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
        radius = DEFAULT_RADIUS if args.radius is None else args.radius
        try:
            particles = load_scene(path, index=step, attributes=wanted, default_radius=radius,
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
    from ..camera import DEFAULT_SIZE, Camera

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


def make_settings(args: argparse.Namespace, particles, camera):
    """The render Settings the flags describe (the light may be placed from the data)."""
    from ..categories import categories, is_categorical
    from ..shading import auto_rectangle_light, load_light

    check_attributes(args, particles)
    from ..render import Settings

    default = Settings()
    packet = args.packet if args.packet is not None else default.packet
    unroll = args.unroll
    if unroll is None:
        unroll = default.unroll if packet % default.unroll == 0 else 1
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
    from ..render import Settings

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

    from ..categories import type_attribute
    from ..datasets import DATASETS, jp8_series
    from ..io import load_series as load_series_file
    from ..particles import TimeSeries
    from ..scene_options import apply_radii, file_attributes, requested_attributes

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
        radius = DEFAULT_RADIUS if args.radius is None else args.radius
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
