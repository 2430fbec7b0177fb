"""Mitsuba 3 scenes of a ParticleSet and sensors of a Camera, and Mitsuba's hits for given rays
(the validation peer).

Two representations:

* ``"sphere"``: one ``sphere`` shape per particle, id ``p<index>``; precise (float32 with a
  careful solver) and fast enough up to ~10^4 particles (building 10^4 shapes takes ~1 s).
* ``"ellipsoids"``: one ``ellipsoids`` shape holding all particles (scales r, r, r, identity
  quaternions, ``extent`` 1 -- Mitsuba's default extent 3 makes each sphere 3x too large).
  It builds instantly for millions of particles, but (Mitsuba 3.9) it culls back faces -- a
  ray starting inside a sphere misses it -- and its hit distance loses accuracy as the
  distance grows in units of the radius (at 500 radii t is off by ~2 %, at 50 radii ~2e-4
  relative), so near misses between neighbours can pick another particle. Prefer spheres for
  depth comparisons and use ``origin_shift``.

Hits are mapped back to particle indices in input order: by shape id for spheres, by
``prim_index`` for ellipsoids.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import drjit as dr
import numpy as np

from .camera import Camera, CameraError
from .jsonfile import positive_int
from .particles import ParticleSet

VARIANT = "llvm_ad_rgb"
SPHERE_SHAPE_LIMIT = 20_000  # "auto" switches to the ellipsoids shape above this count
_ELLIPSOIDS_ID = "particles"


def ensure_variant() -> Any:
    """Import mitsuba with the ``llvm_ad_rgb`` variant active and return the module."""
    import mitsuba as mi

    if mi.variant() != VARIANT:
        mi.set_variant(VARIANT)
    return mi


def sensor(
    camera: Camera, near_clip: float = 0.01, far_clip: float = 10000.0, sample_count: int = 1
) -> dict[str, Any]:
    """Mitsuba 3 sensor dict (perspective, hdrfilm with a box filter) that traces our rays.

    With ``sample_count=1`` the sampler is ``stratified`` without jitter, so the one sample
    of every pixel lies at its centre and a render uses exactly generate_rays' rays (an
    ``independent`` sampler would jitter them across the pixel); a larger count gives an
    ``independent`` sampler. Mitsuba starts each ray at the near plane (see cgt_drjit.camera)
    and ends it at far_clip: raise far_clip for data more than 10^4 units away.
    """
    mi = ensure_variant()
    count = positive_int(sample_count, "to_mitsuba", "sample_count", CameraError)
    sampler: dict[str, Any] = (
        {"type": "stratified", "sample_count": 1, "jitter": False}
        if count == 1
        else {"type": "independent", "sample_count": count}
    )
    to_world = mi.ScalarTransform4f().look_at(
        origin=list(camera.origin), target=list(camera.target), up=list(camera.up)
    )
    if camera.orthographic:
        hx, _ = camera.half_extent()  # Mitsuba's film spans [-1, 1] x [-1/aspect, 1/aspect]
        projection = {"type": "orthographic", "to_world": to_world @ mi.ScalarTransform4f()
                      .scale([hx, hx, 1.0])}  # fmt: skip
    else:
        projection = {"type": "perspective", "fov": camera.fov, "fov_axis": camera.fov_axis,
                      "to_world": to_world}  # fmt: skip
    return {
        **projection,
        "near_clip": float(near_clip),
        "far_clip": float(far_clip),
        "film": {
            "type": "hdrfilm",
            "width": camera.width,
            "height": camera.height,
            "rfilter": {"type": "box"},
        },
        "sampler": sampler,
    }


def build_scene(particles: ParticleSet, shape: str = "auto") -> Any:
    """A Mitsuba scene with one sphere per particle (``shape`` = sphere|ellipsoids|auto)."""
    mi = ensure_variant()
    if shape == "auto":
        shape = "sphere" if particles.n <= SPHERE_SHAPE_LIMIT else "ellipsoids"
    if shape == "sphere":
        scene: dict[str, Any] = {"type": "scene"}
        centres = particles.positions.tolist()
        radii = np.asarray(particles.radii, dtype=np.float64).tolist()
        for i, (centre, radius) in enumerate(zip(centres, radii, strict=True)):
            scene[f"p{i}"] = {"type": "sphere", "center": centre, "radius": radius}
        return mi.load_dict(scene)
    if shape == "ellipsoids":
        data = np.zeros((particles.n, 10), dtype=np.float32)
        data[:, 0:3] = particles.positions
        data[:, 3:6] = np.asarray(particles.radii, dtype=np.float32)[:, None]
        data[:, 9] = 1.0  # quaternion (x, y, z, w) = identity
        return mi.load_dict(
            {
                "type": "scene",
                _ELLIPSOIDS_ID: {"type": "ellipsoids", "data": mi.TensorXf(data), "extent": 1.0},
            }
        )
    raise ValueError(f"build_scene: shape is {shape!r}; expected 'sphere', 'ellipsoids' or 'auto'")


class MitsubaHits(NamedTuple):
    """Mitsuba's nearest hit per ray; unpacks as (t, ids, hit, normals)."""

    t: np.ndarray  # float64 (M,), +inf on miss
    ids: np.ndarray  # int64 (M,), particle index, -1 on miss
    hit: np.ndarray  # bool (M,)
    normals: np.ndarray | None  # float64 (M, 3) unit, zeros on miss; None unless asked for


