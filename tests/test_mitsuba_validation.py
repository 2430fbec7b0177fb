"""Every traversal against Mitsuba 3 on the same rays (sphere shapes as ground truth).

Metric and tolerance (issue: image validation): over all pixels the hit masks
agree on >= 99.9 %, over pixels both hit the particle ids agree on >= 99.9 %,
and the median relative depth error is <= 1e-5. The camera is kept close to the
data so that Mitsuba's own float32 error does not dominate.
"""

from __future__ import annotations

import numpy as np
import pytest

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.datasets import make_dataset
from cgt_drjit.mitsuba_scene import build_scene, trace_mitsuba
from cgt_drjit.render import Settings, grid_for_method, trace

HIT_MASK_AGREEMENT = 0.999
ID_AGREEMENT = 0.999
MEDIAN_REL_DEPTH = 1e-5


def _uniform() -> ParticleSet:
    rng = np.random.default_rng(21)
    return ParticleSet(rng.random((2500, 3)) * 20, 0.45, {"a": rng.random(2500)})


def _polydisperse() -> ParticleSet:
    rng = np.random.default_rng(22)
    return ParticleSet(rng.random((1500, 3)) * 20, rng.uniform(0.1, 1.0, 1500))


def _packed() -> ParticleSet:
    # The Cylinder analog's lattice wall, cut to a few thousand particles.
    ps = make_dataset("cylinder", scale=0.012, seed=3)
    return ps


SCENES = {"uniform": _uniform, "polydisperse": _polydisperse, "packed-analog": _packed}
_cache: dict[str, tuple] = {}


def prepared(kind: str):
    """Particles, a close camera, and Mitsuba's hits on its rays (built once per scene)."""
    if kind not in _cache:
        ps = SCENES[kind]()
        lo, hi = ps.bounds
        framed = Camera.auto_frame(lo, hi, 96, 80, azimuth=35, elevation=20)
        eye = np.asarray(framed.target) + 0.7 * (np.asarray(framed.origin) - framed.target)
        cam = Camera(tuple(eye), framed.target, framed.up, framed.fov, framed.fov_axis, 96, 80)
        rays = cam.generate_rays("scanline")
        o32 = np.stack([rays.o[i].numpy() for i in range(3)], 1).astype(np.float64)
        d32 = np.stack([rays.d[i].numpy() for i in range(3)], 1).astype(np.float64)
        mi_hits = trace_mitsuba(build_scene(ps, "sphere"), o32, d32)
        _cache[kind] = (ps, cam, mi_hits)
    return _cache[kind]


def our_hits(ps: ParticleSet, cam: Camera, method: str, packet: int):
    """(ids, t) per pixel in scanline order from the chosen traversal."""
    grid = grid_for_method(method).build(ps)
    rays = cam.generate_rays("tile", packet)
    hits = trace(grid, rays.o, rays.d, rays.valid, Settings(method=method, packet=packet))
    valid = rays.valid.numpy()
    pixel = rays.pixel.numpy()[valid]
    ids = np.full(cam.width * cam.height, -1, np.int64)
    t = np.full(cam.width * cam.height, np.inf)
    got = hits.ids.numpy()[valid].astype(np.int64)
    ids[pixel] = np.where(got == 0xFFFFFFFF, -1, got)
    t[pixel] = hits.t.numpy()[valid]
    return ids, t


@pytest.mark.parametrize("kind", list(SCENES))
@pytest.mark.parametrize("method", ["cgt", "standard", "single"])
@pytest.mark.parametrize("packet", [2, 4, 8, 16])
def test_matches_mitsuba_on_the_same_rays(kind, method, packet):
    ps, cam, ref = prepared(kind)
    ids, t = our_hits(ps, cam, method, packet)
    ours = ids >= 0
    assert ref.hit.sum() > 0.1 * ids.size, "the camera should see plenty of particles"
    mask_agreement = np.mean(ours == ref.hit)
    both = ours & ref.hit
    id_agreement = np.mean(ids[both] == ref.ids[both])
    same = both & (ids == ref.ids)
    rel_depth = np.median(np.abs(t[same] - ref.t[same]) / ref.t[same])
    assert mask_agreement >= HIT_MASK_AGREEMENT, mask_agreement
    assert id_agreement >= ID_AGREEMENT, id_agreement
    assert rel_depth <= MEDIAN_REL_DEPTH, rel_depth
