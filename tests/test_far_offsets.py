"""Every traversal on a scene and camera far from the world origin, against the float64 oracle.

Float32 coordinates of about 1e5 or 1e6 carry an ulp of 0.008 or 0.06, a sizeable part of
a sphere of radius 0.3. Nothing may depend on those absolute coordinates: a difference of
two nearby float32 values (eye - centre, eye - grid corner) is exact, so a traversal that
only forms such differences keeps the precision it has near the origin.

Tolerances (see hit_checks): no difference other than float32 ties and grazes; t within
median 1e-5 and at most 1e-3 relative of the oracle; unit normals, where the same sphere
as the oracle is hit, within 1e-3 (Euclidean) of the oracle's (about 1e-4 is seen at
every offset, 1.5e-2 at 1e5 with the hit point formed before the centre is subtracted).
"""

from __future__ import annotations

import numpy as np
import pytest
from hit_checks import compare_with_reference
from scenes import GRIDS, host

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.reference import trace_reference
from cgt_drjit.traversal import NO_HIT, trace_cgt, trace_single_ray

OFFSETS = [1e3, 1e5, 1e6]

# (method, grid, packet P, unroll U, flat): CGT with P x P packets and U x U rays a lane.
CGT_PACKETS = {"sphere-center": [(1, 1, True), (4, 1, True), (8, 1, False), (2, 2, True),
                                 (8, 2, True), (8, 4, False)],
               "standard": [(4, 1, True), (8, 2, True)]}  # fmt: skip
METHODS = [("cgt", g, *p) for g, packets in CGT_PACKETS.items() for p in packets] + [
    ("single", g, 0, 0, False) for g in GRIDS
]


def far_scene(offset: float, seed: int = 1) -> ParticleSet:
    """The issue's scene: 2,000 spheres of radius 0.3 in a 12^3 box, moved by ``offset``."""
    rng = np.random.default_rng(seed)
    return ParticleSet(rng.random((2000, 3)) * 12 + offset, 0.3)


def far_camera(ps: ParticleSet, w: int = 64, h: int = 48) -> Camera:
    lo, hi = ps.bounds
    return Camera.auto_frame(lo, hi, w, h, azimuth=30, elevation=25)


def trace(method: str, grid, camera: Camera, packet: int, unroll: int, flat: bool):
    """(ids, t, normal, o, d) of the valid rays."""
    if method == "single":
        rays = camera.generate_rays()
        hits = trace_single_ray(grid, rays.o, rays.d, rays.valid)
    else:
        rays = camera.generate_rays("tile", packet, unroll)
        lanes = (packet // unroll) ** 2
        hits = trace_cgt(
            grid, rays.o, rays.d, rays.valid, packet_lanes=lanes, rays_per_lane=unroll**2, flat=flat
        )
    h = hits.numpy()
    valid = rays.valid.numpy()
    o, d = host(rays.o)[valid], host(rays.d)[valid]
    return h["ids"][valid], h["t"][valid], h["normal"][valid], o, d


def normal_errors(ps: ParticleSet, ids, normal, o, d) -> np.ndarray:
    """Euclidean normal error per ray that hits the oracle's sphere."""
    ref = trace_reference(o, d, (ps.positions.astype(np.float64), ps.radii))
    same = (ids != NO_HIT) & (ids.astype(np.int64) == ref.ids)
    return np.linalg.norm(normal[same] - ref.normals[same], axis=1)


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize(("method", "grid_kind", "packet", "unroll", "flat"), METHODS)
def test_01_far_scene_and_camera_match_oracle(offset, method, grid_kind, packet, unroll, flat):
    ps = far_scene(offset)
    grid = GRIDS[grid_kind].build(ps)
    ids, t, normal, o, d = trace(method, grid, far_camera(ps), packet, unroll, flat)
    assert np.abs(o).min() > 0.5 * offset  # the eye is far from the origin too
    a = compare_with_reference(ids, t, o, d, ps.positions.astype(np.float64), ps.radii)
    assert a.hits > 500, a
    assert a.errors == 0, a
    assert a.median_rel_t <= 1e-5, a
    assert a.max_rel_t <= 1e-3, a
    err = normal_errors(ps, ids, normal, o, d)
    assert err.size > 400
    assert err.max() <= 1e-3, err.max()
