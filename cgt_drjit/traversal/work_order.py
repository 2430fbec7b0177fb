"""Packets ordered by work: packets of like cost side by side in every SIMD vector.

A Dr.Jit loop runs each SIMD vector until its slowest lane is done, so a vector whose
packets need 5 and 50 iterations costs 50 for every lane. In tile order the 16 lanes of
a vector are neighbours on the image, yet their work still differs: over the lanes of
the 1M uniform scene at 1024² the mean is 0.45 of each vector's maximum (JP8 and
Cylinder 0.68). Sorting the packets by work removes that (0.999), but packets that are
neighbours on the image also read neighbouring cells, and a full sort scatters them: it
measured slower than tile order. So the packets are sorted by work only inside blocks of
``BLOCK_PACKETS`` consecutive packets (a patch of the image), which keeps 0.93-0.95 of
the efficiency and the memory locality.

The work of a packet is known after it has been traced (``trace_cgt(lane_work=True)``:
its lanes' loop iterations), so the order comes from the previous frame of an animation,
a time series or an interactive view: its packets' work predicts the next frame's.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
from drjit.llvm import UInt32

BLOCK_PACKETS = 256  # packets sorted among themselves (256 2 x 2 packets: 32 x 32 pixels)
WORK_LEVELS = 256  # work is compared up to this many iterations (more sorts as the most)


@dataclass
class PacketWork:
    """Loop iterations of every packet of a frame, in tile order, and what they belong to
    (``key``: image size and ray layout; another layout cannot reuse them)."""

    key: tuple
    work: UInt32


def packet_order(work: UInt32, block: int = BLOCK_PACKETS) -> UInt32:
    """Permutation of packets (position k traces packet ``order[k]``) that sorts each block
    of ``block`` consecutive packets by ascending work.

    A counting sort by (block, work): one atomic slot per packet, a prefix sum, one
    scatter. Packets of equal work in one block take the order their atomic slots came
    in; that changes no hit (each packet is traced alone), only which vector it shares.
    """
    n = dr.width(work)
    packet = dr.arange(UInt32, n)
    n_blocks = -(-n // block)
    key = (packet // dr.opaque(UInt32, block)) * WORK_LEVELS + dr.minimum(work, WORK_LEVELS - 1)
    counts = dr.zeros(UInt32, n_blocks * WORK_LEVELS)
    slot = dr.scatter_inc(counts, key)
    dr.eval(slot)
    start = dr.prefix_sum(counts)  # exclusive
    order = dr.empty(UInt32, n)
    dr.scatter(order, packet, dr.gather(UInt32, start, key) + slot)
    return order


def packet_work(lane_work: UInt32, packet_lanes: int, order: UInt32 | None) -> UInt32:
    """Work per packet (the most of its lanes), put back in tile order from ``order``."""
    work = dr.block_reduce(dr.ReduceOp.Max, lane_work, packet_lanes)
    if order is None:
        return work
    in_tile_order = dr.empty(UInt32, dr.width(work))
    dr.scatter(in_tile_order, work, order)
    return in_tile_order
