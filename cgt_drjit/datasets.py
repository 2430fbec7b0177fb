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

from .particles import ParticleSet, TimeSeries

__all__ = [
    "DATASETS",
    "DatasetInfo",
    "JP8_STATIC_STEP",
    "JP8_STEPS",
    "dataset_count",
    "jp8_series",
    "make_dataset",
]

F32 = np.float32
SPACING = 0.9  # lattice spacing at scale 1 (world units)
RADIUS_PER_SPACING = 1.0 / 1.8  # r = h / 1.8: spacing = 0.9 diameters
JITTER = 0.08  # largest jitter per axis, in units of the spacing
_TOL = 0.05  # accepted lattice surplus over the count before trimming
_AIM = 0.02  # surplus aimed at when the spacing has to be refined
_CHUNK = 1 << 18  # particles per chunk when attributes are computed
JP8_STEPS = 173  # time steps of the paper's JP8 series
JP8_STATIC_STEP = 100  # the step of the 173-step series that make_dataset("jp8") returns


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


# -- small field helpers -------------------------------------------------------------------------
def _gauss(x: np.ndarray, w: float) -> np.ndarray:
    """exp(-(x/w)^2) in float32."""
    y = x * F32(1.0 / w)
    y *= y
    np.negative(y, out=y)
    return np.exp(y, out=y)


