"""Coherent grid traversal (Wald et al.'s CGT, as adapted to particles by Gribble et al.).

Mappings onto Dr.Jit (one Dr.Jit lane is one SIMD lane; the choice is an ablation,
measured in experiments/bench/bench_traversal.py and experiments/bench/profile_cgt.py):

* ray lanes (``rays_per_lane=1``): one lane per ray, lanes ordered packet by packet, so
  the lanes of a P x P packet read one frustum and walk its slices and cells together;
* unrolled lanes (``rays_per_lane=4``): a 2 x 2 block of rays per lane, each sphere
  fetched once for its four rays; ``packet_lanes`` such lanes share a frustum (1: a lane
  is a 2 x 2 packet, the fastest here).

Every lane keeps its own rays' nearest hits and stops as soon as no later slice can
beat them. The loops are nested as in the paper, or (``flat=True``) folded into one
loop in which a lane either tests its next sphere or moves on to its next run; both
forms only arrange the same named steps.

Per packet, in the paper's order:

1. set-up (``lane_setup``): major axis K, frustum slopes, slab of slices
   (``frustum.py``); the sphere-center grid enlarges the frustum by r_max, since
   spheres are filed by centre only; the standard grid needs no enlargement; both add
   the float32 slack of the cell and eye coordinates (``rounding_margin``,
   ``eye_margin``), without which a far-off scene loses cells to rounding;
2. slice loop along K (``_enter_slice``), with early termination shifted by the
   enlargement, skipping whole slabs of M slices whose macrocells in the frustum are
   empty;
3. cell loop (``_next_run``) over the slice's [a0,a1] x [b0,b1] range as runs of cells
   along A, one contiguous particle range each: a run is a whole row of the range (empty
   space, and under range culling space whose attributes miss the ranges, is passed
   over slab by slab), or, with ``run_macrocells``, a row cut at macrocell bounds, so
   that each macrocell can be passed over by its count and attribute bounds;
4. cull mask (``_fetch_and_cull``): a sphere whose centre lies farther than its radius
   outside one of the four frustum planes is not tested, nor one wholly behind the plane
   of the rays' start along K (secondary rays start among spheres), nor the one every ray
   of the lane ignores (the sphere they leave), nor (range culling) one whose attributes
   miss their ranges, read only for spheres the frustum keeps;
5. ray/sphere intersection (``_visit_sphere``, ``intersect.py``), nearest t wins.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import drjit as dr
from drjit.llvm import Array3f, Bool, Float, Int32, UInt32

from ..grid.layout import GridParams
from ..grid.particle_data import fetch_sphere
from ..grid.sphere_center import SphereCenterGrid
from ..grid.standard import StandardGrid
from ..int_division import Divisor
from .counters import STAT_NAMES, WORK, count, new_counters
from .frustum import (
    PacketFrustum,
    axis_component,
    eye_margin,
    setup_packets,
)
from .hits import NO_HIT, Hits, finish_hits
from .index_gather import gather_index, resolve_pairs
from .intersect import MAILBOX_SLOTS, Mailbox, keep_nearest
from .kernel_grid import KernelGrid, kernel_grid
from .lane_frame import (
    LaneFrame,
    LaneRays,
    RaysAt,
    gather_lane_rays,
    lane_setup,
    no_packet_frustum,
    one_a_lane,
    rays_of_lanes,
)
from .macrocell_skip import (
    MacrocellSkip,
    in_range,
    macro_of,
    macro_skipped,
    range_triples,
    skip_test,
    slab_is_empty,
)


def trace_cgt(
    grid: SphereCenterGrid | StandardGrid | KernelGrid,
    o: Array3f,
    d: Array3f,
    active: Bool,
    *,
    packet_lanes: int = 1,
    rays_per_lane: int = 1,
    culling: bool = True,
    stats: bool = False,
    flat: bool = False,
    ranges: dict[int, tuple[float, float]] | None = None,
    range_macrocells: bool = True,
    t_max: Float | None = None,
    ignore: UInt32 | None = None,
    any_hit: bool = False,
    mailbox: int = MAILBOX_SLOTS,
    lane_work: bool = False,
    parallel: bool = False,
    pair_gathers: bool | None = None,
    run_macrocells: bool = False,
    rays_at: RaysAt | None = None,
) -> Hits:
    """Nearest hit of each ray; rays packet-major, ``packet_lanes * rays_per_lane`` a packet.

    Mapping: each lane traces ``rays_per_lane`` consecutive rays (1 = one lane per ray;
    4 = a 2 x 2 sub-packet unrolled in the lane, each sphere fetched once for its four
    rays), and ``packet_lanes`` consecutive lanes share one packet frustum. ``flat``
    selects the single-loop form of the traversal instead of the nested loops.
    ``active`` marks real rays (padding of border tiles is False). ``ranges`` maps
    attribute slots (0..3) to a valid [lo, hi]: run-time parameter range culling, applied
    to whole macrocells through their min/max and then to each particle, with no rebuild.
    ``range_macrocells=False`` keeps the per-particle test but not the macrocell one
    (empty macrocells are still skipped): the paper's "without macrocells" ablation.
    Other ranges compile nothing; with no range at all the kernel carries no range code,
    so culling off costs nothing (the kernel with range code is compiled once, on first
    use). Statistics (``stats=True``) compile a separate kernel; off, they cost nothing.
    ``mailbox`` (standard grid): how many records each lane remembers, so that a sphere
    met again in the next cells is passed over (0: none; ``mailbox_skips`` counts them).
    ``lane_work=True`` also returns each lane's loop iterations (``Hits.lane_work``), by
    which a later frame can order its lanes (``work_order.py``). ``parallel=True``: the
    rays are parallel, each from its own origin (an orthographic camera); a lane is then
    a whole packet (``packet_lanes=1``), bounded by lines through each ray's origin.
    ``pair_gathers``: read cell starts, macrocell counts and references in pairs
    (``index_gather.py``; None: this machine's measured default). ``run_macrocells``: cut
    each row of cells at macrocell bounds and pass over the macrocells that are empty or
    (range culling) miss the ranges (off: a row is one run; slower in ``bench_traversal``,
    and with range culling in ``bench_features``).

    Shadow rays: ``t_max`` (per ray) keeps only hits closer than the light, ``ignore``
    (per ray) names a record never to report (the sphere the ray leaves), and
    ``any_hit`` stops a lane as soon as each of its rays has found a hit, and reports which
    sphere each ray hit, not where: a hit's t is the ray's ``t_max`` and its normal is not
    meaningful (visibility reads ``ids`` or ``record``). Where a lane's
    rays share their origin and the record they ignore (rays from one hit point), ``o``
    and ``ignore`` may hold one entry a lane instead of one a ray (``rays_per_lane`` > 1,
    one lane a packet), so that nothing has to store them once per ray. ``rays_at``
    (``lane_frame.RaysAt``; one lane a packet): each lane makes its rays in the traversal
    kernel instead of reading them from memory (``d`` and ``t_max``, unevaluated, serve only
    the rays traced again).
    """
    options = CgtOptions.of(
        packet_lanes=packet_lanes, rays_per_lane=rays_per_lane, culling=culling, stats=stats,
        flat=flat, ranges=ranges, range_macrocells=range_macrocells, any_hit=any_hit,
        mailbox=mailbox, lane_work=lane_work, parallel=parallel,
        pair_gathers=pair_gathers, run_macrocells=run_macrocells,
    )  # fmt: skip
    view = kernel_grid(grid, options.pair_gathers)
    first = first_pass(view, o, d, active, t_max, ignore, options, rays_at)
    return complete_hits(view, o, d, active, t_max, ignore, options, first)


@dataclass(frozen=True)
class CgtOptions:
    """What shapes a CGT kernel (see ``trace_cgt``); ranges as (slot, lo, hi) triples."""

    packet_lanes: int = 1
    rays_per_lane: int = 1
    culling: bool = True
    stats: bool = False
    flat: bool = False
    ranges: tuple[tuple[int, float, float], ...] = ()
    range_macrocells: bool = True
    any_hit: bool = False
    mailbox: int = MAILBOX_SLOTS
    lane_work: bool = False
    parallel: bool = False  # parallel rays, each from its own origin
    pair_gathers: bool = False  # index arrays read in pairs (index_gather.py)
    run_macrocells: bool = False  # rows of cells cut at macrocells, each one tested

    @classmethod
    def of(
        cls,
        ranges: dict[int, tuple[float, float]] | None = None,
        pair_gathers: bool | None = None,
        **options,
    ) -> CgtOptions:
        return cls(ranges=range_triples(ranges), pair_gathers=resolve_pairs(pair_gathers),
                   **options)  # fmt: skip


@dataclass
class FirstPass:
    """Nearest t and record of every ray, and which rays must be traced again: those of
    lanes whose own rays disagree in sign on their major axis (rare; one lane per ray)."""

    t: Float
    record: UInt32
    retry: Bool
    counters: dict[str, UInt32]


def first_pass(
    view: KernelGrid,
    o: Array3f,
    d: Array3f,
    active: Bool,
    t_max: Float | None,
    ignore: UInt32 | None,
    options: CgtOptions,
    rays_at: RaysAt | None = None,
) -> FirstPass:
    """The traversal proper, which reads nothing back to the host (``frozen.py``);
    ``rays_at``: see ``trace_cgt``."""
    n_rays = dr.width(d)
    packet_lanes, rays_per_lane = options.packet_lanes, options.rays_per_lane
    packet_rays = packet_lanes * rays_per_lane
    if n_rays % packet_rays:
        raise ValueError(f"cgt: {n_rays} rays are not whole packets of {packet_rays}")
    if options.parallel and packet_lanes > 1:
        raise ValueError("cgt: parallel rays from their own origins need one lane a packet")
    if one_a_lane(o, n_rays, rays_per_lane) and (packet_lanes > 1 or options.parallel):
        raise ValueError("cgt: origins one a lane need one lane a packet of rays sharing it")
    if rays_at is not None and (packet_lanes > 1 or options.parallel):
        raise ValueError("cgt: rays made in the kernel need one lane a packet of rays")
    g = view.params
    # The frustum's shift: r_max on the sphere-center grid (spheres are filed by centre),
    # plus on either grid the float32 slack of the cell coordinates and of the eye's.
    enlarge = view.frustum_shift + eye_margin(o)
    if packet_lanes > 1:
        frustum = setup_packets(o, d, active, packet_rays, g, enlarge)
        dr.eval(frustum)
        lane = dr.arange(UInt32, n_rays // rays_per_lane)
        packet = dr.gather(type(frustum), frustum, Divisor(packet_lanes).quotient(lane))
    else:  # a lane is a whole packet: its own-ray frustum (computed in the kernel) is exact
        packet = no_packet_frustum()
    rays = gather_lane_rays(o, d, active, t_max, ignore, enlarge, rays_per_lane, options.parallel,
                            rays_at)  # fmt: skip
    scene = _Scene(
        g=g, records=view.records, cell_start=view.cell_start, refs=view.refs,
        skip=skip_test(view, options.ranges, options.range_macrocells),
        culling=dr.opaque(Bool, options.culling),
        mailbox=options.mailbox if view.standard else 0,
        pairs=view.even,  # the view of options.pair_gathers (trace_cgt, frozen.py)
        run_macrocells=options.run_macrocells,
        any_hit=options.any_hit,
    )  # fmt: skip
    nearest, counters, handled = _traverse(
        rays, packet, scene, flat=options.flat, stats=options.stats, lane_work=options.lane_work
    )
    if options.any_hit:  # inactive rays report no record
        nearest = _Nearest(t=nearest.t, record=tuple(
            dr.select(rq == SETTLED, UInt32(NO_HIT), rq) for rq in nearest.record))  # fmt: skip
    # One kernel for the traversal loop and all its outputs, then rays back in their order.
    dr.eval(nearest, handled, counters)
    t, record, retry = rays_of_lanes(nearest.t, nearest.record, handled, active, n_rays)
    dr.eval(t, record, retry)
    return FirstPass(t=t, record=record, retry=retry, counters=counters)


def complete_hits(
    view: KernelGrid,
    o: Array3f,
    d: Array3f,
    active: Bool,
    t_max: Float | None,
    ignore: UInt32 | None,
    options: CgtOptions,
    first: FirstPass,
) -> Hits:
    """The hits of a first pass: its rays to retry traced one lane a ray (after one look
    at the host: usually there are none), then ids, normals and statistics."""
    t, record = first.t, first.record
    o, ignore = _per_ray(o, d, options.rays_per_lane), _per_ray(ignore, d, options.rays_per_lane)
    if options.rays_per_lane > 1 and dr.any(first.retry)[0]:
        again_options = replace(options, packet_lanes=1, rays_per_lane=1, stats=False,
                                lane_work=False)  # fmt: skip
        again = first_pass(view, o, d, first.retry, t_max, ignore, again_options)
        t = dr.select(first.retry, again.t, t)
        record = dr.select(first.retry, again.record, record)
    t, ids, normal = finish_hits(o, d, t, record, view.records, view.ids)
    hits = Hits(t=t, ids=ids, normal=normal, record=record)
    counters = first.counters
    if options.lane_work:
        hits.lane_work = counters[WORK]
    if options.stats:
        dr.eval(t, ids, normal, counters)
        hits.stats = {name: int(dr.sum(counters[name])[0]) for name in STAT_NAMES}
        visits = dr.block_reduce(dr.ReduceOp.Max, counters["sphere_visits"], options.packet_lanes)
        culled = dr.block_reduce(dr.ReduceOp.Max, counters["culled"], options.packet_lanes)
        hits.stats["packet_sphere_tests"] = int(dr.sum(visits)[0])
        hits.stats["packet_culled"] = int(dr.sum(culled)[0])
        hits.stats["packets"] = dr.width(d) // (options.packet_lanes * options.rays_per_lane)
    return hits


def _per_ray(values, d: Array3f, rays_per_lane: int):
    """``values`` one entry a ray (a lane's entry for each of its rays where they are one a
    lane), unevaluated."""
    if not one_a_lane(values, dr.width(d), rays_per_lane):
        return values
    lane = Divisor(rays_per_lane).quotient(dr.arange(UInt32, dr.width(d)))
    return dr.gather(type(values), values, lane)


@dataclass
class _Scene:
    """What every lane reads: grid parameters, records, CSR cell starts, the standard
    grid's references, the macrocell skip test, the cull switch, the mailbox size,
    whether index arrays are read in pairs and whether runs stop at macrocells."""

    g: GridParams
    records: Float
    cell_start: UInt32
    refs: UInt32 | None
    skip: MacrocellSkip
    culling: Bool
    mailbox: int
    pairs: bool
    run_macrocells: bool
    any_hit: bool  # rays after any hit: which sphere, not where (their t stays their limit)


@dataclass
class _Nearest:
    """Each of a lane's rays' nearest hit so far: its t and its record (NO_HIT: none)."""

    t: tuple
    record: tuple


@dataclass
class _SliceWalk:
    """A lane's place along K: the next slice to enter and where the next slab starts."""

    i: Int32  # next slice to enter, counted along the direction of travel
    slab_next: Int32  # slice at which the next macrocell slab starts


@dataclass
class _SliceCells:
    """The current slice: its grid index j along K, its macrocell layer and the cell range
    [ca0, ca1] x [.., cb1] that the frustum covers in it (read-only in the cell loop)."""

    j: Int32
    mk: Int32
    ca0: Int32
    ca1: Int32
    cb1: Int32


def _cell_range(
    s_min: Float,
    s_max: Float,
    ta: Float,
    tb: Float,
    o_lo: Float,
    o_hi: Float,
    enlarge: Float,
    lo_axis: Float,
    inv_h: Float,
    n_axis: UInt32,
) -> tuple[Int32, Int32]:
    """Cells [c0, c1] of one axis that the enlarged frustum covers between tk = ta and tb."""
    shift_lo = enlarge * dr.sqrt(dr.fma(s_min, s_min, 1.0))
    shift_hi = enlarge * dr.sqrt(dr.fma(s_max, s_max, 1.0))
    u_lo = o_lo + dr.minimum(s_min * ta, s_min * tb) - shift_lo
    u_hi = o_hi + dr.maximum(s_max * ta, s_max * tb) + shift_hi
    c0 = Int32(dr.clip(dr.floor((u_lo - lo_axis) * inv_h), -1.0, n_axis))
    c1 = Int32(dr.clip(dr.floor((u_hi - lo_axis) * inv_h), -1.0, n_axis))
    return dr.maximum(c0, 0), dr.minimum(c1, Int32(n_axis) - 1)


def _slice(lane: LaneFrame, i: Int32, skip_test: MacrocellSkip, check_slab: Bool):
    """Slice ``i`` of a lane: its index j, near plane ta, cell ranges, and the slab test.

    On entering a slab of M slices (one macrocell layer) with ``check_slab``, the
    macrocells the frustum covers over the rest of the slab are looked at: ``skip``
    says they are all empty, ``slab_slices`` how many slices the slab has left.
    """
    j = lane.j_first + lane.step * i
    k0 = dr.fma(Float(j), lane.h, lane.lo_k)
    ta = dr.minimum((k0 - lane.o_k) * lane.sgn, (k0 + lane.h - lane.o_k) * lane.sgn)
    mk = macro_of(j, lane.inv_m)
    j_slab = dr.select(
        lane.step > 0,
        dr.minimum((mk + 1) * lane.m - 1, lane.j_last),
        dr.maximum(mk * lane.m, lane.j_last),
    )
    slab_slices = (j_slab - j) * lane.step + 1
    tb_slab = ta + Float(slab_slices) * lane.h
    skip = slab_is_empty(
        _cell_range(lane.sa0, lane.sa1, ta, tb_slab, lane.o_a0, lane.o_a1, lane.enlarge, lane.lo_a,
                    lane.inv_h, lane.n_a),
        _cell_range(lane.sb0, lane.sb1, ta, tb_slab, lane.o_b0, lane.o_b1, lane.enlarge, lane.lo_b,
                    lane.inv_h, lane.n_b),
        mk * lane.mstride_k, lane.mstride_a, lane.mstride_b, lane.inv_m, skip_test,
        check_slab,
    )  # fmt: skip
    tb = ta + lane.h
    ca0, ca1 = _cell_range(lane.sa0, lane.sa1, ta, tb, lane.o_a0, lane.o_a1, lane.enlarge,
                           lane.lo_a, lane.inv_h, lane.n_a)  # fmt: skip
    cb0, cb1 = _cell_range(lane.sb0, lane.sb1, ta, tb, lane.o_b0, lane.o_b1, lane.enlarge,
                           lane.lo_b, lane.inv_h, lane.n_b)  # fmt: skip
    return j, ta, skip, slab_slices, ca0, ca1, cb0, cb1, mk


def _run(lane: LaneFrame, j: Int32, mk: Int32, ca: Int32, cb: Int32, ca0: Int32, ca1: Int32,
         scene: _Scene):  # fmt: skip
    """The run of cells from (ca, cb) along A to the end of the row (``run_macrocells``: of
    its macrocell) or a single cell where cells along A are not consecutive in memory.

    Returns its particle range [p, p_end) (empty if its macrocell can be passed over), the
    cell where the next run starts (the next row at the end of this one), and the cells
    the run covered and macrocells it skipped (for the statistics).
    """
    if scene.run_macrocells:
        ma = macro_of(ca, lane.inv_m)
        run_end = dr.select(lane.contiguous, dr.minimum((ma + 1) * lane.m, ca1 + 1), ca + 1)
        mb = macro_of(cb, lane.inv_m)
        macro = mk * lane.mstride_k + ma * lane.mstride_a + mb * lane.mstride_b
        macro_empty = macro_skipped(scene.skip, UInt32(macro))
    else:  # measured faster: one test of a macrocell's count costs more than it saves here
        run_end = dr.select(lane.contiguous, ca1 + 1, ca + 1)
        macro_empty = Bool(False)
    cell_start, pairs = scene.cell_start, scene.pairs
    cell = UInt32(j * lane.stride_k + ca * lane.stride_a + cb * lane.stride_b)
    p = gather_index(cell_start, cell, pairs=pairs)
    p_end = gather_index(cell_start, cell + UInt32(run_end - ca), ~macro_empty, pairs)
    p_end = dr.select(macro_empty, p, p_end)
    cells = dr.select(macro_empty, 0, UInt32(run_end - ca))
    wrap = run_end > ca1
    next_ca = dr.select(wrap, ca0, run_end)
    next_cb = dr.select(wrap, cb + 1, cb)
    return p, p_end, next_ca, next_cb, cells, UInt32(macro_empty)


def _next_run(
    lane: LaneFrame,
    cells: _SliceCells,
    ca: Int32,
    cb: Int32,
    scene: _Scene,
    counters: dict[str, UInt32],
) -> tuple[UInt32, UInt32, Int32, Int32, dict[str, UInt32]]:
    """The run of cells starting at (ca, cb): its spheres [p, p_end) and the next run's cell."""
    p, p_end, ca, cb, n_cells, skipped = _run(lane, cells.j, cells.mk, ca, cb, cells.ca0,
                                              cells.ca1, scene)  # fmt: skip
    counters = count(counters, cells=n_cells, macrocell_skips=skipped, work=Bool(True))
    return p, p_end, ca, cb, counters


def _fetch_and_cull(
    lane: LaneFrame, p: UInt32, refs, records: Float, culling: Bool, skip: MacrocellSkip,
    active=True,
    box: tuple = (),
    pairs: bool = False,
):  # fmt: skip
    """Sphere ``p`` of the current range, and the cull mask: keep it unless its centre
    lies farther than its radius outside one of the four frustum planes or behind the
    plane where the lane's rays start along K (``lane.k_behind``), or every ray of the
    lane ignores it (``lane.ignored``: the sphere secondary rays leave), or (range
    culling) one of its attributes lies outside its valid range, or (mailbox ``box``,
    standard grid) the lane dealt with its record a moment ago (``seen``: not fetched)."""
    rec = p if refs is None else gather_index(refs, p, active, pairs)
    seen = Mailbox.holds(box, rec)
    active = Bool(active) & ~seen
    sphere = fetch_sphere(records, rec, active)
    center = Array3f(sphere.x, sphere.y, sphere.z)
    r = sphere.w
    tc = (axis_component(center, lane.k) - lane.o_k) * lane.sgn
    ac, bc = axis_component(center, lane.ka), axis_component(center, lane.kb)
    inside = (
        ((ac - lane.o_a0 - lane.sa0 * tc) * lane.na0 >= -r)
        & ((lane.sa1 * tc - (ac - lane.o_a1)) * lane.na1 >= -r)
        & ((bc - lane.o_b0 - lane.sb0 * tc) * lane.nb0 >= -r)
        & ((lane.sb1 * tc - (bc - lane.o_b1)) * lane.nb1 >= -r)
        & (tc + r >= lane.k_behind)  # not wholly behind the rays' start (shadow, AO rays)
    )
    if lane.ignored is not None:  # the sphere the lane's rays leave: they never report it
        inside &= rec != lane.ignored
    # A sphere's attributes (the record's second half) are read only if the frustum keeps it.
    near = inside | ~culling
    wanted = in_range(records, rec, skip, active & near)
    return rec, center, r, near & wanted & ~seen, seen


@dr.syntax
def _traverse(
    rays: LaneRays,
    packet: PacketFrustum,
    scene: _Scene,
    *,
    flat: bool,
    stats: bool,
    lane_work: bool,
) -> tuple[_Nearest, dict[str, UInt32], Bool]:
    """Per-lane traversal of the lane's rays through its packet frustum.

    ``flat=False``: nested slice / cell-run / sphere loops, as the paper writes them.
    ``flat=True``: one loop in which every iteration either visits a lane's next sphere
    or moves the lane on to its next run (and slice); lanes of a vector then stay busy
    when their packets need different amounts of work. Both only arrange the steps
    ``_enter_slice``, ``_next_run`` and ``_visit_sphere``. Each loop carries only the
    state it changes (the slice walk, the next run's cell (ca, cb), the run's spheres
    [p, p_end), the nearest hits), which keeps the inner loops' registers few.

    Returns per ray the nearest t and record, the counters by name, and whether the lane
    could trace its rays.
    """
    any_hit = scene.any_hit
    lane, d_k, n_slices, handled = lane_setup(rays, packet, scene.g)
    nearest = _Nearest(t=tuple(Float(tq) for tq in rays.t_max),
                       record=_first_records(rays, any_hit))  # fmt: skip
    counters = new_counters(stats, lane_work)
    box = Mailbox.empty(scene.mailbox)  # records the lane dealt with last (standard grid)
    walk = _SliceWalk(i=Int32(0), slab_next=Int32(0))
    # No slice entered yet: an empty cell range, so the first step enters slice 0.
    cells = _SliceCells(j=Int32(0), mk=Int32(0), ca0=Int32(0), ca1=Int32(-1), cb1=Int32(0))
    ca, cb = Int32(0), Int32(1)
    p, p_end = UInt32(0), UInt32(0)

    if dr.hint(flat, mode="scalar"):
        alive = n_slices > 0
        while alive:
            # -- sphere step: a lane with a sphere pending culls and tests it
            pending = p < p_end
            nearest, box, counters = _visit_sphere(
                lane, rays, scene, p, nearest, box, counters, pending
            )
            p = dr.select(pending, p + 1, p)
            alive = _still(alive, nearest, any_hit)  # any-hit rays: each has one, done
            # -- advance step: a lane with nothing pending moves to its next slice ...
            if ~pending & (cb > cells.cb1):
                walk, cells, ca, cb, done, counters = _enter_slice(
                    lane, walk, scene, nearest, d_k, n_slices, any_hit, counters
                )
                alive &= ~done
            # ... and then to its next run of cells
            if ~pending & alive & (cb <= cells.cb1):
                p, p_end, ca, cb, counters = _next_run(lane, cells, ca, cb, scene, counters)
    else:
        # -- slice loop
        while walk.i < n_slices:
            walk, cells, ca, cb, _, counters = _enter_slice(
                lane, walk, scene, nearest, d_k, n_slices, any_hit, counters
            )
            # -- cell loop: rows along B, each one run of cells along A (cut at macrocells
            #    with run_macrocells)
            while _still(cb <= cells.cb1, nearest, any_hit):
                p, p_end, ca, cb, counters = _next_run(lane, cells, ca, cb, scene, counters)
                # -- sphere loop: cull mask, then intersection
                while _still(p < p_end, nearest, any_hit):
                    nearest, box, counters = _visit_sphere(
                        lane, rays, scene, p, nearest, box, counters, Bool(True)
                    )
                    p += 1
    return nearest, counters, handled


def _enter_slice(
    lane: LaneFrame,
    walk: _SliceWalk,
    scene: _Scene,
    nearest: _Nearest,
    d_k: tuple,
    n_slices: Int32,
    any_hit: bool,
    counters: dict[str, UInt32],
) -> tuple[_SliceWalk, _SliceCells, Int32, Int32, Bool, dict[str, UInt32]]:
    """Move a lane into slice ``walk.i``: early termination, the slab skip, its cell range.

    ``done``: past the last slice, or nothing filed in this or a later slice can come
    closer than the hits found (any-hit rays: every ray has one). A skipped slab jumps to
    the slab's end. Returns the walk at the next slice to enter, the slice's cells and
    its first run's cell (ca, cb) (past the range if done or skipped).
    """
    i = walk.i
    # Past the last slice (the flat loop comes here once more) slice i lies outside the
    # grid: its slab is not looked at, whose macrocells would be read out of bounds.
    check_slab = (i >= walk.slab_next) & (i < n_slices)
    j, ta, skip, slab_slices, ca0, ca1, cb0, cb1, mk = _slice(lane, i, scene.skip, check_slab)
    done = (i >= n_slices) | _all_done(
        nearest.t, d_k, ta - lane.enlarge, nearest.record if any_hit else None, lane.dk
    )
    skip &= ~done
    slab_next = dr.select(~done & check_slab, i + slab_slices, walk.slab_next)
    counters = count(counters, slices=~done & ~skip, slab_skips=skip, work=~done)
    walk = _SliceWalk(i=dr.select(done, n_slices, dr.select(skip, slab_next, i + 1)),
                      slab_next=slab_next)  # fmt: skip
    cells = _SliceCells(j=j, mk=mk, ca0=ca0, ca1=ca1, cb1=cb1)
    cb = dr.select(done | skip | (ca1 < ca0), cb1 + 1, cb0)
    return walk, cells, ca0, cb, done, counters


@dr.syntax
def _visit_sphere(
    lane: LaneFrame,
    rays: LaneRays,
    scene: _Scene,
    p: UInt32,
    nearest: _Nearest,
    box: tuple,
    counters: dict[str, UInt32],
    pending: Bool,
) -> tuple[_Nearest, tuple, dict[str, UInt32]]:
    """Visit sphere ``p`` where ``pending``: cull it, else intersect it with the lane's rays."""
    rec, center, r, keep, seen = _fetch_and_cull(
        lane, p, scene.refs, scene.records, scene.culling, scene.skip, pending, box, scene.pairs
    )
    # A loop that runs at most once is a real branch: when the cull mask rejects the
    # sphere for every lane of a vector, no lane tests it.
    test = pending & keep
    while test:
        nearest = _intersect_rays(rays, center, r, rec, nearest, scene.refs is not None,
                                  track_t=not scene.any_hit)  # fmt: skip
        test = Bool(False)
    box = Mailbox.push(box, rec, pending & ~seen)
    counters = count(
        counters,
        sphere_visits=pending & ~seen,
        culled=pending & ~keep & ~seen,
        ray_sphere_tests=pending & keep,
        mailbox_skips=pending & seen,
        work=pending,
    )
    return nearest, box, counters


def _still(more: Bool, nearest: _Nearest, any_hit: bool) -> Bool:
    """``more`` work in the current slice, and, for any-hit rays, a real ray without a
    hit yet (inactive ones start SETTLED): a lane whose rays all have one leaves the slice
    at once, not at its end."""
    if not any_hit:
        return more
    open_ = Bool(False)
    for record in nearest.record:  # inactive rays start settled (_first_records)
        open_ |= record == NO_HIT
    return more & open_


SETTLED = 0xFFFFFFFE  # an inactive any-hit ray's record until the traversal ends (no record)


def _first_records(rays: LaneRays, any_hit: bool) -> tuple:
    """Each ray's record before the traversal: none; inactive any-hit rays SETTLED, so
    that the loop's test of open rays needs no mask of the real ones (which then leave the
    loop's registers). Shadowed frames, JP8 1024^2, 4x4 samples, 8 rays a lane, 9
    interleaved rounds, the same images: 0.966x (0.946-1.005) and 0.958x (0.827-1.016) in
    the other order; 4 a lane 0.987x (0.898-1.040), Cylinder 0.989x (0.842-1.111): within
    noise."""
    if any_hit:
        return tuple(dr.select(aq, UInt32(NO_HIT), UInt32(SETTLED)) for aq in rays.active)
    return tuple(UInt32(NO_HIT) for _ in rays.d)


def _all_done(
    t_best: tuple,
    d_k: tuple,
    t_next: Float,
    found: tuple | None = None,
    starts: tuple | None = None,
) -> Bool:
    """Whether every ray's hit lies before travel coordinate ``t_next`` (early termination),
    or, for any-hit rays (``found`` given), whether every ray has a hit at all. ``starts``:
    parallel rays' own starting travel coordinates (None: they share the origin)."""
    done = Bool(True)
    for q, (tq, dkq) in enumerate(zip(t_best, d_k, strict=True)):
        finished = (tq * dkq if starts is None else dr.fma(tq, dkq, starts[q])) < t_next
        if found is not None:
            finished |= found[q] != NO_HIT
        done &= finished
    return done


def _intersect_rays(
    rays: LaneRays,
    center: Array3f,
    r: Float,
    rec: UInt32,
    nearest: _Nearest,
    lower_on_tie: bool = False,
    track_t: bool = True,
) -> _Nearest:
    """Test one sphere against each of the lane's rays; keep every ray's nearest hit.

    ``track_t=False`` (any-hit rays): a ray keeps the sphere it hits but not where, its t
    staying its limit, so the loop carries one changing value a ray fewer. Shadowed frames
    at 1024^2, 4x4 samples, 2-core Zen 3, 9 interleaved rounds, the same images: JP8 with
    4 rays a lane 0.909x (0.856-0.943) and, in the other order, 0.918x (0.905-0.980); with
    8, 1.001x (0.956-1.060); Cylinder 0.904x (0.829-1.017) with 8, 0.961x (0.809-1.023)
    with 4, within noise.
    """
    origins = rays.origins or (rays.o,) * len(rays.d)
    kept = [
        keep_nearest(oq, dq, center, r, rec, tq, bq, iq, lower_on_tie=lower_on_tie)
        for oq, dq, tq, bq, iq in zip(
            origins, rays.d, nearest.t, nearest.record, rays.ignore, strict=True
        )
    ]
    t = tuple(t for t, _ in kept) if track_t else nearest.t
    return _Nearest(t=t, record=tuple(b for _, b in kept))
