"""Run-time parameter range culling (the paper's Fig. 7): ``figures/range_culling.png``.

One dataset rendered in full, then with particles outside attribute ranges culled during
traversal (``Settings(cull=...)``: the same grid, no rebuild), side by side from one camera.
Each panel is titled with its range and the fraction of particles inside it (counted on the
particles; the script checks that every particle a frame shows is one of them). Colour:
material, through one map.

BulletTorso (default): organs and bone, bone and bullet, and the pressure shock ahead of the
bullet isolated inside the body. Thunder: the explosive fill inside the fire, the alloy
container around it, the hottest gas.

    python -m experiments.figures.figure_range_culling [--dataset bullettorso|thunder] [--scale S]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cgt_drjit.datasets import DATASETS, make_dataset
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.particles import ParticleSet

from ..lib.common import FIGURES
from ..lib.plotting import Coloring, frame_camera, image_panel, panel_grid, render_colored, save

Range = tuple[str, float, float]


@dataclass(frozen=True)
class Scene:
    """A dataset at ``scale`` seen from (``azimuth``, ``elevation``) degrees, the names of
    its material values, and the ranges to cull to, each with its panel's caption."""

    scale: float
    azimuth: float
    elevation: float
    materials: tuple[str, ...]
    ranges: tuple[tuple[str, Range], ...]  # (caption, (attribute, lo, hi))


SCENES = {
    "bullettorso": Scene(
        0.05, -110.0, 15.0, ("soft tissue", "organs", "bone", "bullet"),
        (("organs and bone", ("material", 1.0, 2.0)),
         ("bone and bullet", ("material", 2.0, 3.0)),
         ("pressure shock", ("pressure", 1.0, 1e9))),
    ),
    "thunder": Scene(
        0.25, -70.0, 15.0, ("alloy", "explosive", "flame gas"),
        (("explosive fill", ("material", 1.0, 1.0)),
         ("alloy container", ("material", 0.0, 0.0)),
         ("hottest gas", ("temperature", 1200.0, 1e9))),
    ),
}  # fmt: skip


def kept_mask(particles: ParticleSet, cull: Range) -> np.ndarray:
    """Which particles have their attribute in [lo, hi] (as the renderer tests, in float32)."""
    name, lo, hi = cull
    values = particles.attribute(name)
    return (values >= np.float32(lo)) & (values <= np.float32(hi))


def range_text(cull: Range) -> str:
    name, lo, hi = cull
    if hi >= 1e9:
        return f"{name} >= {lo:g}"
    return f"{name} = {lo:g}" if lo == hi else f"{name} in [{lo:g}, {hi:g}]"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", choices=sorted(SCENES), default="bullettorso")
    p.add_argument("--scale", type=float, help="dataset scale (default: per dataset)")
    p.add_argument("--size", type=int, default=512, help="image edge of each panel in pixels")
    p.add_argument("--dpi", type=int, default=100)
    p.add_argument("--out", type=Path, default=FIGURES / "range_culling.png")
    args = p.parse_args(argv)

    scene = SCENES[args.dataset]
    scale = args.scale if args.scale is not None else scene.scale
    start = time.perf_counter()
    particles = make_dataset(args.dataset, scale=scale)
    grid = SphereCenterGrid.build(particles)
    camera = frame_camera(particles, args.size, scene.azimuth, scene.elevation)
    coloring = Coloring("material", "viridis", 0.0, float(len(scene.materials) - 1))
    ticks = [float(i) for i in range(len(scene.materials))]
    name = DATASETS[args.dataset].name
    title = (f"Run-time parameter range culling: {name}, {particles.n:,} particles "
             f"(scale {scale:g}), one grid, one camera")  # fmt: skip
    fig, cells = panel_grid(1, 1 + len(scene.ranges), args.size, args.dpi, title)
    panels: list[tuple[str, tuple[Range, ...]]] = [("all particles", ())]
    panels += [(f"{caption}: {range_text(cull)}", (cull,)) for caption, cull in scene.ranges]
    for cell, (caption, cull) in zip(cells, panels, strict=True):
        frame = render_colored(grid, camera, coloring, cull)
        mask = kept_mask(particles, cull[0]) if cull else np.ones(particles.n, bool)
        kept = float(mask.mean())
        assert mask[frame.ids[frame.hit]].all(), "a culled particle was drawn"
        image_panel(cell, frame.rgb, f"{caption}\n{100 * kept:.1f} % of the particles kept",
                    coloring, ticks, scene.materials)  # fmt: skip
        print(f"{caption}: {100 * kept:.2f} % kept, {int(frame.hit.sum()):,} pixels hit, "
              f"render {frame.render_ms:.0f} ms")  # fmt: skip
    save(fig, args.out, args.dpi)
    print(f"total {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
