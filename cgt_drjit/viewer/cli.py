"""``cgt-view SCENE|SERIES [--port P] [--host H]``: serve the interactive viewer.

SCENE is what cgt-render takes (a file or a built-in dataset name); a folder of
``.npz`` files, a multi-step LAMMPS dump or XYZ file is a series with a time-step slider
(``jp8 --series`` is the built-in 173-step JP8 analog). The server binds 127.0.0.1
unless ``--host`` says otherwise, prints the address and serves until Ctrl-C. Bad input
ends with one line and exit status 2, as in cgt-render.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from ..cli import EXIT_BAD_INPUT, UsageError, user_errors
from ..cli.parser import _Parser

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def build_parser() -> argparse.ArgumentParser:
    from ..ambient_occlusion import AO_DISTANCE_RADII
    from .state import AO_DISTANCE_RADII_RANGE, MAX_AO, MAX_SHADOWS, SIZES

    p = _Parser(prog="cgt-view", description="Interactive particle viewer in the browser "
                "(frames ray traced on this machine with coherent grid traversal).")  # fmt: skip
    p.add_argument("scene", help="particle file, folder of .npz steps, or built-in dataset")
    p.add_argument("--port", type=int, default=8080, help="port (the next free one if taken)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")  # fmt: skip
    p.add_argument("--series", action="store_true", help="jp8: the 173-step time series")
    p.add_argument("--scale", type=float, default=1.0, help="built-in dataset size factor")
    p.add_argument("--seed", type=int, default=0, help="built-in dataset seed")
    p.add_argument("--attr", help="colour by this attribute (default: the first)")
    p.add_argument("--colormap", default="viridis", help="initial colour map")
    p.add_argument("--light", help="light JSON the light switch turns on (default: an area "
                   "light above the data)")  # fmt: skip
    p.add_argument("--light-on", action="store_true", help="start with the light on")
    p.add_argument("--shadows", type=int, default=2, help=f"shadow rays N, 0..{MAX_SHADOWS}")
    p.add_argument("--ao", type=int, default=0, help=f"ambient-occlusion rays N, 0..{MAX_AO}")
    lo, hi = AO_DISTANCE_RADII_RANGE
    p.add_argument("--ao-distance", type=float, help=f"reach of the AO rays (world units), "
                   f"{lo:g} to {hi:g} mean radii (default {AO_DISTANCE_RADII:g})")  # fmt: skip
    p.add_argument("--size", type=int, default=768, choices=SIZES, help="longest image side")
    p.add_argument("--reduce", type=int, default=2, help="resolution divisor while moving")
    p.add_argument("--no-progressive", action="store_true",
                   help="render every change at full size with all effects")  # fmt: skip
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    return p


def load_source(args: argparse.Namespace):
    """The SceneSource for SCENE: a series for folders and multi-step files."""
    from ..cli import build_parser as render_parser
    from ..cli import load_particles, load_series
    from ..datasets import DATASETS
    from .scene import SceneSource

    # cgt-render's loaders, with its defaults for every reading option
    spec = render_parser().parse_args([args.scene])
    spec.scale, spec.seed, spec.attr = args.scale, args.seed, args.attr
    path = Path(args.scene)
    if path.exists():
        return SceneSource(load_series(spec), path.name)
    if args.series:
        return SceneSource(load_series(spec), args.scene)
    if args.scene.lower() in DATASETS:
        return SceneSource.single(load_particles(spec), args.scene)
    raise UsageError(
        f"{args.scene}: no such file or folder, and not a built-in dataset ({', '.join(DATASETS)})"
    )


def make_viewer(args: argparse.Namespace):
    """A Viewer for the parsed arguments (checked; UsageError on bad input)."""
    from ..shading import load_light
    from .app import Viewer, ViewerOptions
    from .state import ViewError, ViewSettings

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be in 0..65535, got {args.port}")
    if not (math.isfinite(args.scale) and args.scale > 0):
        raise UsageError(f"--scale must be a finite number > 0, got {args.scale}")
    light = load_light(args.light) if args.light else None
    source = load_source(args)
    settings = ViewSettings()
    try:
        for name, value in (("colormap", args.colormap), ("shadows", args.shadows),
                            ("size", args.size), ("reduce", args.reduce),
                            ("progressive", not args.no_progressive),
                            ("light", bool(args.light_on))):  # fmt: skip
            settings = settings.with_value(name, value, source.limits)
        if args.attr is not None:
            settings = settings.with_value("attribute", args.attr, source.limits)
        settings = settings.with_value("ao", args.ao, source.limits)
        if args.ao_distance is not None:
            settings = settings.with_value("ao_distance", args.ao_distance, source.limits)
    except ViewError as exc:
        raise UsageError(str(exc)) from None
    options = ViewerOptions(host=args.host, port=args.port, settings=settings, light=light)
    return Viewer(source, options)


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        print(f"cgt-view: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else 0
    try:
        viewer = make_viewer(args)
    except (*user_errors(), OSError) as exc:
        if args.debug:
            raise
        text = f"{exc.filename}: {exc.strerror}" if isinstance(exc, OSError) else str(exc)
        print("cgt-view: error: " + " ".join(text.split()), file=sys.stderr)
        return EXIT_BAD_INPUT
    viewer.start()
    scene = viewer.scene
    what = f"{scene.first_count:,} particles" + (
        f", {scene.steps} steps" if scene.steps > 1 else ""
    )
    print(f"cgt-view: {scene.name} ({what}) at {viewer.url}  (Ctrl-C stops)", flush=True)
    if args.host not in LOOPBACK:
        print(f"cgt-view: note: bound to {args.host}: every machine that reaches this address "
              "can view and steer it", file=sys.stderr)  # fmt: skip
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
