"""The standard grid (the paper's baseline): a 4-byte reference per cell a sphere's box overlaps.

Same CSR layout and macrocells as the sphere-center grid, same resolution
rule, but particle records stay in input order and each cell lists the
indices of all spheres whose bounding box touches it. No r_max neighbourhood
is needed to traverse it; the price is a particle stored many times over.

Build phases (Table IV's columns):

* insert: per particle, a loop over the cells of its bounding box, an atomic
  increment per cell giving the reference's slot;
* merge: prefix sums (cell starts, and each particle's first reference),
  then one scatter of the references into cell order;
* macrocells: count and attribute min/max of every reference's macrocell.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import drjit as dr
from drjit.llvm import Array3f, Array3u, Float, UInt32

from .base import BuildInput, GridBase
from .layout import (
    GridParams,
    cell_coords,
    cell_of_linear,
    linear_cell,
    linear_macrocell,
    macro_coords,
)
from .macrocells import reduce_macrocells
from .particle_data import RECORD_FLOATS


def overlap_box(record: object, g: GridParams) -> tuple[Array3u, Array3u]:
    """First cell and cell extent (per axis) of a sphere's bounding box, clamped to the grid."""
    center = Array3f(record[0], record[1], record[2])
    r = record[3]
    first = cell_coords(center - r, g)
    last = cell_coords(center + r, g)
    return first, last - first + 1


def box_cell(first: Array3u, extent: Array3u, j: UInt32) -> Array3u:
    """The j-th cell (x fastest) of a box of cells."""
    jx = j % extent.x
    jyz = j // extent.x
    return first + Array3u(jx, jyz % extent.y, jyz // extent.y)


@dataclass
class StandardGrid(GridBase):
    """Per-cell lists of 4-byte particle indices (CSR), records in input order, macrocells.

    Besides GridBase's fields: ``records`` stay in input order, ``cell_start`` indexes
    ``refs`` (UInt32, n_refs: the particle index of each reference, in cell order), and the
    macrocells count references.
    """

    refs: UInt32 = field(kw_only=True)
    spans_spheres: ClassVar[bool] = True  # every reference lies inside the grid

    @classmethod
    def build_phases(cls, job: BuildInput) -> dict[str, Any]:
        """Reference each of ``n`` records in every cell its bounding box overlaps."""
        # Insert: each particle's cell box, and one slot per overlapped cell.
        g, index, record, timer = job.g, job.index, job.record, job.timer
        first, extent = overlap_box(record, g)
        n_cells_touched = extent.x * extent.y * extent.z
        ref_start = dr.prefix_sum(n_cells_touched)
        dr.eval(ref_start)
        n_refs = int(dr.sum(n_cells_touched)[0])
        counts = dr.zeros(UInt32, job.layout.ncells + 1)
        ref_cell, ref_slot, ref_owner = _insert_references(
            counts, index, first, extent, n_cells_touched, ref_start, n_refs, g
        )
        timer.stop("insert", counts, ref_cell, ref_slot, ref_owner)

        # Merge: CSR cell starts, then each reference scattered into cell order. A cell
        # lists its references in the order the atomic slots came in (it varies with the
        # thread schedule); traversals break exact ties by record, i.e. input index.
        cell_start = dr.prefix_sum(counts)
        dest = dr.gather(UInt32, cell_start, ref_cell) + ref_slot
        refs = dr.empty(UInt32, n_refs)
        dr.scatter(refs, ref_owner, dest)
        timer.stop("merge", cell_start, refs)

        # Macrocells: every reference counts toward the macrocell of its cell.
        cell_xyz = cell_of_linear(ref_cell, g)
        macro = linear_macrocell(macro_coords(cell_xyz, g), g)
        values = [
            dr.gather(Float, job.records, ref_owner * RECORD_FLOATS + 4 + a)
            for a in range(job.n_attributes)
        ]
        macrocells = reduce_macrocells(job.layout, macro, values)
        timer.stop("macrocells", macrocells.count, *macrocells.vmin, *macrocells.vmax)

        return {"records": job.records, "cell_start": cell_start, "refs": refs,
                "macrocells": macrocells}  # fmt: skip

    @property
    def n_refs(self) -> int:
        return dr.width(self.refs)

    @property
    def index_map(self) -> UInt32:
        return self.refs

    def summary(self) -> dict[str, object]:
        return {
            "kind": "standard",
            "references": self.n_refs,
            "refs_per_particle": self.n_refs / self.n,
            **super().summary(),
        }


@dr.syntax
def _insert_references(
    counts: UInt32,
    index: UInt32,
    first: Array3u,
    extent: Array3u,
    n_cells_touched: UInt32,
    ref_start: UInt32,
    n_refs: int,
    g: GridParams,
) -> tuple[UInt32, UInt32, UInt32]:
    """Loop over each particle's box of cells: count it there and record (cell, slot, owner)."""
    ref_cell = dr.empty(UInt32, n_refs)
    ref_slot = dr.empty(UInt32, n_refs)
    ref_owner = dr.empty(UInt32, n_refs)
    j = UInt32(0)
    while dr.hint(j < n_cells_touched, label="standard_grid_insert"):
        cell = linear_cell(box_cell(first, extent, j), g)
        slot = dr.scatter_inc(counts, cell)
        dr.scatter(ref_cell, cell, ref_start + j)
        dr.scatter(ref_slot, slot, ref_start + j)
        dr.scatter(ref_owner, index, ref_start + j)
        j += 1
    return ref_cell, ref_slot, ref_owner
