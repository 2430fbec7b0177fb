"""Macrocells: M x M x M blocks of cells with a particle count and per-attribute min/max.

They let a traversal skip empty space and, for run-time parameter range
culling, skip a whole block whose [min, max] misses the valid range of an
attribute before looking at any of its particles.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import numpy as np
from drjit.llvm import Float, UInt32

from ..particles import MAX_ATTRIBUTES
from .layout import GridLayout

# Expand mode (Dr.Jit's default for small targets) bakes the target size into the kernel,
# which would recompile it for every grid; the macrocell reductions avoid it.
reduce_mode = dr.ReduceMode.Direct


@dataclass
class Macrocells:
    """Per-macrocell particle count and attribute bounds (row-major, x fastest).

    ``vmin``/``vmax`` hold MAX_ATTRIBUTES rows (unused attributes keep +inf /
    -inf there, i.e. "empty"); an empty macrocell has count 0.
    """

    count: UInt32
    vmin: list[Float]
    vmax: list[Float]
    layout: GridLayout
    bounds: Float | None = None  # vmin[0..3], vmax[0..3] per macrocell (see packed_bounds)

    def __post_init__(self) -> None:
        # Unused attribute rows are literals; materialise them so that the packing kernel
        # is the same whatever the number of attributes (one kernel for every scene).
        dr.eval(self.count, *self.vmin, *self.vmax)
        if self.bounds is None:
            self.bounds = self.packed_bounds()

    def packed_bounds(self) -> Float:
        """vmin[0..3], vmax[0..3] of each macrocell as 8 consecutive floats (two packet loads
        for range culling)."""
        n = dr.width(self.count)
        packed = dr.empty(Float, 8 * n)
        base = dr.arange(UInt32, n) * 8
        for a in range(MAX_ATTRIBUTES):
            dr.scatter(packed, self.vmin[a], base + a)
            dr.scatter(packed, self.vmax[a], base + 4 + a)
        dr.eval(packed)
        return packed

    @property
    def memory_bytes(self) -> int:
        """Count, min/max rows and their packed copy."""
        return 4 * dr.width(self.count) * (1 + 4 * len(self.vmin))

    def numpy(self) -> dict[str, np.ndarray]:
        """Host copies (count, vmin (k, n), vmax (k, n)) for tests and inspection."""
        return {
            "count": self.count.numpy(),
            "vmin": np.stack([v.numpy() for v in self.vmin]),
            "vmax": np.stack([v.numpy() for v in self.vmax]),
        }


def reduce_macrocells(
    layout: GridLayout,
    macro_index: UInt32,
    values: list[Float],
    active: object = True,
) -> Macrocells:
    """Scatter-reduce count and attribute min/max of each entry into its macrocell.

    ``macro_index`` and ``values`` have one lane per (particle, macrocell)
    membership: one per particle for the sphere-center grid, one per
    reference for the standard grid.
    """
    n = layout.nmacrocells
    count = dr.zeros(UInt32, n)
    dr.scatter_reduce(dr.ReduceOp.Add, count, UInt32(1), macro_index, active, mode=reduce_mode)
    vmin, vmax = [], []
    for a in range(MAX_ATTRIBUTES):
        lo = dr.full(Float, dr.inf, n)
        hi = dr.full(Float, -dr.inf, n)
        if a < len(values):
            dr.scatter_reduce(dr.ReduceOp.Min, lo, values[a], macro_index, active, mode=reduce_mode)
            dr.scatter_reduce(dr.ReduceOp.Max, hi, values[a], macro_index, active, mode=reduce_mode)
        vmin.append(lo)
        vmax.append(hi)
    return Macrocells(count=count, vmin=vmin, vmax=vmax, layout=layout)
