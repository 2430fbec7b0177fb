"""The BulletTorso analog: a human torso with organs, bones and a bullet's wound cavity."""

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
        z, lab = self.empty_slice(k)
        H = self.H
        a, b = self.half_width(z), self.half_depth(z)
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
