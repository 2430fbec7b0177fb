"""The sphere-center counting sort's cell slots and a deterministic order inside each cell.

Slots from atomics or from racing stores (:func:`cell_slots`) give every item a unique slot
in its cell, but in the order the threads happened to reach the cell, so for large inputs the
order inside a cell changes with the thread count and from run to run. A traversal that
meets two spheres at exactly the same t (coincident duplicates) keeps the first it
tests, so that order would reach the image. Instead each cell's items are put in the
order of their keys (the particle index): every item takes its rank among its cell's
items (a cell holds about 1 / lambda particles). The standard grid keeps its records in
input order and breaks exact ties by record instead (``intersect.keep_nearest``), which
costs its build nothing: ranking its references (several per particle) made it 30-50 %
slower.

The ranks are computed in cell order, not in input order: one lane per position of the
slot listing reads its cell's neighbouring entries, so every read and write after the
listing itself is local (1M uniform spheres in random order, 2-core AMD EPYC: 33 ms
against 51 ms for lanes in input order, whose every read is a cache miss; medians of 5
interleaved builds). The listing stores each key with its cell (one 8-byte store), so a
position finds its cell's range without a pass of its own (it took a compress, a scatter
and a prefix sum), and a position compares its cell's first RANK_UNROLLED entries without a
loop (unmasked reads) before the loop takes any more. With each round's read of ``owner``
released before the next round's store (Dr.Jit copied the array while a read was pending),
whole builds took 0.828x (0.696-0.868) the time on 1M uniform spheres, 0.932x
(0.889-0.974) on JP8 and 0.909x (0.887-1.156) on Cylinder (10 alternating builds in one
process, identical grids). Ranking in input order instead (each item reading its cell's
entries, its place then stored directly) took 1.07x. Slots start empty, the atomic counts
are zeroed only where atomics run and each key's place is stored in the rank kernel: a
further 0.96x (0.86-1.05, within noise).

The slots themselves (:func:`cell_slots`) come from plain stores where cells are sparse and
from atomics where they are crowded (see the constants below). An atomic increment that
returns the old count serialises on every cache miss (Dr.Jit's ``scatter_inc`` took 54 ms
for 1M random cells on a 2-core AMD EPYC, Zen 3, a plain scatter 2.7 ms; medians of 9).
In a round, every item still without a slot writes its key to its cell, and the item whose
key stayed there takes the round's number as its slot; a cell's other items try again. Which
item wins depends on the thread schedule, but only the slots' uniqueness matters:
:func:`cell_order` sorts each cell by key afterwards. The items left after a round are
compacted (``dr.compress``), so that later rounds and the atomics run over those items
alone, with unmasked stores (a masked store of a random part of the items branches per
lane), and the slots are stored by position: a kernel that mixes atomic increments with
Dr.Jit's streaming (non-temporal) stores of a whole output array ran 3.2x slower (815k JP8
cells in input order, 2-core Zen 3, the whole call, 7 each: 26.9 ms, 26.7-27.7, against 8.4
ms, 8.2-8.5, with the slots scattered; likely because an x86 locked add waits for the
pending streaming stores to drain). Whole builds against the masked rounds and streamed
slots before, alternating in one process, 10 each, the same grids: 1M uniform spheres 0.829x
(0.765-0.868) the time, JP8 0.609x (0.549-0.636), Cylinder 0.550x (0.542-0.665), the LAMMPS
heap 0.519x (0.509-0.524) and slab 0.838x (0.807-0.884).
"""

from __future__ import annotations

import drjit as dr
from drjit.llvm import Bool, UInt32, UInt64

