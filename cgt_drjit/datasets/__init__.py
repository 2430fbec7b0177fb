"""Procedural analogs of the paper's six material-point-method (MPM) datasets.

The paper evaluates on six MPM simulation snapshots (Table I) that are not
public. These generators rebuild their character: dense lattices of
equal-radius particles filling solids (as MPM seeds its particles), large empty
space around and inside the solids, and a few physical attributes with spatial
structure for colour maps and parameter range culling. At ``scale=1`` each has
the paper's particle count exactly.

Conventions shared by every dataset
-----------------------------------
* **Count.** ``dataset_count(name, scale) = max(1, round(paper_count * scale))``
  (Python's ``round``); the generators produce exactly that many particles.
* **Lattice and radius.** Particles sit on a cubic lattice of spacing ``h``
  (points at ``(i + 1/2) h``), jittered by at most ``0.08 h`` per axis, with one
  radius ``r = h / 1.8`` for all, so neighbours overlap slightly (spacing = 0.9
  diameters), as MPM renderings look. The geometry is fixed in world units
  whatever the scale; at ``scale=1`` ``h = 0.9`` and ``r = 0.5``. Other scales
  start from ``h = 0.9 * scale**(-1/3)`` and refine ``h`` until the solids hold
  between 1x and 1.05x the count (walls thinner than ``1.1 h`` are thickened
  to stay closed).
* **Exact count.** The surplus lattice points (at most 5%) are removed
  deterministically: from the top (largest z) of a designated part, so that a
  container's rim, a fuel's fill level or a block's top face comes out a little
  lower (within the last, partial lattice layer a seeded random subset is
  kept), or, for the Thunder flame, its weakest fringe points (as if its
  threshold were raised).
* **Determinism.** Everything derives from ``seed`` through numpy's
  ``Generator(PCG64(...))``: the same seed gives bit-identical arrays (on one
  platform and numpy version), another seed other jitter, trimming and random
  geometry (voids, flame turbulence, fragments, debris). The random geometry is
  normalised per seed (flame fill, foam porosity), so every seed meets the count
  at ``h = 0.9``.
* **Memory.** Positions and attributes are float32 and written once into their
  final arrays, slice by slice, so the peak is close to the output itself
  (BulletTorso at scale 1: about 1 GB of output).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..particles import ParticleSet, TimeSeries
from .bullet import _Bullet
from .bullettorso import _BulletTorso
from .cylinder import _Cylinder
from .foam import _Foam
from .jp8 import _JP8, _jp8_state, _jp8_step, _JP8State
from .lattice import JITTER, _build, _Geometry, _Lattice, _Pass, _trim_plan  # noqa: F401
from .thunder import _Thunder

__all__ = [
    "DATASETS",
    "DatasetInfo",
    "JP8_STATIC_STEP",
    "JP8_STEPS",
    "dataset_count",
    "jp8_series",
    "make_dataset",
]

JP8_STEPS = 173  # time steps of the paper's JP8 series
JP8_STATIC_STEP = 100  # the step of the 173-step series that make_dataset("jp8") returns


@dataclass(frozen=True)
class DatasetInfo:
    """One dataset: the paper's name and count, what it shows, its attributes, its generator."""

    name: str
    paper_count: int
    description: str
    attribute_names: tuple[str, ...]
    generator: Callable[[float, int], ParticleSet]
    radius: float  # radius at scale 1 (world units); the spacing is 1.8 radii

    def count(self, scale: float = 1.0) -> int:
        """Particles at ``scale``: max(1, round(paper_count * scale))."""
        return _count(self.paper_count, scale)


def _count(base: int, scale: float) -> int:
    if isinstance(scale, bool) or not isinstance(scale, int | float | np.integer | np.floating):
        raise TypeError(f"scale must be a real number, got {type(scale).__name__}")
    scale = float(scale)
    if not math.isfinite(scale) or scale <= 0.0:
        raise ValueError(f"scale must be finite and > 0, got {scale}")
    return max(1, round(base * scale))


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _source(key: str, scale: float, seed: int, **extra: object) -> str:
    more = "".join(f",{k}={v}" for k, v in extra.items())
    return f"dataset:{key}(scale={float(scale):g},seed={seed}{more})"


def _static(key: str, cls: type[_Geometry]) -> Callable[[float, int], ParticleSet]:
    def generate(scale: float = 1.0, seed: int = 0) -> ParticleSet:
        seed = _check_seed(seed)
        count = _count(cls.paper_count, scale)
        return _build(cls(seed), count, seed, _source(key, scale, seed))

    generate.__name__ = f"generate_{key}"
    generate.__doc__ = f"The {key} analog at ``scale`` (see the module docstring). {cls.__doc__}"
    return generate


def _jp8_time(k: int, steps: int) -> float:
    return k / (steps - 1) if steps > 1 else 0.0


