"""The paper's sphere-center grid: each particle stored once, in the cell of its centre.

Build = a stable sort by cell (each cell's particles in input order), in three Dr.Jit
phases (Table IV's columns):

* insert: the cell of each centre, then, up to RADIX_MAX_PARTICLES particles, the
  particles sorted by cell (``cell_sort.sort_by_cell``: a radix sort, two passes up to 4M
  cells), beyond, each particle's count and slot in its cell (``counting_sort.cell_slots``:
  mostly plain stores, few atomics);
* merge: the CSR cell starts (from the sorted cells, or a prefix sum of the counts; the
  counting sort then ranks each cell's particles by index, ``counting_sort.cell_order``),
  then each 8-float record stored at its place;
* macrocells: count and attribute min/max per M^3 block, reduced run by run from
  the cell order (``macrocells.macrocells_of_cell_order``: no atomics).

Both sorts give the same grid bit for bit. The radix sort's passes gather whole arrays at
random, and beyond the caches those loads wait on memory. Whole builds, radix over
counting, alternating in one process (10 rounds; 5 for BulletTorso), the same grids,
2-core Zen 3 EPYC: 1M uniform spheres 0.832x (0.738-0.957) and 0.752x (0.699-0.795) in two
runs, JP8 (815k) 0.876x and 0.832x, Cylinder (213k) 0.939x and 1.037x, Bullet (2.1M)
0.866x (0.760-0.911), Thunder (2.8M) 0.966x (0.902-1.076), Foam (7.2M) 1.223x
(1.183-1.530), BulletTorso (34.9M) 1.675x (1.580-1.893).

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
from .counting_sort import cell_order, cell_slots
from .layout import cell_coords, linear_cell
from .macrocells import macrocells_of_cell_order
from .particle_data import RECORD_FLOATS

# Particles up to which the build sorts by radix (above: the counting sort; see the module
# docstring: radix faster up to Bullet's 2.1M, even at Thunder's 2.8M, slower from 7.2M).
RADIX_MAX_PARTICLES = 3_000_000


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
        # Insert: the cell of each centre, and the particles sorted by it (or their slots).
        g, n, index, record, timer = job.g, job.n, job.index, job.record, job.timer
        cell_xyz = cell_coords(dr.llvm.Array3f(record[0], record[1], record[2]), g)
        cell = linear_cell(cell_xyz, g)
        n_cells = job.layout.ncells + 1  # the last: a sentinel holding the end
        if n <= RADIX_MAX_PARTICLES:
            dr.eval(cell)
            ids, sorted_cell = sort_by_cell(cell, n_cells)
            timer.stop("insert", ids, sorted_cell)
            cell_start = cell_starts(sorted_cell, n_cells)
            place = dr.empty(UInt32, n)
            dr.scatter(place, index, ids)
        else:
            counts, slot = cell_slots(cell, n_cells)
            timer.stop("insert", counts, slot, cell)
            cell_start = dr.prefix_sum(counts)
            ids, place = cell_order(index, cell, slot, counts, cell_start)
        dr.eval(cell_start, place)

        # Merge (with the cell starts above): each record stored at its place. (Read in
        # input order and stored there, not gathered by id: 1M uniform spheres, 2-core AMD
        # EPYC, 10.2 ms against 18.2, stores not waiting on their cache misses as loads do.)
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