def _shape_table(scene: Any) -> tuple[np.ndarray, int | None]:
    """Registry id -> particle index for sphere shapes; the ellipsoids' registry id if any."""
    mi = ensure_variant()
    table: dict[int, int] = {}
    ellipsoids: int | None = None
    for s in scene.shapes():
        key = int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0])
        if s.is_ellipsoids():
            if ellipsoids is not None:
                raise ValueError("trace_mitsuba: a scene with one ellipsoids shape is expected")
            ellipsoids = key
            continue
        name = s.id()
        if not (name.startswith("p") and name[1:].isdigit()):
            raise ValueError(f"trace_mitsuba: shape {name!r} is not a particle (ids are p<index>)")
        table[key] = int(name[1:])
    lookup = np.full(max(table, default=0) + 2, -1, dtype=np.int64)
    for key, index in table.items():
        lookup[key] = index
    return lookup, ellipsoids


def _box_entry(o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Slab test in float64: the entry t >= 0 into [lo, hi] per ray; 0 where it misses."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t_lo, t_hi = (lo - o) * inv, (hi - o) * inv
    t_lo, t_hi = np.nan_to_num(t_lo, nan=-np.inf), np.nan_to_num(t_hi, nan=np.inf)
    near = np.minimum(t_lo, t_hi).max(axis=1)
    far = np.maximum(t_lo, t_hi).min(axis=1)
    entry = np.maximum(near, 0.0)
    return np.where(far >= entry, entry, 0.0)


def trace_mitsuba(
    scene: Any,
    origins: np.ndarray,
    directions: np.ndarray,
    origin_shift: bool = False,
    normals: bool = False,
) -> MitsubaHits:
    """Mitsuba's ``ray_intersect_preliminary`` on the given rays (cast to float32).

    With ``origin_shift`` each origin first moves (in float64) to just before its entry into
    the scene's bounding box and the offset is added back to t: far from the data this
    removes most of Mitsuba's float32 error. Directions are normalised (t is then a distance).
    """
    mi = ensure_variant()
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    o = np.broadcast_to(np.asarray(origins, dtype=np.float64).reshape(-1, 3), d.shape)
    offset = np.zeros(d.shape[0])
    if origin_shift:
        box = scene.bbox()
        lo, hi = np.array(box.min, dtype=np.float64), np.array(box.max, dtype=np.float64)
        back_off = 1e-3 * float(np.linalg.norm(hi - lo))  # stay outside spheres touching the box
        offset = np.maximum(_box_entry(o, d, lo, hi) - back_off, 0.0)
        o = o + offset[:, None] * d
    o32 = np.ascontiguousarray(o.T, dtype=np.float32)  # (3, M): contiguous rows
    d32 = np.ascontiguousarray(d.T, dtype=np.float32)
    ray = mi.Ray3f(mi.Point3f(*map(mi.Float, o32)), mi.Vector3f(*map(mi.Float, d32)))
    pi = scene.ray_intersect_preliminary(ray)
    n = None
    if normals:
        si = pi.compute_surface_interaction(ray)
        n = np.array(si.n, dtype=np.float64).reshape(3, -1).T
    t = np.array(pi.t, dtype=np.float64)
    key = np.array(dr.reinterpret_array(mi.UInt32, pi.shape), dtype=np.int64)
    prim = np.array(pi.prim_index, dtype=np.int64)
    hit = np.isfinite(t) & (key != 0)
    lookup, ellipsoids = _shape_table(scene)
    ids = np.full(t.shape, -1, dtype=np.int64)
    known = hit & (key < lookup.size)
    ids[known] = lookup[key[known]]
    if ellipsoids is not None:
        on_ellipsoids = hit & (key == ellipsoids)
        ids[on_ellipsoids] = prim[on_ellipsoids]
    hit &= ids >= 0
    t = np.where(hit, t + offset, np.inf)
    if n is not None:
        n = np.where(hit[:, None], n, 0.0)
    return MitsubaHits(t=t, ids=ids, hit=hit, normals=n)


def agreement(ids: np.ndarray, t: np.ndarray, ref_ids: np.ndarray, ref_t: np.ndarray) -> dict:
    """Image-level agreement of hits (ids -1 on a miss) with a reference on the same rays.

    ``hit_mask``: fraction of rays where both hit or both miss; ``same_id``: fraction of
    rays both hit on which the particle is the same; ``median_rel_depth``: median of
    |t - t_ref| / t_ref over rays with the same particle.
    """
    ours, theirs = ids >= 0, ref_ids >= 0
    both = ours & theirs
    same = both & (ids == ref_ids)
    rel = np.abs(t[same] - ref_t[same]) / ref_t[same]
    return {
        "rays": int(ids.size),
        "hits": int(theirs.sum()),
        "hit_mask": float(np.mean(ours == theirs)),
        "same_id": float(same.sum() / max(both.sum(), 1)),
        "median_rel_depth": float(np.median(rel)) if rel.size else 0.0,
    }
