"""Short any-hit rays from shared origins, in two phases: each origin's nearby spheres, then
its rays against that list (the issue's "two phases" hypothesis, for AO rays).

An AO ray is short (its reach D is a few radii) and a hit point sends n x n of them over its
hemisphere. Traced by CGT, each ray (one a lane: a lane of several has a frustum as wide as
the hemisphere) fetches and culls the spheres around its start on its own, n^2 times over
for one hit point. Here:

1. **lists** (:func:`near_lists`), one lane an origin: the spheres any of its rays could
   meet: centre within ``reach + r`` of the origin, not wholly behind its tangent plane
   (the rays leave into the normal's hemisphere), not the sphere it leaves, and (range
   culling) attributes in their ranges. The cells of the box ``origin +- (reach + r_max)``
   are walked row by row (a row of cells is one contiguous range of records);
2. **rays** (:func:`trace_near`), a lane per ``lane_rays`` rays of one origin: each listed
   sphere is fetched once for the lane's rays and intersected with each (the same float32
   test as every traversal), until every ray of the lane has a hit. (Reading the lists and
   the cell starts in pairs, as the traversals do on AMD's AVX2 cores, took 1.05x the AO
   pass on JP8, 1.022-1.061, and 1.04x on Cylinder: not kept.)

The lists are conservative (float32 slack on the reach and the plane), so a ray is open
exactly where CGT's any-hit finds nothing: the same booleans, bit for bit
(``tests/test_ambient_occlusion.py``). Only the sphere-center grid is supported (the
standard grid lists a sphere in every cell it touches; its AO rays go through CGT).

A list's entries lie at ``base[h] .. base[h] + count[h]``, followed by a spare slot. With a
capacity C, origin h's list starts at h (C + 1) (one pass); a pass that finds a longer list
keeps its counts and runs again into lists laid end to end (exact prefix sums), and the
next frame on the same grid and reach starts with the longest list seen as its capacity,
up to LIST_BUDGET_BYTES.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
import numpy as np
from drjit.llvm import Array3f, Bool, Float, UInt32

from ..grid.layout import GridParams, cell_coords
from ..grid.particle_data import fetch_sphere
from .intersect import intersect_sphere
from .kernel_grid import KernelGrid
from .lane_frame import rays_of_lane, to_ray_order
from .macrocell_skip import MacrocellSkip, in_range

FIRST_CAPACITY = 32  # list entries an origin, before a pass has seen the longest list
LIST_BUDGET_BYTES = 256 << 20  # fixed-capacity lists above this are laid end to end instead
# Slack of the reach and of the tangent plane, relative to reach + r_max: far above the
# float32 rounding of a ray's points (about 1e-7 of the reach), so no hit is ever unlisted.
RELATIVE_SLACK = 1e-4


@dataclass
class NearLists:
    """Per origin, its candidate spheres: records ``entries[base[h] : base[h] + count[h]]``."""

    base: UInt32
    count: UInt32
    entries: UInt32


@dataclass(frozen=True)
class Origins:
    """Where a group of rays starts: per origin its point, its unit normal (the rays leave
    into its hemisphere) and the record of the sphere it lies on (never listed)."""

    point: Array3f
    normal: Array3f
    leaves: UInt32


def near_lists(
    view: KernelGrid, origins: Origins, reach: float, skip: MacrocellSkip, cache: dict | None
) -> NearLists | None:
    """Each origin's candidate spheres within ``reach`` (see the module docstring), or None
    where even lists laid end to end would exceed LIST_BUDGET_BYTES (a reach that takes in
    much of the data: the caller traces its rays another way).

    ``cache`` (a dict kept with the grid, or None) remembers the longest list per reach, the
    next call's capacity.
    """
    if view.standard:
        raise ValueError("near_lists: the standard grid lists spheres once per cell; use CGT")
    n = dr.width(origins.leaves)
    capacity = (cache or {}).get(reach, FIRST_CAPACITY)
    reach_f = dr.opaque(Float, reach)
    count = None
    if 4 * n * (capacity + 1) <= LIST_BUDGET_BYTES:
        base = dr.arange(UInt32, n) * dr.opaque(UInt32, capacity + 1)
        entries = dr.empty(UInt32, max(n * (capacity + 1), 1))
        count = _list_pass(view, origins, reach_f, skip, base, dr.opaque(UInt32, capacity),
                           entries)  # fmt: skip
        dr.eval(base, count, entries)
        longest = int(dr.max(count)[0]) if n else 0
        if cache is not None:
            cache[reach] = max(longest, FIRST_CAPACITY)
        if longest <= capacity:
            return NearLists(base=base, count=count, entries=entries)
    if count is None:  # counted alone (capacity 0: each origin writes only its spare slot)
        count = _list_pass(view, origins, reach_f, skip, dr.arange(UInt32, n),
                           dr.opaque(UInt32, 0), dr.empty(UInt32, max(n, 1)))  # fmt: skip
        dr.eval(count)
    # Entries and a spare slot each; summed in int64 (UInt32 sums could wrap).
    total = int(np.sum(count.numpy(), dtype=np.int64)) + n
    if 4 * total > LIST_BUDGET_BYTES:
        return None
    base = dr.prefix_sum(count + 1)
    dr.eval(base)
    entries = dr.empty(UInt32, max(total, 1))
    recount = _list_pass(view, origins, reach_f, skip, base, dr.opaque(UInt32, 0xFFFFFFFF),
                         entries)  # fmt: skip
    dr.eval(recount, entries)
    return NearLists(base=base, count=count, entries=entries)


def _list_pass(
    view: KernelGrid,
    origins: Origins,
    reach: Float,
    skip: MacrocellSkip,
    base: UInt32,
    capacity: UInt32,
    entries: UInt32,
) -> UInt32:
    """One pass of phase 1: per origin, the count of its candidates, the first ``capacity``
    of them stored at ``base`` onwards, which must leave room for ``capacity + 1`` (one
    kernel for every layout: all inputs opaque)."""
    g, records, cell_start = view.params, view.records, view.cell_start
    p, normal, leaves = origins.point, origins.normal, origins.leaves
    r_max = view.ray_reach  # r_max plus the grid's float32 slack
    slack = RELATIVE_SLACK * (reach + r_max)
    box = reach + r_max + slack
    lo, hi = cell_coords(p - box, g), cell_coords(p + box, g)
    behind = r_max + slack  # a centre farther behind the tangent plane is never listed
    n = dr.width(leaves)

    def visit(rec: UInt32, run_end: UInt32, count: UInt32):
        sphere = fetch_sphere(records, rec)
        offset = Array3f(sphere.x, sphere.y, sphere.z) - p
        near = reach + sphere.w + slack
        keep = (
            (rec != leaves)
            & (dr.squared_norm(offset) <= near * near)
            & (dr.dot(offset, normal) >= -(sphere.w + slack))
        )
        keep &= in_range(records, rec, skip, keep)
        # Every sphere is stored at the next free slot and only a kept one takes it (the
        # last store lands in the list's spare slot): unmasked by the test, whose outcome
        # is random, so the store does not branch on it.
        dr.scatter(entries, rec, base + dr.minimum(count, capacity))
        return rec + 1, run_end, count + UInt32(keep)

    def row(y: UInt32, z: UInt32, count: UInt32):
        # The row's run of cells (clipped to the ball, none where wholly behind the tangent
        # plane), then its spheres.
        x0, cells = _row_run(p, normal, box, behind, y, z, lo.x, hi.x, g)
        first_cell = x0 + g.dims.x * (y + g.dims.y * z)
        rec = dr.gather(UInt32, cell_start, first_cell)
        run_end = dr.gather(UInt32, cell_start, first_cell + cells)
        _, _, count = dr.while_loop(
            state=(rec, run_end, count),
            cond=lambda rec, run_end, count: rec < run_end,
            body=visit,
            labels=("rec", "run_end", "count"),
        )
        wrap = y >= hi.y
        return dr.select(wrap, lo.y, y + 1), dr.select(wrap, z + 1, z), count

    _, _, count = dr.while_loop(
        state=(UInt32(lo.y), UInt32(lo.z), dr.zeros(UInt32, n)),
        cond=lambda y, z, count: z <= hi.z,
        body=row,
        labels=("y", "z", "count"),
    )
    return count


def _row_run(
    p: Array3f, normal: Array3f, box: Float, behind: Float, y: UInt32, z: UInt32,
    lo_x: UInt32, hi_x: UInt32, g: GridParams,
) -> tuple[UInt32, UInt32]:  # fmt: skip
    """The cells of row (y, z), from x0 on, that may hold a centre within ``box`` of ``p``
    and no farther than ``behind`` behind its tangent plane: the row clipped to the ball
    (none where the row misses it) and dropped where its cells lie wholly behind. (Clipping
    each row to the plane's half-space as well visited 20 % fewer spheres on JP8, 74.9
    against 93.5 a hit, for 0.993x the AO pass, 0.935-1.049: not kept.)"""
    y0, z0 = dr.fma(Float(y), g.h, g.lo.y), dr.fma(Float(z), g.h, g.lo.z)
    dy = dr.maximum(dr.maximum(y0 - p.y, p.y - (y0 + g.h)), 0.0)
    dz = dr.maximum(dr.maximum(z0 - p.z, p.z - (z0 + g.h)), 0.0)
    left = box * box - dy * dy - dz * dz
    half = dr.sqrt(dr.maximum(left, 0.0))
    upper = Float(g.dims.x - 1)
    xa = UInt32(dr.clip(dr.floor((p.x - half - g.lo.x) * g.inv_h), 0.0, upper))
    xb = UInt32(dr.clip(dr.floor((p.x + half - g.lo.x) * g.inv_h), 0.0, upper))
    xa, xb = dr.maximum(xa, lo_x), dr.minimum(xb, hi_x)
    # The run's box seen along the normal: its highest point above the tangent plane.
    x0 = dr.fma(Float(xa), g.h, g.lo.x)
    x1 = dr.fma(Float(xb + 1), g.h, g.lo.x)
    top = (dr.maximum(normal.x * (x0 - p.x), normal.x * (x1 - p.x))
           + dr.maximum(normal.y * (y0 - p.y), normal.y * (y0 + g.h - p.y))
           + dr.maximum(normal.z * (z0 - p.z), normal.z * (z0 + g.h - p.z)))  # fmt: skip
    keep = (left >= 0) & (top >= -behind) & (xa <= xb)
    return xa, dr.select(keep, xb - xa + 1, 0)


def trace_near(
    view: KernelGrid,
    lists: NearLists,
    origin_of_lane: UInt32,
    point: Array3f,
    direction: Array3f,
    reach: Float,
    active: Bool,
    lane_rays: int,
) -> Bool:
    """Per ray: True where none of its origin's listed spheres is hit within ``reach``
    (False on inactive rays). Rays are lane-major, ``lane_rays`` consecutive rays a lane,
    all from origin ``origin_of_lane`` (whose point is ``point``, one entry per origin);
    ``direction`` must be unit length; ``reach`` is one value for all rays."""
    n_rays = dr.width(active)
    lane = dr.arange(UInt32, n_rays // lane_rays)
    o = dr.gather(Array3f, point, origin_of_lane)
    first = dr.gather(UInt32, lists.base, origin_of_lane)
    end = first + dr.gather(UInt32, lists.count, origin_of_lane)
    d = rays_of_lane(direction, lane, lane_rays)
    records = view.records

    def body(j: UInt32, *open_: Bool) -> tuple:
        sphere = fetch_sphere(records, dr.gather(UInt32, lists.entries, j))
        center = Array3f(sphere.x, sphere.y, sphere.z)
        still = []
        for d_k, open_k in zip(d, open_, strict=True):
            hit, t = intersect_sphere(o, d_k, center, sphere.w)
            still.append(open_k & ~(hit & (t < reach)))
        return (j + 1, *still)

    def more(j: UInt32, *open_: Bool) -> Bool:
        any_open = open_[0]
        for open_k in open_[1:]:
            any_open = any_open | open_k  # not |=: that would change open_[0] in place
        return any_open & (j < end)

    _, *open_ = dr.while_loop(
        state=(first, *rays_of_lane(active, lane, lane_rays)),
        cond=more,
        body=body,
        labels=("j", *(f"open{k}" for k in range(lane_rays))),
    )
    if lane_rays > 1:
        dr.eval(*open_)  # the loop once, its outputs together (not a loop per store)
    return to_ray_order(tuple(open_), n_rays)
