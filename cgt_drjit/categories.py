"""Particle types and elements: one colour per type, the legend's entries, per-type radii.

A *categorical* attribute holds small integers that name a kind of particle: LAMMPS'
``type`` column (1, 2, ...) or the XYZ reader's ``species_id`` (0, 1, ... into the sorted
species names, which ``ParticleSet.labels`` keeps). It is coloured one colour per value
from a qualitative palette, not through a continuous colour map:

* element symbols as labels (C, H, Cu, ...) and ``ase`` installed: the CPK colours of
  Jmol (``ase.data.colors.jmol_colors``), one per element, whatever the file's order;
* otherwise matplotlib's ``tab10`` (up to 10 types) or ``tab20``: value ``v`` gets entry
  ``(v - base) mod K``, ``base`` the smallest value of the (first) step, so LAMMPS types
  1, 2, 3 are tab10's blue, orange, green.

Radii by type: ``--type-radius 1:0.5,2:1.2`` (types by value, or by label: ``C:0.7``);
elements take covalent or van der Waals radii from ``ase.data`` (``--element-radii``);
unmapped types keep their radius. All of it happens on the ParticleSet before the grid
is built, so the renderer sees ordinary radii and an ordinary attribute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .colormaps import palette_srgb, srgb_to_linear
from .particles import ParticleSet

CATEGORICAL_NAMES = ("type", "species_id")
ELEMENT_RADII = ("covalent", "vdw")
MAX_CATEGORIES = 4096  # distinct values a categorical attribute may hold


def is_categorical(particles: ParticleSet, name: str | None) -> bool:
    """Whether an attribute names particle kinds (``type``, ``species_id`` or labelled)."""
    return name is not None and (name in CATEGORICAL_NAMES or name in particles.labels)


def type_attribute(names: tuple[str, ...] | list[str]) -> str | None:
    """The attribute that holds the particle type: ``type``, else ``species_id``."""
    return next((n for n in CATEGORICAL_NAMES if n in names), None)


def _ase_data():
    try:
        import ase.data
        import ase.data.colors
    except ImportError:
        return None
    return ase.data


def atomic_numbers(labels: tuple[str, ...]) -> list[int] | None:
    """Atomic numbers of element-symbol labels (case as written, e.g. 'Cu'); None if any
    label is not an element or ``ase`` is missing."""
    data = _ase_data()
    if data is None or not labels:
        return None
    numbers = [data.atomic_numbers.get(label) for label in labels]
    return None if any(z is None or z == 0 for z in numbers) else numbers


@dataclass(frozen=True)
class Categories:
    """The kinds present in a categorical attribute, with their colours and legend text.

    ``table`` (K, 3, linear RGB) is what the renderer indexes with ``(v - base) mod K``;
    ``values``, ``labels`` and ``colors_srgb`` list the kinds present, for the legend.
    """

    name: str
    values: tuple[int, ...]
    labels: tuple[str, ...]
    colors_srgb: np.ndarray
    table: tuple[tuple[float, float, float], ...]
    base: int
    source: str  # where the colours come from: "jmol", "tab10" or "tab20"


def categories(particles: ParticleSet, name: str, base: int | None = None) -> Categories:
    """Colours and legend entries of the categorical attribute ``name``.

    ``base`` is the value of palette entry 0 (default: the smallest value present).
    Raises ValueError naming the attribute when its values are not integers.
    """
    raw = particles.attribute(name).astype(np.float64)
    values = np.unique(raw)
    if not np.array_equal(values, np.rint(values)):
        bad = values[values != np.rint(values)][0]
        raise ValueError(
            f"attribute {name!r} holds {bad:g}, not an integer: a type must be a whole number "
            "(colour it with a colour map under another name, or round it first)"
        )
    if values.size > MAX_CATEGORIES:
        raise ValueError(
            f"attribute {name!r} holds {values.size} distinct values; at most "
            f"{MAX_CATEGORIES} types can have a colour each"
        )
    present = tuple(int(v) for v in values)
    labels = particles.labels.get(name)
    numbers = atomic_numbers(labels) if labels else None
    if labels and numbers is not None:
        data = _ase_data()
        srgb = np.asarray(data.colors.jmol_colors[numbers], dtype=np.float64)
        base, source = 0, "jmol"
    else:
        source = "tab10" if max(present) - min(present) < 10 else "tab20"
        srgb = palette_srgb(source).astype(np.float64)
        base = min(present) if base is None else int(base)
    k = srgb.shape[0]
    table = tuple(tuple(float(c) for c in row) for row in srgb_to_linear(srgb))
    text = tuple(labels[v] if labels and 0 <= v < len(labels) else f"{name} {v}" for v in present)
    colors = np.array([srgb[(v - base) % k] for v in present], dtype=np.float64)
    return Categories(name, present, text, colors, table, base, source)


def parse_type_radius(text: str) -> dict[str, float]:
    """``1:0.5,2:1.2`` (or ``C:0.7,H:0.3``) as {type: radius}; ValueError on a bad entry."""
    mapping: dict[str, float] = {}
    for entry in text.split(","):
        key, sep, value = entry.strip().rpartition(":")
        try:
            if not (sep and key.strip()):
                raise ValueError
            radius = float(value)
        except ValueError:
            raise ValueError(
                f"--type-radius {text!r}: expected TYPE:RADIUS[,TYPE:RADIUS...], e.g. 1:0.5,2:1.2"
            ) from None
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"--type-radius {text!r}: the radius of {key!r} must be > 0")
        mapping[key.strip()] = radius
    return mapping


def _kind_values(particles: ParticleSet, name: str, key: str) -> float:
    """The attribute value a --type-radius key means: a number, or a label's index."""
    labels = particles.labels.get(name, ())
    if key in labels:
        return float(labels.index(key))
    try:
        return float(key)
    except ValueError:
        known = f"; the labels are {list(labels)}" if labels else ""
        raise ValueError(f"--type-radius: no type {key!r} in attribute {name!r}{known}") from None


