"""Ray/sphere intersection in float32, written once for every traversal.

The formulation is the numerically robust one of Haines et al. ("Precision
Improvements for Ray/Sphere Intersection", Ray Tracing Gems, ch. 7): the
discriminant is computed from the distance of the centre to the ray line
(``r^2 - |f - (f.d) d|^2``) instead of ``b^2 - c``, which cancels
catastrophically when the eye is far from a small sphere, and the near root
is ``c / q`` so that it keeps its relative precision.

Directions must be unit length. A ray that starts inside a sphere reports
the exit point (the first root after ``t_min``).
"""

from __future__ import annotations

import drjit as dr
from drjit.llvm import Array3f, Bool, Float, UInt32


def intersect_sphere(
    o: Array3f, d: Array3f, center: Array3f, r: Float, t_min: Float | float = 0.0
) -> tuple[Bool, Float]:
    """Nearest root ``t > t_min`` of a unit-direction ray with a sphere (hit mask, t)."""
    f = o - center
    b = dr.dot(f, d)
    perp = f - b * d
    disc = r * r - dr.squared_norm(perp)
    hit = disc >= 0
    c = dr.squared_norm(f) - r * r
    q = -b - dr.copysign(dr.sqrt(dr.maximum(disc, 0.0)), b)
    t_near = c / q
    t_far = q
    t0 = dr.minimum(t_near, t_far)
    t1 = dr.maximum(t_near, t_far)
    t = dr.select(t0 > t_min, t0, t1)
    return hit & (t > t_min) & (q != 0), t


def keep_nearest(
    o: Array3f,
    d: Array3f,
    center: Array3f,
    r: Float,
    rec: UInt32,
    t_best: Float,
    best: UInt32,
    ignore: UInt32 | None = None,
) -> tuple[Float, UInt32]:
    """Test sphere ``rec`` against a ray; keep it if it is hit before ``t_best``.

    ``ignore`` names a record never to report (the sphere a shadow ray leaves).
    """
    hit, t = intersect_sphere(o, d, center, r)
    closer = hit & (t < t_best)
    if ignore is not None:
        closer &= rec != ignore
    return dr.select(closer, t, t_best), dr.select(closer, rec, best)


def sphere_normal(o: Array3f, d: Array3f, t: Float, center: Array3f) -> Array3f:
    """Unit outward normal of a sphere where the ray ``o + t d`` meets it.

    Formed as ``(o - c) + t d``, not ``(o + t d) - c``: the difference of the eye and a
    nearby centre is exact in float32, while the hit point ``o + t d`` far from the world
    origin is rounded to an ulp of its coordinates (0.06 at 1e6, a fifth of a small
    sphere's radius).
    """
    return dr.normalize(dr.fma(d, t, o - center))
