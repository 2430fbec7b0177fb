"""The Thunder analog: an explosive-filled container engulfed by a pool-fire plume."""

from __future__ import annotations

import math

import numpy as np

from .fields import _cols, _gauss, _Noise, _stack
from .lattice import (
    F32,
    _Geometry,
    _Lattice,
    _paint,
)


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
        z, lab = self.empty_slice(k)
        dz = F32(z - self.ZC)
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
