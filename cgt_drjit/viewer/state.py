"""What the browser may change, and the checks every change passes on the server.

A page can only send values for the fields of :class:`ViewSettings` (and a camera pose,
see :mod:`.camera_sync`); no path, no code, no free-form string reaches the renderer.
Each value is checked here against limits the server derived from the data (attribute
names and bounds, number of time steps), not against the widget's own min/max, which a
client could rewrite. A refused value raises :class:`ViewError` with a one-line reason and
leaves the settings as they were.

=============  ================  ===========  ==============================================
field          type              default      meaning
=============  ================  ===========  ==============================================
attribute      str or None       first attr   colour by this attribute (None: one colour)
colormap       str               viridis      colour map (cgt_drjit.colormaps)
value_range    (lo, hi) or None  data range   colour map range
cull           {name: (lo, hi)}  {}           run-time range culling: keep lo <= v <= hi
light          bool              False        area light (or the --light file) on; off:
                                              headlight
shadows        int               2            shadow rays N (N x N per hit), 0..MAX_SHADOWS
ao             int               0            ambient-occlusion rays N (N x N per hit and
                                              pass), 0 (off)..MAX_AO
ao_distance    float or None     4 radii      reach D of the AO rays (world units), within
                                              AO_DISTANCE_RADII x the data's mean radius
                                              (None: the renderer's default for the step)
passes         int               8            shadow / AO passes accumulated at rest,
                                              1..MAX_PASSES
size           int               768          longest image side in pixels, SIZES
reduce         int               2            reduced-resolution divisor while moving, 1..4
progressive    bool              True         reduced frames while moving, full at rest
step           int               0            time step of a series, 0..steps-1
playing        bool              False        advance the time step after every frame
=============  ================  ===========  ==============================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from ..ambient_occlusion import AO_DISTANCE_RADII
from ..colormaps import colormap_names

MAX_SHADOWS = 8  # N x N shadow rays per hit in the viewer (cgt-render allows 64)
MAX_AO = 8  # N x N AO rays per hit and pass in the viewer (cgt-render allows 64)
AO_DISTANCE_RADII_RANGE = (0.25, 32.0)  # AO distance D in the viewer, in mean radii
MAX_PASSES = 32
MAX_REDUCE = 4
SIZES = (256, 384, 512, 640, 768, 1024, 1280, 1536)
NO_ATTRIBUTE = "(none)"


class ViewError(ValueError):
    """A value from the page that the server refuses; the message names field and value."""


@dataclass(frozen=True)
class Limits:
    """What the data allows: attribute names with their [min, max], the step count and
    the mean particle radius (the scale of the AO distance)."""

    attribute_bounds: dict[str, tuple[float, float]]
    steps: int = 1
    mean_radius: float = 1.0

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return tuple(self.attribute_bounds)

    @property
    def ao_distance_range(self) -> tuple[float, float]:
        """The AO distances a page may ask for: AO_DISTANCE_RADII_RANGE mean radii."""
        lo, hi = AO_DISTANCE_RADII_RANGE
        return lo * self.mean_radius, hi * self.mean_radius

    @property
    def default_ao_distance(self) -> float:
        """The renderer's default AO distance (AO_DISTANCE_RADII mean radii)."""
        return AO_DISTANCE_RADII * self.mean_radius


