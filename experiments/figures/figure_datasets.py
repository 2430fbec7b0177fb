"""The six dataset analogs, colour-mapped (the paper's Fig. 2): ``figures/datasets.png``.

One panel per dataset (2 x 3), each titled with the dataset's name and particle count and
with a colour bar naming the attribute and its range. By default the large datasets are
generated at a reduced scale (0.2 to 1.8 million particles each; seconds on two cores);
``--scale S`` uses one scale for all six.

    python -m experiments.figures.figure_datasets [--scale S] [--size 512]
        [--out figures/datasets.png]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

from cgt_drjit.datasets import DATASETS, make_dataset
from cgt_drjit.grid import SphereCenterGrid

from ..lib.common import FIGURES
from ..lib.plotting import (
    Coloring,
    frame_camera,
    image_panel,
    panel_grid,
    render_colored,
    save,
    value_range,
)


@dataclass(frozen=True)
class Panel:
    """How one dataset is shown: scale, attribute, colour map, unit and view."""

    key: str
    scale: float
    attribute: str
    colormap: str
    unit: str
    azimuth: float = 45.0
    elevation: float = 30.0


PANELS = (
    Panel("cylinder", 1.0, "stress", "plasma", "MPa", azimuth=20.0, elevation=35.0),
    Panel("jp8", 1.0, "temperature", "inferno", "K", azimuth=-60.0, elevation=25.0),
    Panel("bullet", 0.5, "stress", "turbo", "MPa", azimuth=-115.0, elevation=20.0),
    Panel("thunder", 0.25, "temperature", "inferno", "K", azimuth=-70.0, elevation=15.0),
    Panel("foam", 0.1, "stress", "viridis", "MPa", azimuth=35.0, elevation=30.0),
    Panel("bullettorso", 0.05, "strain", "coolwarm", "", azimuth=-100.0, elevation=10.0),
)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scale", type=float, help="one dataset scale for all (default: per dataset)")
    p.add_argument("--size", type=int, default=512, help="image edge of each panel in pixels")
    p.add_argument("--dpi", type=int, default=100)
    p.add_argument("--out", type=Path, default=FIGURES / "datasets.png")
    args = p.parse_args(argv)

    title = "Dataset analogs, each colour-mapped by one attribute (headlight shading)"
    fig, cells = panel_grid(2, 3, args.size, args.dpi, title)
    for cell, panel in zip(cells, PANELS, strict=True):
        start = time.perf_counter()
        scale = args.scale if args.scale is not None else panel.scale
        particles = make_dataset(panel.key, scale=scale)
        grid = SphereCenterGrid.build(particles)
        lo, hi = value_range(particles, panel.attribute)
        coloring = Coloring(panel.attribute, panel.colormap, lo, hi, panel.unit)
        camera = frame_camera(particles, args.size, panel.azimuth, panel.elevation)
        frame = render_colored(grid, camera, coloring)
        name = DATASETS[panel.key].name
        image_panel(cell, frame.rgb, f"{name}: {particles.n:,} particles (scale {scale:g})",
                    coloring)  # fmt: skip
        print(f"{name}: {particles.n:,} particles, {time.perf_counter() - start:.1f} s")
        del grid, particles
    save(fig, args.out, args.dpi)


if __name__ == "__main__":
    main()
