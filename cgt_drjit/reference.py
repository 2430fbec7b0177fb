"""Brute-force float64 ray/sphere oracle: every ray against every sphere, in numpy.

It is the ground truth the renderer and Mitsuba are both measured against, so it favours
precision over speed: the ray/sphere root uses the stable formulation of Haines et al.
("Precision Improvements for Ray/Sphere Intersection", Ray Tracing Gems, ch. 7), which keeps
its accuracy when the eye is far from the spheres (large |o - c|) and for grazing rays.

Conventions: a hit is the nearest root with ``t > t_min``. A ray starting inside a sphere
therefore hits that sphere's exit point (its normal points outward, along the ray). Equal t
goes to the lowest particle index. Directions need not be unit: t is the parameter of
``o + t d``. Normals are unit, world space, pointing out of the sphere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .particles import ParticleSet

_EPS = np.finfo(np.float64).eps


@dataclass
class ReferenceHits:
    """Nearest hit per ray: ``t`` (+inf on miss), ``ids`` (-1 on miss), unit ``normals``."""

    t: np.ndarray  # float64 (M,)
    ids: np.ndarray  # int64 (M,), particle index in input order
    normals: np.ndarray  # float64 (M, 3), zeros on miss

    @property
    def hit(self) -> np.ndarray:
        """Boolean hit mask."""
        return self.ids >= 0


def _spheres(
    spheres: ParticleSet | tuple[np.ndarray, np.ndarray | float],
) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(spheres, ParticleSet):
        centres, radii = spheres.positions, spheres.radii
    else:
        centres, radii = spheres
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    radii = np.broadcast_to(np.asarray(radii, dtype=np.float64), (centres.shape[0],))
    if not (np.isfinite(centres).all() and np.isfinite(radii).all() and (radii > 0).all()):
        raise ValueError("trace_reference: centres and radii must be finite, radii > 0")
    return centres, np.ascontiguousarray(radii)


def sphere_roots(f: np.ndarray, d: np.ndarray, r: np.ndarray, t_min: float = 0.0) -> np.ndarray:
    """Nearest root t > t_min of |f + t d| = r per row (f = o - c), +inf where none.

    With b = f.d and a = d.d the quadratic is a t^2 + 2 b t + (f.f - r^2) = 0. Its reduced
    discriminant b^2 - a c is evaluated as a (r^2 - |f - (b/a) d|^2), which does not cancel
    when |f| >> r; the roots are q / a and c / q with q = -(b + sign(b) sqrt(...)).
    """
    a = np.einsum("ij,ij->i", d, d)
    b = np.einsum("ij,ij->i", f, d)
    c = np.einsum("ij,ij->i", f, f) - r * r
    g = f - (b / a)[:, None] * d
    disc = r * r - np.einsum("ij,ij->i", g, g)
    root = np.sqrt(a * np.maximum(disc, 0.0))
    q = -(b + np.where(b >= 0, root, -root))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = np.where(q != 0, c / q, 0.0)
        t1 = q / a
    near, far = np.minimum(t0, t1), np.maximum(t0, t1)
    t = np.where(near > t_min, near, np.where(far > t_min, far, np.inf))
    return np.where(disc >= 0, t, np.inf)


def trace_reference(
    origins: np.ndarray,
    directions: np.ndarray,
    particles_or_centres_radii: ParticleSet | tuple[np.ndarray, np.ndarray | float],
    t_min: float = 0.0,
    ray_chunk: int = 512,
    sphere_chunk: int = 2048,
) -> ReferenceHits:
    """Nearest hit of every ray among all spheres (float64, O(rays x spheres)).

    ``origins`` and ``directions`` are (M, 3) (or one origin for all rays);
    ``particles_or_centres_radii`` is a ParticleSet or ``(centres (N, 3), radii (N,) or
    scalar)``. Work is chunked (ray_chunk x sphere_chunk pairs at a time) to bound memory: a
    cheap matrix-product bound selects candidate pairs, which are then solved exactly.
    """
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    o = np.broadcast_to(np.asarray(origins, dtype=np.float64).reshape(-1, 3), d.shape)
    centres, radii = _spheres(particles_or_centres_radii)
    a = np.einsum("ij,ij->i", d, d)
    if not (np.isfinite(o).all() and np.isfinite(d).all() and (a > 0).all()):
        raise ValueError("trace_reference: origins/directions must be finite, directions != 0")
    m = d.shape[0]
    best_t = np.full(m, np.inf)
    best_id = np.full(m, -1, dtype=np.int64)
    # Candidate bound on unit directions: |f|^2 - (f.u)^2 <= r^2 (the centre is within r of
    # the line) and -(f.u) + r > t_min |d| (the sphere is not wholly behind), with
    # f.f = o.o - 2 o.c + c.c from matrix products and a slack that covers their rounding.
    length = np.sqrt(a)
    u = d / length[:, None]
    cc_rr = np.einsum("ij,ij->i", centres, centres) - radii * radii
    minus_2c = -2.0 * centres
    minus_c = -centres
    for r0 in range(0, m, ray_chunk):
        rs = slice(r0, min(r0 + ray_chunk, m))
        o_c, u_c = o[rs], u[rs]
        oo = np.einsum("ij,ij->i", o_c, o_c)
        ou = np.einsum("ij,ij->i", o_c, u_c)
        t_lo = t_min * length[rs]
        for s0 in range(0, centres.shape[0], sphere_chunk):
            ss = slice(s0, min(s0 + sphere_chunk, centres.shape[0]))
            c_max = float(np.abs(centres[ss]).max())
            slack = 64 * _EPS * (float(oo.max()) + 3 * c_max * c_max + 1.0)
            b = u_c @ minus_c[ss].T  # f.u with f = o - c
            b += ou[:, None]
            line2 = o_c @ minus_2c[ss].T
            line2 += cc_rr[None, ss]
            line2 += oo[:, None]
            line2 -= b * b  # |f|^2 - (f.u)^2 - r^2
            near = line2 <= slack
            near &= b <= np.add.outer(-t_lo, radii[ss]) + np.sqrt(slack)
            ri, si = np.nonzero(near)
            if ri.size == 0:
                continue
            gi = si + s0
            gr = ri + r0
            t = sphere_roots(o[gr] - centres[gi], d[gr], radii[gi], t_min)
            keep = np.isfinite(t)
            gr, gi, t = gr[keep], gi[keep], t[keep]
            if gr.size == 0:
                continue
            order = np.lexsort((gi, t, gr))  # by ray, then t, then particle id
            gr, gi, t = gr[order], gi[order], t[order]
            first = np.ones(gr.size, dtype=bool)
            first[1:] = gr[1:] != gr[:-1]
            gr, gi, t = gr[first], gi[first], t[first]
            better = t < best_t[gr]  # equal t keeps the earlier (lower) id
            best_t[gr[better]] = t[better]
            best_id[gr[better]] = gi[better]
    normals = np.zeros((m, 3))
    hit = best_id >= 0
    if hit.any():
        idx = best_id[hit]
        n = o[hit] - centres[idx] + best_t[hit, None] * d[hit]
        normals[hit] = n / np.linalg.norm(n, axis=1, keepdims=True)
    return ReferenceHits(t=best_t, ids=best_id, normals=normals)
