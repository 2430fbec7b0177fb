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
) -> Float:
    """Fraction of the light that reaches each primary hit (1 where nothing is hit)."""
    s = samples_per_hit(light, n)
    if s == 0:
        return Float(1.0)
    count = dr.width(hits.t)
    ray = dr.arange(UInt32, count * s)
    per_hit = dr.opaque(UInt32, s)
    i = ray // per_hit
    q = ray - i * per_hit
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
        to_light = to_light + dr.zeros(Array3f, count * s)
        reach = Float(dr.inf)
    else:
        if isinstance(light, PointLight):
            target = dr.opaque(Array3f, list(light.position)) + dr.zeros(Array3f, count * s)
        else:
            side = dr.opaque(UInt32, n)
            qu, qv = _sample_cell(q, n)
            salt = dr.opaque(UInt32, seed & 0xFFFFFFFF)
            jitter_u = dr.select(side > 1, _hash01(ray, salt), 0.5)
            jitter_v = dr.select(side > 1, _hash01(ray, salt ^ 0x5BD1E995), 0.5)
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
    active = hit & (dr.dot(normal, to_light) > 0) & (weight > 0)

    # Four shadow rays per lane, each lane its own frustum (faster here than lanes sharing
    # the hit point's whole n x n frustum: 4x4 samples cost 7x an unshadowed frame, not 13x).
    lanes, unroll = (1, 4) if s >= 4 else (s, 1)
    shadow = trace_cgt(grid, p, to_light, active, lanes, culling, False, unroll,
                       ranges=ranges, t_max=reach, ignore=record, any_hit=True,
                       range_macrocells=range_macrocells)  # fmt: skip
    weight = dr.select(active, weight, 0.0)
    lit = dr.select(shadow.ids == NO_HIT, weight, 0.0)
    # Sums over each hit's samples by scatter-add (a block reduction would bake n into a
    # kernel; consecutive lanes share a target, which the local pre-reduction absorbs).
    total = dr.zeros(Float, count)
    reached = dr.zeros(Float, count)
    dr.scatter_reduce(dr.ReduceOp.Add, total, weight, i, mode=dr.ReduceMode.Local)
    dr.scatter_reduce(dr.ReduceOp.Add, reached, lit, i, mode=dr.ReduceMode.Local)
    return dr.select(total > 0, reached / total, 1.0)
