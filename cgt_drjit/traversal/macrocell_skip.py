"""Passing over macrocells: empty ones, and (range culling) those whose attribute
[min, max] misses the valid ranges; also the particle-level range test."""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
from drjit.llvm import Array4f, Bool, Float, Int32, UInt32

from ..grid.particle_data import fetch_attributes
from .index_gather import gather_index
from .kernel_grid import KernelGrid


@dataclass
class MacrocellSkip:
    """What lets a traversal pass over a macrocell: no particles, or (run-time parameter
    range culling, when ``on``) an attribute [min, max] that misses its valid [lo, hi].
    Attributes without a range have lo = -inf, hi = +inf."""

    count: UInt32
    bounds: Float  # vmin[0..3], vmax[0..3] per macrocell
    lo: Array4f
    hi: Array4f
    on: Bool
    macro_on: Bool  # the range test of whole macrocells (off: particle by particle only)
    compiled_in: bool  # False: no range code in the kernel at all (culling off costs nothing)
    pairs: bool = False  # counts read in pairs (the view's arrays allow it: index_gather.py)


def range_triples(ranges: dict[int, tuple[float, float]] | None) -> tuple:
    """Attribute ranges ``{slot: (lo, hi)}`` as sorted ``(slot, lo, hi)`` triples (hashable:
    kernel options key on them)."""
    return tuple((slot, float(a), float(b)) for slot, (a, b) in sorted((ranges or {}).items()))


def skip_test(
    view: KernelGrid, ranges: tuple[tuple[int, float, float], ...], range_macrocells: bool = True
) -> MacrocellSkip:
    """Macrocell skip inputs, with the attribute ranges as opaque kernel inputs
    (``range_macrocells=False``: the ranges reach the particles only, not the macrocells);
    the counts are read in pairs where the view allows it (``index_gather.py``)."""
    lo, hi = [-dr.inf] * 4, [dr.inf] * 4
    for slot, a, b in ranges:
        if not 0 <= slot < 4:
            raise ValueError(f"range culling: attribute slot {slot} is not in 0..3")
        if not a <= b:
            raise ValueError(f"range culling: empty range [{a}, {b}] for attribute {slot}")
        lo[slot], hi[slot] = float(a), float(b)
    return MacrocellSkip(
        count=view.macro_count,
        bounds=view.macro_bounds,
        lo=dr.opaque(Array4f, lo),
        hi=dr.opaque(Array4f, hi),
        on=dr.opaque(Bool, bool(ranges)),
        macro_on=dr.opaque(Bool, bool(ranges) and range_macrocells),
        compiled_in=bool(ranges),
        pairs=view.even,
    )


@dr.syntax
def macro_skipped(skip: MacrocellSkip, macro: UInt32) -> Bool:
    """Whether macrocell ``macro`` holds nothing a ray could be shown."""
    empty = gather_index(skip.count, macro, pairs=skip.pairs) == 0
    if dr.hint(skip.compiled_in, mode="scalar"):
        check = Bool(skip.macro_on)
        while check:  # runs at most once, and not at all while no range is set
            vmin = dr.gather(Array4f, skip.bounds, macro * 2)
            vmax = dr.gather(Array4f, skip.bounds, macro * 2 + 1)
            empty |= dr.any((vmax < skip.lo) | (vmin > skip.hi))
            check = Bool(False)
    return empty


@dr.syntax
def in_range(records: Float, rec: UInt32, skip: MacrocellSkip, active: Bool) -> Bool:
    """Whether a particle's attributes all lie in their valid ranges (range culling)."""
    ok = Bool(True)
    if dr.hint(skip.compiled_in, mode="scalar"):
        check = skip.on & active
        while check:  # runs at most once, and not at all while no range is set
            values = fetch_attributes(records, rec)
            ok = dr.all((values >= skip.lo) & (values <= skip.hi))
            check = Bool(False)
    return ok


def macro_of(c: Int32, inv_m: Float) -> Int32:
    """Macrocell coordinate of a cell coordinate, by a float multiply instead of a division."""
    return Int32(dr.floor((Float(c) + 0.5) * inv_m))


@dr.syntax
def slab_is_empty(
    range_a: tuple[Int32, Int32],
    range_b: tuple[Int32, Int32],
    slab_macro: Int32,
    mstride_a: Int32,
    mstride_b: Int32,
    inv_m: Float,
    skip: MacrocellSkip,
    check: Bool,
) -> Bool:
    """Whether every macrocell of a slab that the cell ranges touch can be passed over
    (always False where ``check`` is off)."""
    ma0, ma1 = macro_of(range_a[0], inv_m), macro_of(range_a[1], inv_m)
    mb0, mb1 = macro_of(range_b[0], inv_m), macro_of(range_b[1], inv_m)
    empty = Bool(check)
    ma = Int32(ma0)
    mb = dr.select(~check | (range_a[1] < range_a[0]), mb1 + 1, mb0)
    while empty & (mb <= mb1):
        macro = UInt32(slab_macro + ma * mstride_a + mb * mstride_b)
        empty = macro_skipped(skip, macro)
        wrap = ma >= ma1
        ma = dr.select(wrap, ma0, ma + 1)
        mb = dr.select(wrap, mb + 1, mb)
    return empty
