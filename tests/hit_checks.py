"""Shared comparison of a traversal's hits with the float64 brute-force oracle.

Differences that float32 arithmetic cannot avoid are classified, not ignored:

* a *tie*: both answers hit, and the float64 t of our sphere is within
  ``tie_rel`` (relative) of the oracle's nearest t;
* a *graze*: one answer misses, and the sphere the other hit passes the ray
  line within ``graze_rel * |o - c|`` of its radius (the float32 discriminant
  ``r^2 - |perp|^2`` carries an error of that order).

Every other difference is a real error. Depth is compared relative to t after
forgiving 8 float32 ulps of the scene's coordinates (the rounding of the inputs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cgt_drjit.reference import sphere_roots, trace_reference

NO_HIT = 0xFFFFFFFF


@dataclass
class Agreement:
    rays: int
    hits: int
    mismatched_hit_mask: int
    grazes: int
    mismatched_ids: int
    ties: int
    median_rel_t: float
    max_rel_t: float

    @property
    def errors(self) -> int:
        """Differences that are neither ties nor grazes."""
        return (self.mismatched_hit_mask - self.grazes) + (self.mismatched_ids - self.ties)


def _graze(o, d, c, r, graze_rel):
    f = o - c
    b = np.einsum("ij,ij->i", f, d)
    perp = np.linalg.norm(f - b[:, None] * d, axis=1)
    return np.abs(perp - r) <= graze_rel * np.linalg.norm(f, axis=1) + 1e-6 * r


def compare_with_reference(
    ids: np.ndarray,
    t: np.ndarray,
    o: np.ndarray,
    d: np.ndarray,
    positions: np.ndarray,
    radii: np.ndarray,
    tie_rel: float = 1e-4,
    graze_rel: float = 1e-5,
) -> Agreement:
    """Classify every difference between (ids, t) and the oracle on the same float rays."""
    o = np.asarray(o, np.float64)
    d = np.asarray(d, np.float64)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    ref = trace_reference(o, d, (positions, radii))
    ours_hit = ids != NO_HIT
    ref_hit = ref.ids >= 0
    mask_diff = ours_hit != ref_hit
    grazes = 0
    for sel, who in ((mask_diff & ours_hit, ids), (mask_diff & ref_hit, ref.ids)):
        if sel.any():
            k = who[sel].astype(np.int64)
            grazes += int(_graze(o[sel], d[sel], positions[k], radii[k], graze_rel).sum())
    both = ours_hit & ref_hit
    id_diff = both & (ids.astype(np.int64) != ref.ids)
    ties = 0
    if id_diff.any():
        k = ids[id_diff].astype(np.int64)
        t_ours = sphere_roots(o[id_diff] - positions[k], d[id_diff], radii[k])
        ties = int((np.abs(t_ours - ref.t[id_diff]) <= tie_rel * ref.t[id_diff]).sum())
    same = both & ~id_diff
    # float32 inputs carry an absolute error of a few ulps of the coordinates (|o - c| is
    # formed in float32), which dominates for short t (an eye inside a sphere); that part
    # is forgiven, the rest is measured relative to t.
    floor = (
        8 * np.finfo(np.float32).eps * max(float(np.abs(o).max()), float(np.abs(positions).max()))
    )
    err = np.maximum(np.abs(t[same] - ref.t[same]) - floor, 0.0)
    rel = err / np.maximum(ref.t[same], 1e-30)
    return Agreement(
        rays=len(ids),
        hits=int(ref_hit.sum()),
        mismatched_hit_mask=int(mask_diff.sum()),
        grazes=grazes,
        mismatched_ids=int(id_diff.sum()),
        ties=ties,
        median_rel_t=float(np.median(rel)) if rel.size else 0.0,
        max_rel_t=float(rel.max()) if rel.size else 0.0,
    )
