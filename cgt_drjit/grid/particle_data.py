"""The 8-float particle record (x y z r v0 v1 v2 v3) on the Dr.Jit side.

Every grid and traversal reads particles through this one layout: 32 bytes a
particle in one flat Float array, so a record is one aligned packet gather.
"""

from __future__ import annotations

import drjit as dr
import numpy as np
from drjit.llvm import Array4f, ArrayXf, Float, UInt32

from ..particles import MAX_ATTRIBUTES, ParticleSet

RECORD_FLOATS = 4 + MAX_ATTRIBUTES  # x y z r v0..v3


def upload_records(particles: ParticleSet) -> Float:
    """The particles as a flat Float of N records in input order, in Dr.Jit's own memory.

    One kernel reads the validated numpy columns where they lie (Dr.Jit maps them without a
    copy; scalar reads, so that their chance alignment changes no kernel) and writes each
    record with one packet store. The radius stride (0 for one radius) and the attribute
    count are opaque: every particle set runs the same kernel. (JP8, 815k particles, 2-core
    Zen 3 EPYC: 2.8-3.1 ms against 16.2-16.8 ms for interleaving the columns on the host,
    and 33 ms where that host buffer was fresh memory, as in every step of a series.)
    """
    n, k = particles.n, len(particles.attribute_names)
    index = dr.arange(UInt32, n)
    # The numpy buffers stay referenced here until the kernel has run.
    host_positions = np.ascontiguousarray(particles.positions).reshape(-1)
    host_columns = np.ascontiguousarray(particles.attributes).reshape(-1)
    positions = Float(host_positions)
    xyz = [dr.gather(Float, positions, index * dr.opaque(UInt32, 3) + c) for c in range(3)]
    one_radius = particles.radius_scalar is not None
    # (Stand-ins of two entries: Dr.Jit reads a one-entry array as a constant, another kernel.)
    radii = dr.opaque(Float, particles.r_max, 2) if one_radius else Float(particles.radii)
    radius = dr.gather(Float, radii, index * dr.opaque(UInt32, 0 if one_radius else 1))
    columns = Float(host_columns) if k else dr.opaque(Float, 0.0, 2)
    count = dr.opaque(UInt32, k)
    values = [dr.gather(Float, columns, index * count + a, dr.opaque(UInt32, a) < count)
              for a in range(MAX_ATTRIBUTES)]  # fmt: skip
    records = dr.empty(Float, RECORD_FLOATS * n)
    dr.scatter(records, ArrayXf(*xyz, radius, *values), index)
    dr.eval(records)
    return records


def gather_records(records: Float, index: UInt32, active: object = True) -> ArrayXf:
    """Records ``index`` as an 8-row ArrayXf (one packet load per lane)."""
    return dr.gather(ArrayXf, records, index, active, shape=(RECORD_FLOATS, dr.width(index)))


def records_numpy(records: Float) -> np.ndarray:
    """(N, 8) float32 copy of a record array, for tests and host code."""
    return records.numpy().reshape(-1, RECORD_FLOATS)


def fetch_sphere(records: Float, record: UInt32, active: object = True) -> Array4f:
    """x y z r of records ``record`` (the first half of the 8-float record, one 16-byte load)."""
    return dr.gather(Array4f, records, record * 2, active)


def fetch_attributes(records: Float, record: UInt32, active: object = True) -> Array4f:
    """v0..v3 of records ``record`` (the second half of the 8-float record)."""
    return dr.gather(Array4f, records, record * 2 + 1, active)
