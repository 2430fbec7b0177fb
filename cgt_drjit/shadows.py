"""Shadows: from every hit point, a packet of shadow rays towards the light, traced by CGT.

The shadow rays of one hit point share it as their origin, so they form a packet
exactly as the paper's shadow packets do (the frustum's apex is the hit point); they
are any-hit rays limited to the light's distance, skipping the sphere they leave.

* point and directional lights: one ray per hit (hard shadows);
* rectangle light with ``n``: n x n stratified samples on the light, jittered per
  pixel (n = 1: the light's centre, a hard shadow). The visibility is the fraction of
  the light's unshadowed contribution (cos at the surface x cos at the light / r^2)
  that reaches the point; ``shade`` multiplies the exact unshadowed irradiance by it.
"""

from __future__ import annotations

import drjit as dr
from drjit.llvm import Array3f, Bool, Float, UInt32

from .grid import SphereCenterGrid, StandardGrid
from .shading import DirectionalLight, Headlight, Light, PointLight, RectangleLight
from .traversal import NO_HIT, Hits, trace_cgt


def samples_per_hit(light: Light, n: int) -> int:
    """Shadow rays per hit point: n^2 for a rectangle light, 1 for a point/directional one."""
    if n < 0:
        raise ValueError(f"shadows: {n} samples; expected n >= 0")
    if n == 0:
        return 0
    if isinstance(light, Headlight):
        raise ValueError("shadows need a light (point, directional or rectangle), not a headlight")
    return n * n if isinstance(light, RectangleLight) else 1


def _hash01(k: UInt32, salt: UInt32) -> Float:
    """A float in [0, 1) from two integers (a 32-bit integer hash; reproducible)."""
    x = k * 0x9E3779B9 + salt
    x ^= x >> 16
    x *= 0x7FEB352D
    x ^= x >> 15
    x *= 0x846CA68B
    x ^= x >> 16
    return Float(x >> 8) * (1.0 / (1 << 24))


