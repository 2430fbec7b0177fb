"""A CGT lane's frame: its rays, the frustum it traces (its packet's, or its own rays'
when the packet is incoherent) and the per-lane set-up of axes, slopes, cull normals,
strides and the slices to walk."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import drjit as dr
from drjit.llvm import Array3f, Array4b, Array4f, Array4u, Bool, Float, Int32, UInt32

from ..grid.layout import GridParams
from ..int_division import Divisor
from .frustum import (
    PacketFrustum,
    axis_component,
    cross_axes,
    eye_margin,
    grid_upper,
    major_axis,
    ray_box_interval,
)
from .hits import NO_HIT

# A lane's rays made where they are traced: (the first ray of each lane, rays a lane) ->
# (each of the lane's rays' direction, each one's t_max), the values ``d`` and ``t_max`` hold.
RaysAt = Callable[[UInt32, int], tuple[tuple, tuple]]


@dataclass
class LaneRays:
    """The rays one lane traces: a shared origin, and per ray its direction, whether it is
    real, how far it may go (``t_max``) and which record it must not report (``ignore``)."""

    o: Array3f
    d: tuple
    active: tuple
    t_max: tuple
    ignore: tuple
    enlarge: Float  # the frustum's shift for this lane (r_max + float32 slack)
    origins: tuple | None = None  # parallel rays: each ray's own origin (``o``: the first's)


@dataclass
class ParallelOrigins:
    """Parallel rays from their own origins, relative to the lane's first: the frustum's
    lines a = ia + s tk cross the first origin's K plane at [ia0, ia1] x [ib0, ib1], and
    each ray starts ``dk`` further along K (a hit's travel coordinate is dk + t d_K)."""

    ia0: Float
    ia1: Float
    ib0: Float
    ib1: Float
    dk: tuple


def no_packet_frustum() -> PacketFrustum:
    """Placeholder frustum marked incoherent, so that every lane uses its own rays'."""
    zero = Float(0.0)
    return PacketFrustum(UInt32(0), zero, Bool(False), zero, zero, zero, zero, zero, zero)


def lane_frustum(rays: LaneRays, g: GridParams) -> tuple[PacketFrustum, ParallelOrigins | None]:
    """Frustum of one lane's own rays (the fallback of an incoherent packet), and where
    parallel rays start relative to the lane's first origin (None: one shared origin)."""
    o, enlarge = rays.o, rays.enlarge
    mean = rays.d[0]
    for dq in rays.d[1:]:
        mean = mean + dq
    k = major_axis(mean)
    sgn = dr.select(axis_component(mean, k) >= 0, Float(1.0), Float(-1.0))
    ka, kb = cross_axes(k)
    coherent = Bool(True)
    big = Float(dr.inf)
    sa0, sa1, sb0, sb1 = Float(big), Float(-big), Float(big), Float(-big)
    tk0, tk1 = Float(big), Float(-big)
    ia0, ia1, ib0, ib1, dks = Float(big), Float(-big), Float(big), Float(-big), []
    for q, (dq, aq) in enumerate(zip(rays.d, rays.active, strict=True)):
        d_k = axis_component(dq, k) * sgn
        coherent &= (d_k > 0) | ~aq
        inv = dr.rcp(dr.maximum(d_k, 1e-30))
        s_a, s_b = axis_component(dq, ka) * inv, axis_component(dq, kb) * inv
        sa0, sa1 = _widen(sa0, sa1, s_a, aq)
        sb0, sb1 = _widen(sb0, sb1, s_b, aq)
        oq, dk = o, None
        if rays.origins is not None:  # the ray's own origin, relative to the lane's first
            oq = rays.origins[q]
            delta = oq - o
            dk = axis_component(delta, k) * sgn
            ia = axis_component(delta, ka) - s_a * dk
            ib = axis_component(delta, kb) - s_b * dk
            ia0, ia1 = _widen(ia0, ia1, ia, aq)
            ib0, ib1 = _widen(ib0, ib1, ib, aq)
            dks.append(dk)
        t_in, t_out = ray_box_interval(oq, dq, g.lo - enlarge, grid_upper(g) + enlarge)
        t_in = dr.maximum(t_in, 0.0)
        meets = aq & (t_in <= t_out)
        tk_in, tk_out = t_in * d_k, t_out * d_k  # travel coordinates: from the first origin
        if dk is not None:
            tk_in, tk_out = dk + tk_in, dk + tk_out
        tk0 = dr.select(meets, dr.minimum(tk0, tk_in - enlarge), tk0)
        tk1 = dr.select(meets, dr.maximum(tk1, tk_out + enlarge), tk1)
    frustum = PacketFrustum(k, sgn, coherent, sa0, sa1, sb0, sb1, tk0, tk1)
    if rays.origins is None:
        return frustum, None
    return frustum, ParallelOrigins(ia0=ia0, ia1=ia1, ib0=ib0, ib1=ib1, dk=tuple(dks))


def _widen(lo: Float, hi: Float, value: Float, mask: Bool) -> tuple[Float, Float]:
    """[lo, hi] grown to hold ``value`` where ``mask`` (an inactive ray widens nothing)."""
    return dr.select(mask, dr.minimum(lo, value), lo), dr.select(mask, dr.maximum(hi, value), hi)


def choose_frustum(mask: Bool, a: PacketFrustum, b: PacketFrustum) -> PacketFrustum:
    """Frustum ``a`` where ``mask``, else ``b`` (field by field)."""
    return PacketFrustum(
        *(dr.select(mask, getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    )


@dataclass
class LaneFrame:
    """A lane's frustum frame: packet axes, origin, slopes, cull normals, grid strides."""

    k: UInt32
    ka: UInt32
    kb: UInt32
    sgn: Float
    o_k: Float
    o_a0: Float  # where the frustum's lower and upper A bounds cross the origin's K plane
    o_a1: Float
    o_b0: Float
    o_b1: Float
    dk: tuple | None  # parallel rays: each ray's start along K (None: a shared origin)
    lo_k: Float
    lo_a: Float
    lo_b: Float
    n_a: Float
    n_b: Float
    sa0: Float
    sa1: Float
    sb0: Float
    sb1: Float
    na0: Float
    na1: Float
    nb0: Float
    nb1: Float
    stride_k: Int32
    stride_a: Int32
    stride_b: Int32
    mstride_k: Int32
    mstride_a: Int32
    mstride_b: Int32
    contiguous: Bool
    j_first: Int32
    j_last: Int32
    step: Int32
    m: Int32
    inv_m: Float
    enlarge: Float
    h: Float
    inv_h: Float
    k_behind: Float  # a sphere whose travel coordinates all lie below is behind every start
    ignored: UInt32 | None = None  # the record every real ray of the lane ignores (or none)


def lane_setup(rays: LaneRays, packet: PacketFrustum, g: GridParams):
    """Per-lane packet set-up: an incoherent packet falls back to the lane's own rays.

    Returns the lane frame, the travel speed of each ray, the slice count and whether
    the lane can trace its rays (not if its own rays disagree in sign on its axis).
    """
    own, origins = lane_frustum(rays, g)
    active = any_of(rays.active)
    coherent = packet.coherent & active
    handled = coherent | own.coherent
    active &= handled
    f = choose_frustum(coherent, packet, own)
    k, sgn = f.axis, f.sign
    sa0, sa1, sb0, sb1 = f.s_u_min, f.s_u_max, f.s_v_min, f.s_v_max
    ka, kb = cross_axes(k)
    # Travel speed along K of every ray (> 0); inactive rays never hold the lane back.
    d_k = travel_speeds(rays.d, rays.active, k, sgn)
    o = rays.o
    o_k, lo_k = axis_component(o, k), axis_component(g.lo, k)
    o_a, o_b = axis_component(o, ka), axis_component(o, kb)
    # Where the frustum's four bounding lines leave the first origin's K plane: the
    # origin itself, unless parallel rays start from origins of their own.
    o_a0, o_a1, o_b0, o_b1 = o_a, o_a, o_b, o_b
    if origins is not None:
        o_a0, o_a1, o_b0, o_b1 = (
            o_a + origins.ia0,
            o_a + origins.ia1,
            o_b + origins.ib0,
            o_b + origins.ib1,
        )
    dims = Array3f(g.dims)
    n_k = axis_component(dims, k)
    strides = Array3f(1.0, dims.x, dims.x * dims.y)
    mdims = Array3f(g.macro_dims)
    mstrides = Array3f(1.0, mdims.x, mdims.x * mdims.y)
    stride_a = Int32(axis_component(strides, ka))
    # Slices j_first .. j_last along K in the direction of travel.
    j_first = Int32(dr.clip(dr.floor((o_k + sgn * f.tk_start - lo_k) * g.inv_h), 0.0, n_k - 1))
    j_last = Int32(dr.clip(dr.floor((o_k + sgn * f.tk_end - lo_k) * g.inv_h), 0.0, n_k - 1))
    step = Int32(sgn)
    k_behind = _start_plane(rays, origins, g)
    n_slices = dr.select(active & (f.tk_start <= f.tk_end), (j_last - j_first) * step + 1, 0)
    lane = LaneFrame(
        k=k, ka=ka, kb=kb, sgn=sgn,
        o_k=o_k, o_a0=o_a0, o_a1=o_a1, o_b0=o_b0, o_b1=o_b1,
        dk=None if origins is None else origins.dk,
        lo_k=lo_k, lo_a=axis_component(g.lo, ka), lo_b=axis_component(g.lo, kb),
        n_a=axis_component(dims, ka), n_b=axis_component(dims, kb),
        sa0=sa0, sa1=sa1, sb0=sb0, sb1=sb1,
        # Cull planes a - s * tk = 0 with unit normals: keep a sphere within r of the inside.
        na0=dr.rsqrt(dr.fma(sa0, sa0, 1.0)), na1=dr.rsqrt(dr.fma(sa1, sa1, 1.0)),
        nb0=dr.rsqrt(dr.fma(sb0, sb0, 1.0)), nb1=dr.rsqrt(dr.fma(sb1, sb1, 1.0)),
        stride_k=Int32(axis_component(strides, k)), stride_a=stride_a,
        stride_b=Int32(axis_component(strides, kb)),
        mstride_k=Int32(axis_component(mstrides, k)),
        mstride_a=Int32(axis_component(mstrides, ka)),
        mstride_b=Int32(axis_component(mstrides, kb)),
        contiguous=stride_a == 1,  # cells along A are consecutive: a run is one range
        j_first=j_first, j_last=j_last, step=step,
        m=Int32(g.macrocell), inv_m=dr.rcp(Float(g.macrocell)),
        enlarge=rays.enlarge, h=g.h, inv_h=g.inv_h, k_behind=k_behind,
        ignored=_ignored_by_all(rays),
    )  # fmt: skip
    return lane, d_k, n_slices, handled


def _ignored_by_all(rays: LaneRays) -> UInt32 | None:
    """The record that every real ray of the lane ignores (NO_HIT where they differ), or
    None for rays that ignore nothing: a sphere all of them ignore can be culled untested
    (secondary rays leave one hit, so each lane's rays ignore the same sphere)."""
    if rays.ignore[0] is None:
        return None
    first = rays.ignore[0]
    same = Bool(True)
    for iq, aq in zip(rays.ignore[1:], rays.active[1:], strict=True):
        same &= (iq == first) | ~aq
    return dr.select(same & rays.active[0], first, UInt32(NO_HIT))


def _start_plane(rays: LaneRays, origins: ParallelOrigins | None, g: GridParams) -> Float:
    """The travel coordinate where the lane's first ray starts (parallel rays: the earliest
    start), less float32 slack: no ray meets a sphere whose centre plus radius lies below it.

    Every ray of a lane travels forwards along K (``d_K > 0``) from t = 0, so it meets
    only points at or beyond its start's travel coordinate. Secondary rays start on a
    sphere among its neighbours, half of which lie behind. The slack is 8 ulps of the
    eye's, the grid's and r_max's magnitudes (the rounding of ``c_K - o_K`` and ``+ r``).
    """
    scale = dr.maximum(dr.max(dr.abs(g.lo)), dr.max(dr.abs(grid_upper(g))))
    slack = eye_margin(rays.o) + 1e-6 * (scale + rays.enlarge)
    start = Float(0.0)
    if origins is not None:
        start = Float(dr.inf)
        for dk, aq in zip(origins.dk, rays.active, strict=True):
            start = dr.select(aq, dr.minimum(start, dk), start)
    return start - slack


def any_of(masks: tuple) -> Bool:
    out = Bool(False)
    for m in masks:
        out |= m
    return out


def travel_speeds(ds: tuple, actives: tuple, k: UInt32, sgn: Float) -> tuple:
    """|d_K| of each ray along the direction of travel; +inf for inactive rays."""
    return tuple(
        dr.select(aq, axis_component(dq, k) * sgn, dr.inf)
        for dq, aq in zip(ds, actives, strict=True)
    )


# Packet types: 4 consecutive rays of a lane read (or written) as one 4-wide record.
_PACKETS = {Float: Array4f, UInt32: Array4u, Bool: Array4b}


def rays_of_lane(values, lane: UInt32, rays_per_lane: int) -> tuple:
    """Each of a lane's ray's entry of a per-ray array (Float, UInt32, Bool or Array3f):
    one lane a ray reads its own; 4 or 8 rays a lane read their consecutive entries as
    one or two packets (vector loads, not a gather a ray); other counts gather ray by ray."""
    if rays_per_lane == 1:
        return (values,)
    if isinstance(values, Array3f):
        parts = [rays_of_lane(values[c], lane, rays_per_lane) for c in range(3)]
        return tuple(Array3f(x, y, z) for x, y, z in zip(*parts, strict=True))
    if rays_per_lane % 4 == 0:
        k = rays_per_lane // 4
        packets = [dr.gather(_PACKETS[type(values)], values, lane * k + j) for j in range(k)]
        return tuple(packet[q] for packet in packets for q in range(4))
    first = lane * dr.opaque(UInt32, rays_per_lane)
    return tuple(dr.gather(type(values), values, first + q) for q in range(rays_per_lane))


def one_a_lane(values, n_rays: int, rays_per_lane: int) -> bool:
    """Whether ``values`` (origins, or records to ignore) hold one entry a lane of
    ``rays_per_lane`` rays, shared by its rays, rather than one a ray."""
    return (values is not None and rays_per_lane > 1
            and dr.width(values) * rays_per_lane == n_rays)  # fmt: skip


def gather_lane_rays(
    o: Array3f,
    d: Array3f,
    active: Bool,
    t_max: Float | None,
    ignore: UInt32 | None,
    enlarge: Float,
    rays_per_lane: int,
    parallel: bool,
    rays_at: RaysAt | None = None,
) -> LaneRays:
    """Each lane's ``rays_per_lane`` consecutive rays (parallel rays keep their origins).
    ``o``, ``enlarge`` and ``ignore`` may hold one entry a lane (its rays share them).
    ``rays_at`` (``RaysAt``; lanes sharing an origin): the lane's rays made where the lane is
    traced, instead of read from ``d`` and ``t_max``."""
    n_lanes = dr.width(d) // rays_per_lane
    lane = dr.arange(UInt32, n_lanes)
    first_ray = lane * dr.opaque(UInt32, rays_per_lane)
    if ignore is None or one_a_lane(ignore, dr.width(d), rays_per_lane):
        ignored = (ignore,) * rays_per_lane  # none, or one record a lane
    else:
        ignored = rays_of_lane(ignore, lane, rays_per_lane)
    if not parallel and one_a_lane(o, dr.width(d), rays_per_lane):
        if rays_at is not None:  # made here, from the lane's first ray
            d_of, t_max_of = rays_at(first_ray, rays_per_lane)
        else:
            d_of, t_max_of = (
                rays_of_lane(d, lane, rays_per_lane),
                _limits(t_max, lane, rays_per_lane),
            )
        return LaneRays(o=o, d=d_of, active=rays_of_lane(active, lane, rays_per_lane),
                        t_max=t_max_of, ignore=ignored, enlarge=enlarge)  # fmt: skip
    t_max_of = _limits(t_max, lane, rays_per_lane)
    origins = None
    if parallel:
        origins = rays_of_lane(o, lane, rays_per_lane)
        lane_enlarge = rays_of_lane(enlarge, lane, rays_per_lane)
        shift = lane_enlarge[0]
        for e in lane_enlarge[1:]:
            shift = dr.maximum(shift, e)
    else:
        shift = enlarge if rays_per_lane == 1 else dr.gather(Float, enlarge, first_ray)
    return LaneRays(
        # the rays of a lane share an origin (parallel rays: the first one's)
        o=origins[0] if origins else (o if rays_per_lane == 1 else
                                      dr.gather(Array3f, o, first_ray)),
        d=rays_of_lane(d, lane, rays_per_lane),
        active=rays_of_lane(active, lane, rays_per_lane),
        t_max=t_max_of,
        ignore=ignored,
        enlarge=shift,
        origins=origins,
    )  # fmt: skip


def _limits(t_max: Float | None, lane: UInt32, rays_per_lane: int) -> tuple:
    """Each of a lane's rays' t_max (unbounded where none is given)."""
    if t_max is None:
        return (Float(dr.inf),) * rays_per_lane
    return rays_of_lane(t_max, lane, rays_per_lane)


def rays_of_lanes(
    t: tuple, record: tuple, handled: Bool, active: Bool, n_rays: int
) -> tuple[Float, UInt32, Bool]:
    """Lane results back in ray order: each ray's t and record, and whether it must be
    traced again (its lane's own rays disagreed in sign on the major axis)."""
    if len(t) == 1:  # a lane of one ray always agrees with itself
        return t[0], record[0], Bool(False)
    again = to_ray_order((~handled,) * len(t), n_rays)
    return to_ray_order(t, n_rays), to_ray_order(record, n_rays), again & active


def to_ray_order(values: tuple, n_rays: int):
    """A lane's value for each of its rays (one array each, one entry a lane) as one array
    in ray order: 4 or 8 rays a lane as one or two packet stores a lane, other counts by a
    gather a ray (one, where all the lane's rays share the value)."""
    rays_per_lane, kind = len(values), type(values[0])
    if rays_per_lane == 1:
        return values[0]
    if rays_per_lane % 4 == 0:
        k = rays_per_lane // 4
        lane = dr.arange(UInt32, n_rays // rays_per_lane)
        out = dr.empty(kind, n_rays)
        for j in range(k):
            dr.scatter(out, _PACKETS[kind](*values[4 * j : 4 * j + 4]), lane * k + j)
        return out
    ray = dr.arange(UInt32, n_rays)
    lane_of_ray, q_of_ray = Divisor(rays_per_lane).divmod(ray)
    out = dr.gather(kind, values[0], lane_of_ray)
    if all(v is values[0] for v in values):
        return out
    for q in range(1, rays_per_lane):
        out = dr.select(q_of_ray == q, dr.gather(kind, values[q], lane_of_ray), out)
    return out