@dataclass(frozen=True)
class ViewSettings:
    """Every view setting a page may change (see the module docstring for the table)."""

    attribute: str | None = None
    colormap: str = "viridis"
    value_range: tuple[float, float] | None = None
    cull: dict[str, tuple[float, float]] = field(default_factory=dict)
    light: bool = False
    shadows: int = 2
    ao: int = 0
    ao_distance: float | None = None
    passes: int = 8
    size: int = 768
    reduce: int = 2
    progressive: bool = True
    step: int = 0
    playing: bool = False

    def with_value(self, name: str, value: Any, limits: Limits) -> ViewSettings:
        """A copy with ``name`` set to ``value`` after the server-side check (else ViewError)."""
        check = _CHECKS.get(name)
        if check is None:
            raise ViewError(f"{name}: not a view setting")
        return replace(self, **{name: check(value, limits, self)})

    def with_cull(self, name: str, value: Any, limits: Limits) -> ViewSettings:
        """A copy whose range culling of attribute ``name`` is ``value`` = (lo, hi); the
        data's full range (or wider) switches culling of that attribute off."""
        if name not in limits.attribute_bounds:
            raise ViewError(f"range culling: no attribute {name!r}")
        lo, hi = _pair(value, f"range culling of {name}")
        amin, amax = limits.attribute_bounds[name]
        cull = dict(self.cull)
        if lo <= amin and hi >= amax:
            cull.pop(name, None)
        else:
            cull[name] = (lo, hi)
        return replace(self, cull=cull)


def _pair(value: Any, what: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ViewError(f"{what}: {value!r} is not two numbers lo, hi") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ViewError(f"{what}: {value!r}; expected finite numbers lo <= hi")
    return lo, hi


def _int(value: Any, name: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ViewError(f"{name}: {value!r} is not an integer in {lo}..{hi}")
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        raise ViewError(f"{name}: {value!r} is not an integer in {lo}..{hi}")
    if not lo <= int(value) <= hi:
        raise ViewError(f"{name}: {int(value)} is out of range {lo}..{hi}")
    return int(value)


def _float(value: Any, name: str, lo: float, hi: float) -> float:
    what = f"{name}: {value!r} is not a number in {lo:.6g}..{hi:.6g}"
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ViewError(what)
    if not math.isfinite(value):
        raise ViewError(what)
    slack = 1e-6 * (hi - lo)  # a slider's end, rounded by the page
    if not lo - slack <= value <= hi + slack:
        raise ViewError(f"{name}: {value:.6g} is out of range {lo:.6g}..{hi:.6g}")
    return min(max(float(value), lo), hi)


def _bool(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise ViewError(f"{name}: {value!r} is not true or false")
    return value


def _check_attribute(value: Any, limits: Limits, _: ViewSettings) -> str | None:
    if value is None or value == NO_ATTRIBUTE:
        return None
    if value not in limits.attribute_bounds:
        raise ViewError(f"attribute: {value!r}; the data has {list(limits.attribute_names)}")
    return str(value)


def _check_colormap(value: Any, limits: Limits, _: ViewSettings) -> str:
    if value not in colormap_names():
        raise ViewError(f"colormap: {value!r}; expected one of {list(colormap_names())}")
    return str(value)


def _check_value_range(value: Any, limits: Limits, _: ViewSettings) -> tuple[float, float] | None:
    return None if value is None else _pair(value, "colour range")


def _check_size(value: Any, limits: Limits, _: ViewSettings) -> int:
    size = _int(value, "size", min(SIZES), max(SIZES))
    if size not in SIZES:
        raise ViewError(f"size: {size}; expected one of {list(SIZES)}")
    return size


def _check_ao_distance(value: Any, limits: Limits, _: ViewSettings) -> float:
    lo, hi = limits.ao_distance_range
    return _float(value, "ao_distance", lo, hi)


_CHECKS = {
    "attribute": _check_attribute,
    "colormap": _check_colormap,
    "value_range": _check_value_range,
    "light": lambda v, limits, s: _bool(v, "light"),
    "shadows": lambda v, limits, s: _int(v, "shadows", 0, MAX_SHADOWS),
    "ao": lambda v, limits, s: _int(v, "ao", 0, MAX_AO),
    "ao_distance": _check_ao_distance,
    "passes": lambda v, limits, s: _int(v, "passes", 1, MAX_PASSES),
    "size": _check_size,
    "reduce": lambda v, limits, s: _int(v, "reduce", 1, MAX_REDUCE),
    "progressive": lambda v, limits, s: _bool(v, "progressive"),
    "step": lambda v, limits, s: _int(v, "step", 0, limits.steps - 1),
    "playing": lambda v, limits, s: _bool(v, "playing"),
}
