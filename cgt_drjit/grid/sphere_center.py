"""The paper's sphere-center grid: each particle stored once, in the cell of its centre.

Build = counting sort by scatter, in three Dr.Jit phases (Table IV's columns):

* insert: cell of each centre; an atomic increment of that cell's count
  yields the particle's slot inside its cell;
* merge: exclusive prefix sum of the counts (CSR ``cell_start[ncells+1]``),
  then one scatter of the 8-float records and of the input ids into cell order;
* macrocells: count and attribute min/max per M^3 block.

A traversal must look r_max beyond a cell to find every sphere touching it,
since spheres are filed by centre only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import drjit as dr
from drjit.llvm import Float, UInt32

from .base import BuildInput, GridBase
from .counting_sort import ordered_destination
from .layout import (
    cell_coords,
    linear_cell,
    linear_macrocell,
    macro_coords,
)
from .macrocells import reduce_macrocells
from .particle_data import RECORD_FLOATS, gather_records


@dataclass
class SphereCenterGrid(GridBase):
    """Particles sorted by the cell of their centre, with CSR cell starts and macrocells.

    Besides GridBase's fields: ``records`` are in cell order, ``cell_start`` indexes them
    (its last entry is N), and ``ids`` (UInt32, N) gives the input index of each record.
    """

    ids: UInt32 = field(kw_only=True)

    @classmethod
    def build_phases(cls, job: BuildInput) -> dict[str, Any]:
        """Counting-sort ``n`` input-order records into ``layout``'s cells."""
        # Insert: the cell of each centre, and the particle's slot in it.
        g, n, index, record, timer = job.g, job.n, job.index, job.record, job.timer
        cell_xyz = cell_coords(dr.llvm.Array3f(record[0], record[1], record[2]), g)
        cell = linear_cell(cell_xyz, g)
        counts = dr.zeros(UInt32, job.layout.ncells + 1)
        slot = dr.scatter_inc(counts, cell)
        timer.stop("insert", counts, slot, cell)

        # Merge: CSR cell starts, then records and ids scattered into cell order, each
        # cell's particles by input index (the atomic slots follow the thread schedule).
        cell_start = dr.prefix_sum(counts)
        dest = ordered_destination(index, cell, slot, counts, cell_start)
        sorted_records = dr.empty(Float, RECORD_FLOATS * n)
        dr.scatter(sorted_records, record, dest)
        ids = dr.empty(UInt32, n)
        dr.scatter(ids, index, dest)
        timer.stop("merge", cell_start, sorted_records, ids)

        # Macrocells: count and attribute bounds per M^3 block, read in cell order so that
        # neighbouring lanes mostly share a macrocell (a local pre-reduction then helps).
        sorted_record = gather_records(sorted_records, index)
        sorted_xyz = dr.llvm.Array3f(sorted_record[0], sorted_record[1], sorted_record[2])
        macro = linear_macrocell(macro_coords(cell_coords(sorted_xyz, g), g), g)
        values = [sorted_record[4 + a] for a in range(job.n_attributes)]
        macrocells = reduce_macrocells(job.layout, macro, values)
        timer.stop("macrocells", macrocells.count, *macrocells.vmin, *macrocells.vmax)

        return {"records": sorted_records, "cell_start": cell_start, "ids": ids,
                "macrocells": macrocells}  # fmt: skip

    @property
    def index_map(self) -> UInt32:
        return self.ids

    def summary(self) -> dict[str, object]:
        return {"kind": "sphere-center", **super().summary()}
