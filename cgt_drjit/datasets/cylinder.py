"""The Cylinder analog: an open, bulged container under pressure (Table I's smallest)."""

from __future__ import annotations

import math

import numpy as np

from .fields import _cols, _gauss, _stack
from .lattice import (
    F32,
    _Geometry,
    _Lattice,
)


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
        self.rho = lat.axial_distance()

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