def with_type_radii(particles: ParticleSet, name: str, mapping: dict[str, float]) -> ParticleSet:
    """Particles whose type (attribute ``name``) is in ``mapping`` get that radius."""
    kind = particles.attribute(name)
    radii = np.array(particles.radii, dtype=np.float32)
    for key, radius in mapping.items():
        value = _kind_values(particles, name, key)
        chosen = kind == value
        if not chosen.any():
            present = sorted({float(v) for v in np.unique(kind)})
            raise ValueError(
                f"--type-radius {key}:{radius:g}: no particle has {name} {key} "
                f"(present: {[int(v) if v.is_integer() else v for v in present]})"
            )
        radii[chosen] = radius
    return particles.replace(radii=radii)


def with_element_radii(particles: ParticleSet, name: str, table: str = "covalent") -> ParticleSet:
    """Radii from ``ase.data`` (``covalent_radii`` or ``vdw_radii``, in Å) by element label."""
    if table not in ELEMENT_RADII:
        raise ValueError(f"--element-radii {table!r}: expected one of {list(ELEMENT_RADII)}")
    data = _ase_data()
    if data is None:
        raise ValueError("--element-radii needs ase: pip install 'cgt_drjit[interop]'")
    labels = particles.labels.get(name)
    numbers = atomic_numbers(labels) if labels else None
    if numbers is None:
        raise ValueError(
            f"--element-radii: attribute {name!r} does not name elements "
            f"(labels {list(labels) if labels else 'none'})"
        )
    per_kind = np.asarray(
        (data.covalent_radii if table == "covalent" else data.vdw_radii)[numbers], np.float64
    )
    missing = [labels[i] for i in np.flatnonzero(~np.isfinite(per_kind))]
    if missing:
        raise ValueError(f"--element-radii {table}: ase.data has no radius for {missing}")
    index = particles.attribute(name).astype(np.int64)
    return particles.replace(radii=per_kind[index])


def scaled_radii(particles: ParticleSet, scale: float) -> ParticleSet:
    """Every radius times ``scale``."""
    if scale == 1.0:
        return particles
    if particles.radius_scalar is not None:
        return particles.replace(radii=particles.radius_scalar * scale)
    return particles.replace(radii=np.asarray(particles.radii, np.float64) * scale)
