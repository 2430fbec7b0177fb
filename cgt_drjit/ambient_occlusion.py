"""Ambient occlusion: N x N cosine-weighted rays per primary hit, any hit within a reach D.

Definition (also the EXR ``AO`` channel): AO at a hit point is the fraction of its
cosine-weighted directions on the hemisphere about the normal (turned towards the eye)
that hit no sphere within the distance D of the point, the sphere the ray leaves not
counted. 1 means fully open; pixels that hit nothing get 1.

Sampling: the unit square is cut into n x n strata (for even n in 2 x 2 blocks, so the
four rays a Dr.Jit lane traces aim into one quadrant), each jittered by a hash of the
primary ray and the sample, mapped to the disk by Shirley and Chiu's concentric map (it
keeps the strata compact) and lifted to the hemisphere (Malley's method: cosine-weighted).
The rays are any-hit rays limited to D, laid out as the shadow rays are
(``cgt_drjit.hit_rays``) and traced one of two ways (:data:`AO_METHODS`, the same answer
for every ray): in two phases (``traversal/near_spheres.py``: each hit's spheres within
D + r in its hemisphere are listed once, then its rays are tested against that list, four
a Dr.Jit lane), or by the shadow rays' CGT kernel, one ray a lane (``AO_RAYS_PER_LANE``;
four a lane make a frustum as wide as the hemisphere). ``auto``, the default, takes the
lists where they were measured faster (from 4 rays a hit, D up to 6 r_max).

Sample sets: a frame traces ``sets`` sets of n x n samples, starting at set ``first_set``;
set k's offsets depend only on k, so K frames of one set each (``first_set`` 0..K-1) see
exactly the samples of one frame of K sets. :class:`AOAccumulator` uses that for
progressive rendering while the camera rests. n (of the same parity), the set, the seed
and D are all opaque: changing them compiles nothing.

=================  ======  =======  ====================================================
parameter          type    default  meaning
=================  ======  =======  ====================================================
n                  int     --       edge of the strata grid: n x n rays per set and hit
distance           float   --       D, the reach of the rays (world units; see
                                    :func:`default_ao_distance`)
sets               int     1        sample sets traced in this frame
first_set          int     0        index of the first set (progressive frames)
seed               int     0        decorrelates the jitter of different runs
=================  ======  =======  ====================================================

Example::

    rays = camera.generate_rays("tile", 2, 2)
    hits = trace(grid, rays.o, rays.d, rays.valid, Settings())
    ao = ambient_occlusion(grid, hits, rays.o, rays.d, 4, default_ao_distance(grid))
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import drjit as dr
import numpy as np
from drjit.llvm import Array3f, Bool, Float, UInt32

from .grid import SphereCenterGrid, StandardGrid
from .hit_rays import (
    FREEZE_SECONDARY,
    HitRays,
    hash01,
    hit_rays,
    lane_slots,
    per_primary_ray,
    slot_fields,
    stratum,
    sum_per_hit,
    trace_unoccluded,
)
from .int_division import Divisor
from .traversal import Hits
from .traversal.kernel_grid import kernel_grid
from .traversal.macrocell_skip import range_triples, skip_test
from .traversal.near_spheres import Origins, near_lists, trace_near

if TYPE_CHECKING:
    from .camera import Camera
    from .render import Frame, Settings

AO_DISTANCE_RADII = 4.0  # default D: 4 mean radii (two diameters)
MAX_AO_SAMPLES = 64  # n x n rays per set, at most 64 x 64
# One AO ray per Dr.Jit lane: AO rays of a hit spread over the whole hemisphere, so four in
# a lane (the shadow rays' mapping) make a wide frustum, and lanes whose rays disagree in
# sign on the major axis are traced again one ray a lane; on JP8 at 1024^2, 4 x 4 AO rays
# took about half the time with one ray a lane (experiments/bench/bench_ambient_occlusion.py).
AO_RAYS_PER_LANE = 1
# How AO rays are traced (``trace_ao_rays``): "lists", in two phases (each hit's nearby
# spheres listed once, then its rays tested against that list: traversal/near_spheres.py),
# or "cgt", each ray traversing the grid as a packet of its own. The same booleans either
# way; "lists" needs the sphere-center grid (the standard grid's AO rays take CGT). "auto"
# (the default) takes the lists where they were measured faster. JP8 at 1024^2, 2-core Zen
# 3, lists over CGT (the whole AO pass, 7 interleaved rounds, the same AO; two runs agree):
# 1x1 rays 2.06x (one list serves one ray), 2x2 0.84x, 3x3 0.57x, 4x4 0.385x, 8x8 0.26x at
# the default D; at 4x4, D = 2 radii 0.23x, 6 radii 0.65x, 8 radii 0.945x (near even; JP8's
# radii all equal r_max; the listed ball grows as D^3, a ray's cells as D).
AO_METHODS = ("auto", "lists", "cgt")
AO_METHOD = "auto"
LISTS_MIN_RAYS = 4  # auto: lists from this many rays a hit on ...
LISTS_MAX_DISTANCE_RADII = 6.0  # ... up to this reach, in r_max (known without a read)
AO_LIST_RAYS_PER_LANE = 4  # rays a lane tests against its hit's list (each sphere read once)
_SAMPLING_OPTIONS = ("sets", "first_set", "seed", "rays_per_lane", "key")  # ao_rays' keywords
_TRAVERSAL_OPTIONS = ("culling", "ranges", "range_macrocells", "frozen", "method")


@dataclass
class AORays:
    """The AO rays of a frame: layout, unit directions, reach D, and which are traced."""

    rays: HitRays
    direction: Array3f
    reach: Float
    active: Bool
    distance: float  # the reach D, on the host


_mean_radii: dict[int, float] = {}


def mean_radius(grid: SphereCenterGrid | StandardGrid) -> float:
    """Mean particle radius of a grid (computed once per grid, in float64)."""
    key = id(grid)
    if key not in _mean_radii:
        radii = grid.records.numpy().reshape(-1, 8)[: grid.n, 3]
        _mean_radii[key] = float(np.mean(radii, dtype=np.float64))
        weakref.finalize(grid, _mean_radii.pop, key, None)
    return _mean_radii[key]


def default_ao_distance(grid: SphereCenterGrid | StandardGrid) -> float:
    """D when none is given: ``AO_DISTANCE_RADII`` mean radii, the scale of the crevices
    between neighbours that AO is meant to show in dense particle data."""
    return AO_DISTANCE_RADII * mean_radius(grid)


def check_ao(n: int, distance: float | None, sets: int = 1, first_set: int = 0) -> None:
    """Refuse AO parameters that cannot work (one-line messages naming the value)."""
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_AO_SAMPLES:
        raise ValueError(f"ambient occlusion: n is {n!r}; expected an int in 0..{MAX_AO_SAMPLES}")
    if distance is not None and not (math.isfinite(distance) and distance > 0):
        raise ValueError(f"ambient occlusion: distance is {distance!r}; expected a number > 0")
    if isinstance(sets, bool) or not isinstance(sets, int) or sets < 1:
        raise ValueError(f"ambient occlusion: sets is {sets!r}; expected an int >= 1")
    if isinstance(first_set, bool) or not isinstance(first_set, int) or first_set < 0:
        raise ValueError(f"ambient occlusion: first_set is {first_set!r}; expected an int >= 0")


def cosine_hemisphere(u: Float, v: Float, normal: Array3f) -> Array3f:
    """Unit direction about ``normal`` with density cos / pi from (u, v) in [0, 1)^2.

    Concentric square-to-disk map (Shirley and Chiu 1997), lifted to the hemisphere, in
    the orthonormal frame of Duff et al. (2017), which has no singular normal.
    """
    a, b = dr.fma(u, 2.0, -1.0), dr.fma(v, 2.0, -1.0)
    wide = dr.abs(a) > dr.abs(b)
    radius = dr.select(wide, a, b)
    safe_a = dr.select(a == 0, 1.0, a)
    safe_b = dr.select(b == 0, 1.0, b)
    phi = dr.select(wide, (math.pi / 4) * b / safe_a, math.pi / 2 - (math.pi / 4) * a / safe_b)
    sin_phi, cos_phi = dr.sincos(phi)
    x, y = radius * cos_phi, radius * sin_phi
    z = dr.sqrt(dr.maximum(1.0 - dr.fma(x, x, y * y), 0.0))
    sign = dr.select(normal.z >= 0, 1.0, -1.0)
    k = -1.0 / (sign + normal.z)
    m = normal.x * normal.y * k
    t1 = Array3f(dr.fma(sign * normal.x * normal.x, k, 1.0), sign * m, -sign * normal.x)
    t2 = Array3f(m, dr.fma(normal.y * normal.y, k, sign), -normal.y)
    return dr.normalize(t1 * x + t2 * y + normal * z)


def ao_rays(
    hits: Hits,
    o: Array3f,
    d: Array3f,
    n: int,
    distance: float,
    sets: int = 1,
    first_set: int = 0,
    seed: int = 0,
    rays_per_lane: int = AO_RAYS_PER_LANE,
    key: UInt32 | None = None,
) -> AORays:
    """The ``sets * n * n`` AO rays of every primary hit (see the module docstring).

    Sample q of a hit (0 <= q < sets n^2) belongs to set ``first_set + q // n^2`` and to
    stratum ``q % n^2`` of it; its jitter is keyed by the primary ray's ``key`` (default:
    its index; ``render`` passes the pixel, so that any ray order gives the same image)
    and that global sample number, never by its slot in the layout.
    """
    check_ao(n, distance, sets, first_set)
    if n == 0:
        raise ValueError("ambient occlusion: n is 0 (AO off); nothing to trace")
    per_set = n * n
    rays = hit_rays(hits, o, d, sets * per_set, rays_per_lane)
    if rays.hit_count == 0:
        return AORays(rays=rays, direction=rays.point, reach=Float(float(distance)),
                      active=rays.real, distance=float(distance))  # fmt: skip
    _, cell = Divisor(per_set).divmod(rays.sample)
    global_sample = dr.opaque(UInt32, first_set * per_set) + rays.sample
    cu, cv = stratum(cell, n)
    salt = dr.opaque(UInt32, (seed * 0x27D4EB2F + 0x165667B1) & 0xFFFFFFFF)
    ray_key = rays.hit_index if key is None else dr.gather(UInt32, key, rays.hit_index)
    mixed = ray_key * 0x85EBCA6B + global_sample * 0xC2B2AE35
    side = Float(dr.opaque(UInt32, n))
    u = (Float(cu) + hash01(mixed, salt)) / side
    v = (Float(cv) + hash01(mixed, salt ^ 0x5BD1E995)) / side
    direction = cosine_hemisphere(u, v, rays.normal)
    reach = dr.opaque(Float, float(distance))
    return AORays(rays=rays, direction=direction, reach=reach, active=rays.real & rays.hit,
                  distance=float(distance))  # fmt: skip


def trace_ao_rays(grid: SphereCenterGrid | StandardGrid, ao: AORays, **traversal: Any) -> Bool:
    """Per AO ray: True where it hits no sphere within D (False on inactive rays).

    ``traversal``: ``method`` (:data:`AO_METHODS`, default :data:`AO_METHOD`), ``ranges``,
    and for CGT :func:`trace_unoccluded`'s ``culling``, ``range_macrocells`` and ``frozen``
    (here by default :data:`FREEZE_SECONDARY`); the lists have no frustum to cull by and
    are always traced.
    """
    stride = ao.rays.rays // max(ao.rays.slots, 1)  # rays a hit, with its layout's padding
    method = resolve_ao_method(traversal.pop("method", AO_METHOD), grid, stride, ao.distance)
    if method == "lists":
        open_ = _trace_ao_lists(grid, ao, traversal.get("ranges"))
        if open_ is not None:
            return open_  # else a reach that takes in much of the data: CGT below
    traversal.setdefault("frozen", FREEZE_SECONDARY)
    return trace_unoccluded(grid, ao.rays, ao.direction, ao.reach, ao.active, **traversal)


def resolve_ao_method(
    method: str, grid: SphereCenterGrid | StandardGrid, rays_per_hit: int, distance: float
) -> str:
    """ "lists" or "cgt" for ``method`` (see :data:`AO_METHODS`): the standard grid always
    takes CGT; "auto" takes the lists from LISTS_MIN_RAYS rays a hit (the slots of its
    layout) up to a reach of LISTS_MAX_DISTANCE_RADII times r_max (the listed box's
    margin; known on the host, where the mean radius would read every record back)."""
    if method not in AO_METHODS:
        raise ValueError(f"ambient occlusion: method {method!r}; expected one of {AO_METHODS}")
    if not isinstance(grid, SphereCenterGrid):
        return "cgt"
    if method == "auto":
        near = distance <= LISTS_MAX_DISTANCE_RADII * grid.r_max * (1 + 1e-6)
        return "lists" if rays_per_hit >= LISTS_MIN_RAYS and near else "cgt"
    return method


def _trace_ao_lists(
    grid: SphereCenterGrid, ao: AORays, ranges: dict[int, tuple[float, float]] | None
) -> Bool | None:
    """AO rays in two phases: each hit's candidate spheres, then its rays against them
    (None where the lists would not fit their memory budget: ``near_lists``)."""
    rays = ao.rays
    view = kernel_grid(grid)
    point, normal, leaves, _ = slot_fields(rays.packed, dr.arange(UInt32, rays.slots))
    origins = Origins(point=point, normal=normal, leaves=leaves)
    cache = grid.__dict__.setdefault("_near_capacity", {})
    lists = near_lists(view, origins, ao.distance, skip_test(view, range_triples(ranges)), cache)
    if lists is None:
        return None
    lane_rays = rays.lane_rays
    if lane_rays > 1:  # read as packets: in memory first, in one kernel
        dr.eval(ao.direction, ao.active)
    return trace_near(view, lists, lane_slots(rays), origins.point, ao.direction, ao.reach,
                      ao.active, lane_rays)  # fmt: skip


def ambient_occlusion(
    grid: SphereCenterGrid | StandardGrid,
    hits: Hits,
    o: Array3f,
    d: Array3f,
    n: int,
    distance: float,
    **options: Any,
) -> Float:
    """AO of every primary ray: the unoccluded fraction of its ``sets * n^2`` rays (1 on a
    miss). The sum runs in sample order, so the result is deterministic.

    ``options``: :func:`ao_rays`' ``sets``, ``first_set``, ``seed``, ``rays_per_lane`` and
    ``key``, and :func:`trace_ao_rays`' ``culling``, ``ranges``, ``range_macrocells`` and
    ``frozen`` (the traversal replayed, ``traversal/frozen.py``).
    """
    sampling = {k: options.pop(k) for k in _SAMPLING_OPTIONS if k in options}
    method = resolve_ao_method(options.get("method", AO_METHOD), grid,
                               sampling.get("sets", 1) * n * n, distance)  # fmt: skip
    if method == "lists":
        sampling.setdefault("rays_per_lane", AO_LIST_RAYS_PER_LANE)
    unknown = sorted(set(options) - set(_TRAVERSAL_OPTIONS))
    if unknown:
        raise TypeError(f"ambient_occlusion() got an unexpected keyword argument {unknown[0]!r}")
    rays = ao_rays(hits, o, d, n, distance, **sampling)
    if rays.rays.hit_count == 0:
        return dr.full(Float, 1.0, rays.rays.count)
    open_ = trace_ao_rays(grid, rays, **options)
    (count,) = sum_per_hit((dr.select(open_, 1.0, 0.0),), rays.rays)
    return per_primary_ray(count / Float(rays.rays.per_hit), rays.rays, 1.0)


class AOAccumulator:
    """Progressive AO: while the camera and settings rest, each frame adds new sample sets.

    ``add`` renders the next ``settings.ao_sets`` sets (``ao_set`` advanced past those
    already accumulated) and returns the running mean of the frames' RGB and AO, so K
    frames equal one frame of K times the samples up to float rounding. A change of the
    grid, the camera or any other setting starts over.

    Example::

        acc = AOAccumulator()
        for _ in range(8):  # while the viewer's camera does not move
            frame = acc.add(grid, camera, Settings(ao=4))
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget everything accumulated (the next ``add`` starts at the settings' set)."""
        self.frames = 0
        self._grid: SphereCenterGrid | StandardGrid | None = None
        self._key: tuple | None = None
        self._rgb: np.ndarray | None = None
        self._ao: np.ndarray | None = None

    def add(self, grid: SphereCenterGrid | StandardGrid, camera: Camera, settings: Settings
            ) -> Frame:  # fmt: skip
        """Render one more frame of new sample sets and return the accumulated frame."""
        from .render import render

        if settings.ao == 0:
            raise ValueError("AO accumulation: settings.ao is 0 (AO off)")
        key = (camera, replace(settings, ao_set=0))
        if grid is not self._grid or key != self._key:
            self.reset()
            self._grid, self._key = grid, key
        first = settings.ao_set + self.frames * settings.ao_sets
        frame = render(grid, camera, replace(settings, ao_set=first))
        if self._rgb is None:
            self._rgb = np.zeros(frame.rgb.shape, np.float64)
            self._ao = np.zeros(frame.ao.shape, np.float64)
        self._rgb += frame.rgb
        self._ao += frame.ao
        self.frames += 1
        return replace(frame, rgb=(self._rgb / self.frames).astype(np.float32),
                       ao=(self._ao / self.frames).astype(np.float32))  # fmt: skip
