"""A colour bar or a type legend drawn beside a rendered image (``--colorbar``).

The render's own pixels stay untouched: the key is drawn by matplotlib (the ``plots``
extra) as a strip of the image's height and joined to its right edge, so the PNG is the
image plus a key. A continuous attribute gets a vertical colour bar of its map over the
value range, with ticks and the attribute's name; a categorical one (particle types,
elements) a swatch and a label per kind present.
"""

from __future__ import annotations

import numpy as np

from .categories import Categories
from .colormaps import colormap_srgb


class LegendError(ValueError):
    """The key cannot be drawn (matplotlib missing); one line for the command line."""


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.figure import Figure
    except ImportError:
        raise LegendError("--colorbar needs matplotlib: pip install 'cgt_drjit[plots]'") from None
    return Figure


def _strip(height: int, width: int, draw) -> np.ndarray:
    """An RGBA uint8 strip of ``height`` x ``width`` pixels that ``draw(figure)`` fills."""
    figure_type = _pyplot()
    dpi = 100
    fig = figure_type(figsize=(width / dpi, height / dpi), dpi=dpi)
    fig.patch.set_alpha(0.0)
    draw(fig)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    pixels = np.asarray(canvas.buffer_rgba(), dtype=np.uint8)
    return pixels[:height, :width].copy()


def _font(height: int) -> float:
    return float(np.clip(height / 40.0, 6.0, 28.0))


def colorbar_strip(height: int, colormap: str, lo: float, hi: float, label: str) -> np.ndarray:
    """A vertical colour bar of ``colormap`` over [lo, hi] (sRGB, as matplotlib shows it)."""
    width = max(80, int(0.22 * height))
    font = _font(height)

    def draw(fig) -> None:
        from matplotlib.colors import ListedColormap, Normalize

        ax = fig.add_axes((0.12, 0.06, 0.18, 0.8))
        cmap = ListedColormap(colormap_srgb(colormap))
        gradient = np.linspace(0.0, 1.0, 256)[:, None]
        ax.imshow(gradient, aspect="auto", cmap=cmap, origin="lower",
                  extent=(0, 1, lo, hi if hi != lo else lo + 1))  # fmt: skip
        ax.set_xticks([])
        ax.yaxis.tick_right()
        ax.tick_params(labelsize=font)
        ax.set_title(label, fontsize=font, loc="left")
        del Normalize

    return _strip(height, width, draw)


def legend_strip(height: int, cats: Categories) -> np.ndarray:
    """A swatch and a label per particle type (or element) present."""
    font = _font(height)
    longest = max(len(t) for t in cats.labels)
    width = max(80, int(font * (2.5 + 0.62 * longest) * 1.4))
    shown = min(len(cats.values), max(1, int(height / (font * 1.8))))

    def draw(fig) -> None:
        from matplotlib.patches import Patch

        handles = [
            Patch(
                facecolor=cats.colors_srgb[i],
                edgecolor="black",
                linewidth=0.4,
                label=cats.labels[i],
            )  # fmt: skip
            for i in range(shown)
        ]
        if shown < len(cats.values):
            handles.append(Patch(facecolor="none", edgecolor="none",
                                 label=f"+{len(cats.values) - shown} more"))  # fmt: skip
        fig.legend(handles=handles, loc="center left", fontsize=font, frameon=False,
                   bbox_to_anchor=(0.02, 0.5))  # fmt: skip

    return _strip(height, width, draw)


def attach(image: np.ndarray, strip: np.ndarray, transparent: bool) -> np.ndarray:
    """The RGBA image with the key joined on its right (opaque white unless transparent)."""
    h = image.shape[0]
    key = strip[:h]
    if key.shape[0] < h:
        key = np.concatenate([key, np.zeros((h - key.shape[0], *key.shape[1:]), np.uint8)])
    if not transparent:  # composite the key over white
        a = key[..., 3:4].astype(np.float64) / 255.0
        rgb = key[..., :3] * a + 255.0 * (1.0 - a)
        opaque = np.full((*key.shape[:2], 1), 255, np.uint8)
        key = np.concatenate([np.round(rgb).astype(np.uint8), opaque], axis=-1)
    return np.concatenate([image, key], axis=1)
