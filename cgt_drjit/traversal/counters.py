"""CGT's traversal counters, addressed by name: a frame's statistics (``stats``) and each
lane's loop iterations (``WORK``, the input of ordering packets by work). Counters not
asked for are absent from the dict, so the kernel holds no code for them."""

from __future__ import annotations

from drjit.llvm import Bool, UInt32

STAT_NAMES = (
    "slices",
    "slab_skips",
    "cells",
    "macrocell_skips",
    "sphere_visits",
    "culled",
    "ray_sphere_tests",
    "mailbox_skips",
)
WORK = "work"  # per lane: slices entered + cell runs + sphere visits (its loop iterations)


def new_counters(stats: bool, lane_work: bool) -> dict[str, UInt32]:
    """Statistics counters by name; empty (so compiled to nothing) when nothing is counted."""
    names = (STAT_NAMES if stats else ()) + ((WORK,) if lane_work else ())
    return {name: UInt32(0) for name in names}


def count(counters: dict[str, UInt32], **increments: Bool | UInt32) -> dict[str, UInt32]:
    """The counters with ``increments`` added (those not counted are dropped)."""
    return {
        name: c + UInt32(increments[name]) if name in increments else c
        for name, c in counters.items()
    }
