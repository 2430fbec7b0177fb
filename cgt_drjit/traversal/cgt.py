"""Coherent grid traversal (Wald et al.'s CGT, as adapted to particles by Gribble et al.).

Mapping onto Dr.Jit ("tile lanes"): one lane per ray, lanes ordered tile by
tile, so the lanes of one SIMD vector belong to one packet. Every lane reads
its packet's frustum and walks the packet's slices and cells itself; control
flow and gathers are therefore uniform across a vector, and each lane keeps
its own nearest hit and stops as soon as no later slice can beat it.

Per packet, in the paper's order:

1. set-up: major axis K, frustum slopes, slab of slices (``frustum.py``);
   the sphere-center grid enlarges the frustum by r_max, since spheres are
   filed by centre only; the standard grid needs no enlargement;
2. slice loop along K, with early termination shifted by the enlargement;
3. cell loop over the slice's [u0,u1] x [v0,v1] range, skipping empty
   macrocells a macrocell row at a time;
4. cull mask: a sphere whose centre lies farther than its radius outside
   one of the four frustum planes is not tested;
5. ray/sphere intersection (``intersect.py``), nearest t wins.
"""

from __future__ import annotations

import drjit as dr
from drjit.llvm import Array3f, Array3u, Array4f, Bool, Float, Int32, UInt32

from ..grid.layout import GridParams, linear_cell, linear_macrocell, macro_coords
from ..grid.sphere_center import SphereCenterGrid
from ..grid.standard import StandardGrid
from .frustum import axis_component, major_axis, setup_packets
from .hits import NO_HIT, Hits, finish_hits
from .intersect import intersect_sphere

STAT_NAMES = ("slices", "cells", "macrocell_skips", "sphere_visits", "culled", "ray_sphere_tests")


def trace_cgt(
    grid: SphereCenterGrid | StandardGrid,
    o: Array3f,
    d: Array3f,
    active: Bool,
    packet_lanes: int,
    culling: bool = True,
    stats: bool = False,
) -> Hits:
    """Nearest hit of each ray; rays tile-major with ``packet_lanes`` lanes a packet.

    ``active`` marks real rays (padding lanes of border tiles are False).
    Statistics (``stats=True``) compile a separate kernel; off, they cost nothing.
    """
    if dr.width(d) % packet_lanes:
        raise ValueError(f"cgt: {dr.width(d)} rays are not whole packets of {packet_lanes}")
    g = grid.layout.kernel_params()
    standard = isinstance(grid, StandardGrid)
    enlarge = dr.opaque(Float, 0.0 if standard else grid.r_max)
    frustum = setup_packets(o, d, active, packet_lanes, g, enlarge)
    dr.eval(frustum)
    lane_packet = dr.arange(UInt32, dr.width(d)) // dr.opaque(UInt32, packet_lanes)
    pf = dr.gather(type(frustum), frustum, lane_packet)

    t, record, counters = _traverse(
        o,
        d,
        active,
        pf.axis,
        pf.sign,
        pf.coherent,
        pf.s_u_min,
        pf.s_u_max,
        pf.s_v_min,
        pf.s_v_max,
        pf.tk_start,
        pf.tk_end,
        g,
        grid.records,
        grid.cell_start,
        grid.refs if standard else None,
        grid.macrocells.count,
        enlarge,
        dr.opaque(Bool, culling),
        stats,
    )
    t, ids, normal = finish_hits(o, d, t, record, grid.records, None if standard else grid.ids)
    hits = Hits(t=t, ids=ids, normal=normal)
    if stats:
        dr.eval(t, ids, normal, counters)
        hits.stats = {name: int(dr.sum(c)[0]) for name, c in zip(STAT_NAMES, counters, strict=True)}
        visits = dr.block_reduce(dr.ReduceOp.Max, counters[3], packet_lanes)
        culled = dr.block_reduce(dr.ReduceOp.Max, counters[4], packet_lanes)
        hits.stats["packet_sphere_tests"] = int(dr.sum(visits)[0])
        hits.stats["packet_culled"] = int(dr.sum(culled)[0])
        hits.stats["packets"] = dr.width(d) // packet_lanes
    return hits


def _select_axes(k: UInt32, a_k: object, a_u: object, a_v: object) -> tuple:
    """(x, y, z) of a point given in the packet axes (K, U = K+1, V = K+2)."""
    x = dr.select(k == 0, a_k, dr.select(k == 1, a_v, a_u))
    y = dr.select(k == 0, a_u, dr.select(k == 1, a_k, a_v))
    z = dr.select(k == 0, a_v, dr.select(k == 1, a_u, a_k))
    return x, y, z


