"""Lattice machinery shared by the dataset analogs: cover a box, label solids, trim, jitter.

A geometry labels the lattice points of each z slice (``_Geometry.label_slice``);
``_solve`` refines the spacing until the solids hold the count, ``_trim_plan`` says
which surplus points go, ``_lattice_particles`` writes the jittered positions. The
conventions (spacing, radius, trimming, seeds) are the package docstring's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..particles import ParticleSet

F32 = np.float32
SPACING = 0.9  # lattice spacing at scale 1 (world units)
RADIUS_PER_SPACING = 1.0 / 1.8  # r = h / 1.8: spacing = 0.9 diameters
JITTER = 0.08  # largest jitter per axis, in units of the spacing
_TOL = 0.05  # accepted lattice surplus over the count before trimming
_AIM = 0.02  # surplus aimed at when the spacing has to be refined
_CHUNK = 1 << 18  # particles per chunk when attributes are computed


# -- lattice machinery ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _Lattice:
    """Lattice points ``(i + 1/2) h`` covering a box; coordinates per axis as float32."""

    h: float
    xs: np.ndarray
    ys: np.ndarray
    zs: np.ndarray

    @classmethod
    def cover(cls, lo: tuple[float, ...], hi: tuple[float, ...], h: float) -> _Lattice:
        axes = []
        for a, b in zip(lo, hi, strict=True):
            i0 = math.ceil(a / h - 0.5)
            i1 = math.floor(b / h - 0.5)
            axes.append(((np.arange(i0, max(i1, i0) + 1, dtype=np.float64) + 0.5) * h).astype(F32))
        return cls(h, *axes)

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) of one z slice."""
        return self.ys.size, self.xs.size

    def window(self, x0: float, x1: float, y0: float, y1: float) -> tuple[slice, slice]:
        """Index window (rows, columns) of the slice points with x0<=x<=x1, y0<=y<=y1."""
        sx = slice(int(np.searchsorted(self.xs, x0)), int(np.searchsorted(self.xs, x1, "right")))
        sy = slice(int(np.searchsorted(self.ys, y0)), int(np.searchsorted(self.ys, y1, "right")))
        return sy, sx

    def grid(self, win: tuple[slice, slice]) -> tuple[np.ndarray, np.ndarray]:
        """Broadcastable X (1, nx) and Y (ny, 1) of a window."""
        sy, sx = win
        return self.xs[sx][None, :], self.ys[sy][:, None]

    def axial_distance(self) -> np.ndarray:
        """Distance of every slice point (ny, nx) from the z axis, for the round containers."""
        x, y = self.grid((slice(None), slice(None)))
        return np.sqrt(x * x + y * y)


def _paint(lab: np.ndarray, win: tuple[slice, slice], mask: np.ndarray, value: int) -> None:
    """Give ``value`` to the still empty points of a window where ``mask`` holds (priority)."""
    sub = lab[win]
    sub[mask & (sub == 0)] = value


class _Geometry:
    """A dataset's solids as labels on lattice slices, plus its attribute fields.

    Subclasses set the class constants and implement ``label_slice`` (uint8
    labels 1..n_labels of one z slice, 0 = empty) and ``attributes``.
    """

    paper_count: int = 0
    lo: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hi: tuple[float, float, float] = (1.0, 1.0, 1.0)
    n_labels: int = 1
    absorb: int | None = None  # label trimmed first (from its top); None: all from the top
    keyed = False  # label_slice leaves slice_keys: trim keys of the absorb points (smallest go)
    attribute_names: tuple[str, ...] = ()

    def __init__(self, seed: int) -> None:
        self.rng = _rng(seed, 1)

    def prepare(self, lat: _Lattice) -> None:
        """Set up the per-lattice state (thickened walls, precomputed fields)."""
        self.lat = lat
        self.h = lat.h
        self.slice_keys = np.zeros(0, F32)

    def thick(self, t: float) -> float:
        """A wall thickness, at least 1.1 lattice spacings so that walls stay closed."""
        return max(t, 1.1 * self.h)

    def label_slice(self, k: int) -> np.ndarray:
        raise NotImplementedError

    def empty_slice(self, k: int) -> tuple[float, np.ndarray]:
        """Height of lattice slice ``k`` and an all-empty label array for it to paint."""
        return float(self.lat.zs[k]), np.zeros(self.lat.shape, np.uint8)

    def attributes(self, pos: np.ndarray, lab: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def _rng(seed: int, stream: int = 0) -> np.random.Generator:
    """Stream 0 drives jitter and trimming, stream 1 the random geometry, 2 the motion."""
    if stream == 0:
        return np.random.Generator(np.random.PCG64(seed))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(stream,))))


@dataclass(eq=False)
class _Pass:
    """One lattice's labels per z slice (None where empty), counts per slice and label, and,
    for keyed geometries, the trim keys of the absorbing label's points per slice."""

    lat: _Lattice
    labs: list[np.ndarray | None]
    counts: np.ndarray
    keys: list[np.ndarray] | None

    @property
    def total(self) -> int:
        return int(self.counts[:, 1:].sum())


def _label_pass(geom: _Geometry, lat: _Lattice) -> _Pass:
    geom.prepare(lat)
    labs: list[np.ndarray | None] = []
    keys: list[np.ndarray] | None = [] if geom.keyed else None
    counts = np.zeros((lat.zs.size, geom.n_labels + 1), np.int64)
    for k in range(lat.zs.size):
        lab = geom.label_slice(k)
        c = np.bincount(lab.ravel(), minlength=geom.n_labels + 1)
        counts[k] = c
        labs.append(lab if c[1:].any() else None)
        if keys is not None:
            keys.append(geom.slice_keys)
    return _Pass(lat, labs, counts, keys)