# Slot rounds: the first always runs (its winners are the occupied cells); more follow only
# where the occupied cells hold at most MAX_ROUND_OCCUPANCY items on average (every cell
# needs as many rounds as it holds items, and each round passes over all of them), and
# while a round gives slots to at least 1/ROUND_MIN_FRACTION of the items (an atomic slot
# costs about ten times an item's share of a round), MAX_SLOT_ROUNDS at most. (Run to the
# end, rounds were 1.50x slower than atomics alone at 7.3 items an occupied cell.)
# Whole builds against the atomic build, alternating processes, 15 builds each, same grids,
# 2-core AMD EPYC (Zen 3): 0.66x on 1M uniform spheres, 0.57x on the LAMMPS slab, 0.70x on
# JP8 series step 0 (1.5 items an occupied cell); within noise where cells are crowded: JP8
# 0.97x, its steps 90 and 172 0.98x and 0.96x, Bullet 1.03x, the LAMMPS heap 1.07x.
MAX_SLOT_ROUNDS = 8
MAX_ROUND_OCCUPANCY = 3.0
ROUND_MIN_FRACTION = 16
# Before any round, the first 1/PROBE_FRACTION of the items (input order) are counted into
# cells: simulation output often comes spatially sorted, and where those items already
# crowd their cells, atomics alone are used (no round is wasted). Input in random order
# looks sparse there and is judged again by the first full round.
PROBE_FRACTION = 16


def cell_slots(cell: UInt32, n_cells: int) -> tuple[UInt32, UInt32]:
    """Items per cell (``n_cells`` wide) and, per item, a slot unique within its cell in
    0 .. count - 1 (see the module docstring: rounds of plain stores, then atomics)."""
    global _both_paths_compiled
    if not _both_paths_compiled:
        # Whether a build runs rounds, atomics or both depends on its data: all compiled
        # here once (one round and atomics, on 64 items in 8 cells), so that a later build
        # on another path compiles nothing.
        _both_paths_compiled = True
        _slots(dr.arange(UInt32, 64) & 7, 8, max_rounds=1)
    owner = dr.empty(UInt32, n_cells)  # every use writes the cells it reads
    rounds = 0 if _looks_crowded(cell, owner) else MAX_SLOT_ROUNDS
    counts, slot, _ = _slots(cell, n_cells, rounds, owner)
    return counts, slot


_both_paths_compiled = False


def _winners(owner: UInt32, key: UInt32, cell: UInt32) -> Bool:
    """One round's store and read-back: the item whose key stayed in its cell (one per
    cell that any item names); unmasked, every item takes part."""
    dr.scatter(owner, key, cell)
    dr.eval(owner)  # every store lands before any item reads its cell back
    return dr.gather(UInt32, owner, cell) == key


