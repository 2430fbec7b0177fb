"""Index reads inside traversal loops (cell starts, macrocell counts, references), in the
form the CPU runs fastest.

Dr.Jit gives LLVM a masked gather for ``dr.gather(UInt32, ...)`` (inside a loop every
gather is masked by the loop's active lanes). LLVM only emits the hardware gather where
it deems gathers fast (AVX-512, or Intel's AVX2 cores); elsewhere, AMD's AVX2 cores
among them, it turns the gather into one test, branch and scalar load per lane. A
packet gather (``dr.gather(Array2u, ...)``: two neighbouring entries a lane) is written
by Dr.Jit itself as per-lane loads with no branch, so the pair holding an entry, read
as a packet and then selected from, replaces the branchy form there. Measured on a
2-core AMD EPYC (Zen 1, AVX2), CGT traversal at 1024^2 (``bench_traversal``, which keeps
both forms as rows): 1.07x (1M uniform), 1.04x (Cylinder), 1.10x (JP8), 1.07x and 1.05x
(the LAMMPS heap and slab) faster, the same hits; on a Zen 3 EPYC 1.03-1.08x (beyond
the noise on four of the five). Where LLVM uses hardware gathers (AVX-512) the plain
gather stays the default: the pair form was not measured there.

A packet gather needs a source of even length (a pair read of the last entry of an odd
one would reach past it), so the arrays read in pairs are copies of even length
(``padded``, in the grid's pair view: ``kernel_grid.kernel_grid(grid, pairs=True)``).
"""

from __future__ import annotations

import platform
from functools import cache

import drjit as dr
from drjit.llvm import Array2u, UInt32


@cache
def pairs_by_default() -> bool:
    """Whether this CPU gets branchy scalarized gathers from LLVM: x86 with AVX2 but no
    AVX-512, from AMD (the machines the pair form was measured on)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            info = f.read(1 << 16)
    except OSError:
        return False
    flags = next((line.split(":", 1)[1].split() for line in info.splitlines()
                  if line.startswith("flags")), [])  # fmt: skip
    return "AuthenticAMD" in info and "avx2" in flags and "avx512f" not in flags


def resolve_pairs(pairs: bool | None) -> bool:
    """``pairs``, or this machine's default where it is None."""
    return pairs_by_default() if pairs is None else bool(pairs)


def padded(array: UInt32) -> UInt32:
    """A copy of ``array`` of even length (one more entry, 0, where its length is odd);
    copied whatever the length, so that one kernel serves every array."""
    n = dr.width(array)
    out = dr.zeros(UInt32, n + n % 2)
    dr.scatter(out, array, dr.arange(UInt32, n))
    dr.eval(out)
    return out


def gather_index(source: UInt32, index: UInt32, active=True, pairs: bool = False) -> UInt32:
    """``source[index]`` where ``active`` (0 elsewhere); ``pairs``: read as the packet of the
    two entries holding it (``source`` must then be ``padded``)."""
    if not pairs:
        return dr.gather(UInt32, source, index, active)
    pair = dr.gather(Array2u, source, index >> 1, active)
    return dr.select((index & 1) == 1, pair[1], pair[0])
