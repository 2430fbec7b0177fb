"""The sphere-center counting sort's last step: a deterministic place in cell order.

An atomic increment per cell (``dr.scatter_inc``) gives every item a unique slot in its
cell, but in the order the threads happened to reach the cell, so for large inputs the
order inside a cell changes with the thread count and from run to run. A traversal that
meets two spheres at exactly the same t (coincident duplicates) keeps the first it
tests, so that order would reach the image. Instead each item takes its rank among its
cell's items by key (the particle index): one short loop per item over its cell (a cell
holds about 1 / lambda particles). The standard grid keeps its records in input order and
breaks exact ties by record instead (``intersect.keep_nearest``), which costs its build
nothing: ranking its references (several per particle) made it 30-50 % slower.
"""

from __future__ import annotations

import drjit as dr
from drjit.llvm import UInt32


def ordered_destination(
    key: UInt32, cell: UInt32, slot: UInt32, counts: UInt32, cell_start: UInt32
) -> UInt32:
    """Position in cell order of each item: its cell's start plus its rank by ``key``.

    ``slot`` is the item's atomic slot in ``cell`` (unique per cell), ``counts`` the items
    per cell and ``cell_start`` their exclusive prefix sum; keys are distinct within a cell.
    """
    start = dr.gather(UInt32, cell_start, cell)
    count = dr.gather(UInt32, counts, cell)
    listed = dr.empty(UInt32, dr.width(key))  # the cell's keys, in atomic-slot order
    dr.scatter(listed, key, start + slot)
    dr.eval(listed)

    def body(k: UInt32, rank: UInt32) -> tuple[UInt32, UInt32]:
        return k + 1, rank + UInt32(dr.gather(UInt32, listed, start + k) < key)

    _, rank = dr.while_loop(
        state=(dr.zeros(UInt32, dr.width(key)), dr.zeros(UInt32, dr.width(key))),
        cond=lambda k, rank: k < count,
        body=body,
        labels=("k", "rank"),
    )
    return start + rank
