"""Packet set-up: major axis, frustum slopes and the slab of slices each packet must visit.

A packet is ``packet_lanes`` consecutive lanes (a P x P tile, tile-major ray
order) whose rays share an origin. Its frustum is described in the packet's
own axes: K, the major axis of its mean direction, travelled in the
direction ``sign`` (so the travel coordinate ``tk = (k - o_K) * sign`` grows
along every ray), and A, B the other two axes (``cross_axes``; "U" and "V"
in the paper). In the A-K plane the packet is bounded by the lines
``a = o_A + s * tk`` for the smallest and largest slope ``s = d_A / |d_K|``
of its rays (likewise B). A linear-fractional
slope over a pixel rectangle is extreme at its corners, so the min/max over
the rays is the exact frustum.

A packet whose rays do not all travel the same way along K is *incoherent*:
each lane then uses a frustum of its own ray only (a 1x1 packet).

Enlarging the frustum by ``r`` (the paper's shift) moves each bounding line
by ``S = r * sqrt(1 + s^2)`` along A (or B), which contains every point within
``r`` of the original frustum.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
from drjit.llvm import Array3f, Bool, Float, UInt32

from ..grid.layout import GridLayout, GridParams


def axis_component(v: Array3f, axis: UInt32) -> Float:
    """Component ``axis`` (0, 1, 2; per lane) of a vector."""
    return dr.select(axis == 0, v.x, dr.select(axis == 1, v.y, v.z))


def cross_axes(k: UInt32) -> tuple[UInt32, UInt32]:
    """The two axes other than K, as (A, B) with A the lower one.

    When K is not x, A is x: cells along A are then consecutive in the grid's
    row-major order, so a run of them is one contiguous range of particles.
    """
    return dr.select(k == 0, UInt32(1), UInt32(0)), dr.select(k == 2, UInt32(1), UInt32(2))


def major_axis(v: Array3f) -> UInt32:
    """Axis of the largest |component| (ties go to the lower axis)."""
    a = dr.abs(v)
    return dr.select(
        (a.x >= a.y) & (a.x >= a.z), UInt32(0), dr.select(a.y >= a.z, UInt32(1), UInt32(2))
    )


def ray_box_interval(o: Array3f, d: Array3f, lo: Array3f, hi: Array3f) -> tuple[Float, Float]:
    """Slab-test interval [t_in, t_out] of a ray with a box (empty when t_in > t_out).

    A zero direction component (of either sign) never crosses its slab: the ray is
    inside it for all t if its origin lies within [lo, hi] on that axis (boundary
    included), and outside for all t otherwise.
    """
    inv = dr.rcp(d)
    t0 = (lo - o) * inv
    t1 = (hi - o) * inv
    parallel = d == 0
    within = (o >= lo) & (o <= hi)
    near = dr.select(parallel, dr.select(within, -dr.inf, dr.inf), dr.minimum(t0, t1))
    far = dr.select(parallel, dr.select(within, dr.inf, -dr.inf), dr.maximum(t0, t1))
    return dr.max(near), dr.min(far)


def rounding_margin(layout: GridLayout, r_max: float) -> float:
    """Slack added to r_max so float32 rounding (cell filing, walls) never loses a sphere.

    About 8 float32 ulps of the largest coordinate, plus 1e-5 of a cell and of r_max.
    The traversals add as much of the eye's largest coordinate per ray (``eye_margin``).
    """
    scale = max(max(abs(v) for v in layout.lo), max(abs(v) for v in layout.hi))
    return 1e-6 * scale + 1e-5 * (layout.h + r_max)


def eye_margin(o: Array3f) -> Float:
    """Per-ray slack for the rounding of ``o - lo`` and of t far from the eye: 8 ulps of |o|."""
    return 1e-6 * dr.max(dr.abs(o))


def grid_upper(g: GridParams) -> Array3f:
    """The grid's maximum corner."""
    return g.lo + Array3f(g.dims) * g.h


@dataclass
class PacketFrustum:
    """Per-packet frustum (arrays of one entry per packet)."""

    axis: UInt32  # K
    sign: Float  # +1 or -1: direction of travel along K
    coherent: Bool  # all rays travel the same way along K
    s_u_min: Float
    s_u_max: Float
    s_v_min: Float
    s_v_max: Float
    tk_start: Float  # travel coordinate of the first and last centre to visit
    tk_end: Float


def setup_packets(
    o: Array3f, d: Array3f, active: Bool, packet_lanes: int, g: GridParams, enlarge: Float
) -> PacketFrustum:
    """Reduce each packet's rays to its frustum and K-range over the grid (+ ``enlarge``)."""
    # Major axis of the packet's mean direction, and whether every ray agrees in sign.
    mean_d = dr.block_reduce(dr.ReduceOp.Add, dr.select(active, d, 0.0), packet_lanes)
    axis = major_axis(mean_d)
    sign = dr.select(axis_component(mean_d, axis) >= 0, Float(1.0), Float(-1.0))
    lane_packet = dr.arange(UInt32, dr.width(d)) // packet_lanes
    lane_axis = dr.gather(UInt32, axis, lane_packet)
    lane_sign = dr.gather(Float, sign, lane_packet)
    d_k = axis_component(d, lane_axis) * lane_sign
    forward = (d_k > 0) | ~active
    coherent = dr.block_reduce(dr.ReduceOp.And, UInt32(forward), packet_lanes) != 0

    # Slopes of every ray in the packet's cross axes (A, B) relative to travel along K.
    inv_dk = dr.rcp(dr.maximum(d_k, 1e-30))
    axis_a, axis_b = cross_axes(lane_axis)
    s_u = axis_component(d, axis_a) * inv_dk
    s_v = axis_component(d, axis_b) * inv_dk
    big = Float(dr.inf)
    s_u_min = dr.block_reduce(dr.ReduceOp.Min, dr.select(active, s_u, big), packet_lanes)
    s_u_max = dr.block_reduce(dr.ReduceOp.Max, dr.select(active, s_u, -big), packet_lanes)
    s_v_min = dr.block_reduce(dr.ReduceOp.Min, dr.select(active, s_v, big), packet_lanes)
    s_v_max = dr.block_reduce(dr.ReduceOp.Max, dr.select(active, s_v, -big), packet_lanes)

    # Travel-coordinate range of centres that can touch a ray inside the enlarged grid.
    t_in, t_out = ray_box_interval(o, d, g.lo - enlarge, grid_upper(g) + enlarge)
    t_in = dr.maximum(t_in, 0.0)
    meets = active & (t_in <= t_out)
    tk_in = t_in * d_k - enlarge
    tk_out = t_out * d_k + enlarge
    tk_start = dr.block_reduce(dr.ReduceOp.Min, dr.select(meets, tk_in, big), packet_lanes)
    tk_end = dr.block_reduce(dr.ReduceOp.Max, dr.select(meets, tk_out, -big), packet_lanes)
    return PacketFrustum(axis, sign, coherent, s_u_min, s_u_max, s_v_min, s_v_max, tk_start, tk_end)
