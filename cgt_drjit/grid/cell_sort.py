"""The sphere-center build's sort: particles by the cell of their centre, stable, so each
cell lists its particles in input order (the same grid whatever the thread count).

A least-significant-digit radix sort over the cell index: ``RADIX_BITS`` bits a pass (two
passes up to 4M cells, three beyond), each pass Dr.Jit's stable bucket permutation of one
digit (``dr.detail.block_mkperm``, the primitive under ``dr.argsort``, which always sorts
all 32 bits in three passes) and the gathers that apply it. The cells' CSR starts then come
from the sorted cells themselves: each run of equal cells stores where it begins, and an
empty cell takes the start of the next filled one (a reversed prefix minimum).

It takes the place of the counting sort (``counting_sort.py``) up to
``sphere_center.RADIX_MAX_PARTICLES`` particles: whole builds took 0.75-0.88x the time on
1M uniform spheres and JP8, but 1.22x on 7.2M particles and 1.68x on 34.9M, where each
pass's random gathers of whole arrays wait on memory (figures in ``sphere_center.py``).
(``dr.argsort`` of 1M cells took 20.0 ms, 17.95-22.58; one bucket per cell, 1M buckets in a
single ``block_mkperm``, 42.6 ms; a pass of 2048 buckets 3.85 ms. Gathering the cell and
the index packed in one 8-byte value a pass: 0.73x the sort's time at 7.2M and 0.68x at
34.9M, but 1.18x at 1M: not kept.)
"""

from __future__ import annotations

import drjit as dr
from drjit.llvm import UInt32

RADIX_BITS = 11  # bits a pass: 2048 buckets (Dr.Jit's own choice for the LLVM backend)


def sort_by_cell(cell: UInt32, n_cells: int) -> tuple[UInt32, UInt32]:
    """The particles in cell order, each cell's in input order (the grid's ``ids``), and
    their cells in that order; ``cell`` < ``n_cells``."""
    n = dr.width(cell)
    ids, key = dr.arange(UInt32, n), UInt32(cell)
    if n == 0:
        return ids, key
    bits = max(int(n_cells - 1).bit_length(), 1)
    passes = -(-bits // RADIX_BITS)
    digit_bits = -(-bits // passes)  # as even as the passes allow
    mask = dr.opaque(UInt32, (1 << digit_bits) - 1)
    for p in range(passes):
        # Shift and mask opaque: every pass (and any number of them) runs the same kernels.
        digit = (key >> dr.opaque(UInt32, p * digit_bits)) & mask
        dr.eval(digit)
        perm = dr.detail.block_mkperm(digit, n, 1 << digit_bits)
        ids = perm if p == 0 else dr.gather(UInt32, ids, perm)
        key = dr.gather(UInt32, key, perm)
        dr.eval(ids, key)
    return ids, key


def cell_starts(sorted_cell: UInt32, n_cells: int) -> UInt32:
    """CSR starts of ``n_cells`` cells (the last cell a sentinel holding the end) from the
    cells of the particles in cell order."""
    n = dr.width(sorted_cell)
    start = dr.full(UInt32, n, n_cells)
    if n:
        i = dr.arange(UInt32, n)
        before = dr.gather(UInt32, sorted_cell, dr.maximum(i, 1) - 1)
        dr.scatter(start, i, sorted_cell, (i == 0) | (sorted_cell != before))
    return dr.prefix_reduce(dr.ReduceOp.Min, start, exclusive=False, reverse=True)