def _solve(geom: _Geometry, count: int) -> _Pass:
    """Find a spacing whose lattice holds count..1.05 count points in the solids."""
    h = SPACING * (geom.paper_count / count) ** (1.0 / 3.0)
    best: tuple[int, float] | None = None
    for _ in range(12):
        p = _label_pass(geom, _Lattice.cover(geom.lo, geom.hi, h))
        m = p.total
        if count <= m <= count * (1.0 + _TOL):
            return p
        if m >= count and (best is None or m < best[0]):
            best = (m, h)
        h *= (m / (count * (1.0 + _AIM))) ** (1.0 / 3.0) if m > 0 else 0.5
    for _ in range(100):  # not met within the tolerance: take the closest surplus, or refine on
        if best is not None:
            h = best[1]
        p = _label_pass(geom, _Lattice.cover(geom.lo, geom.hi, h))
        if p.total >= count:
            return p
        h *= 0.8
    raise RuntimeError(f"no lattice spacing yields {count} particles")  # pragma: no cover


def _trim_plan(
    p: _Pass, count: int, absorb: int | None
) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Points to keep per slice and label, and keep masks of the absorbing label's points.

    The surplus goes from ``absorb``: its points with the smallest keys where the geometry
    has keys, else its top slices; should it hold too few, the rest goes from the top slices
    of all labels. Within a partly kept slice the generator keeps a seeded random subset.
    """
    keep = p.counts.copy()
    keep[:, 0] = 0
    surplus = int(keep.sum()) - count
    select: dict[int, np.ndarray] = {}
    if surplus and absorb is not None and p.keys is not None and surplus < keep[:, absorb].sum():
        every = np.concatenate(p.keys)
        kth = np.partition(every, surplus - 1)[surplus - 1]
        ties = surplus - int((every < kth).sum())  # points keyed exactly kth to drop, in order
        for k, key in enumerate(p.keys):
            kept = key > kth
            equal = np.flatnonzero(key == kth)
            if equal.size:
                n_drop = min(ties, equal.size)
                ties -= n_drop
                kept[equal[n_drop:]] = True
            if not kept.all():
                select[k] = kept
                keep[k, absorb] = int(kept.sum())
        return keep, select
    order = [absorb] if absorb is not None else []
    order.append(None)  # then every label, slice by slice from the top
    for lbl in order:
        for k in range(keep.shape[0] - 1, -1, -1):
            if surplus == 0:
                return keep, select
            for j in [lbl] if lbl is not None else range(keep.shape[1] - 1, 0, -1):
                take = min(int(keep[k, j]), surplus)
                keep[k, j] -= take
                surplus -= take
    return keep, select


def _lattice_particles(
    geom: _Geometry, count: int, seed: int
) -> tuple[np.ndarray, np.ndarray, float]:
    """Positions (count, 3) float32 and labels (count,) of the solids, and the spacing."""
    p = _solve(geom, count)
    lat, labs, counts = p.lat, p.labs, p.counts
    keep, select = _trim_plan(p, count, geom.absorb)
    p.keys = None
    rng = _rng(seed)
    pos = np.empty((count, 3), F32)
    labels = np.empty(count, np.uint8)
    amp = F32(2.0 * JITTER * lat.h)
    nx = lat.xs.size
    off = 0
    for k, lab in enumerate(labs):
        if lab is None or not keep[k].any():
            continue
        flat = lab.ravel()
        idx = np.flatnonzero(flat)
        lv = flat[idx]
        partial = [j for j in range(1, keep.shape[1]) if keep[k, j] < counts[k, j]]
        if partial:
            mask = np.ones(idx.size, bool)
            for lbl in partial:
                members = np.flatnonzero(lv == lbl)
                if lbl == geom.absorb and k in select:
                    mask[members[~select[k]]] = False
                    continue
                drop = rng.choice(members.size, members.size - int(keep[k, lbl]), replace=False)
                mask[members[drop]] = False
            idx, lv = idx[mask], lv[mask]
        n = idx.size
        iy, ix = np.divmod(idx, nx)
        out = pos[off : off + n]
        out[:, 0] = lat.xs[ix]
        out[:, 1] = lat.ys[iy]
        out[:, 2] = lat.zs[k]
        jitter = rng.random((n, 3), dtype=F32)
        jitter -= F32(0.5)
        jitter *= amp
        out += jitter
        labels[off : off + n] = lv
        off += n
        labs[k] = None  # release the slice as soon as it is used
    assert off == count, (off, count)
    return pos, labels, lat.h


def _attributes(geom: _Geometry, pos: np.ndarray, labels: np.ndarray) -> np.ndarray:
    out = np.empty((pos.shape[0], len(geom.attribute_names)), F32)
    for a in range(0, pos.shape[0], _CHUNK):
        out[a : a + _CHUNK] = geom.attributes(pos[a : a + _CHUNK], labels[a : a + _CHUNK])
    return out


def _build(geom: _Geometry, count: int, seed: int, source: str) -> ParticleSet:
    pos, labels, h = _lattice_particles(geom, count, seed)
    attrs = _attributes(geom, pos, labels)
    del labels
    return ParticleSet(pos, F32(h * RADIUS_PER_SPACING), attrs, geom.attribute_names, source)
