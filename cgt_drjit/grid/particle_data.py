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


def _aligned_zeros(shape: tuple[int, int], dtype: type, align: int = 64) -> np.ndarray:
    """A zeroed numpy array whose data starts on an ``align``-byte boundary."""
    nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
    raw = np.zeros(nbytes + align, np.uint8)
    offset = (-raw.ctypes.data) % align
    return raw[offset : offset + nbytes].view(dtype).reshape(shape)


def upload_records(particles: ParticleSet) -> Float:
    """The particles as a flat Float of N records in input order.

    Dr.Jit wraps a numpy buffer without copying and compiles its loads for the buffer's
    actual alignment; numpy's alignment is chance, which would make kernels differ from
    scene to scene. The records are therefore laid out in a 64-byte aligned buffer.
    """
    records = _aligned_zeros((particles.n, RECORD_FLOATS), np.float32)
    records[:, 0:3] = particles.positions
    records[:, 3] = particles.radii
    k = len(particles.attribute_names)
    records[:, 4 : 4 + k] = particles.attributes
    flat = Float(records.reshape(-1))
    dr.eval(flat)
    return flat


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
