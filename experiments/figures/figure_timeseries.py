"""figures/timeseries.png: six steps of the JP8 analog's break-up (like the paper's Fig. 8),
one camera and one colour range for all, each panel with its step and frame time."""

from __future__ import annotations

import argparse

import numpy as np

from cgt_drjit.camera import Camera
from cgt_drjit.datasets import JP8_STEPS, jp8_series
from cgt_drjit.playback import play
from cgt_drjit.render import Settings

from ..lib.common import FIGURES
from ..lib.plotting import Coloring, image_panel, panel_grid, save


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=0.25)
    parser.add_argument("--size", type=int, default=320)
    args = parser.parse_args()
    series = jp8_series(scale=args.scale)
    last = series[JP8_STEPS - 1]  # frame the break-up: the last step spans the most
    lo_hi = np.percentile(last.positions, [1.0, 99.0], axis=0)  # a few stray fragments aside
    cam = Camera.auto_frame(*lo_hi, args.size, args.size, azimuth=40, elevation=20)
    lo, hi = 290.0, 1200.0
    settings = Settings(attribute="temperature", colormap="inferno", value_range=(lo, hi))
    steps = [round(i * (JP8_STEPS - 1) / 5) for i in range(6)]
    coloring = Coloring("temperature", "inferno", lo, hi, unit="K")
    fig, panels = panel_grid(1, 6, args.size, title=f"JP8 analog, {last.n:,} particles a step: "
                             "the grid is rebuilt for every step")  # fmt: skip
    for axes, item in zip(panels, play(series, settings, cam, steps), strict=True):
        image_panel(axes, item.frame.rgb, f"step {item.step} (t = {item.time:.2f}): "
                    f"{item.frame_ms:.0f} ms", coloring)  # fmt: skip
    save(fig, FIGURES / "timeseries.png")


if __name__ == "__main__":
    main()
