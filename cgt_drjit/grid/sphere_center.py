"""The paper's sphere-center grid: each particle stored once, in the cell of its centre.

Build = a sort by cell, in three Dr.Jit phases (Table IV's columns):

* insert: the cell of each centre, and the particles sorted by cell, each cell's in input
  order (``cell_sort.sort_by_cell``: a stable radix sort, two passes up to 4M cells);
* merge: the CSR cell starts from the sorted cells (``cell_sort.cell_starts``), then each
  8-float record stored at its place;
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
from .cell_sort import cell_starts, sort_by_cell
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
        """Sort ``n`` input-order records into ``layout``'s cells, each cell's in input order."""
        # Insert: the cell of each centre, and the particles sorted by it.
        g, n, index, record, timer = job.g, job.n, job.index, job.record, job.timer
        cell_xyz = cell_coords(dr.llvm.Array3f(record[0], record[1], record[2]), g)
        cell = linear_cell(cell_xyz, g)
        dr.eval(cell)
        ids, sorted_cell = sort_by_cell(cell, job.layout.ncells + 1)
        timer.stop("insert", ids, sorted_cell)

        # Merge: CSR cell starts, then each record stored at its place. (Read in input
        # order and stored there, not gathered by id: 1M uniform spheres, 2-core AMD EPYC,
        # 10.2 ms against 18.2, stores not waiting on their cache misses as loads do.)
        cell_start = cell_starts(sorted_cell, job.layout.ncells + 1)
        place = dr.empty(UInt32, n)
        dr.scatter(place, index, ids)
        dr.eval(cell_start, place)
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
