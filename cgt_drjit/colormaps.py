"""Named colour maps as RGB lookup tables, and their application to attribute values.

The tables are matplotlib's maps sampled to 256 entries by
``experiments/figures/export_colormaps.py`` and shipped in ``cgt_drjit/data/colormaps.npz``,
so rendering needs no matplotlib. Entry i of a table is the map at i / (K - 1).

Colour spaces: matplotlib's values are sRGB-encoded (what a screen shows), while the renderer
shades in linear RGB and its PNG writer encodes linear to sRGB. So :func:`colormap` gives the
table decoded to linear RGB (the renderer's albedo: an unshaded pixel shows matplotlib's
colour), and :func:`colormap_srgb` gives matplotlib's values (for colour bars drawn by
matplotlib). Qualitative palettes (tab10, tab20, for particle types) are kept apart, as
their listed colours (:func:`palette_srgb`). :func:`apply_colormap` interpolates whatever
table it gets, linear in its values.

Mapping a value v with a range [lo, hi]: ``x = (v - lo) / (hi - lo)`` is clamped to [0, 1]
and the table is interpolated linearly between its entries at ``x (K - 1)``. Like
matplotlib's ``Normalize``, ``lo == hi`` maps every value to entry 0; NaN maps to entry 0
too. ``lo > hi`` reverses the map. In Dr.Jit the range and the table size are opaque and the
table is a buffer, so another range or another map compiles nothing.
"""

from __future__ import annotations

from functools import cache
from importlib import resources

import drjit as dr
import numpy as np
from drjit.llvm import Array3f, Float, UInt32

_ARCHIVE = "colormaps.npz"
_PALETTES = "palettes.npz"


@cache
def _archive(file: str) -> dict[str, np.ndarray]:
    """The read-only tables of one packaged ``data/`` archive (names starting "_" skipped)."""
    source = resources.files(__package__).joinpath("data", file)
    with source.open("rb") as handle, np.load(handle, allow_pickle=False) as archive:
        tables = {name: archive[name] for name in archive.files if not name.startswith("_")}
    for table in tables.values():
        table.setflags(write=False)
    return tables


def _tables() -> dict[str, np.ndarray]:
    return _archive(_ARCHIVE)


def _palettes() -> dict[str, np.ndarray]:
    return _archive(_PALETTES)


def palette_names() -> tuple[str, ...]:
    """The qualitative palettes (one colour per category), sorted."""
    return tuple(sorted(_palettes()))


def palette_srgb(name: str) -> np.ndarray:
    """Matplotlib's listed colours of a qualitative palette (tab10, tab20), sRGB-encoded:
    a fresh (K, 3) float32 array."""
    tables = _palettes()
    if not isinstance(name, str) or name.lower() not in tables:
        raise ValueError(f"unknown palette {name!r}; expected one of {list(palette_names())}")
    return tables[name.lower()].copy()


def colormap_names() -> tuple[str, ...]:
    """The names :func:`colormap` accepts, sorted."""
    return tuple(sorted(_tables()))


def colormap_srgb(name: str) -> np.ndarray:
    """Matplotlib's table of a named map, sRGB-encoded: a fresh (256, 3) float32 array in
    [0, 1] (for colour bars; the renderer uses :func:`colormap`)."""
    tables = _tables()
    if not isinstance(name, str) or name.lower() not in tables:
        raise ValueError(f"unknown colour map {name!r}; expected one of {list(colormap_names())}")
    return tables[name.lower()].copy()


def colormap(name: str) -> np.ndarray:
    """The renderer's table of a named map: matplotlib's colours decoded to linear RGB, a
    fresh (256, 3) float32 array in [0, 1]."""
    return srgb_to_linear(colormap_srgb(name)).astype(np.float32)


def srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear RGB (IEC 61966-2-1, in float64); the inverse
    of the PNG writer's encoding."""
    c = np.asarray(srgb, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _check_lut(lut: np.ndarray) -> np.ndarray:
    table = np.asarray(lut, dtype=np.float32)
    if table.ndim != 2 or table.shape[1] != 3 or table.shape[0] < 2:
        raise ValueError(f"colour table has shape {table.shape}; expected (K, 3) with K >= 2")
    return table


def lut_to_drjit(lut: np.ndarray) -> Float:
    """A (K, 3) table as the flat Float buffer :func:`apply_colormap` gathers from."""
    flat = Float(np.ascontiguousarray(_check_lut(lut)).reshape(-1))
    dr.eval(flat)
    return flat


def apply_colormap(
    values: Float, lo: float | Float, hi: float | Float, lut: np.ndarray | Float
) -> Array3f:
    """Colours of ``values`` through ``lut`` over the range [lo, hi] (module notes).

    ``lut`` is a (K, 3) array or a flat Float from :func:`lut_to_drjit` (reuse that to
    avoid uploading the table every frame). ``lo`` and ``hi`` become opaque.
    """
    table = lut if isinstance(lut, Float) else lut_to_drjit(lut)
    entries = dr.width(table) // 3
    if entries < 2 or dr.width(table) != 3 * entries:
        raise ValueError(f"colour table has {dr.width(table)} floats; expected 3 K with K >= 2")
    lo_v, hi_v = _opaque(lo), _opaque(hi)
    last = dr.opaque(UInt32, entries - 1)
    span = hi_v - lo_v
    scale = dr.select(span != 0, 1.0 / span, 0.0)
    x = (Float(values) - lo_v) * scale
    x = dr.select(x > 0, x, 0.0)  # NaN (including inf * 0) goes to 0 as well
    x = dr.select(x < 1, x, 1.0)
    pos = x * Float(last)
    index = UInt32(pos)  # pos >= 0: truncation is floor
    index = dr.select(index < last, index, last - 1)
    frac = pos - Float(index)
    c0 = dr.gather(Array3f, table, index)
    c1 = dr.gather(Array3f, table, index + 1)
    return dr.fma(c1 - c0, frac, c0)


def apply_colormap_numpy(values: np.ndarray, lo: float, hi: float, lut: np.ndarray) -> np.ndarray:
    """Float64 twin of :func:`apply_colormap`: (..., 3) colours of ``values``."""
    table = _check_lut(lut).astype(np.float64)
    v = np.asarray(values, dtype=np.float64)
    span = float(hi) - float(lo)
    with np.errstate(invalid="ignore"):
        x = (v - float(lo)) * (1.0 / span if span != 0 else 0.0)
    x = np.where(x > 0, x, 0.0)
    x = np.where(x < 1, x, 1.0)
    last = table.shape[0] - 1
    pos = x * last
    index = np.minimum(pos.astype(np.int64), last - 1)
    frac = (pos - index)[..., None]
    return table[index] + (table[index + 1] - table[index]) * frac


def _opaque(value: float | Float) -> Float:
    if isinstance(value, Float):
        if dr.width(value) != 1:
            raise ValueError(f"range bound has width {dr.width(value)}; expected one value")
        out = Float(value)
        dr.make_opaque(out)
        return out
    return dr.opaque(Float, float(value))
