"""The ``cgt-render`` argument parser: options, groups, defaults (read from Settings)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..io._text import is_number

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


def _join_view(args: list[str] | None) -> list[str]:
    """``--view AZ EL`` as one token, so that --view takes one value (a preset name or
    the two angles) and never swallows the scene that may follow it."""
    args = list(sys.argv[1:] if args is None else args)
    out, i = [], 0
    while i < len(args):
        if args[i] == "--view":
            pair = args[i + 1 : i + 3]
            if len(pair) == 2 and all(map(is_number, pair)):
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
    from ..camera import DEFAULT_SIZE
    from ..colormaps import colormap_names
    from ..framing import VIEWS
    from ..grid.layout import DEFAULT_LAMBDA, DEFAULT_MACROCELL
    from ..particles import DEFAULT_RADIUS
    from ..render import METHODS, Settings

    default = Settings()  # every render option defaults to what Settings() renders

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
                           f"(default {DEFAULT_RADIUS:g})")  # fmt: skip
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
    look.add_argument("--colormap", default=default.colormap, type=str.lower,
                      help=f"colour map for --attr: {', '.join(colormap_names())} "
                           "(any letter case)")  # fmt: skip
    look.add_argument("--range", type=float, nargs=2, metavar=("LO", "HI"), dest="value_range",
                      help="colour map range (default: the attribute min/max)")  # fmt: skip
    look.add_argument("--colorbar", action="store_true",
                      help="draw the colour bar (or the type legend) beside the image "
                           "(needs matplotlib)")  # fmt: skip
    look.add_argument("--light", help="light JSON (point, directional, rectangle), or 'auto' "
                      "(an area light above the data); default: a headlight")  # fmt: skip
    look.add_argument("--ambient", type=float, default=default.ambient, help="ambient term (0..1)")
    look.add_argument("--background", type=float, nargs=3, default=default.background,
                      metavar=("R", "G", "B"),
                      help="colour of pixels that hit nothing (default: 1 1 1, white)")  # fmt: skip
    look.add_argument(
        "--transparent", action="store_true", help="PNG with alpha 0 where nothing is hit"
    )
    look.add_argument("--shadows", type=int, default=default.shadows, metavar="N",
                      help="shadow rays per hit: N x N samples of a rectangle light (1: hard), "
                           "one for a point/directional light; 0: no shadows")  # fmt: skip
    look.add_argument("--ao", type=int, default=default.ao, metavar="N",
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
    run.add_argument("--dask", metavar="ADDRESS",
                     help="render the --frames as tasks of a running Dask distributed cluster "
                          "(e.g. tcp://host:8786; pip install 'cgt_drjit[dask]')")  # fmt: skip
    run.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="render the --frames on a local Dask cluster of N worker processes",
    )

    expert = p.add_argument_group("expert (traversal and grid)")
    expert.add_argument("--method", choices=METHODS, default=default.method,
                        help="cgt: coherent grid traversal; standard: CGT over the standard "
                             "grid; single: per-ray 3D-DDA; impostor: screen-space splatting "
                             "of each sphere, exact per pixel (shadow/AO rays by CGT)")  # fmt: skip
    expert.add_argument(
        "--packet",
        type=int,
        default=None,
        help=f"packet edge P (P x P rays share a frustum; default {default.packet})",
    )
    expert.add_argument("--unroll", type=int, default=None,
                        help="mapping: U x U rays unrolled per lane (1 = a lane per ray; "
                             f"default {default.unroll} where it divides P, else 1)")  # fmt: skip
    expert.add_argument("--flat-loop", action="store_true",
                        help="one flat traversal loop instead of nested loops")  # fmt: skip
    expert.add_argument("--no-culling", action="store_true", help="disable the frustum cull mask")
    expert.add_argument(
        "--lambda",
        dest="lambda_",
        type=float,
        default=DEFAULT_LAMBDA,
        metavar="L",
        help="grid cells per particle",
    )
    expert.add_argument(
        "--macrocell", type=int, default=DEFAULT_MACROCELL, help="macrocell edge in cells"
    )
    return p