def _sample_cell(q: UInt32, n: int) -> tuple[UInt32, UInt32]:
    """Cell (u, v) of sample q on the light's n x n grid: for even n, in 2 x 2 blocks, so
    that the four rays one lane traces aim at a compact patch of the light."""
    if n % 2:
        side = dr.opaque(UInt32, n)
        qv = q // side
        return q - qv * side, qv
    blocks = dr.opaque(UInt32, n // 2)
    b, w = q // 4, q % 4
    bv = b // blocks
    bu = b - bv * blocks
    return 2 * bu + (w & 1), 2 * bv + (w >> 1)


def shadow_visibility(
    grid: SphereCenterGrid | StandardGrid,
    hits: Hits,
    o: Array3f,
    d: Array3f,
    light: Light,
    n: int,
    seed: int = 0,
    culling: bool = True,
    ranges: dict[int, tuple[float, float]] | None = None,
    range_macrocells: bool = True,
    rays_per_lane: int = 4,
) -> Float:
    """Fraction of the light that reaches each primary hit (1 where nothing is hit).

    Layout: the shadow rays of hit i are rays ``i * stride .. i * stride + s - 1`` (s =
    :func:`samples_per_hit`). Once s >= 4, a Dr.Jit lane traces 4 consecutive rays (the
    mapping ``rays_per_lane=4``; 1 = a lane per ray, the reference the tests compare
    against) from one origin, the hit point of its first ray; so that no lane mixes two
    hit points, ``stride`` is s rounded up to a multiple of 4 and the padding rays are
    inactive copies of the hit's last sample (9 samples: 12 rays, 3 of them idle).
    The sums over a hit's samples run in sample order, so the result is deterministic
    and the same for either mapping.
    """
    if rays_per_lane not in (1, 4):
        raise ValueError(f"shadows: {rays_per_lane} rays per lane; expected 1 or 4")
    s = samples_per_hit(light, n)
    if s == 0:
        return Float(1.0)
    lane_rays = 4 if s >= 4 and rays_per_lane == 4 else 1
    stride_n = -(-s // lane_rays) * lane_rays
    count = dr.width(hits.t)
    ray = dr.arange(UInt32, count * stride_n)
    per_hit, stride = dr.opaque(UInt32, s), dr.opaque(UInt32, stride_n)
    i = ray // stride
    slot = ray - i * stride
    real = slot < per_hit  # False: padding that fills the hit's last lane
    q = dr.select(real, slot, per_hit - 1)
    hit = dr.gather(Bool, hits.hit, i)
    t = dr.gather(Float, dr.select(hits.hit, hits.t, 0.0), i)
    view = dr.gather(Array3f, d, i)
    p = dr.fma(view, t, dr.gather(Array3f, o, i))
    normal = dr.gather(Array3f, hits.normal, i)
    normal = dr.select(dr.dot(normal, view) > 0, -normal, normal)  # the side the eye sees
    record = dr.gather(UInt32, hits.record, i, hit)

    # Direction and reach of every shadow ray, and the sample's unshadowed weight.
    weight = Float(1.0)
    if isinstance(light, DirectionalLight):
        to_light = dr.normalize(-dr.opaque(Array3f, list(light.direction)))
        to_light = to_light + dr.zeros(Array3f, count * stride_n)
        reach = Float(dr.inf)
    else:
        if isinstance(light, PointLight):
            target = dr.opaque(Array3f, list(light.position)) + dr.zeros(Array3f, count * stride_n)
        else:
            side = dr.opaque(UInt32, n)
            qu, qv = _sample_cell(q, n)
            salt = dr.opaque(UInt32, seed & 0xFFFFFFFF)
            sample = i * per_hit + q  # the key of the jitter: the sample, not its slot
            jitter_u = dr.select(side > 1, _hash01(sample, salt), 0.5)
            jitter_v = dr.select(side > 1, _hash01(sample, salt ^ 0x5BD1E995), 0.5)
            u = (Float(qu) + jitter_u) / Float(side) - 0.5
            v = (Float(qv) + jitter_v) / Float(side) - 0.5
            centre = dr.opaque(Array3f, list(light.center))
            edge_u = dr.opaque(Array3f, list(light.edge_u))
            edge_v = dr.opaque(Array3f, list(light.edge_v))
            target = centre + edge_u * u + edge_v * v
        offset = target - p
        dist = dr.norm(offset)
        to_light = offset / dist
        reach = dist * (1.0 - 1e-5)
        if isinstance(light, RectangleLight):
            emit_normal = dr.normalize(dr.cross(edge_u, edge_v))
            cos_light = dr.maximum(-dr.dot(emit_normal, to_light), 0.0)
            weight = dr.maximum(dr.dot(normal, to_light), 0.0) * cos_light / (dist * dist)
    active = real & hit & (dr.dot(normal, to_light) > 0) & (weight > 0)

    # Four shadow rays per lane, each lane its own frustum (faster here than lanes sharing
    # the hit point's whole n x n frustum: 4x4 samples cost 7x an unshadowed frame, not 13x).
    shadow = trace_cgt(grid, p, to_light, active, rays_per_lane=lane_rays, culling=culling,
                       ranges=ranges, range_macrocells=range_macrocells, t_max=reach,
                       ignore=record, any_hit=True)  # fmt: skip
    weight = dr.select(active, weight, 0.0)
    lit = dr.select(shadow.ids == NO_HIT, weight, 0.0)
    total, reached = _sum_per_hit(weight, lit, count, per_hit, stride)
    return dr.select(total > 0, reached / total, 1.0)


def _sum_per_hit(
    weight: Float, lit: Float, count: int, per_hit: UInt32, stride: UInt32
) -> tuple[Float, Float]:
    """Sums of ``weight`` and ``lit`` over each hit's samples, in sample order.

    A loop over the samples (their count opaque) rather than a scatter-add, whose atomics
    add in whatever order the threads reach them (the last bit of a sum would vary from
    run to run), or a block reduction, which would bake the sample count into a kernel.
    """
    dr.eval(weight, lit)
    first = dr.arange(UInt32, count) * stride

    def body(q: UInt32, total: Float, reached: Float) -> tuple[UInt32, Float, Float]:
        total += dr.gather(Float, weight, first + q)
        reached += dr.gather(Float, lit, first + q)
        return q + 1, total, reached

    _, total, reached = dr.while_loop(
        state=(dr.zeros(UInt32, count), dr.zeros(Float, count), dr.zeros(Float, count)),
        cond=lambda q, total, reached: q < per_hit,
        body=body,
        labels=("q", "total", "reached"),
    )
    return total, reached
