"""Traversals replayed, not traced again: CGT and the single-ray DDA under ``dr.freeze``.

Before Dr.Jit compiles (or finds in its cache) a kernel, Python runs the traversal's
code once to record it: every loop body, every step function, thousands of operations.
For a CGT frame that tracing took about as long as the kernels of a 256² frame and
20-50 % of a 1024² one (profile_cgt.py, "fixed costs"), and it is paid again by every
frame. A frozen function records the kernels of its first call and replays them for
every later call whose inputs have the same structure, without running Python.

The inputs are the rays and the grid's kernel view (``kernel_grid.py``: arrays only),
so a new camera or a new grid of any layout replays the recording. The options that
shape the kernel (packet mapping, culling, ranges, any-hit, mailbox, ...) are plain
Python values among the arguments, so a change of one of them records anew (the last
``RECORDINGS`` recordings are kept). The number of rays is part of the key too, since
sizes derived from it are baked into a recording. Statistics read counters back to
the host, so a traversal with ``stats=True`` is traced as before.
"""

from __future__ import annotations

import drjit as dr
from drjit.llvm import Array3f, Bool, Float, UInt32

from ..grid.sphere_center import SphereCenterGrid
from ..grid.standard import StandardGrid
from .cgt import CgtOptions, complete_hits, first_pass, trace_cgt
from .hits import Hits
from .intersect import MAILBOX_SLOTS
from .kernel_grid import KernelGrid, kernel_grid
from .single_ray import trace_single_ray

RECORDINGS = 32  # recordings kept per traversal (least recently used dropped first)


def _ray_count(view, o, d, *args) -> int:
    """The part of a frozen traversal's key that its PyTree inputs do not carry."""
    return dr.width(d)


def _single_ray_arrays(view, o, d, active, mailbox: int) -> tuple:
    hits = trace_single_ray(view, o, d, active, mailbox=mailbox)
    return hits.t, hits.ids, hits.normal, hits.record


_frozen_first_pass = dr.freeze(first_pass, state_fn=_ray_count, limit=RECORDINGS,
                               warn_after=RECORDINGS)  # fmt: skip
_frozen_single_ray = dr.freeze(_single_ray_arrays, state_fn=_ray_count, limit=RECORDINGS,
                               warn_after=RECORDINGS)  # fmt: skip


def trace_cgt_frozen(
    grid: SphereCenterGrid | StandardGrid | KernelGrid,
    o: Array3f,
    d: Array3f,
    active: Bool,
    *,
    t_max: Float | None = None,
    ignore: UInt32 | None = None,
    ranges: dict[int, tuple[float, float]] | None = None,
    **options,
) -> Hits:
    """``trace_cgt`` with the same arguments; its first pass replayed after the first call
    (the rare rays to retry, ids and normals are traced as before: a few small kernels)."""
    cgt = CgtOptions.of(ranges=ranges, **options)
    if cgt.stats:
        return trace_cgt(grid, o, d, active, t_max=t_max, ignore=ignore, ranges=ranges, **options)
    view = kernel_grid(grid)
    first = _frozen_first_pass(view, o, d, active, t_max, ignore, cgt)
    return complete_hits(view, o, d, active, t_max, ignore, cgt, first)


def trace_single_ray_frozen(
    grid: SphereCenterGrid | StandardGrid | KernelGrid,
    o: Array3f,
    d: Array3f,
    active: Bool,
    stats: bool = False,
    **options,
) -> Hits:
    """``trace_single_ray`` with the same arguments, replayed after the first call."""
    if stats:
        return trace_single_ray(grid, o, d, active, stats=True, **options)
    t, ids, normal, record = _frozen_single_ray(
        kernel_grid(grid), o, d, active, options.get("mailbox", MAILBOX_SLOTS)
    )
    return Hits(t=t, ids=ids, normal=normal, record=record)
