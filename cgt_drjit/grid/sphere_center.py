"""The paper's sphere-center grid: each particle stored once, in the cell of its centre.

Build = counting sort by scatter, in three Dr.Jit phases (Table IV's columns):

* insert: cell of each centre, the count of each cell and a slot unique inside it for
  each particle (``counting_sort.cell_slots``: mostly plain stores, few atomics);
* merge: exclusive prefix sum of the counts (CSR ``cell_start[ncells+1]``),
  the input ids in cell order (``counting_sort.cell_order``), then each 8-float
  record stored at its place;
* macrocells: count and attribute min/max per M^3 block, reduced run by run from
  the cell order (``macrocells.macrocells_of_cell_order``: no atomics).

A traversal must look r_max beyond a cell to find every sphere touching it,
since spheres are filed by centre only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import drjit as dr
from drjit.llvm import Float, UInt32

from .base import BuildInput, GridBase
from .counting_sort import cell_order, cell_slots
from .layout import cell_coords, linear_cell
from .macrocells import macrocells_of_cell_order
from .particle_data import RECORD_FLOATS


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
        counts, slot = cell_slots(cell, job.layout.ncells + 1)
        timer.stop("insert", counts, slot, cell)

        # Merge: CSR cell starts, the input ids in cell order (each cell's by input index:
        # the slots follow the thread schedule), then each record stored at its place. (Read
        # in input order and stored there, not gathered by id: 1M uniform spheres, 2-core
        # AMD EPYC, 10.2 ms against 18.2, stores not waiting on their cache misses as loads do.)
        cell_start = dr.prefix_sum(counts)
        ids, place = cell_order(index, cell, slot, counts, cell_start)
        sorted_records = dr.empty(Float, RECORD_FLOATS * n)
        dr.scatter(sorted_records, record, place)
        timer.stop("merge", cell_start, sorted_records, ids)

        # Macrocells: count and attribute bounds per M^3 block, from the cell order.
        macrocells = macrocells_of_cell_order(job.layout, g, cell_start, sorted_records,
                                              job.n_attributes)  # fmt: skip
        timer.stop("macrocells", macrocells.count, *macrocells.vmin, *macrocells.vmax)

        return {"records": sorted_records, "cell_start": cell_start, "ids": ids,
                "macrocells": macrocells}  # fmt: skip

    @property
    def index_map(self) -> UInt32:
        return self.ids

    def summary(self) -> dict[str, object]:
        return {"kind": "sphere-center", **super().summary()}
