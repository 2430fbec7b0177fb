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
from .hit_rays import (
    RayFields,
    hash01,
    hit_rays,
    per_primary_ray,
    stratum,
    sum_per_hit,
    trace_unoccluded,
)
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

    samples = _LightSamples(light, n, seed, rays.per_hit)

    def rays_at(first: UInt32, count: int) -> tuple[tuple, tuple]:
        """Directions and reaches of a lane's shadow rays, made where they are traced."""
        made = [samples.towards(f)[:2] for f in rays.lane_fields(first, count)]
        return tuple(d for d, _ in made), tuple(t for _, t in made)

    # Direction and reach of every shadow ray, and the sample's unshadowed weight.
    to_light, reach, weight = samples.towards(rays.fields)
    active = rays.real & rays.hit & (dr.dot(rays.normal, to_light) > 0) & (weight > 0)
    # The weights with the rays' activity, in one kernel. Lanes of 4 or 8 rays make their
    # directions and reaches in the traversal kernel (``rays_at``) instead of reading them
    # back, so this kernel stores 5 bytes a ray, not 21 (JP8 4x4: 21-22 ms instead of
    # 31-38). Frames against the directions and reaches stored, 9 interleaved rounds, the
    # same images, 1024^2, 2-core Zen 3 EPYC, two runs: 8x8 samples JP8 0.950x and 0.959x,
    # Cylinder 0.892x and 0.925x, Bullet 0.957x, Thunder 0.978x; 4x4 samples within noise
    # (JP8 0.987x and 1.024x, Cylinder 0.943x and 0.967x, Bullet 0.974x, Thunder 1.032x):
    # the traversal kernel's extra arithmetic takes back most of what the stores cost.
    weight = dr.select(active, weight, 0.0)
    dr.eval(active, weight)

    # Four shadow rays per lane, each lane its own frustum (faster here than lanes sharing the
    # hit point's whole n x n frustum: 4x4 samples cost 7x an unshadowed frame, not 13x).
    open_ = trace_unoccluded(grid, rays, to_light, reach, active, culling, ranges,
                             range_macrocells, rays_at=rays_at)  # fmt: skip
    lit = dr.select(open_, weight, 0.0)
    total, reached = sum_per_hit((weight, lit), rays)
    return per_primary_ray(dr.select(total > 0, reached / total, 1.0), rays, 1.0)


class _LightSamples:
    """Where secondary rays aim: the light's n x n jittered samples (a rectangle), its
    position or its direction, as opaque values made once a frame, so that the shadow
    rays made in the traversal kernel (``rays_at``) add no constants of their own."""

    def __init__(self, light: Light, n: int, seed: int, per_hit: UInt32) -> None:
        self.light, self.n, self.per_hit = light, n, per_hit
        if isinstance(light, DirectionalLight):
            self.direction = dr.normalize(-dr.opaque(Array3f, list(light.direction)))
        elif isinstance(light, PointLight):
            self.position = dr.opaque(Array3f, list(light.position))
        else:
            self.side = dr.opaque(UInt32, n)
            self.salt = dr.opaque(UInt32, seed & 0xFFFFFFFF)
            self.centre = dr.opaque(Array3f, list(light.center))
            self.edge_u = dr.opaque(Array3f, list(light.edge_u))
            self.edge_v = dr.opaque(Array3f, list(light.edge_v))
            self.emit_normal = dr.normalize(dr.cross(self.edge_u, self.edge_v))

    def towards(self, f: RayFields) -> tuple[Array3f, Float, Float]:
        """Unit direction towards each ray's sample, its reach (just short of the light) and
        the sample's unshadowed weight (cos at the surface x cos at the light / r^2; 1 for
        a point or directional light), for secondary rays with fields ``f``."""
        width = dr.width(f.sample)
        if isinstance(self.light, DirectionalLight):
            return self.direction + dr.zeros(Array3f, width), Float(dr.inf), Float(1.0)
        if isinstance(self.light, PointLight):
            target = self.position + dr.zeros(Array3f, width)
        else:
            qu, qv = stratum(f.sample, self.n)
            sample = f.hit_index * self.per_hit + f.sample  # the jitter's key: the sample
            jitter_u = dr.select(self.side > 1, hash01(sample, self.salt), 0.5)
            jitter_v = dr.select(self.side > 1, hash01(sample, self.salt ^ 0x5BD1E995), 0.5)
            u = (Float(qu) + jitter_u) / Float(self.side) - 0.5
            v = (Float(qv) + jitter_v) / Float(self.side) - 0.5
            target = self.centre + self.edge_u * u + self.edge_v * v
        offset = target - f.point
        dist = dr.norm(offset)
        to_light = offset / dist
        reach = dist * (1.0 - 1e-5)
        weight = Float(1.0)
        if isinstance(self.light, RectangleLight):
            cos_light = dr.maximum(-dr.dot(self.emit_normal, to_light), 0.0)
            weight = dr.maximum(dr.dot(f.normal, to_light), 0.0) * cos_light / (dist * dist)
        return to_light, reach, weight