def _cell_range(
    s_min: Float,
    s_max: Float,
    ta: Float,
    tb: Float,
    o_axis: Float,
    enlarge: Float,
    lo_axis: Float,
    inv_h: Float,
    n_axis: UInt32,
) -> tuple[Int32, Int32]:
    """Cells [c0, c1] of one axis that the enlarged frustum covers between tk = ta and tb."""
    shift_lo = enlarge * dr.sqrt(dr.fma(s_min, s_min, 1.0))
    shift_hi = enlarge * dr.sqrt(dr.fma(s_max, s_max, 1.0))
    u_lo = o_axis + dr.minimum(s_min * ta, s_min * tb) - shift_lo
    u_hi = o_axis + dr.maximum(s_max * ta, s_max * tb) + shift_hi
    top = Float(n_axis) - 1.0
    c0 = Int32(dr.clip(dr.floor((u_lo - lo_axis) * inv_h), -1.0, top + 1.0))
    c1 = Int32(dr.clip(dr.floor((u_hi - lo_axis) * inv_h), -1.0, top + 1.0))
    return dr.maximum(c0, 0), dr.minimum(c1, Int32(n_axis) - 1)


@dr.syntax
def _traverse(
    o: Array3f,
    d: Array3f,
    active: Bool,
    axis: UInt32,
    sign: Float,
    coherent: Bool,
    s_u_min: Float,
    s_u_max: Float,
    s_v_min: Float,
    s_v_max: Float,
    tk_start: Float,
    tk_end: Float,
    g: GridParams,
    records: Float,
    cell_start: UInt32,
    refs: UInt32 | None,
    macro_count: UInt32,
    enlarge: Float,
    culling: Bool,
    stats: bool,
) -> tuple[Float, UInt32, list[UInt32]]:
    """Per-lane slice / cell / sphere loops over a packet frustum (see module docstring)."""
    # -- packet set-up, per lane: incoherent packets fall back to the lane's own ray
    own_axis = major_axis(d)
    own_sign = dr.select(axis_component(d, own_axis) >= 0, Float(1.0), Float(-1.0))
    k = dr.select(coherent, axis, own_axis)
    sgn = dr.select(coherent, sign, own_sign)
    d_k = axis_component(d, k) * sgn  # > 0: travel speed along K
    inv_dk = dr.rcp(d_k)
    own_su = axis_component(d, (k + 1) % 3) * inv_dk
    own_sv = axis_component(d, (k + 2) % 3) * inv_dk
    su0 = dr.select(coherent, s_u_min, own_su)
    su1 = dr.select(coherent, s_u_max, own_su)
    sv0 = dr.select(coherent, s_v_min, own_sv)
    sv1 = dr.select(coherent, s_v_max, own_sv)
    if ~coherent:
        grid_hi = g.lo + Array3f(g.dims) * g.h
        inv = dr.rcp(d)
        lo_t = (g.lo - enlarge - o) * inv
        hi_t = (grid_hi + enlarge - o) * inv
        lo_t = dr.select(dr.isnan(lo_t), -dr.inf, lo_t)
        hi_t = dr.select(dr.isnan(hi_t), dr.inf, hi_t)
        t_in = dr.maximum(dr.max(dr.minimum(lo_t, hi_t)), 0.0)
        t_out = dr.min(dr.maximum(lo_t, hi_t))
        tk_start = dr.select(t_in <= t_out, t_in * d_k - enlarge, dr.inf)
        tk_end = dr.select(t_in <= t_out, t_out * d_k + enlarge, -dr.inf)

    o_k = axis_component(o, k)
    o_u = axis_component(o, (k + 1) % 3)
    o_v = axis_component(o, (k + 2) % 3)
    lo_k = axis_component(g.lo, k)
    lo_u = axis_component(g.lo, (k + 1) % 3)
    lo_v = axis_component(g.lo, (k + 2) % 3)
    dims_f = Array3f(g.dims)
    n_k = UInt32(axis_component(dims_f, k))
    n_u = UInt32(axis_component(dims_f, (k + 1) % 3))
    n_v = UInt32(axis_component(dims_f, (k + 2) % 3))
    # Cull planes: u - s * tk = 0 with unit normals; keep a sphere within r of the inside.
    nu0 = dr.rsqrt(dr.fma(su0, su0, 1.0))
    nu1 = dr.rsqrt(dr.fma(su1, su1, 1.0))
    nv0 = dr.rsqrt(dr.fma(sv0, sv0, 1.0))
    nv1 = dr.rsqrt(dr.fma(sv1, sv1, 1.0))

    # Slices j_first .. j_last along K in the direction of travel.
    top_k = Float(n_k) - 1.0
    j_first = Int32(dr.clip(dr.floor((o_k + sgn * tk_start - lo_k) * g.inv_h), 0.0, top_k))
    j_last = Int32(dr.clip(dr.floor((o_k + sgn * tk_end - lo_k) * g.inv_h), 0.0, top_k))
    step = Int32(sgn)
    n_slices = dr.select(active & (tk_start <= tk_end), (j_last - j_first) * step + 1, 0)

    t_best = Float(dr.inf)
    best = UInt32(NO_HIT)
    # Statistics counters (only incremented, and so only compiled, when stats=True).
    n_slices_seen, n_cells_seen, n_macro_skips = UInt32(0), UInt32(0), UInt32(0)
    n_visits, n_culled, n_tests = UInt32(0), UInt32(0), UInt32(0)
    m = g.macrocell
    i = Int32(0)
    # -- slice loop
    while i < n_slices:
        j = j_first + step * i
        k0 = dr.fma(Float(j), g.h, lo_k)
        ta = dr.minimum((k0 - o_k) * sgn, (k0 + g.h - o_k) * sgn)
        tb = ta + g.h
        # Early termination: nothing filed in this or a later slice can come closer.
        done = t_best * d_k < ta - enlarge
        cu0, cu1 = _cell_range(su0, su1, ta, tb, o_u, enlarge, lo_u, g.inv_h, n_u)
        cv0, cv1 = _cell_range(sv0, sv1, ta, tb, o_v, enlarge, lo_v, g.inv_h, n_v)
        width = dr.maximum(cu1 - cu0 + 1, 1)  # >= 1: masked lanes still divide by it
        n_cells = dr.select(done | (cu1 < cu0), 0, width * dr.maximum(cv1 - cv0 + 1, 0))
        if stats:
            n_slices_seen += UInt32(~done)
        c = Int32(0)
        # -- cell loop, row by row along U
        while c < n_cells:
            cu = cu0 + c % width
            cv = cv0 + c // width
            x, y, z = _select_axes(k, UInt32(j), UInt32(cu), UInt32(cv))
            cell_xyz = Array3u(x, y, z)
            macro_empty = (
                dr.gather(UInt32, macro_count, linear_macrocell(macro_coords(cell_xyz, g), g)) == 0
            )
            cell = linear_cell(cell_xyz, g)
            p = dr.gather(UInt32, cell_start, cell)
            p_end = dr.select(macro_empty, p, dr.gather(UInt32, cell_start, cell + 1))
            # An empty macrocell skips the rest of its row of cells.
            row_end = dr.minimum((Int32(UInt32(cu) // m) + 1) * Int32(m), cu1 + 1)
            c += dr.select(macro_empty, row_end - cu, 1)
            if stats:
                n_cells_seen += UInt32(~macro_empty)
                n_macro_skips += UInt32(macro_empty)
            # -- sphere loop: cull mask, then intersection
            while p < p_end:
                rec = p if refs is None else dr.gather(UInt32, refs, p)
                sphere = dr.gather(Array4f, records, rec * 2)
                center = Array3f(sphere.x, sphere.y, sphere.z)
                r = sphere.w
                tc = (axis_component(center, k) - o_k) * sgn
                uc = axis_component(center, (k + 1) % 3) - o_u
                vc = axis_component(center, (k + 2) % 3) - o_v
                inside = (
                    ((uc - su0 * tc) * nu0 >= -r)
                    & ((su1 * tc - uc) * nu1 >= -r)
                    & ((vc - sv0 * tc) * nv0 >= -r)
                    & ((sv1 * tc - vc) * nv1 >= -r)
                )
                keep = inside | ~culling
                hit, t = intersect_sphere(o, d, center, r)
                closer = keep & hit & (t < t_best)
                t_best = dr.select(closer, t, t_best)
                best = dr.select(closer, rec, best)
                if stats:
                    n_visits += 1
                    n_culled += UInt32(~keep)
                    n_tests += UInt32(keep)
                p += 1
        i = dr.select(done, n_slices, i + 1)
    counters = [n_slices_seen, n_cells_seen, n_macro_skips, n_visits, n_culled, n_tests]
    return t_best, best, counters
