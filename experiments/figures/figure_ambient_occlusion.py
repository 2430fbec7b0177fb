"""figures/ambient_occlusion.png: the JP8 and Foam analogs under the headlight, with ambient
occlusion alone, and with AO and soft shadows, each panel with its frame time.

Panels per dataset (grey particles, so that only the lighting varies):

* headlight: ``albedo (0.15 + 0.85 |cos|)``, no secondary rays;
* AO: 4 x 4 AO rays per hit within the default D (4 mean radii), shown as the ambient
  term alone (ambient 1: ``albedo x AO``);
* AO + soft shadows: an area light at 5 % of the data's solid angle with 4 x 4 shadow
  rays and 4 x 4 AO rays, ambient 0.3: ``albedo (0.3 AO + E / pi x visibility)``.

Times: the second of two frames (the first compiles), all cores.
"""

from __future__ import annotations

import argparse
import io
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from PIL import Image

from cgt_drjit.camera import Camera
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.render import Settings, render
from cgt_drjit.shading import auto_rectangle_light

from ..lib.common import FIGURES
from ..lib.plotting import frame_camera, image_panel, panel_grid

# (key, name, scale, azimuth, zoom): the eye moved towards the data's centre by ``zoom``,
# so that particles span a few pixels and the crevices between them show.
DATASETS = (("jp8", "JP8", 0.05, 45.0, 0.55), ("foam", "Foam", 0.02, 35.0, 0.6))
GREY = (0.75, 0.75, 0.75)


def save_grey(fig: Figure, path: Path) -> None:
    """Write the figure as an 8-bit greyscale PNG: every panel is grey (grey particles,
    white lights), so this loses nothing and takes a third of an RGB file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=100, format="png")
    plt.close(fig)
    with Image.open(buffer) as image:
        image.convert("L").save(path, optimize=True)
    print(f"wrote {path} ({path.stat().st_size / 2**20:.2f} MiB)")


def zoomed(cam: Camera, zoom: float) -> Camera:
    """The camera with its eye ``zoom`` times as far from its target."""
    target, eye = np.asarray(cam.target), np.asarray(cam.origin)
    return replace(cam, origin=tuple((target + zoom * (eye - target)).tolist()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=300, help="panel edge in pixels")
    parser.add_argument("--ao", type=int, default=4, help="AO rays per hit: N x N")
    args = parser.parse_args()
    fig, panels = panel_grid(len(DATASETS), 3, args.size,
                             title="Ambient occlusion through CGT packets "
                             f"({args.ao}x{args.ao} AO rays a hit, D = 4 mean radii)")  # fmt: skip
    cells = iter(panels)
    for key, name, scale, azimuth, zoom in DATASETS:
        ps = make_dataset(key, scale=scale)
        grid = SphereCenterGrid.build(ps)
        cam = zoomed(frame_camera(ps, args.size, azimuth=azimuth), zoom)
        light = auto_rectangle_light(*ps.bounds, cam.origin, cam.up)
        variants = (
            ("headlight", Settings(base_color=GREY)),
            (f"AO {args.ao}x{args.ao}", Settings(base_color=GREY, ao=args.ao, ambient=1.0)),
            ("AO + soft shadows 4x4", Settings(base_color=GREY, ao=args.ao, light=light,
                                               shadows=4, ambient=0.3)),
        )  # fmt: skip
        for label, settings in variants:
            render(grid, cam, settings)  # warm-up (compilation)
            frame = render(grid, cam, settings)
            title = f"{name} ({ps.n:,}): {label}\n{frame.render_ms:.0f} ms"
            image_panel(next(cells), frame.rgb, title)
            print(f"{name} {label}: {frame.render_ms:.0f} ms", flush=True)
        del grid, ps
    save_grey(fig, FIGURES / "ambient_occlusion.png")


if __name__ == "__main__":
    main()
