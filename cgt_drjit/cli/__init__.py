"""``cgt-render``: load particles, build the grid, render, report timings.

SCENE is a file (.npz, LAMMPS dump, XYZ/extended XYZ) or a built-in dataset
name (cylinder, jp8, bullet, thunder, foam, bullettorso; ``--scale``,
``--seed``). Bad input (an option's value, a file, a camera or light JSON, a
step, an attribute) ends with a one-line message naming the problem and exit
code 2, like argparse's own errors (a traceback only with ``--debug``). Any
other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .checks import check_args, parse_cull
from .cluster import cluster_requested
from .parser import EXIT_BAD_INPUT, UsageError, build_parser
from .scene_inputs import load_particles, load_series, make_camera, make_settings
from .series import run_series
from .single_frame import run

__all__ = [
    "EXIT_BAD_INPUT",
    "UsageError",
    "build_parser",
    "check_args",
    "load_particles",
    "load_series",
    "main",
    "make_camera",
    "make_settings",
    "parse_cull",
    "run",
    "run_series",
    "user_errors",
]


def user_errors() -> tuple[type[Exception], ...]:
    """The exceptions that report bad input, not a bug: each names the file or the field."""
    from ..camera import CameraError
    from ..image_io import ImageWriteError
    from ..io.errors import FormatError
    from ..particles import ParticleDataError
    from ..shading import LightError

    return UsageError, CameraError, LightError, FormatError, ParticleDataError, ImageWriteError


def _error_line(exc: BaseException) -> str:
    """One line naming the problem (an OSError as 'file: reason')."""
    if isinstance(exc, OSError) and exc.strerror:
        names = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        text = f"{names}: {exc.strerror}" if names else exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    return "cgt-render: error: " + " ".join(text.split())


def pair_copies(report: dict) -> str:
    """The memory line's note of the grid's index copies for pair reads, where made."""
    copies = report["grid"].get("kernel_copy_bytes", 0)
    return f" + {copies / 2**20:.1f} MiB of index copies for pair reads" if copies else ""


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
            from ..scene_options import columns_table

            if not Path(args.scene).exists():
                raise UsageError(f"--list-columns: {args.scene}: no such file")
            print(columns_table(args.scene))
            return 0
        series = args.frames or args.video or cluster_requested(args)  # --dask: a series
        report = run_series(args) if series else run(args)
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
            f"MiB{pair_copies(report)}), build {report['build_ms']:.1f} ms, render "
            f"{report['render_ms']:.1f} ms "
            f"({report['method']}"
            + (
                ""
                if report["method"] == "impostor"
                else f", {report['packet']}x{report['packet']} packets"
            )
            + (
                ""
                if report["timed"]
                else f"; JIT compile {report['compile_ms']:.0f} ms "
                "included, --repeat times without it"
            )
            + f"), {report['hit_pixels']:,} pixels hit"
            + (f" -> {report['out']}" if report["out"] else "")
        )
    if report.get("failed_steps"):  # each printed above as it came; the rest written
        return EXIT_BAD_INPUT
    return 0
