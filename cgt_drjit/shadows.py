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
from drjit.llvm import Array3f, Float, UInt32

from .grid import SphereCenterGrid, StandardGrid
from .hit_rays import hash01, hit_rays, per_primary_ray, stratum, sum_per_hit, trace_unoccluded
from .shading import DirectionalLight, Headlight, Light, PointLight, RectangleLight
from .traversal import Hits


def samples_per_hit(light: Light, n: int) -> int:
    """Shadow rays per hit point: n^2 for a rectangle light, 1 for a point/directional one."""
    if n < 0:
        raise ValueError(f"shadows: {n} samples; expected n >= 0")
    if n == 0:
        return 0
    if isinstance(light, Headlight):
        raise ValueError("shadows need a light (point, directional or rectangle), not a headlight")
    return n * n if isinstance(light, RectangleLight) else 1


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
    rays_per_lane: int = 8,
) -> Float:
    """Fraction of the light that reaches each primary hit (1 where nothing is hit).

    Layout (``cgt_drjit.hit_rays``): the shadow rays of the h-th hit are rays ``h * stride
    .. h * stride + s - 1`` (s = :func:`samples_per_hit`). A Dr.Jit lane traces up to
    ``rays_per_lane`` consecutive rays from one origin, the hit point of its first ray: 8
    where s is a multiple of 8 (4 x 4 and 8 x 8 samples; two 2 x 2 blocks of strata, half or
    an eighth of the light), else 4 once s >= 4 (1 = a lane per ray, the reference the tests
    compare against; ``hit_rays`` refuses other counts). So that no lane mixes two hit
    points, ``stride`` is s rounded up to a multiple of the lane's rays and the padding rays
    are inactive copies of the hit's last sample (9 samples: 12 rays, 3 of them idle). 8
    rays a lane fetch and cull each sphere once for twice the rays of 4 (frames at 1024^2,
    2-core Zen 3, 8 interleaved rounds, the same images; 8 a lane over 4 a lane: 4x4 samples
    0.87x on Cylinder, 0.89x on Bullet, 0.96x on Thunder, but 1.08x on JP8, whose lanes of 8
    visit 1.44x the spheres of a lane of 4 (the frustum of half the light takes in more of a
    dense neighbourhood; on Cylinder 1.06x); 8x8 samples 0.83x on Cylinder, 0.90x on JP8;
    re-measured with lanes reading their origin once and any-hit rays not tracking t, 4 a
    lane over 8 at 4x4: JP8 0.948x, Cylinder 1.197x, Bullet 1.148x, Thunder 1.105x).
    The sums over a hit's samples run in sample order, so the result is deterministic and
    the same for every mapping.
    """
    s = samples_per_hit(light, n)
    if s == 0:
        return Float(1.0)
    rays = hit_rays(hits, o, d, s, rays_per_lane)
    if rays.hit_count == 0:
        return dr.full(Float, 1.0, rays.count)
    total_rays, per_hit, i, q = rays.rays, rays.per_hit, rays.hit_index, rays.sample
    p, normal = rays.point, rays.normal

    # Direction and reach of every shadow ray, and the sample's unshadowed weight.
    weight = Float(1.0)
    if isinstance(light, DirectionalLight):
        to_light = dr.normalize(-dr.opaque(Array3f, list(light.direction)))
        to_light = to_light + dr.zeros(Array3f, total_rays)
        reach = Float(dr.inf)
    else:
        if isinstance(light, PointLight):
            target = dr.opaque(Array3f, list(light.position)) + dr.zeros(Array3f, total_rays)
        else:
            side = dr.opaque(UInt32, n)
            qu, qv = stratum(q, n)
            salt = dr.opaque(UInt32, seed & 0xFFFFFFFF)
            sample = i * per_hit + q  # the key of the jitter: the sample, not its slot
            jitter_u = dr.select(side > 1, hash01(sample, salt), 0.5)
            jitter_v = dr.select(side > 1, hash01(sample, salt ^ 0x5BD1E995), 0.5)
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
    active = rays.real & rays.hit & (dr.dot(normal, to_light) > 0) & (weight > 0)
    # The weights with the traversal's inputs, in one kernel: evaluated later on their own,
    # they would repeat the light sampling (a 3.3M-ray kernel of 32 ms for 4x4 on JP8).
    weight = dr.select(active, weight, 0.0)
    dr.eval(to_light, reach, active, weight)

    # Four shadow rays per lane, each lane its own frustum (faster here than lanes sharing
    # the hit point's whole n x n frustum: 4x4 samples cost 7x an unshadowed frame, not 13x).
    open_ = trace_unoccluded(grid, rays, to_light, reach, active, culling, ranges,
                             range_macrocells)  # fmt: skip
    lit = dr.select(open_, weight, 0.0)
    total, reached = sum_per_hit((weight, lit), rays)
    return per_primary_ray(dr.select(total > 0, reached / total, 1.0), rays, 1.0)
