"""Secondary rays from primary hits, traced as CGT packets: the layout shadows and AO share.

Only primary rays that hit send secondary rays: the hits are first compacted (``source``
lists the primary ray of each, in ray order, so neighbouring hits stay neighbours), and hit
h sends ``s`` rays (its samples) that all start at its hit point; they are rays ``h *
stride .. h * stride + s - 1`` of one flat array. (Without the compaction, a frame whose
rays mostly miss traced mostly idle lanes: on JP8 at 1024^2, 19 % of the pixels hit.) The
hits fill a few more slots than there are hits (:func:`padded_hits`; the extra ones are
inactive), so that frames whose hit counts differ a little trace as many rays (a frozen
traversal, ``frozen=True``, keys its recordings by that count). A Dr.Jit lane traces
``lane_rays`` consecutive rays from one origin (the hit point of its first ray):
:func:`lane_rays_for` picks 8 where s is a multiple of 8, else 4 once s >= 4, at most the
caller's ``rays_per_lane``. ``stride`` is s rounded up to a multiple of it and the padding
rays are inactive copies of the hit's last sample: no lane mixes two hit points. With
``rays_per_lane=1`` a lane traces one ray (the AO rays' default, and the reference the
tests compare the wider mappings against).

The rays are any-hit rays limited to a per-ray reach and skipping the sphere they leave
(``trace_cgt``'s ``t_max``, ``ignore``, ``any_hit``). Sums over a hit's samples run in sample
order in a loop (:func:`sum_per_hit`), so results are deterministic and the same for either
mapping. The sample count, the stride and every per-frame value are opaque: another count
of the same kind compiles nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
from drjit.llvm import Array3f, ArrayXf, Bool, Float, UInt32

from .grid import SphereCenterGrid, StandardGrid
from .int_division import Divisor
from .traversal import NO_HIT, Hits, trace_cgt
from .traversal.frozen import trace_cgt_frozen
from .traversal.lane_frame import RaysAt


@dataclass
class HitRays:
    """Where each secondary ray comes from (arrays one entry per secondary ray, ``rays``
    wide, but ``source``: one per hit).

    ``hit_index`` is the primary ray i (the key of per-ray jitter), ``sample`` the sample q
    in 0..s-1 (padding rays repeat s - 1), ``real`` is False on padding, ``hit`` tells
    whether ray i hit at all (always: every slot holds a hit), ``point`` is the hit point,
    ``normal`` the unit normal turned towards the eye, ``record`` the grid record of the
    sphere the ray leaves. The per-ray fields are unevaluated: each is read from its hit
    slot's packet of 8 floats (one load a ray), evaluated with its caller's rays.
    """

    count: int  # primary rays
    hit_count: int  # primary rays that hit (the compacted hits)
    slots: int  # hit slots: hit_count rounded up (padded_hits)
    source: UInt32  # primary ray of each hit slot (slots wide)
    filled: Bool  # slot holds a hit (False: padding; slots wide)
    rays: int  # secondary rays (slots * stride)
    lane_rays: int  # rays a Dr.Jit lane traces (1, 4 or 8)
    per_hit: UInt32  # s, opaque
    stride: UInt32  # s rounded up to a multiple of lane_rays, opaque
    hit_index: UInt32
    sample: UInt32
    real: Bool
    hit: Bool
    point: Array3f
    normal: Array3f
    record: UInt32
    # Per hit slot, 8 floats: hit point, record (bits), eye-side normal, primary ray (bits);
    # read with slot_fields.
    packed: Float

    @property
    def fields(self) -> RayFields:
        """Every secondary ray's fields above, as one RayFields."""
        return RayFields(hit_index=self.hit_index, sample=self.sample, real=self.real,
                         point=self.point, normal=self.normal, record=self.record)  # fmt: skip

    def lane_fields(self, first: UInt32, count: int) -> list[RayFields]:
        """The fields of ``count`` consecutive rays from rays ``first``, all of one hit slot
        (a lane's rays), unevaluated: the slot is found and read once for all of them."""
        h, slot = Divisor(self.rays // self.slots).divmod(first)
        read, filled = slot_fields(self.packed, h), h < dr.opaque(UInt32, self.hit_count)
        return [_fields(read, filled, slot + q, self.per_hit) for q in range(count)]


@dataclass
class RayFields:
    """One secondary ray's origin data (see ``HitRays``)."""

    hit_index: UInt32
    sample: UInt32
    real: Bool
    point: Array3f
    normal: Array3f
    record: UInt32


def ray_fields(packed: Float, ray: UInt32, stride: int, per_hit: UInt32,
               hit_count: int) -> RayFields:  # fmt: skip
    """Fields of secondary rays ``ray`` from the hit slots' packets (``stride`` rays a slot)."""
    h, slot = Divisor(stride).divmod(ray)
    return _fields(slot_fields(packed, h), h < dr.opaque(UInt32, hit_count), slot, per_hit)


def _fields(read: tuple, filled: Bool, slot: UInt32, per_hit: UInt32) -> RayFields:
    """A ray's fields from its hit slot's packet (``read``: ``slot_fields``; ``filled``: the
    slot holds a hit) and its place ``slot`` in that hit's rays (``per_hit`` on: padding)."""
    p, normal, record, i = read
    real = (slot < per_hit) & filled  # False: padding
    q = dr.select(slot < per_hit, slot, per_hit - 1)
    return RayFields(hit_index=i, sample=q, real=real, point=p, normal=normal, record=record)


# Secondary traversals are traced, not frozen: their ray count follows the hit count, which
# is part of a frozen function's key, and a new recording at another size bakes other
# sizes into its kernels (Dr.Jit makes the changed ones opaque), so another light, cull
# range or sample count compiled kernels anew (tests/test_shadows.py, test_render_shading).
FREEZE_SECONDARY = False

_SLOT_FLOATS = 8  # a hit slot's packet: point, record (bits), normal, primary ray (bits)


def padded_hits(hit_count: int) -> int:
    """Hits rounded up to one of a few sizes (at most ~6 % more): the ray count is part of
    a frozen traversal's key, so frames whose hit counts differ a little replay the same
    recording instead of recording a new one."""
    step = max(64, 1 << max(hit_count.bit_length() - 5, 0))
    return -(-hit_count // step) * step


LANE_RAYS = (1, 4, 8)  # the rays a Dr.Jit lane may trace


def lane_rays_for(s: int, rays_per_lane: int) -> int:
    """Rays a lane traces for ``s`` rays a hit, at most ``rays_per_lane``: 8 only where
    s is a multiple of 8 and 4 only once s >= 4, so that padding idles few rays."""
    if rays_per_lane >= 8 and s % 8 == 0:
        return 8
    return 4 if rays_per_lane >= 4 and s >= 4 else 1


def hit_rays(hits: Hits, o: Array3f, d: Array3f, s: int, rays_per_lane: int = 4) -> HitRays:
    """The layout of ``s`` secondary rays per primary ray (see the module docstring)."""
    if rays_per_lane not in LANE_RAYS:
        raise ValueError(
            f"secondary rays: {rays_per_lane} rays per lane; expected one of {LANE_RAYS}"
        )
    if s < 1:
        raise ValueError(f"secondary rays: {s} per hit; expected >= 1")
    lane_rays = lane_rays_for(s, rays_per_lane)
    stride_n = -(-s // lane_rays) * lane_rays
    count = dr.width(hits.t)
    # The hits' fields in one kernel: the gathers below would evaluate each alone (each
    # normal component in a kernel of its own, every one fetching the spheres again).
    dr.eval(hits.t, hits.normal, hits.record, hits.hit)
    compact = dr.compress(hits.hit)
    hit_count = dr.width(compact)
    per_hit, stride = dr.opaque(UInt32, s), dr.opaque(UInt32, stride_n)
    if hit_count == 0:  # nothing to trace; callers return their no-hit values
        none, no, nowhere = dr.zeros(UInt32, 0), dr.zeros(Bool, 0), dr.zeros(Array3f, 0)
        return HitRays(count=count, hit_count=0, slots=0, source=none, filled=no, rays=0,
                       lane_rays=lane_rays, per_hit=per_hit, stride=stride, hit_index=none,
                       sample=none, real=no, hit=no, point=nowhere,
                       normal=nowhere, record=none, packed=Float())  # fmt: skip
    # Hit slots: the compacted hits, then copies of the last one (inactive) up to a size
    # that later frames are likely to share.
    slots = padded_hits(hit_count)
    slot_of_hit = dr.arange(UInt32, slots)
    filled = slot_of_hit < dr.opaque(UInt32, hit_count)
    last = dr.opaque(UInt32, hit_count - 1)  # opaque: a literal would compile per count
    source = dr.gather(UInt32, compact, dr.select(filled, slot_of_hit, last))
    # Per hit slot, once: its primary ray, hit point, eye-side normal and record, packed as
    # 8 floats, so that each secondary ray reads its slot's with one packet load (16
    # secondary rays a hit each gathering these from the primary arrays, scalar by scalar,
    # were the larger part of the shadow rays' set-up kernel).
    i = source
    view = dr.gather(Array3f, d, i)
    t = dr.gather(Float, dr.select(hits.hit, hits.t, 0.0), i)
    p = dr.fma(view, t, dr.gather(Array3f, o, i))
    normal = dr.gather(Array3f, hits.normal, i)
    normal = dr.select(dr.dot(normal, view) > 0, -normal, normal)  # the side the eye sees
    record = dr.gather(UInt32, hits.record, i)
    packed = dr.empty(Float, _SLOT_FLOATS * slots)  # the integers as float bit patterns
    slot_values = ArrayXf(p.x, p.y, p.z, dr.reinterpret_array(Float, record),
                          normal.x, normal.y, normal.z, dr.reinterpret_array(Float, i))  # fmt: skip
    dr.scatter(packed, slot_values, slot_of_hit)
    dr.eval(packed)
    # Per secondary ray: its slot's packet, its sample, whether it is real.
    f = ray_fields(packed, dr.arange(UInt32, slots * stride_n), stride_n, per_hit, hit_count)
    hit = Bool(True)  # every slot holds a hit (padding slots repeat the last one)
    return HitRays(count=count, hit_count=hit_count, slots=slots, source=source,
                   filled=filled, rays=slots * stride_n, lane_rays=lane_rays,
                   per_hit=per_hit, stride=stride, hit_index=f.hit_index, sample=f.sample,
                   real=f.real, hit=hit, point=f.point, normal=f.normal, record=f.record,
                   packed=packed)  # fmt: skip


def slot_fields(packed: Float, slot: UInt32) -> tuple[Array3f, Array3f, UInt32, UInt32]:
    """Hit point, eye-side normal, record and primary ray of hit slots ``slot`` (one
    packet load each, from ``HitRays.packed``), unevaluated."""
    v = dr.gather(ArrayXf, packed, slot, shape=(_SLOT_FLOATS, dr.width(slot)))
    point, normal = Array3f(v[0], v[1], v[2]), Array3f(v[4], v[5], v[6])
    return point, normal, dr.reinterpret_array(UInt32, v[3]), dr.reinterpret_array(UInt32, v[7])


def lane_slots(rays: HitRays) -> UInt32:
    """The hit slot of each Dr.Jit lane of ``rays.lane_rays`` rays (no lane mixes two)."""
    lane = dr.arange(UInt32, rays.rays // rays.lane_rays)
    return Divisor(rays.rays // rays.slots).quotient(lane * rays.lane_rays)


def trace_unoccluded(
    grid: SphereCenterGrid | StandardGrid,
    rays: HitRays,
    direction: Array3f,
    reach: Float,
    active: Bool,
    culling: bool = True,
    ranges: dict[int, tuple[float, float]] | None = None,
    range_macrocells: bool = True,
    frozen: bool = False,
    rays_at: RaysAt | None = None,
) -> Bool:
    """Per ray: True where no sphere (other than the one it leaves) lies within ``reach``.

    Inactive rays report False. ``direction`` must be unit length. Each lane traces its
    ``lane_rays`` rays as its own packet (for shadow rays faster here than lanes sharing a
    hit's whole frustum). ``frozen``: the traversal replayed from a recording
    (``traversal/frozen.py``); off by default, see :data:`FREEZE_SECONDARY`. ``rays_at``
    (``traversal.lane_frame.RaysAt``, the values of ``direction`` and ``reach``): lanes of 4
    or 8 rays make their rays in the traversal kernel instead of reading them from memory,
    and ``direction`` and ``reach`` are never stored (traced, not frozen).
    """
    reach = reach + dr.zeros(Float, rays.rays)
    origin, leaves = rays.point, rays.record
    if frozen:  # a recording's inputs: one entry a ray, in memory
        dr.eval(origin, direction, reach, active, leaves)
    elif rays.lane_rays > 1:
        # Every input of the traversal in one kernel: 4 or 8 rays a lane are gathered as
        # packets, and a gather from an unevaluated array evaluates it alone (each component
        # of each vector in a kernel of its own, recomputing the shared work: on JP8, 4x4 AO
        # rays spent as long in those kernels as in the traversal); with ``rays_at``, only
        # ``active`` is read from memory. The origin and the sphere left, shared by a lane's
        # rays, are read from the lane's hit slot instead of stored once a ray (JP8 4x4
        # shadow rays: their set-up 26.2 ms instead of 48.3).
        if rays_at is None:
            dr.eval(direction, reach, active)
        else:
            dr.eval(active)
        origin, _, leaves, _ = slot_fields(rays.packed, lane_slots(rays))
    # One ray a lane reads its inputs as they are made: left unevaluated, the rays are
    # generated inside the traversal kernel instead of written out and read back (AO 4x4
    # on JP8 at 1024^2, 2-core Zen 3: 0.966x the frame, 0.962-0.984, 9 interleaved frames).
    made = {}
    if rays_at is not None and not frozen and rays.lane_rays > 1:
        made["rays_at"] = rays_at
    cgt = trace_cgt_frozen if frozen else trace_cgt
    found = cgt(grid, origin, direction, active, rays_per_lane=rays.lane_rays,
                culling=culling, ranges=ranges, range_macrocells=range_macrocells,
                t_max=reach, ignore=leaves, any_hit=True, **made)  # fmt: skip
    # By record, not by id: an id is a masked gather a ray (a branch a lane on AVX2).
    return active & (found.record == NO_HIT)


def sum_per_hit(values: tuple[Float, ...], rays: HitRays) -> tuple[Float, ...]:
    """Sums of each array in ``values`` over every hit's samples, in sample order (one
    entry per hit slot; :func:`per_primary_ray` spreads them back).

    A loop over the samples (their count opaque) rather than a scatter-add, whose atomics
    add in whatever order the threads reach them (the last bit of a sum would vary from
    run to run), or a block reduction, which would bake the sample count into a kernel.
    """
    dr.eval(*values)
    first = dr.arange(UInt32, rays.slots) * rays.stride

    def body(q: UInt32, *sums: Float) -> tuple:
        out = tuple(
            total + dr.gather(Float, v, first + q) for total, v in zip(sums, values, strict=True)
        )
        return (q + 1, *out)

    n = rays.slots
    state = (dr.zeros(UInt32, n), *(dr.zeros(Float, n) for _ in values))
    _, *sums = dr.while_loop(
        state=state,
        cond=lambda q, *sums: q < rays.per_hit,
        body=body,
        labels=("q", *(f"sum{k}" for k in range(len(values)))),
    )
    return tuple(sums)


def per_primary_ray(value: Float, rays: HitRays, fill: float) -> Float:
    """A per-hit value (one entry per hit slot) as one per primary ray, ``fill`` where the
    ray hit nothing."""
    out = dr.full(Float, fill, rays.count)
    if rays.hit_count:
        dr.scatter(out, value, rays.source, rays.filled)
    return out


def hash01(k: UInt32, salt: UInt32) -> Float:
    """A float in [0, 1) from two integers (a 32-bit integer hash; reproducible)."""
    x = k * 0x9E3779B9 + salt
    x ^= x >> 16
    x *= 0x7FEB352D
    x ^= x >> 15
    x *= 0x846CA68B
    x ^= x >> 16
    return Float(x >> 8) * (1.0 / (1 << 24))


def stratum(q: UInt32, n: int) -> tuple[UInt32, UInt32]:
    """Cell (u, v) of sample q on an n x n grid of strata: for even n, in 2 x 2 blocks, so
    that the four rays one lane traces aim at a compact patch of the sampled domain."""
    if n % 2:
        qv, qu = Divisor(n).divmod(q)
        return qu, qv
    b, w = q >> 2, q & 3
    bv, bu = Divisor(n // 2).divmod(b)
    return 2 * bu + (w & 1), 2 * bv + (w >> 1)
