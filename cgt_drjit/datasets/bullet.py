"""The Bullet analog: a bullet half-way through a plate, with spall and ejecta."""

from __future__ import annotations

import math

import numpy as np

from .fields import _cols, _gauss, _stack
from .lattice import (
    F32,
    _Geometry,
    _Lattice,
    _paint,
)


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
        z, lab = self.empty_slice(k)
        dz = F32(z - self.ZC)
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
