"""What a traversal returns: nearest hit per ray, and optional traversal statistics."""

from __future__ import annotations

from dataclasses import dataclass, field

import drjit as dr
import numpy as np
from drjit.llvm import Array3f, Bool, Float, UInt32

from ..grid.particle_data import fetch_sphere
from .intersect import sphere_normal

NO_HIT = 0xFFFFFFFF  # particle id of a ray that hits nothing


@dataclass
class Hits:
    """Nearest hit of every ray (lane order of the rays that were traced).

    ``t`` is +inf and ``ids`` is NO_HIT where a ray misses; ``ids`` index the
    particles in input order; ``normal`` is the unit outward normal (zero on a
    miss).
    """

    t: Float
    ids: UInt32
    normal: Array3f
    stats: dict[str, int] = field(default_factory=dict)
    record: UInt32 | None = None  # index into the grid's records (before the id map)
    lane_work: UInt32 | None = None  # per lane: its loop iterations (CGT, if asked for)

    @property
    def hit(self) -> Bool:
        return self.ids != NO_HIT

    def numpy(self) -> dict[str, np.ndarray]:
        """Host copies: t, ids, normal (M, 3)."""
        return {
            "t": self.t.numpy(),
            "ids": self.ids.numpy(),
            "normal": np.stack([self.normal[i].numpy() for i in range(3)], axis=1),
        }


def finish_hits(
    o: Array3f,
    d: Array3f,
    t: Float,
    record: UInt32,
    records: Float,
    record_to_id: UInt32 | None,
) -> tuple[Float, UInt32, Array3f]:
    """Turn (t, record index) into (t, input-order id, normal); misses keep t = inf."""
    hit = record != NO_HIT
    sphere = fetch_sphere(records, record, hit)
    center = Array3f(sphere.x, sphere.y, sphere.z)
    normal = dr.select(hit, sphere_normal(o, d, t, center), Array3f(0.0))
    ids = record if record_to_id is None else dr.gather(UInt32, record_to_id, record, hit)
    ids = dr.select(hit, ids, UInt32(NO_HIT))
    return dr.select(hit, t, dr.inf), ids, normal