def _looks_crowded(cell: UInt32, owner: UInt32) -> bool:
    """Whether the first items hold more than MAX_ROUND_OCCUPANCY items an occupied cell
    (their distinct cells counted as a round counts them: one winner a cell)."""
    n = dr.width(cell)
    m = min(n, max(n // PROBE_FRACTION, 1024))
    key = dr.arange(UInt32, m)
    distinct = dr.count(_winners(owner, key, dr.gather(UInt32, cell, key)))[0]
    return distinct * MAX_ROUND_OCCUPANCY < m


def _more_rounds(rounds: int, won_last: int, n: int) -> bool:
    """Whether another round pays, after ``rounds`` of them (the last gave ``won_last``
    slots to ``n`` items)."""
    if rounds == 0:
        return True
    if rounds == 1 and won_last * MAX_ROUND_OCCUPANCY < n:
        return False
    return won_last * ROUND_MIN_FRACTION >= n


def _slots(cell: UInt32, n_cells: int, max_rounds: int,
           owner: UInt32 | None = None) -> tuple[UInt32, UInt32, int]:  # fmt: skip
    """cell_slots after at most ``max_rounds`` rounds (the items left take atomic slots),
    and the number of rounds run; ``owner``: scratch of ``n_cells`` entries."""
    n = dr.width(cell)
    dr.eval(cell)  # read by every round
    # Opaque (arrays in memory, not constants): then every build launches the same kernels
    # whatever number of rounds ran (the first round's is every round's).
    slot = dr.empty(UInt32, n)  # every item takes a slot: in a round or from the atomics
    if owner is None:
        owner = dr.empty(UInt32, n_cells)  # each round writes every cell it reads
    # Rounds a cell won (a cell wins each round until its items run out): a plain store,
    # one winner a cell. (A scatter-add would bake the cell count into its kernel.)
    rounds_won = dr.opaque(UInt32, 0, n_cells)
    # The items without a slot (their keys) and their cells; in memory from the start, so
    # that every round and the atomics read arrays alike (one set of kernels for all).
    left, left_cell = dr.arange(UInt32, n), cell
    dr.eval(left)
    rounds, remaining, won_last = 0, n, 0
    while rounds < max_rounds and remaining and _more_rounds(rounds, won_last, n):
        won = _winners(owner, left, left_cell)
        this_round = dr.opaque(UInt32, rounds)
        # Unmasked: a loser's slot is overwritten by a later round or the atomics, and
        # every cell an item names this round has its winner, so all of them won it.
        dr.scatter(slot, this_round, left)
        dr.scatter(rounds_won, this_round + 1, left_cell)
        lost = dr.compress(~won)
        # Let go of the round's read of ``owner`` before the next round's store to it: a
        # pending read makes Dr.Jit copy the array first (n_cells entries, every round).
        del won
        left, left_cell = dr.gather(UInt32, left, lost), dr.gather(UInt32, left_cell, lost)
        dr.eval(slot, rounds_won, left, left_cell)
        rounds += 1
        won_last, remaining = remaining - dr.width(left), dr.width(left)
    if not remaining:
        return rounds_won, slot, rounds
    taken = dr.opaque(UInt32, 0, n_cells)  # the items that take atomic slots after the rounds
    later = dr.scatter_inc(taken, left_cell, Bool(True))
    dr.scatter(slot, later + dr.opaque(UInt32, rounds), left)  # stored, not streamed
    dr.eval(taken, slot)  # an atomic's result may be evaluated once only: here, together
    counts = rounds_won + taken
    dr.eval(counts)
    return counts, slot, rounds


def cell_order(
    key: UInt32, cell: UInt32, slot: UInt32, counts: UInt32, cell_start: UInt32
) -> tuple[UInt32, UInt32]:
    """The keys in cell order, each cell's keys ascending (so: the grid's ``ids``), and
    each key's place in that order (indexed by key; keys are 0 .. n-1).

    ``slot`` is each item's slot in ``cell`` (:func:`cell_slots`: unique per cell, in an
    order that follows the thread schedule), ``counts`` the items
    per cell and ``cell_start`` their exclusive prefix sum.
    """
    n = dr.width(key)
    # The slot listing: each cell's keys at its start plus their slots, each with its cell
    # (one 8-byte store a key, so that no second pass has to find a position's cell).
    listed = dr.empty(UInt64, n)
    dr.scatter(listed, UInt64(key) | (UInt64(cell) << 32),
               dr.gather(UInt32, cell_start, cell) + slot)  # fmt: skip
    # Evaluated alone: where every cell holds one item the next kernel has the same width
    # and would fuse with this one into a kernel of its own (compiled for such data only).
    dr.eval(listed)
    listed_key, own_cell = UInt32(listed), UInt32(listed >> 32)
    dr.eval(listed_key, own_cell)
    del listed

    # Per listed position: its key's rank among the cell's keys, then the key at its place.
    start = dr.gather(UInt32, cell_start, own_cell)
    end = dr.gather(UInt32, cell_start, own_cell + 1)
    rank = _rank_among(listed_key, start, end, n)
    ordered, place = dr.empty(UInt32, n), dr.empty(UInt32, n)
    dr.scatter(ordered, listed_key, start + rank)
    dr.scatter(place, start + rank, listed_key)
    dr.eval(ordered, place)
    return ordered, place


# Entries of a cell compared without a loop (most cells hold fewer): unmasked reads, where a
# loop's reads are masked, and a masked read is a branch and a scalar load per lane on CPUs
# that LLVM gives no hardware gather (AVX2 on AMD).
RANK_UNROLLED = 4


def _rank_among(listed_key: UInt32, start: UInt32, end: UInt32, n: int) -> UInt32:
    """Per position of ``listed_key``: how many keys in its cell's range [start, end) are
    smaller than its own."""
    own = listed_key
    rank = dr.zeros(UInt32, n)
    last = dr.opaque(UInt32, n - 1)  # not a literal: every build shares the kernel
    for j in range(RANK_UNROLLED):
        k = start + j
        other = dr.gather(UInt32, listed_key, dr.minimum(k, last))
        rank += UInt32((k < end) & (other < own))

    def body(k: UInt32, rank: UInt32) -> tuple[UInt32, UInt32]:
        return k + 1, rank + UInt32(dr.gather(UInt32, listed_key, k) < own)

    _, rank = dr.while_loop(
        state=(start + RANK_UNROLLED, rank),
        cond=lambda k, rank: k < end,
        body=body,
        labels=("k", "rank"),
    )
    return rank
