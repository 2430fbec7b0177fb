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

import drjit as dr
import numpy as np
from drjit.llvm import Float, UInt32

from ..particles import ParticleSet
from .base import GridBase
from .counting_sort import ordered_destination
from .layout import (
    GridLayout,
    cell_coords,
    linear_cell,
    linear_macrocell,
    macro_coords,
)
from .macrocells import Macrocells, reduce_macrocells
from .particle_data import RECORD_FLOATS, gather_records
from .phases import PhaseTimer


@dataclass
class SphereCenterGrid(GridBase):
    """Particles sorted by the cell of their centre, with CSR cell starts and macrocells.

    ================  ==========================  ==================================
    field             type                        meaning
    ================  ==========================  ==================================
    layout            GridLayout                  origin, cell size, dimensions
    records           Float (8 N)                 x y z r v0..v3 per particle, cell order
    cell_start        UInt32 (ncells + 1)         first record of each cell; last = N
    ids               UInt32 (N)                  input index of each sorted record
    macrocells        Macrocells                  count and attribute min/max per block
    n, r_max          int, float                  particle count, largest radius
    attribute_names   tuple of str                names of v0..v{k-1}
    phase_ms          dict                        insert / merge / macrocells times
    ================  ==========================  ==================================
    """

    layout: GridLayout
    records: Float
    cell_start: UInt32
    ids: UInt32
    macrocells: Macrocells
    n: int
    r_max: float
    attribute_names: tuple[str, ...]
    phase_ms: dict[str, float] = field(default_factory=dict)

    @staticmethod
    def domain(particles: ParticleSet) -> tuple[np.ndarray, np.ndarray]:
        """The grid spans the sphere centres: each particle is filed by its centre."""
        return particles.center_bounds

    @classmethod
    def build_from_records(
        cls,
        records: Float,
        layout: GridLayout,
        n: int,
        r_max: float,
        attribute_names: tuple[str, ...] = (),
    ) -> SphereCenterGrid:
        """Counting-sort ``n`` input-order records into ``layout``'s cells."""
        g = layout.kernel_params()
        timer = PhaseTimer()
        timer.start()

        # Insert: the cell of each centre, and the particle's slot in it.
        index = dr.arange(UInt32, n)
        record = gather_records(records, index)
        cell_xyz = cell_coords(dr.llvm.Array3f(record[0], record[1], record[2]), g)
        cell = linear_cell(cell_xyz, g)
        counts = dr.zeros(UInt32, layout.ncells + 1)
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
        values = [sorted_record[4 + a] for a in range(len(attribute_names))]
        macrocells = reduce_macrocells(layout, macro, values)
        timer.stop("macrocells", macrocells.count, *macrocells.vmin, *macrocells.vmax)

        return cls(
            layout=layout,
            records=sorted_records,
            cell_start=cell_start,
            ids=ids,
            macrocells=macrocells,
            n=n,
            r_max=float(r_max),
            attribute_names=tuple(attribute_names),
            phase_ms=dict(timer.ms),
        )

    @property
    def memory_bytes(self) -> int:
        """Bytes of the structure a traversal reads: records, cell starts, id map, macrocells."""
        return (
            4 * dr.width(self.records)
            + 4 * dr.width(self.cell_start)
            + 4 * dr.width(self.ids)
            + self.macrocells.memory_bytes
        )

    def summary(self) -> dict[str, object]:
        return {"kind": "sphere-center", **super().summary()}
