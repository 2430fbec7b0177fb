"""Macrocells: M x M x M blocks of cells with a particle count and per-attribute min/max.

They let a traversal skip empty space and, for run-time parameter range
culling, skip a whole block whose [min, max] misses the valid range of an
attribute before looking at any of its particles.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import numpy as np
from drjit.llvm import Array4f, Bool, Float, UInt32

from ..int_division import Divisor
from ..particles import MAX_ATTRIBUTES
from .layout import GridLayout, GridParams
from .particle_data import fetch_attributes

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


def macrocells_of_cell_order(
    layout: GridLayout, g: GridParams, cell_start: UInt32, records: Float, n_attributes: int
) -> Macrocells:
    """Count and attribute min/max per macrocell of records sorted in cell order.

    No atomics: a macrocell's cells form M x M runs along x, each run one contiguous
    range of records, so one lane per run reduces its range (reading records in memory
    order) and one lane per macrocell then reduces its M x M runs. The result is the
    same as ``reduce_macrocells``' (min, max and counts are exact in any order).
    """
    m, dims, mdims = g.macrocell, g.dims, g.macro_dims
    # Runs: (macrocell column mx, cell row y, cell plane z), mx fastest.
    n_runs = layout.macro_dims[0] * layout.dims[1] * layout.dims[2]
    run = dr.arange(UInt32, n_runs)
    columns = Divisor(layout.macro_dims[0])
    yz, mx = columns.divmod(run)
    row = dims.x * yz  # first cell of the run's row (x = 0)
    x0 = mx * m
    first = dr.gather(UInt32, cell_start, row + x0)
    end = dr.gather(UInt32, cell_start, row + dr.minimum(x0 + m, dims.x))

    def run_body(p: UInt32, lo: Array4f, hi: Array4f) -> tuple[UInt32, Array4f, Array4f]:
        v = fetch_attributes(records, p)
        return p + 1, dr.minimum(lo, v), dr.maximum(hi, v)

    # Without attributes only the counts matter: the runs read no record (the stop is
    # opaque, so that both cases run one kernel; 1M uniform spheres without attributes: the
    # phase 1.35 ms instead of 4.0-4.5).
    stop = dr.select(dr.opaque(Bool, n_attributes > 0), end, first)
    _, lo, hi = dr.while_loop(
        state=(UInt32(first), dr.full(Array4f, dr.inf, n_runs), dr.full(Array4f, -dr.inf, n_runs)),
        cond=lambda p, lo, hi: p < stop,
        body=run_body,
        labels=("p", "lo", "hi"),
    )
    run_lo, run_hi = dr.empty(Float, 4 * n_runs), dr.empty(Float, 4 * n_runs)
    dr.scatter(run_lo, lo, run)
    dr.scatter(run_hi, hi, run)
    run_count = end - first
    dr.eval(run_lo, run_hi, run_count)

    # Macrocells: each reduces its runs (y, z) in [my M, my M + M) x [mz M, mz M + M).
    n = layout.nmacrocells
    macro = dr.arange(UInt32, n)
    myz, mx = columns.divmod(macro)
    mz, my = Divisor(layout.macro_dims[1]).divmod(myz)
    y0, z0 = my * m, mz * m
    side = Divisor(layout.macrocell)

    def macro_body(i: UInt32, count: UInt32, lo: Array4f, hi: Array4f):
        dz, dy = side.divmod(i)
        y, z = y0 + dy, z0 + dz
        inside = (y < dims.y) & (z < dims.z)
        r = mx + mdims.x * (y + dims.y * z)
        count += dr.gather(UInt32, run_count, r, inside)  # an outside run counts 0
        lo = dr.select(inside, dr.minimum(lo, dr.gather(Array4f, run_lo, r, inside)), lo)
        hi = dr.select(inside, dr.maximum(hi, dr.gather(Array4f, run_hi, r, inside)), hi)
        return i + 1, count, lo, hi

    big = dr.full(Array4f, dr.inf, n)
    _, count, lo, hi = dr.while_loop(
        state=(dr.zeros(UInt32, n), dr.zeros(UInt32, n), big, -big),
        cond=lambda i, count, lo, hi: i < m * m,
        body=macro_body,
        labels=("i", "count", "lo", "hi"),
    )
    # Unused attribute rows stay empty (+inf, -inf), as reduce_macrocells leaves them.
    used = range(MAX_ATTRIBUTES)
    vmin = [lo[a] if a < n_attributes else dr.full(Float, dr.inf, n) for a in used]
    vmax = [hi[a] if a < n_attributes else dr.full(Float, -dr.inf, n) for a in used]
    return Macrocells(count=count, vmin=vmin, vmax=vmax, layout=layout)
