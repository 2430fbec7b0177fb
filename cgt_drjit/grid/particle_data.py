"""The 8-float particle record (x y z r v0 v1 v2 v3) on the Dr.Jit side.

Every grid and traversal reads particles through this one layout: 32 bytes a
particle in one flat Float array, so a record is one aligned packet gather.
"""

from __future__ import annotations

import drjit as dr
import numpy as np
from drjit.llvm import ArrayXf, Float, UInt32

from ..particles import MAX_ATTRIBUTES, ParticleSet

RECORD_FLOATS = 4 + MAX_ATTRIBUTES  # x y z r v0..v3


def upload_records(particles: ParticleSet) -> Float:
    """The particles as a flat Float of N records in input order (one host-to-JIT copy)."""
    records = np.zeros((particles.n, RECORD_FLOATS), np.float32)
    records[:, 0:3] = particles.positions
    records[:, 3] = particles.radii
    k = len(particles.attribute_names)
    records[:, 4 : 4 + k] = particles.attributes
    # Float(ndarray) wraps numpy's memory, whose alignment is chance; Dr.Jit compiles packet
    # gathers only for aligned buffers, so kernels would differ scene by scene. A scatter
    # copies the records into Dr.Jit's own (aligned) memory (a gather by arange would be
    # folded away, and dr.copy keeps the same buffer).
    wrapped = Float(records.reshape(-1))
    flat = dr.empty(Float, dr.width(wrapped))
    dr.scatter(flat, wrapped, dr.arange(UInt32, dr.width(wrapped)))
    dr.eval(flat)
    return flat


def gather_records(records: Float, index: UInt32, active: object = True) -> ArrayXf:
    """Records ``index`` as an 8-row ArrayXf (one packet load per lane)."""
    return dr.gather(ArrayXf, records, index, active, shape=(RECORD_FLOATS, dr.width(index)))


def records_numpy(records: Float) -> np.ndarray:
    """(N, 8) float32 copy of a record array, for tests and host code."""
    return records.numpy().reshape(-1, RECORD_FLOATS)
