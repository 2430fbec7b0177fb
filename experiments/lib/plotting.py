"""Shared by the figure scripts: render a dataset, draw image panels with colour bars.

The colour bars use the very tables the renderer interpolates (``cgt_drjit.colormaps``), in
their sRGB encoding (``colormap_srgb``; the renderer shades the same table decoded to linear
RGB and the PNG encodes it back), so a bar shows exactly the colours of unshaded particles;
the rendered particles are those colours shaded by the light (by the headlight in
``render_colored``).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from PIL import Image

import cgt_drjit  # noqa: F401  (selects a working libLLVM before drjit loads)
from cgt_drjit.camera import Camera
from cgt_drjit.colormaps import colormap_srgb
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.image_io import linear_to_srgb8
from cgt_drjit.particles import ParticleSet
from cgt_drjit.render import Frame, Settings, render

matplotlib.use("Agg")  # files only, no display


@dataclass(frozen=True)
class Coloring:
    """What a panel's colour encodes: attribute, colour map and range (for the bar)."""

    attribute: str
    colormap: str
    lo: float
    hi: float
    unit: str = ""

    @property
    def label(self) -> str:
        return f"{self.attribute} ({self.unit})" if self.unit else self.attribute


def mpl_colormap(name: str) -> ListedColormap:
    """The renderer's table of a colour map as a matplotlib colour map (sRGB-encoded, as
    matplotlib draws colours)."""
    return ListedColormap(colormap_srgb(name), name=f"cgt_{name}")


def value_range(particles: ParticleSet, attribute: str) -> tuple[float, float]:
    """Min and max of one attribute over all particles."""
    values = particles.attribute(attribute)
    return float(values.min()), float(values.max())


def frame_camera(
    particles: ParticleSet, size: int, azimuth: float = 45.0, elevation: float = 30.0
) -> Camera:
    """A square auto-framed camera on the particles' bounds."""
    return Camera.auto_frame(*particles.bounds, size, size, azimuth=azimuth, elevation=elevation)


def render_colored(
    grid: SphereCenterGrid,
    camera: Camera,
    coloring: Coloring,
    cull: tuple[tuple[str, float, float], ...] = (),
) -> Frame:
    """One frame coloured by ``coloring`` under the headlight, optionally range-culled."""
    settings = Settings(
        attribute=coloring.attribute,
        colormap=coloring.colormap,
        value_range=(coloring.lo, coloring.hi),
        cull=cull,
    )
    return render(grid, camera, settings)


# Layout of one panel in figure pixels: title, image, colour bar with its ticks and label.
TITLE_PX, GAP_PX, BAR_PX, BAR_TEXT_PX, SIDE_PX, SUPTITLE_PX = 44, 12, 14, 46, 14, 44


def panel_grid(
    rows: int, cols: int, size: int, dpi: int = 100, title: str = ""
) -> tuple[Figure, list[tuple[Axes, Axes]]]:
    """A figure of rows x cols panels, each an image of exactly ``size`` x ``size`` figure
    pixels (one rendered pixel each at ``dpi``) above a colour bar: (figure, [(image axes,
    colour bar axes)] in row-major order)."""
    cell_w = size + 2 * SIDE_PX
    cell_h = TITLE_PX + size + GAP_PX + BAR_PX + BAR_TEXT_PX
    top = SUPTITLE_PX if title else 0
    width, height = cols * cell_w, top + rows * cell_h
    fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    if title:
        fig.suptitle(title, y=1 - 0.5 * SUPTITLE_PX / height, va="center", fontsize=12)
    panels = []
    for r in range(rows):
        for c in range(cols):
            x = c * cell_w + SIDE_PX
            y = height - top - r * cell_h - TITLE_PX - size  # bottom of the image
            image_ax = fig.add_axes((x / width, y / height, size / width, size / height))
            bar_x = x + 0.1 * size
            bar_y = y - GAP_PX - BAR_PX
            bar_ax = fig.add_axes((bar_x / width, bar_y / height, 0.8 * size / width,
                                   BAR_PX / height))  # fmt: skip
            panels.append((image_ax, bar_ax))
    return fig, panels


def image_panel(
    axes: tuple[Axes, Axes],
    rgb: np.ndarray,
    title: str,
    coloring: Coloring | None = None,
    ticks: Sequence[float] | None = None,
    tick_labels: Sequence[str] | None = None,
) -> None:
    """Draw a linear-RGB image (as sRGB) with a title and, given a colouring, a colour bar
    under it naming the attribute and its range (``ticks``/``tick_labels``: where and how
    to label the bar; default: matplotlib's choice). ``axes`` is one of panel_grid's."""
    ax, bar_ax = axes
    ax.imshow(linear_to_srgb8(rgb), interpolation="nearest")
    ax.set_title(title, fontsize=10)
    ax.set_axis_off()
    if coloring is None:
        bar_ax.set_axis_off()
        return
    mappable = ScalarMappable(Normalize(coloring.lo, coloring.hi), mpl_colormap(coloring.colormap))
    bar = ax.figure.colorbar(mappable, cax=bar_ax, orientation="horizontal")
    bar.set_label(f"{coloring.label}: {coloring.lo:.4g} to {coloring.hi:.4g}", fontsize=9)
    if ticks is not None:
        bar.set_ticks(list(ticks), labels=list(tick_labels) if tick_labels else None)
    bar.ax.tick_params(labelsize=8)


def save(fig: Figure, path: Path, dpi: int = 100) -> None:
    """Write a figure as an RGB PNG and report its size."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format="png")
    plt.close(fig)
    with Image.open(buffer) as image:  # RGB without alpha, best compression: a smaller file
        image.convert("RGB").save(path, optimize=True)
    print(f"wrote {path} ({path.stat().st_size / 2**20:.2f} MiB)")