def _generate_jp8(scale: float = 1.0, seed: int = 0) -> ParticleSet:
    """JP8 at step JP8_STATIC_STEP of the 173-step series: the container breaking up."""
    seed = _check_seed(seed)
    st = _jp8_state(_count(_JP8.paper_count, scale), seed)
    t = _jp8_time(JP8_STATIC_STEP, JP8_STEPS)
    return _jp8_step(st, t, _source("jp8", scale, seed))


DATASETS: dict[str, DatasetInfo] = {
    "cylinder": DatasetInfo(
        "Cylinder",
        _Cylinder.paper_count,
        "An open cylindrical container (wall and floor, hollow inside) under internal pressure, "
        "bulging at mid-height and heated from below; a weld seam raises the wall stress.",
        _Cylinder.attribute_names,
        _static("cylinder", _Cylinder),
        0.5,
    ),
    "jp8": DatasetInfo(
        "JP8",
        _JP8.paper_count,
        "A closed steel container in a fire breaking up: wall and lid fragments fly out and "
        "tumble while the JP-8 fuel sprays out behind them, burns and pools on the ground "
        f"(step {JP8_STATIC_STEP} of the {JP8_STEPS}-step series, see jp8_series).",
        _JP8.attribute_names,
        _generate_jp8,
        0.5,
    ),
    "bullet": DatasetInfo(
        "Bullet",
        _Bullet.paper_count,
        "A bullet half-way through a thick vertical plate: a raised crater lip at the entry, "
        "a cracked bulge at the back, spall and ejecta flying from both faces.",
        _Bullet.attribute_names,
        _static("bullet", _Bullet),
        0.5,
    ),
    "thunder": DatasetInfo(
        "Thunder",
        _Thunder.paper_count,
        "A horizontal alloy container filled with explosive, on two saddles, engulfed by a "
        "turbulent pool-fire plume of hot gas particles.",
        _Thunder.attribute_names,
        _static("thunder", _Thunder),
        0.5,
    ),
    "foam": DatasetInfo(
        "Foam",
        _Foam.paper_count,
        "A foam microstructure: a block riddled with thousands of overlapping spherical voids, "
        "compressed from the top, stress concentrated in its thin struts.",
        _Foam.attribute_names,
        _static("foam", _Foam),
        0.5,
    ),
    "bullettorso": DatasetInfo(
        "BulletTorso",
        _BulletTorso.paper_count,
        "A human torso with soft tissue, organs (lungs, heart, liver, intestines), spine, ribs "
        "and sternum, and a bullet at the end of its wound cavity.",
        _BulletTorso.attribute_names,
        _static("bullettorso", _BulletTorso),
        0.5,
    ),
}


def _info(name: str) -> tuple[str, DatasetInfo]:
    key = str(name).lower()
    if key not in DATASETS:
        raise ValueError(f"unknown dataset {name!r}; valid names: {', '.join(DATASETS)}")
    return key, DATASETS[key]


def dataset_count(name: str, scale: float = 1.0) -> int:
    """Exact particle count of a dataset at ``scale``, without generating it."""
    return _info(name)[1].count(scale)


def make_dataset(name: str, scale: float = 1.0, seed: int = 0) -> ParticleSet:
    """Generate a dataset (case-insensitive name) with ``dataset_count(name, scale)`` particles."""
    return _info(name)[1].generator(scale, seed)


def jp8_series(scale: float = 1.0, seed: int = 0, steps: int = JP8_STEPS) -> TimeSeries:
    """The JP8 break-up as a lazy time series of ``steps`` steps (normalised times 0..1).

    The intact container heats in the fire and bulges; from t = 0.2 its wall
    fragments (Voronoi pieces) detach one after another, spreading from a hot
    spot, the lid pieces early; they fly ballistically, tumble and cool. The
    fuel behind each opening sprays out, burns (up to about 1,200 K) and pools
    on the ground. Attributes: material (0 steel, 1 fuel), temperature (K),
    speed (world units per unit of normalised time).

    Every step has the same particles in the same order (the count stays
    constant); step k is computed on demand, in closed form, from the intact
    state, which is generated once, on first access, and kept by the series
    (about 40 bytes a particle). Other step counts resample the same
    evolution, so with the default 173 steps, step ``JP8_STATIC_STEP``
    equals ``make_dataset("jp8")``.
    """
    seed = _check_seed(seed)
    count = _count(_JP8.paper_count, scale)
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    steps = int(steps)
    cache: dict[str, _JP8State] = {}
    source = _source("jp8_series", scale, seed, steps=steps)

    def load(k: int) -> ParticleSet:
        if "state" not in cache:
            cache["state"] = _jp8_state(count, seed)
        step_source = _source("jp8", scale, seed, step=f"{k}/{steps}")
        return _jp8_step(cache["state"], _jp8_time(k, steps), step_source)

    loaders = [lambda k=k: load(k) for k in range(steps)]
    return TimeSeries(loaders, [_jp8_time(k, steps) for k in range(steps)], source)
