"""figures/soft_shadows.png: one dataset under an area light with no shadows, 2x2, 4x4 and
8x8 shadow rays per pixel (like the paper's Fig. 9), each panel with its frame time."""

from __future__ import annotations

import argparse

from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.render import Settings, render
from cgt_drjit.shading import auto_rectangle_light

from ..lib.common import FIGURES
from ..lib.plotting import Coloring, frame_camera, image_panel, panel_grid, save, value_range


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="jp8")
    parser.add_argument("--attribute", default="temperature")
    parser.add_argument("--scale", type=float, default=0.25)
    parser.add_argument("--size", type=int, default=400)
    args = parser.parse_args()
    ps = make_dataset(args.dataset, scale=args.scale)
    grid = SphereCenterGrid.build(ps)
    cam = frame_camera(ps, args.size)
    light = auto_rectangle_light(*ps.bounds, cam.origin, cam.up)
    lo, hi = value_range(ps, args.attribute)
    coloring = Coloring(args.attribute, "inferno", lo, hi)
    fig, panels = panel_grid(1, 4, args.size, title=f"{args.dataset} analog, {ps.n:,} particles: "
                             "soft shadows from an area light at 5 % solid angle")  # fmt: skip
    for axes, n in zip(panels, (0, 2, 4, 8), strict=True):
        settings = Settings(attribute=args.attribute, colormap="inferno", value_range=(lo, hi),
                            light=light, shadows=n, ambient=0.1)  # fmt: skip
        render(grid, cam, settings)  # warm-up (compilation)
        frame = render(grid, cam, settings)
        label = "no shadows" if n == 0 else f"{n}x{n} shadow rays"
        image_panel(axes, frame.rgb, f"{label}: {frame.render_ms:.0f} ms", coloring)
    save(fig, FIGURES / "soft_shadows.png")


if __name__ == "__main__":
    main()