def _cols(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return pos[:, 0], pos[:, 1], pos[:, 2]


def _stack(*columns: np.ndarray) -> np.ndarray:
    return np.stack([np.asarray(c, F32) for c in columns], axis=1)


class _Noise:
    """A smooth random field: unit-variance sum of random-direction sinusoids (seeded)."""

    def __init__(self, rng: np.random.Generator, terms: int, wl_min: float, wl_max: float) -> None:
        d = rng.normal(size=(terms, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        wl = np.exp(rng.uniform(math.log(wl_min), math.log(wl_max), terms))
        amp = np.sqrt(wl / wl_max)
        self.k = [tuple(float(c) for c in row) for row in d * (2.0 * math.pi / wl)[:, None]]
        self.phase = [float(p) for p in rng.uniform(0.0, 2.0 * math.pi, terms)]
        norm = math.sqrt(0.5 * float((amp**2).sum()))
        self.amp = [float(a) / norm for a in amp]

    def __call__(self, x: np.ndarray, y: np.ndarray, z: np.ndarray | float) -> np.ndarray:
        out = None
        for (kx, ky, kz), ph, a in zip(self.k, self.phase, self.amp, strict=True):
            arg = x * F32(kx) + y * F32(ky) + (z * F32(kz) + F32(ph))
            term = np.sin(arg, out=arg) if isinstance(arg, np.ndarray) else np.sin(arg)
            term *= F32(a)
            out = term if out is None else out + term
        return out


# -- Cylinder ------------------------------------------------------------------------------------
class _Cylinder(_Geometry):
    """An open, slightly bulged cylindrical container: wall and floor, hollow inside.

    Outer radius 48 (50.5 at mid-height), wall and floor 3.6 thick, about 123 tall.
    Attributes: stress (MPa; hoop stress of the pressurised wall, peaks at the floor
    junction and a weld seam at +x), temperature (K; heated from below, hotter at +x),
    speed (m/s; radial bulging rate).
    """

    paper_count = 212_980
    R0, BULGE, WALL, FLOOR, HEIGHT = 48.0, 2.5, 3.6, 3.6, 126.0
    lo = (-R0 - BULGE - 1.0, -R0 - BULGE - 1.0, 0.0)
    hi = (R0 + BULGE + 1.0, R0 + BULGE + 1.0, HEIGHT)
    attribute_names = ("stress", "temperature", "speed")

    def prepare(self, lat: _Lattice) -> None:
        super().prepare(lat)
        self.wall, self.floor = self.thick(self.WALL), self.thick(self.FLOOR)
        x, y = lat.grid((slice(None), slice(None)))
        self.rho = np.sqrt(x * x + y * y)

    def radius(self, z: np.ndarray | float) -> np.ndarray:
        """Outer radius at height z (the bulge peaks at mid-height)."""
        u = np.clip(np.asarray(z, F32) / F32(self.HEIGHT), 0.0, 1.0)
        return F32(self.R0) + F32(self.BULGE) * np.sin(F32(math.pi) * u)

    def label_slice(self, k: int) -> np.ndarray:
        z = float(self.lat.zs[k])
        r_out = float(self.radius(z))
        inside = self.rho <= r_out
        if z > self.floor:
            inside &= self.rho >= r_out - self.wall
        return inside.astype(np.uint8)

    def attributes(self, pos: np.ndarray, lab: np.ndarray) -> np.ndarray:
        x, y, z = _cols(pos)
        rho = np.sqrt(x * x + y * y)
        theta = np.arctan2(y, x)
        r_out = self.radius(z)
        u = np.clip(z / F32(self.HEIGHT), 0.0, 1.0)
        floor = z <= F32(self.floor)
        # Hoop stress p R / t of the pressurised wall, raised by bending at the floor junction
        # and by a weld seam at theta = 0; the floor plate bends with a centre maximum.
        hoop = F32(12.0 / self.WALL) * r_out
        hoop *= 1.0 + 0.9 * np.exp(-np.maximum(z - F32(self.floor), 0.0) / F32(8.0))
        hoop *= 1.0 + 0.6 * _gauss(theta, 0.08)
        plate = 60.0 + 110.0 * np.abs(1.0 - 2.0 * (rho / r_out) ** 2)
        stress = np.where(floor, plate, hoop)
        # Heated from below, hotter on the fire side (+x).
        temperature = 300.0 + 420.0 * np.exp(-z / F32(45.0)) * (0.7 + 0.3 * np.cos(theta))
        # Radial bulging rate, largest at mid-height; the floor bows down.
        wall_speed = 1.8 * np.sin(F32(math.pi) * u) * (1.0 + 0.25 * np.cos(2.0 * theta))
        speed = np.where(floor, 0.6 * np.maximum(1.0 - (rho / r_out) ** 2, 0.0), wall_speed)
        return _stack(stress, temperature, speed)


# -- JP8 -----------------------------------------------------------------------------------------
class _JP8(_Geometry):
    """Intact state of the JP8 container: closed steel cylinder (label 1), fuel fill (label 2).

    Radius 48, height 100, walls 3.6 thick, fuel filled to about z = 77 (the fill level
    takes up the lattice surplus). The motion is in ``_jp8_step``.
    """

    paper_count = 815_345
    R, WALL, CAP, HEIGHT, FILL = 48.0, 3.6, 3.6, 100.0, 77.7
    lo = (-R - 1.0, -R - 1.0, 0.0)
    hi = (R + 1.0, R + 1.0, HEIGHT)
    n_labels = 2
    absorb = 2  # the fuel's fill level takes up the surplus
    attribute_names = ("material", "temperature", "speed")

    def prepare(self, lat: _Lattice) -> None:
        super().prepare(lat)
        self.wall, self.cap = self.thick(self.WALL), self.thick(self.CAP)
        x, y = lat.grid((slice(None), slice(None)))
        self.rho = np.sqrt(x * x + y * y)

    def label_slice(self, k: int) -> np.ndarray:
        z = float(self.lat.zs[k])
        solid = self.rho <= self.R
        if self.cap < z < self.HEIGHT - self.cap:
            lab = (solid & (self.rho >= self.R - self.wall)).astype(np.uint8)
            if z < self.FILL:
                lab[self.rho < self.R - self.wall] = 2
            return lab
        return solid.astype(np.uint8)


@dataclass(frozen=True, eq=False)
class _JP8State:
    """The intact JP8 container and everything its motion needs (grouped: floor, fragments, fuel).

    Particles are ordered floor, fragment 0, fragment 1, ..., fuel, so each
    fragment is a contiguous slice; the order is the same in every step.
    """

    radius: float
    pos0: np.ndarray  # (n, 3) at rest
    bounds: np.ndarray  # fragment f is [bounds[f], bounds[f + 1]); floor before, fuel after
    heat: np.ndarray  # (n_container,) relative heating of the container particles
    t_detach: np.ndarray  # (F,)
    centre: np.ndarray  # (F, 3) centroid at detachment
    velocity: np.ndarray  # (F, 3)
    spin: np.ndarray  # (F, 3) angular velocity vector
    detached0: np.ndarray  # (n_frag, 3) fragment particles at their detachment (bulged)
    fuel_start: np.ndarray  # (n_fuel,) release time
    fuel_velocity: np.ndarray  # (n_fuel, 3)
    fuel_ground: np.ndarray  # (n_fuel,) resting height on the ground
    fuel_burn: np.ndarray  # (n_fuel,) how strongly a released droplet burns


_JP8_T_RUPTURE = 0.2  # normalised time at which the first fragment detaches
_JP8_GRAVITY = 250.0  # world units per (normalised time)^2
_JP8_WALL_SEEDS = (6, 7)  # Voronoi seeds of the wall fragments: height bands x sectors
_JP8_LID_SEEDS = 7


def _jp8_bulge(p: np.ndarray, t: np.ndarray | float, t_f: np.ndarray | float) -> np.ndarray:
    """Radial pressure bulge of the intact wall (4% at detachment, largest at mid-height)."""
    u = np.minimum(t / t_f, 1.0) if isinstance(t_f, np.ndarray) else min(t / t_f, 1.0)
    f = 1.0 + 0.04 * (np.asarray(u, F32) ** 2) * np.sin(p[:, 2] * F32(math.pi / _JP8.HEIGHT))
    out = p.copy()
    out[:, 0] *= f
    out[:, 1] *= f
    return out


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = (float(c) for c in axis)
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def _jp8_state(count: int, seed: int) -> _JP8State:
    geom = _JP8(seed)
    pos, labels, h = _lattice_particles(geom, count, seed)
    rng = _rng(seed, 2)
    R, H, cap = geom.R, geom.HEIGHT, geom.cap
    x, y, z = _cols(pos)
    theta = np.arctan2(y, x)
    container = labels == 1
    floor = container & (z <= F32(cap))
    lid = container & (z >= F32(H - cap))
    wall = container & ~floor & ~lid

    # Voronoi fragments: wall seeds stratified in (height band, sector), lid seeds in the disc.
    bands, sectors = _JP8_WALL_SEEDS
    jb, js = np.meshgrid(np.arange(bands), np.arange(sectors), indexing="ij")
    seed_z = (jb.ravel() + rng.uniform(0.15, 0.85, jb.size)) * (H / bands)
    seed_t = (js.ravel() + rng.uniform(0.0, 1.0, js.size)) * (2 * math.pi / sectors) - math.pi
    n_wall = seed_z.size
    lid_r = R * np.sqrt(rng.uniform(0.0, 1.0, _JP8_LID_SEEDS))
    lid_a = rng.uniform(-math.pi, math.pi, _JP8_LID_SEEDS)
    seed_xy = np.stack([lid_r * np.cos(lid_a), lid_r * np.sin(lid_a)], axis=1)
    n_frag = n_wall + _JP8_LID_SEEDS

    def wall_cell(th: np.ndarray, zz: np.ndarray) -> np.ndarray:
        best = np.zeros(th.size, np.int64)
        dmin = np.full(th.size, np.inf, F32)
        for i in range(n_wall):
            d = np.abs(th - F32(seed_t[i]))
            d = np.minimum(d, F32(2 * math.pi) - d) * F32(R)
            d = d * d + (zz - F32(seed_z[i])) ** 2
            closer = d < dmin
            best[closer] = i
            dmin[closer] = d[closer]
        return best

    frag = np.full(count, -1, np.int64)
    frag[wall] = wall_cell(theta[wall], z[wall])
    lid_d = (x[lid, None] - seed_xy[None, :, 0].astype(F32)) ** 2 + (
        y[lid, None] - seed_xy[None, :, 1].astype(F32)
    ) ** 2
    frag[lid] = n_wall + np.argmin(lid_d, axis=1)
    group = np.where(floor, -1, np.where(labels == 2, n_frag, frag))
    order = np.argsort(group, kind="stable")
    pos, labels, group, theta = pos[order], labels[order], group[order], theta[order]
    z = pos[:, 2]
    bounds = np.searchsorted(group, np.arange(n_frag + 1))
    n_cont = int(bounds[-1])

    # Fragment motion: cracks spread from a hot spot at (theta 0, 0.3 H); the lid goes early.
    hot = np.hypot(np.minimum(np.abs(seed_t), 2 * math.pi - np.abs(seed_t)) * R, seed_z - 0.3 * H)
    t_detach = np.empty(n_frag)
    t_detach[:n_wall] = _JP8_T_RUPTURE + 0.45 * hot / hot.max() + rng.uniform(0, 0.05, n_wall)
    t_detach[n_wall:] = _JP8_T_RUPTURE + 0.1 + rng.uniform(0.0, 0.25, _JP8_LID_SEEDS)
    velocity = np.empty((n_frag, 3))
    radial = rng.uniform(120.0, 220.0, n_wall)
    velocity[:n_wall, 0] = np.cos(seed_t) * radial
    velocity[:n_wall, 1] = np.sin(seed_t) * radial
    velocity[:n_wall, 2] = rng.uniform(100.0, 200.0, n_wall)
    out = rng.uniform(30.0, 80.0, _JP8_LID_SEEDS)
    velocity[n_wall:, 0] = np.cos(lid_a) * out
    velocity[n_wall:, 1] = np.sin(lid_a) * out
    velocity[n_wall:, 2] = rng.uniform(200.0, 300.0, _JP8_LID_SEEDS)
    axes = rng.normal(size=(n_frag, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    spin = axes * rng.uniform(2.0, 9.0, n_frag)[:, None]

    per_particle_t = np.repeat(t_detach, np.diff(bounds)).astype(F32)
    frag_pos = pos[bounds[0] : n_cont]
    detached0 = _jp8_bulge(frag_pos, per_particle_t, per_particle_t)
    centre = np.stack(
        [
            detached0[bounds[f] - bounds[0] : bounds[f + 1] - bounds[0]].mean(axis=0)
            if bounds[f + 1] > bounds[f]
            else np.zeros(3, F32)
            for f in range(n_frag)
        ]
    )
    cont_theta = theta[:n_cont]
    heat = (0.55 + 0.45 * np.exp(-z[:n_cont] / F32(35.0))) * (0.75 + 0.25 * np.cos(cont_theta))

    # Fuel leaves behind the wall fragment in its direction, slower the deeper it sits.
    fuel = pos[n_cont:]
    fth = theta[n_cont:]
    frho = np.sqrt(fuel[:, 0] ** 2 + fuel[:, 1] ** 2)
    rel = frho / F32(R - geom.wall)
    cell = wall_cell(fth, fuel[:, 2])
    n_fuel = fuel.shape[0]
    fuel_start = (t_detach[cell] + 0.03 + 0.08 * (1.0 - rel)).astype(F32)
    speed_out = (np.hypot(velocity[cell, 0], velocity[cell, 1]) * (0.35 + 0.5 * rel)).astype(F32)
    fuel_velocity = rng.normal(0.0, 12.0, (n_fuel, 3)).astype(F32)
    fuel_velocity[:, 0] += np.cos(fth) * speed_out
    fuel_velocity[:, 1] += np.sin(fth) * speed_out
    fuel_velocity[:, 2] += rng.uniform(10.0, 50.0, n_fuel).astype(F32)
    fuel_ground = (h * (0.5 + 2.0 * rng.random(n_fuel, dtype=F32))).astype(F32)
    fuel_burn = rng.uniform(0.3, 1.0, n_fuel).astype(F32)
    return _JP8State(
        radius=h * RADIUS_PER_SPACING,
        pos0=pos,
        bounds=bounds,
        heat=heat.astype(F32),
        t_detach=t_detach,
        centre=centre.astype(np.float64),
        velocity=velocity,
        spin=spin,
        detached0=detached0,
        fuel_start=fuel_start,
        fuel_velocity=fuel_velocity,
        fuel_ground=fuel_ground,
        fuel_burn=fuel_burn,
    )


def _jp8_step(st: _JP8State, t: float, source: str) -> ParticleSet:
    """The JP8 configuration at normalised time t in [0, 1] (closed-form kinematics)."""
    n = st.pos0.shape[0]
    b = st.bounds
    n_cont = int(b[-1])
    pos = st.pos0.copy()
    temperature = np.empty(n, F32)
    speed = np.zeros(n, F32)
    material = np.zeros(n, F32)
    material[n_cont:] = 1.0
    g = np.array([0.0, 0.0, -_JP8_GRAVITY])

    # Container: heats up in the fire; a fragment bulges, detaches, flies and cools.
    temperature[:n_cont] = 300.0 + 550.0 * t * st.heat
    for f in range(b.size - 1):
        a, e = int(b[f]), int(b[f + 1])
        if a == e:
            continue
        t_f = float(st.t_detach[f])
        p0 = st.pos0[a:e]
        if t <= t_f:
            pos[a:e] = _jp8_bulge(p0, t, t_f)
            rate = 0.08 * t / (t_f * t_f) * np.sqrt(p0[:, 0] ** 2 + p0[:, 1] ** 2)
            speed[a:e] = rate * np.sin(p0[:, 2] * F32(math.pi / _JP8.HEIGHT))
            continue
        tau = t - t_f
        rot = _rotation(st.spin[f] / np.linalg.norm(st.spin[f]), np.linalg.norm(st.spin[f]) * tau)
        c = st.centre[f] + st.velocity[f] * tau + 0.5 * g * tau * tau
        rel = (st.detached0[a - b[0] : e - b[0]] - st.centre[f].astype(F32)) @ rot.T.astype(F32)
        pos[a:e] = rel + c.astype(F32)
        v = np.cross(st.spin[f].astype(F32), rel) + (st.velocity[f] + g * tau).astype(F32)
        speed[a:e] = np.sqrt((v * v).sum(axis=1))
        t_hot = 300.0 + 550.0 * t_f * st.heat[a:e]
        temperature[a:e] = 300.0 + (t_hot - 300.0) * F32(math.exp(-2.5 * tau))

    # Fuel: at rest and warming until released, then ballistic; it burns and pools on the ground.
    fuel = pos[n_cont:]
    p0 = st.pos0[n_cont:]
    rho2 = (p0[:, 0] ** 2 + p0[:, 1] ** 2) / F32((_JP8.R - _JP8.WALL) ** 2)
    tau = np.maximum(F32(t) - st.fuel_start, F32(0.0))
    t_release = 290.0 + 200.0 * np.minimum(F32(t), st.fuel_start) * rho2
    v = st.fuel_velocity
    gz = F32(_JP8_GRAVITY)
    z_free = p0[:, 2] + v[:, 2] * tau - F32(0.5) * gz * tau * tau
    ground = st.fuel_ground
    drop = np.maximum(p0[:, 2] - ground, F32(0.0))
    t_land = (v[:, 2] + np.sqrt(v[:, 2] * v[:, 2] + F32(2.0) * gz * drop)) / gz
    landed = tau > t_land
    t_fly = np.minimum(tau, t_land)
    slide = np.where(landed, F32(0.25) * (tau - t_land), F32(0.0))
    fuel[:, 0] = p0[:, 0] + v[:, 0] * (t_fly + slide)
    fuel[:, 1] = p0[:, 1] + v[:, 1] * (t_fly + slide)
    fuel[:, 2] = np.where(landed, ground, z_free)
    vh = np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2)
    vz = v[:, 2] - gz * tau
    speed[n_cont:] = np.where(
        landed, F32(0.25) * vh, np.where(tau > 0, np.sqrt(vh * vh + vz * vz), F32(0.0))
    )
    flame = (1.0 - np.exp(F32(-5.0) * tau)) * np.exp(F32(-1.2) * tau) * st.fuel_burn
    temperature[n_cont:] = t_release + F32(1500.0) * flame
    np.maximum(pos[:, 2], F32(0.0), out=pos[:, 2])
    attrs = np.stack([material, temperature, speed], axis=1)
    return ParticleSet(pos, F32(st.radius), attrs, _JP8.attribute_names, source)


# -- Bullet --------------------------------------------------------------------------------------
class _Bullet(_Geometry):
    """A bullet (label 2) half-way through a vertical plate (label 1), with spall and ejecta (3).

    Plate 24 thick (x), 250 wide (y), about 248 tall; bullet radius 8, length 40, flying
    along +x, its nose 15 deep in the plate. Attributes: material (0 steel plate and its
    debris, 1 bullet), speed (m/s), stress (MPa; von Mises, a ring at the crater wall and
    an elastic wave ring at radius 80).
    """

    paper_count = 2_100_000
    TP, W, HP, ZC = (
        24.0,
        125.0,
        254.7,
        125.0,
    )  # plate: thickness (x), half width (y), height; impact z
    RB, LB, LN, TIP = 8.0, 40.0, 13.0, 15.0  # bullet radius, length, nose length, nose tip x
    LIP, LIP_R, LIP_W, BULGE, BULGE_W = 3.5, 12.5, 3.5, 9.0, 24.0
    lo = (-75.0, -W - 1.0, 0.0)
    hi = (135.0, W + 1.0, HP)
    n_labels = 3
    attribute_names = ("material", "speed", "stress")

    def __init__(self, seed: int) -> None:
        super().__init__(seed)
        rng = self.rng
        blobs = []
        for n, origin, axis, half_angle, d_range, r_range in (
            (60, (self.TP + self.BULGE, 0.0, self.ZC), 1.0, 35.0, (16.0, 110.0), (1.2, 4.5)),
            (40, (-2.0, 0.0, self.ZC), -1.0, 55.0, (10.0, 70.0), (1.0, 3.0)),
        ):
            while n:
                cos_max = math.cos(math.radians(half_angle))
                c = rng.uniform(cos_max, 1.0)
                phi = rng.uniform(0.0, 2 * math.pi)
                sn = math.sqrt(1.0 - c * c)
                d = rng.uniform(*d_range)
                r = rng.uniform(*r_range) * (
                    1.0 - 0.4 * (d - d_range[0]) / (d_range[1] - d_range[0])
                )
                cx = origin[0] + axis * c * d
                cy = origin[1] + sn * math.cos(phi) * d
                cz = origin[2] + sn * math.sin(phi) * d
                if math.hypot(cy, cz - self.ZC) < self.RB + r + 2.0 or cx - r < self.lo[0]:
                    continue  # keep clear of the bullet and inside the box
                blobs.append((cx, cy, cz, r))
                n -= 1
        self.blobs = np.array(blobs)

    def prepare(self, lat: _Lattice) -> None:
        super().prepare(lat)
        self.plate_win = lat.window(-self.LIP - 1.0, self.TP + self.BULGE + 1.0, -self.W, self.W)
        self.bullet_win = lat.window(self.TIP - self.LB, self.TIP, -self.RB, self.RB)
        self.blob_r = np.maximum(self.blobs[:, 3], 0.75 * self.h)

    def bullet_radius(self, x: np.ndarray) -> np.ndarray:
        """Radius profile along x: a slight boat tail, a cylindrical body, an elliptic nose."""
        tail = np.clip(0.85 + 0.15 * (x - F32(self.TIP - self.LB)) / F32(4.0), 0.0, 1.0)
        u = np.clip((x - F32(self.TIP - self.LN)) / F32(self.LN), 0.0, 1.0)
        return F32(self.RB) * np.minimum(tail, np.sqrt(1.0 - u * u))

    def label_slice(self, k: int) -> np.ndarray:
        lat = self.lat
        z = float(lat.zs[k])
        dz = F32(z - self.ZC)
        lab = np.zeros(lat.shape, np.uint8)
        if abs(dz) <= self.RB:
            X, Y = lat.grid(self.bullet_win)
            inside = Y * Y + dz * dz <= self.bullet_radius(X) ** 2
            _paint(lab, self.bullet_win, inside, 2)
        if z <= self.HP:
            X, Y = lat.grid(self.plate_win)
            rho = np.sqrt(Y * Y + dz * dz)
            front = F32(-self.LIP) * _gauss(rho - F32(self.LIP_R), self.LIP_W)
            back = F32(self.TP) + F32(self.BULGE) * _gauss(rho, self.BULGE_W)
            inside = (X >= front) & (X <= back)
            inside &= ~((rho < F32(1.08 * self.RB)) & (X < F32(self.TIP + 2.0)))  # the channel
            # Petal cracks of the bulged back face.
            theta = np.arctan2(np.broadcast_to(dz, rho.shape), Y)
            crack = np.abs(np.sin(F32(2.5) * theta)) < 0.1 * (1.0 - rho / F32(30.0)) + 0.02
            inside &= ~(crack & (rho < F32(30.0)) & (X > F32(self.TP - 3.0)))
            _paint(lab, self.plate_win, inside, 1)
        near = np.flatnonzero(np.abs(self.blobs[:, 2] - z) <= self.blob_r)
        for i in near:
            cx, cy, cz = self.blobs[i, :3]
            r = float(self.blob_r[i])
            win = lat.window(cx - r, cx + r, cy - r, cy + r)
            X, Y = lat.grid(win)
            inside = (X - F32(cx)) ** 2 + (Y - F32(cy)) ** 2 <= F32(r * r - (z - cz) ** 2)
            _paint(lab, win, inside, 3)
        return lab

    def attributes(self, pos: np.ndarray, lab: np.ndarray) -> np.ndarray:
        x, y, z = _cols(pos)
        dz = z - F32(self.ZC)
        rho = np.sqrt(y * y + dz * dz)
        bullet = lab == 2
        debris = lab == 3
        material = bullet.astype(F32)
        # Speed (m/s): the bullet; the plug pushed ahead of its nose and the bulging back face;
        # an elastic wave ring; debris flies ballistically from the impact (distance / time).
        plug = 300.0 * _gauss(rho, 11.0) * np.clip(x / F32(self.TP), 0.0, 1.0)
        plate_speed = plug + 150.0 * _gauss(rho, self.BULGE_W) + 20.0 * _gauss(rho - 80.0, 10.0)
        dist = np.sqrt((x - F32(self.TP / 2)) ** 2 + y * y + dz * dz)
        speed = np.where(bullet, F32(420.0), np.where(debris, dist / F32(0.25), plate_speed))
        # Von Mises stress (MPa): a ring at the crater wall, the elastic wave, the bullet's nose.
        plate_stress = 50.0 + 900.0 * _gauss(rho - F32(self.RB), 9.0) + 350.0 * _gauss(rho - 80, 12)
        nose = 1200.0 * np.exp(-(F32(self.TIP) - x) / F32(10.0))
        stress = np.where(bullet, nose, np.where(debris, F32(0.0), plate_stress))
        return _stack(material, speed, stress)


# -- Thunder -------------------------------------------------------------------------------------
class _Thunder(_Geometry):
    """A horizontal alloy container (1) filled with explosive (2), engulfed by a pool fire (3).

    Container radius 30, length 144, axis 62 above the ground, on two saddles; the flame
    (a turbulent noise field thresholded inside a narrowing envelope) is about 275 wide
    and 280 tall. Attributes: material (0 alloy, 1 explosive, 2 flame gas), temperature
    (K), pressure (MPa), speed (m/s; buoyant rise of the gas).
    """

    paper_count = 2_800_000
    ZC, RC, LH, WALL, CAP = 62.0, 30.0, 72.0, 3.6, 3.6  # container axis height, radius, half length
    ZF, AX, AY = 290.0, 120.0, 80.0  # flame height, half widths at the base
    FIRE_FILL = 0.365  # fraction of the flame envelope (outside the container) holding particles
    lo = (-AX * 1.3 - 12.0, -AY * 1.3 - 10.0, 0.0)
    hi = (AX * 1.3 + 12.0, AY * 1.3 + 10.0, ZF)
    n_labels = 3
    absorb = 3  # the flame takes up the surplus: its weakest (lowest noise excess) points go
    keyed = True
    attribute_names = ("material", "temperature", "pressure", "speed")

    def __init__(self, seed: int) -> None:
        super().__init__(seed)
        self.noise = _Noise(self.rng, 8, 18.0, 70.0)
        self.phase = [float(p) for p in self.rng.uniform(0.0, 2 * math.pi, 2)]
        self.theta0 = self.calibrate()

    def excess(self, x: np.ndarray, y: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray]:
        """Flattened envelope points of a slice outside the container body, and by how much
        their noise exceeds the local threshold (fire where it exceeds theta0)."""
        e, u = self.envelope(x, y, z)
        r2 = y * y + F32((z - self.ZC) ** 2)
        outside = (r2 > F32(self.RC**2)) | (np.abs(x) > F32(self.LH))
        cand = np.flatnonzero(((e < 1.0) & outside).ravel())
        iy, ix = np.divmod(cand, e.shape[1])
        xs, ys = x.ravel()[ix], y.ravel()[iy]
        return cand, self.noise(xs, ys, z) - F32(0.7) * u - F32(0.6) * e.ravel()[cand]

    def calibrate(self) -> float:
        """The threshold at which the fire fills FIRE_FILL of its envelope, estimated on a coarse
        lattice, so that every seed's random flame holds about the same number of particles."""
        lat = _Lattice.cover(self.lo, self.hi, 3.0)
        x, y = lat.grid((slice(None), slice(None)))
        values = np.concatenate([self.excess(x, y, float(z))[1] for z in lat.zs])
        return float(np.quantile(values, 1.0 - self.FIRE_FILL))

    def prepare(self, lat: _Lattice) -> None:
        super().prepare(lat)
        self.wall, self.cap = self.thick(self.WALL), self.thick(self.CAP)
        self.box_win = lat.window(-self.LH, self.LH, -self.RC, self.RC)
        self.saddle_win = lat.window(-self.LH, self.LH, -20.0, 20.0)

    def envelope(
        self, x: np.ndarray, y: np.ndarray, z: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Normalised flame radius e (<1 inside) and its height fraction u."""
        u = np.asarray(z, F32) / F32(self.ZF)
        w = np.maximum(1.0 - np.minimum(u, 1.0) ** 1.2, 0.0) ** 0.8
        w = w * (1.0 + 0.25 * np.exp(-(((np.asarray(z, F32) - F32(self.ZC)) / F32(60.0)) ** 2)))
        xo = 10.0 * np.sin(np.asarray(z, F32) / F32(45.0) + F32(self.phase[0]))
        yo = 8.0 * np.sin(np.asarray(z, F32) / F32(37.0) + F32(self.phase[1]))
        w = np.maximum(w, F32(1e-6))
        e = ((x - xo) / (F32(self.AX) * w)) ** 2 + ((y - yo) / (F32(self.AY) * w)) ** 2
        return e.astype(F32), u

    def label_slice(self, k: int) -> np.ndarray:
        lat = self.lat
        z = float(lat.zs[k])
        dz = F32(z - self.ZC)
        lab = np.zeros(lat.shape, np.uint8)
        if abs(dz) <= self.RC:
            X, Y = lat.grid(self.box_win)
            r = np.sqrt(Y * Y + dz * dz)
            body = (r <= F32(self.RC)) & (np.abs(X) <= F32(self.LH))
            shell = body & (
                (r >= F32(self.RC - self.wall)) | (np.abs(X) >= F32(self.LH - self.cap))
            )
            _paint(lab, self.box_win, shell, 1)
            _paint(lab, self.box_win, body, 2)
        if z <= self.ZC:  # two saddle supports under the container
            X, Y = lat.grid(self.saddle_win)
            under = float(self.ZC) - np.sqrt(np.maximum(F32(self.RC**2) - Y * Y, 0.0)) + 1.0
            saddle = (np.abs(np.abs(X) - F32(45.0)) <= F32(4.0)) & (F32(z) <= under)
            _paint(lab, self.saddle_win, saddle, 1)
        X, Y = lat.grid((slice(None), slice(None)))
        cand, excess = self.excess(X, Y, z)
        fire = excess > F32(self.theta0)
        hit, excess = cand[fire], excess[fire]
        flat = lab.ravel()
        free = flat[hit] == 0
        flat[hit[free]] = 3
        self.slice_keys = excess[free]  # the weakest flame points go first when trimming
        return lab

    def attributes(self, pos: np.ndarray, lab: np.ndarray) -> np.ndarray:
        x, y, z = _cols(pos)
        material = (lab - 1).astype(F32)
        e, u = self.envelope(x, y, z)
        e = np.minimum(e, 1.0)
        n = self.noise(x, y, z)
        r = np.sqrt(y * y + (z - F32(self.ZC)) ** 2) / F32(self.RC)
        # Temperature (K): a hot flame core cooling with height; the container hotter at the
        # bottom (facing the pool); the explosive colder at its core.
        fire_t = 300.0 + 1400.0 * (1.0 - e) * np.exp(-1.2 * u) * np.clip(0.75 + 0.25 * n, 0.3, 1.2)
        wall_t = 350.0 + 500.0 * np.clip((F32(self.ZC + self.RC) - z) / F32(2 * self.RC), 0, 1)
        core_t = 320.0 + (wall_t - 320.0) * np.minimum(r, 1.0) ** 2
        temperature = np.select([lab == 3, lab == 1], [fire_t, wall_t], core_t)
        # Pressure (MPa): ambient with turbulent fluctuation in the fire, decomposition gas
        # building up in the explosive near the hot wall, hoop load in the alloy.
        pressure = np.select(
            [lab == 3, lab == 1],
            [0.101 + 0.02 * n, 5.0 + 8.0 * _gauss(z - F32(self.ZC - self.RC), 25.0)],
            2.0 + 30.0 * np.minimum(r, 1.0) ** 4,
        )
        # Speed (m/s): buoyant rise of the flame gas, fastest in the core; solids at rest.
        speed = np.where(lab == 3, (1.5 + 9.0 * np.sqrt(u)) * (1.0 - 0.6 * e) * (1 + 0.3 * n), 0.0)
        return _stack(material, temperature, pressure, speed)


# -- Foam ----------------------------------------------------------------------------------------
class _Foam(_Geometry):
    """A foam block: a solid riddled with overlapping spherical voids (Swiss-cheese foam).

    Block 240 x 240 x about 218 (the height normalises each seed's porosity), about 4,300
    voids of radius 5..13, solid fraction about 0.42. Attributes: stress (MPa; concentrated
    in thin struts next to void surfaces), strain (compressed from the top).
    """

    paper_count = 7_200_000
    L, HZ = 240.0, 223.8  # block side (x, y) and nominal height
    R_MIN, R_MAX, VOID_FRACTION, MARGIN = 5.0, 13.0, 0.9, 4.0  # void radii, sum of their volumes
    SOLID_FRACTION = 0.416  # per block volume; clearance is exact up to MARGIN
    lo = (0.0, 0.0, 0.0)
    hi = (L, L, HZ)
    attribute_names = ("stress", "strain")

    def __init__(self, seed: int) -> None:
        super().__init__(seed)
        rng = self.rng
        ext = self.R_MAX
        lo = np.array(self.lo) - ext
        hi = np.array(self.hi) + ext
        mean_volume = math.pi * (self.R_MAX**4 - self.R_MIN**4) / (3.0 * (self.R_MAX - self.R_MIN))
        n = round(self.VOID_FRACTION * float(np.prod(hi - lo)) / mean_volume)
        self.centres = rng.uniform(lo, hi, (n, 3))
        self.radii = rng.uniform(self.R_MIN, self.R_MAX, n)
        # Normalise the random voids' porosity: stretch the block's height so that every seed
        # holds about the same solid volume (solid fraction estimated on a coarse lattice).
        coarse = _Lattice.cover(self.lo, self.hi, 2.0)
        solid = float((self.carve(coarse) > 0).mean())
        self.hi = (self.L, self.L, self.HZ * self.SOLID_FRACTION / solid)

    def carve(self, lat: _Lattice) -> np.ndarray:
        """Clearance (signed distance to the voids' union, capped at MARGIN) per lattice point."""
        h, m = lat.h, self.MARGIN
        clear = np.full((lat.zs.size, lat.ys.size, lat.xs.size), F32(m), F32)
        x0, y0, z0 = float(lat.xs[0]), float(lat.ys[0]), float(lat.zs[0])
        for (cx, cy, cz), r in zip(self.centres, self.radii, strict=True):
            reach = r + m
            idx = []
            for c, o, size in ((cz, z0, lat.zs.size), (cy, y0, lat.ys.size), (cx, x0, lat.xs.size)):
                a = max(math.ceil((c - reach - o) / h), 0)
                b = min(math.floor((c + reach - o) / h) + 1, size)
                idx.append((a, b))
            (za, zb), (ya, yb), (xa, xb) = idx
            if za >= zb or ya >= yb or xa >= xb:
                continue
            dz2 = (lat.zs[za:zb] - F32(cz)) ** 2
            dy2 = (lat.ys[ya:yb] - F32(cy)) ** 2
            dx2 = (lat.xs[xa:xb] - F32(cx)) ** 2
            d = dz2[:, None, None] + dy2[None, :, None] + dx2[None, None, :]
            np.sqrt(d, out=d)
            d -= F32(r)
            sub = clear[za:zb, ya:yb, xa:xb]
            np.minimum(sub, d, out=sub)
        return clear

    def prepare(self, lat: _Lattice) -> None:
        super().prepare(lat)
        self.clear = self.carve(lat)

    def label_slice(self, k: int) -> np.ndarray:
        return (self.clear[k] > 0).astype(np.uint8)

    def attributes(self, pos: np.ndarray, lab: np.ndarray) -> np.ndarray:
        lat = self.lat
        h = F32(lat.h)
        ix, iy, iz = (
            np.rint((pos[:, a] - axis[0]) / h).astype(np.intp)
            for a, axis in enumerate((lat.xs, lat.ys, lat.zs))
        )
        clear = self.clear[iz, iy, ix]
        u = pos[:, 2] / F32(self.hi[2])
        # A platen compresses the block from the top: strain grows towards it (densification);
        # stress concentrates in the thin struts next to void surfaces.
        strain = 0.05 + 0.3 * u**3
        stress = 1.2 * (1.0 + 3.0 * np.exp(-clear / F32(1.2))) * (0.8 + 0.4 * u)
        return _stack(stress, strain)


# -- BulletTorso ---------------------------------------------------------------------------------
class _BulletTorso(_Geometry):
    """A torso: soft tissue (1), organs (2), spine, ribs and sternum (3), a bullet (4) at the
    end of its wound cavity. x is lateral, y front (-) to back (+), z up.

    Elliptic cross-section up to 420 x 200, about 443 tall (the paper's grid is 420 x 198 x
    432 cells). Attributes: material (0 soft tissue, 1 organs, 2 bone, 3 bullet: culling
    to [1, 2] isolates bone and organs as in the paper's Fig. 7), speed (m/s), pressure
    (MPa; a spherical shock shell ahead of the bullet), strain (around the wound channel).
    """

    paper_count = 34_900_000
    A, B, H = 210.0, 100.0, 454.6  # half width, half depth, height
    lo = (-A - 1.0, -B - 1.0, 0.0)
    hi = (A + 1.0, B + 1.0, H)
    n_labels = 4
    attribute_names = ("material", "speed", "pressure", "strain")
    # bullet path: entry on the front surface, direction, bullet centre along the path
    ENTRY_XZ = (-55.0, 0.57)  # x and z / H of the entry wound on the front surface
    DIRECTION = (0.12, 1.0, -0.08)  # of flight, mostly front to back (+y)
    DEPTH, BULLET_R, BULLET_HALF = 85.0, 4.5, 10.0  # bullet centre along the path, size
    RIB_START = 66.0  # degrees (atan2(y, |x|)) where a rib leaves the spine
    ORGANS = (  # centre and semi-axes in units of (A, B, H): lungs, heart, liver, intestines
        ((0.42, 0.02, 0.68), (0.3, 0.5, 0.2)),
        ((-0.42, 0.02, 0.68), (0.3, 0.5, 0.2)),
        ((-0.1, -0.35, 0.6), (0.2, 0.3, 0.1)),
        ((0.2, -0.05, 0.43), (0.42, 0.55, 0.09)),
        ((0.0, -0.15, 0.2), (0.6, 0.5, 0.16)),
    )

    def __init__(self, seed: int) -> None:
        super().__init__(seed)
        xe, fz = self.ENTRY_XZ
        ze = fz * self.H
        ye = -self.half_depth(ze) * math.sqrt(1.0 - (xe / self.half_width(ze)) ** 2)
        d = np.array(self.DIRECTION)
        self.entry = np.array([xe, ye, ze])
        self.dir = d / np.linalg.norm(d)
        self.cavity_end = self.DEPTH - self.BULLET_HALF
        # each rib: attachment height, end angle; a little seeded variation of the rib heights
        z_top = 0.88 * self.H
        self.ribs = [
            (z_top - i * 16.5 + float(self.rng.uniform(-1.0, 1.0)), -70.0 + max(0, i - 6) * 14.0)
            for i in range(12)
        ]

    def half_width(self, z: float) -> float:
        t = min(max((z / self.H - 0.25) / 0.5, 0.0), 1.0)
        return self.A * (0.82 + 0.18 * t * t * (3.0 - 2.0 * t))

    def half_depth(self, z: float) -> float:
        return self.B * (0.88 + 0.12 * math.sin(math.pi * min(max(z / self.H, 0.0), 1.0)))

    def prepare(self, lat: _Lattice) -> None:
        super().prepare(lat)
        self.rib_r = (max(5.0, 0.6 * self.h), max(3.2, 0.6 * self.h))  # radial, vertical half sizes
        self.full = (slice(None), slice(None))
        p0 = self.entry - 8.0 * self.dir
        p1 = self.entry + (self.DEPTH + self.BULLET_HALF + 2.0) * self.dir
        reach = 16.0
        lo, hi = np.minimum(p0, p1) - reach, np.maximum(p0, p1) + reach
        self.path_box = (lo, hi)
        self.path_win = lat.window(lo[0], hi[0], lo[1], hi[1])

    def cavity_radius(self, s: np.ndarray) -> np.ndarray:
        u = np.clip(s / F32(self.cavity_end), 0.0, 1.0)
        return 3.0 + 9.0 * np.sin(F32(math.pi) * u)

    def path_coords(self, x: np.ndarray, y: np.ndarray, z: np.ndarray | float):
        """Distance along the bullet path from the entry (s) and from its axis (q)."""
        ex, ey, ez = (F32(c) for c in self.entry)
        dx, dy, dz = (F32(c) for c in self.dir)
        px, py, pz = x - ex, y - ey, z - ez
        s = px * dx + py * dy + pz * dz
        q2 = px * px + py * py + pz * pz - s * s
        return s, np.sqrt(np.maximum(q2, 0.0))

    def bullet_radius(self, s: np.ndarray) -> np.ndarray:
        u = (s - F32(self.DEPTH)) / F32(self.BULLET_HALF)  # -1 tail .. 1 nose
        nose = np.sqrt(np.maximum(1.0 - np.maximum(u - 0.3, 0.0) ** 2 / F32(0.49), 0.0))
        return np.where(np.abs(u) <= 1.0, F32(self.BULLET_R) * nose, F32(-1.0))

    def label_slice(self, k: int) -> np.ndarray:
        lat = self.lat
        z = float(lat.zs[k])
        H = self.H
        a, b = self.half_width(z), self.half_depth(z)
        lab = np.zeros(lat.shape, np.uint8)
        # Bullet (4) and the empty wound cavity (255, cleared at the end) come first.
        lo, hi = self.path_box
        if lo[2] <= z <= hi[2]:
            X, Y = lat.grid(self.path_win)
            s, q = self.path_coords(X, Y, F32(z))
            _paint(lab, self.path_win, q <= self.bullet_radius(s), 4)
            cavity = (s >= -8.0) & (s <= F32(self.cavity_end)) & (q <= self.cavity_radius(s))
            _paint(lab, self.path_win, cavity, 255)
        # Spine (3): vertebral bodies with discs (2), arch, spinous and transverse processes.
        ys = 0.42 * b
        grow = 1.15 - 0.3 * z / H
        vx, vy = 19.0 * grow, 14.0 * grow
        phase = (z % 18.0) / 18.0
        win = lat.window(-vx - 22.0, vx + 22.0, ys - vy - 1.0, ys + vy + 36.0)
        X, Y = lat.grid(win)
        body = (X / F32(vx)) ** 2 + ((Y - F32(ys)) / F32(vy)) ** 2 <= 1.0
        if phase < 0.78:
            cy = ys + vy + 7.0
            rc = np.sqrt(X * X + (Y - F32(cy)) ** 2)
            bone = body | ((rc >= 6.0) & (rc <= 11.0))
            if 0.1 <= phase <= 0.6:
                bone |= (np.abs(X) <= F32(self.thick(3.5))) & (Y >= cy + 10.0) & (Y <= cy + 26.0)
            if phase < 0.5:
                side = (np.abs(Y - F32(cy - 2.0)) <= F32(self.thick(3.5))) & (np.abs(X) <= vx + 20)
                bone |= side & (np.abs(X) >= vx)
            _paint(lab, win, bone, 3)
            _paint(lab, win, rc < 5.0, 2)  # spinal cord
        else:
            _paint(lab, win, body, 2)  # intervertebral disc
        # Ribs (3): elliptic tubes following the body wall, descending from the spine forward.
        active = [(zr, end) for zr, end in self.ribs if zr - 38.0 <= z <= zr + 4.0]
        X, Y = lat.grid(self.full)
        if active:
            ar, br = 0.9 * a - 6.0, 0.9 * b - 4.0
            th = np.arctan2(Y, np.abs(X))  # left mirrored onto right: back is +90 degrees
            ct, st = np.cos(th), np.sin(th)
            rho_e = F32(ar * br) / np.sqrt((F32(br) * ct) ** 2 + (F32(ar) * st) ** 2)
            rho = np.sqrt(X * X + Y * Y)
            deg = np.degrees(th)
            for zr, end in active:
                phi = (F32(self.RIB_START) - deg) / F32(self.RIB_START - end)
                dz = F32(z - zr) + F32(34.0) * phi
                path = rho_e * (1.0 - 0.33 * _gauss(phi, 0.1))  # the head bends in to the spine
                tube = ((rho - path) / F32(self.rib_r[0])) ** 2 + (dz / F32(self.rib_r[1])) ** 2
                _paint(lab, self.full, (tube <= 1.0) & (phi >= 0.0) & (phi <= 1.0), 3)
        if 0.58 * H <= z <= 0.86 * H:  # sternum
            win = lat.window(-9.0, 9.0, -b + 6.0, -b + 6.0 + self.thick(7.0))
            _paint(lab, win, np.ones(lab[win].shape, bool), 3)
        # Organs (2): lungs, heart, liver, intestines.
        for (cx, cy, cz), (sx, sy, sz) in self.ORGANS:
            cx, cy, cz, sx, sy, sz = (
                cx * self.A,
                cy * self.B,
                cz * H,
                sx * self.A,
                sy * self.B,
                sz * H,
            )
            w = 1.0 - ((z - cz) / sz) ** 2
            if w <= 0.0:
                continue
            win = lat.window(cx - sx, cx + sx, cy - sy, cy + sy)
            Xo, Yo = lat.grid(win)
            inside = ((Xo - F32(cx)) / F32(sx)) ** 2 + ((Yo - F32(cy)) / F32(sy)) ** 2 <= F32(w)
            _paint(lab, win, inside, 2)
        # Everything else inside the body wall is soft tissue (1).
        _paint(lab, self.full, (X / F32(a)) ** 2 + (Y / F32(b)) ** 2 <= 1.0, 1)
        # Only the body, cut to its outline, is kept: clear what lies outside or in the cavity.
        lab[((X / F32(a)) ** 2 + (Y / F32(b)) ** 2 > 1.0) & (lab != 4)] = 0
        lab[lab == 255] = 0
        return lab

    def attributes(self, pos: np.ndarray, lab: np.ndarray) -> np.ndarray:
        x, y, z = _cols(pos)
        material = (lab - 1).astype(F32)
        s, q = self.path_coords(x, y, z)
        nose = self.entry + (self.DEPTH + self.BULLET_HALF) * self.dir
        dn = np.sqrt((x - F32(nose[0])) ** 2 + (y - F32(nose[1])) ** 2 + (z - F32(nose[2])) ** 2)
        along = ((s >= 0.0) & (s <= F32(self.DEPTH))).astype(F32)
        bone = lab == 3
        stiff = np.where(bone, F32(0.25), F32(1.0))
        # Speed (m/s): the bullet; tissue thrown outward around the temporary cavity behind it
        # and pushed ahead of its nose (bone moves less).
        wake = 45.0 * np.exp(-q / F32(10.0)) * along + 25.0 * np.exp(-dn / F32(8.0))
        speed = np.where(lab == 4, F32(340.0), wake * stiff)
        # Pressure (MPa): a spherical shock shell ahead of the bullet plus the cavity's push.
        shell = (
            6.0 * _gauss(dn - F32(38.0), 5.0) * np.minimum(F32(25.0) / np.maximum(dn, 1e-3), 1.0)
        )
        pressure = 0.1 + shell + 1.5 * np.exp(-q / F32(6.0)) * along
        # Strain: large in the tissue lining the wound channel, small in bone and the bullet.
        gap = np.maximum(q - self.cavity_radius(s), 0.0)
        lining = ((s >= -8.0) & (s <= F32(self.cavity_end))).astype(F32)
        strain = 0.9 * np.exp(-gap / F32(8.0)) * lining
        strain = np.where(lab == 4, F32(0.02), np.where(bone, F32(0.05) * strain, strain))
        return _stack(material, speed, pressure, strain)


# -- public API ----------------------------------------------------------------------------------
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
