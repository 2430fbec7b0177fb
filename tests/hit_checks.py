"""Shared comparison of a traversal's hits with a reference on the same float32 rays.

The reference is the float64 brute-force oracle (``compare_with_reference``) or another
renderer's hits (``classify``). Differences that float32 arithmetic cannot avoid are
classified, not ignored:

* a *tie*: both answers hit, and the float64 t of our sphere is within ``tie_rel``
  (relative) of the float64 t of the reference's sphere;
* a *graze*: one answer misses, and the sphere the other hit passes the ray line within
  ``graze_rel * |o - c|`` of its radius (the float32 discriminant ``r^2 - |perp|^2``
  carries an error of that order);
* an *occluder graze*: both hit different spheres (not a tie), and one of the two only
  grazes the ray as above (e.g. the nearest sphere grazed and missed in float32, the ray
  going on to the sphere behind it): the same float32 limit with something behind.

Every other difference is a real error.

Depth, over the rays where both hit the same sphere, is measured against the reference's
own t with nothing forgiven: the oracle traces the very same float32 rays converted
exactly to float64, so ``median_rel_t`` is the plain median of ``|t - t_ref| / t_ref``.
Its maximum is ill-conditioned on some rays (an eye a hair from a sphere's surface,
where ``|o-c|^2 - r^2`` cancels; a graze, where the root's slope is unbounded), so the
maximum is also stated against a per-ray error model (``max_t_model``):

    |t - t_ref| <= k * eps32 * s,   s = t + |f| + (r^2 + |f| r) / sqrt(disc)
                                        + [t = c / q] (|f|^2 + r^2) / |q|

with f = o - c, ``disc = r^2 - |f - (f.u) u|^2`` and ``q = -(b + sign(b) sqrt(disc))``
from the robust root (Haines et al.): the rounding of f and f.u, of the discriminant
through its square root, and (where t is the root c / q) of c = |f|^2 - r^2, which
cancels for an eye a hair from the surface, inside or out. ``max_t_model`` is the largest
k over the rays, ``median_t_model`` its median.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cgt_drjit.reference import sphere_roots, trace_reference
from cgt_drjit.traversal import NO_HIT

EPS32 = float(np.finfo(np.float32).eps)

# Bounds on the per-ray error models, shared by the CGT and single-ray tests. Measured over
# every oracle comparison in tests/test_cgt.py and tests/test_single_ray.py plus 1400 random
# tiny scenes of their property tests (eyes inside and outside, both grids):
MAX_T_MODEL = 5.0  # max |t - t_ref| / (eps32 s): measured <= 0.58, ~9x
MEDIAN_T_MODEL = 3.0  # median of the same per scene: measured <= 0.36, ~8x
MAX_N_MODEL = 4.0  # max |n - n_ref| / (eps32 (|f| + t + s) / r): measured <= 0.39, ~10x


@dataclass
class Agreement:
    rays: int
    hits: int
    mismatched_hit_mask: int
    grazes: int
    mismatched_ids: int
    ties: int
    median_rel_t: float  # median |t - t_ref| / t_ref over rays with the same sphere
    max_rel_t: float  # the maximum of the same
    max_t_model: float  # max |t - t_ref| / (eps32 s) (see the module docstring)
    median_t_model: float  # the median of the same
    max_normal: float = 0.0  # max |n - n_ref| (Euclidean) where normals were given
    max_n_model: float = 0.0  # max |n - n_ref| / (eps32 (|f| + t + s) / r)
    occluder_grazes: int = 0  # id differences (not ties) where one sphere only grazes

    @property
    def errors(self) -> int:
        """Differences that are neither ties nor grazes."""
        return (self.mismatched_hit_mask - self.grazes) + (
            self.mismatched_ids - self.ties - self.occluder_grazes
        )


def _graze(o, d, c, r, graze_rel):
    f = o - c
    b = np.einsum("ij,ij->i", f, d)
    perp = np.linalg.norm(f - b[:, None] * d, axis=1)
    return np.abs(perp - r) <= graze_rel * np.linalg.norm(f, axis=1) + 1e-6 * r


def depth_error_scale(o: np.ndarray, d: np.ndarray, c: np.ndarray, r: np.ndarray, t: np.ndarray):
    """Per-ray scale s of the float32 error of t (module docstring); d is unit."""
    f = o - c
    b = np.einsum("ij,ij->i", f, d)
    ff = np.einsum("ij,ij->i", f, f)
    g = f - b[:, None] * d
    disc = r * r - np.einsum("ij,ij->i", g, g)
    sq = np.sqrt(np.maximum(disc, 0.0))
    q = -(b + np.where(b >= 0, sq, -sq))
    norm_f = np.sqrt(ff)
    with np.errstate(divide="ignore", invalid="ignore"):
        near_root = np.abs((ff - r * r) / q - t) <= np.abs(q - t)  # t is c / q, not q
        s = t + norm_f + (r * r + norm_f * r) / sq
        s = s + np.where(near_root, (ff + r * r) / np.abs(q), 0.0)
    return np.where(np.isfinite(s), s, np.inf)


def classify(
    ids: np.ndarray,
    t: np.ndarray,
    ref_ids: np.ndarray,
    ref_t: np.ndarray,
    o: np.ndarray,
    d: np.ndarray,
    positions: np.ndarray,
    radii: np.ndarray,
    tie_rel: float = 1e-4,
    graze_rel: float = 1e-5,
    normals: np.ndarray | None = None,
    ref_normals: np.ndarray | None = None,
) -> Agreement:
    """Classify every difference between (ids, t) and a reference (ref_ids, ref_t).

    ``ids`` use NO_HIT or -1 for a miss, ``ref_ids`` -1; t is the parameter along the
    normalised direction (the traversals' rays are unit to float32 rounding).
    """
    o = np.asarray(o, np.float64)
    d = np.asarray(d, np.float64)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    positions = np.asarray(positions, np.float64)
    radii = np.broadcast_to(np.asarray(radii, np.float64), (len(positions),))
    ids = np.where(ids == NO_HIT, -1, ids.astype(np.int64))
    ref_ids = np.asarray(ref_ids, np.int64)
    t = np.asarray(t, np.float64)
    ref_t = np.asarray(ref_t, np.float64)
    ours_hit = ids >= 0
    ref_hit = ref_ids >= 0
    mask_diff = ours_hit != ref_hit
    grazes = 0
    for sel, who in ((mask_diff & ours_hit, ids), (mask_diff & ref_hit, ref_ids)):
        if sel.any():
            k = who[sel]
            grazes += int(_graze(o[sel], d[sel], positions[k], radii[k], graze_rel).sum())
    both = ours_hit & ref_hit
    id_diff = both & (ids != ref_ids)
    ties = occluder_grazes = 0
    if id_diff.any():
        k, kr = ids[id_diff], ref_ids[id_diff]
        od, dd = o[id_diff], d[id_diff]
        t_ours = sphere_roots(od - positions[k], dd, radii[k])
        t_ref = sphere_roots(od - positions[kr], dd, radii[kr])
        tie = np.abs(t_ours - t_ref) <= tie_rel * t_ref
        graze = _graze(od, dd, positions[k], radii[k], graze_rel)
        graze |= _graze(od, dd, positions[kr], radii[kr], graze_rel)
        ties = int(tie.sum())
        occluder_grazes = int((graze & ~tie).sum())
    same = both & ~id_diff
    err = np.abs(t[same] - ref_t[same])
    rel = err / np.maximum(ref_t[same], 1e-30)
    k = ids[same]
    scale = depth_error_scale(o[same], d[same], positions[k], radii[k], ref_t[same])
    model = err / (EPS32 * scale)
    max_normal = max_n_model = 0.0
    if normals is not None and ref_normals is not None and same.any():
        dn = np.asarray(normals, np.float64)[same] - np.asarray(ref_normals, np.float64)[same]
        dn = np.linalg.norm(dn, axis=1)
        max_normal = float(dn.max())
        # n = normalize((o - c) + t d): the rounding of f and of t, over the radius.
        f_len = np.linalg.norm(o[same] - positions[k], axis=1)
        n_scale = (f_len + ref_t[same] + scale) / radii[k]
        max_n_model = float((dn / (EPS32 * n_scale)).max())
    return Agreement(
        rays=len(ids),
        hits=int(ref_hit.sum()),
        mismatched_hit_mask=int(mask_diff.sum()),
        grazes=grazes,
        mismatched_ids=int(id_diff.sum()),
        ties=ties,
        median_rel_t=float(np.median(rel)) if rel.size else 0.0,
        max_rel_t=float(rel.max()) if rel.size else 0.0,
        max_t_model=float(model.max()) if err.size else 0.0,
        median_t_model=float(np.median(model)) if err.size else 0.0,
        max_normal=max_normal,
        max_n_model=max_n_model,
        occluder_grazes=occluder_grazes,
    )


def compare_with_reference(ids: np.ndarray, t: np.ndarray, o: np.ndarray, d: np.ndarray,
                           positions: np.ndarray, radii: np.ndarray,
                           **tolerances: Any) -> Agreement:  # fmt: skip
    """Classify every difference between (ids, t) and the oracle on the same float rays.

    ``tolerances``: ``classify``'s ``tie_rel``, ``graze_rel`` and our ``normals`` (compared
    with the oracle's)."""
    o = np.asarray(o, np.float64)
    d = np.asarray(d, np.float64)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    ref = trace_reference(o, d, (positions, radii))
    return classify(ids, t, ref.ids, ref.t, o, d, positions, radii, ref_normals=ref.normals,
                    **tolerances)  # fmt: skip
