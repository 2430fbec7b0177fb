"""The Foam analog: a compressed block riddled with overlapping spherical voids."""

from __future__ import annotations

import math

import numpy as np

from .fields import _stack
from .lattice import (
    F32,
    _Geometry,
    _Lattice,
)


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
