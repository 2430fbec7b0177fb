"""All traversals agree on the hit particle of every ray, except documented float ties.

A tie: two methods report different particles whose float64 ray distances differ by less
than 1e-4 relative (touching spheres of a lattice, seen edge-on); both are then correct.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.datasets import make_dataset
from cgt_drjit.reference import sphere_roots
from cgt_drjit.render import Settings, grid_for_method, trace

METHODS = {
    "cgt ray-lanes": Settings(method="cgt", packet=4, unroll=1),
    "cgt unrolled": Settings(method="cgt", packet=4, unroll=2),
    "cgt lane=packet": Settings(method="cgt", packet=2, unroll=2),
    "standard": Settings(method="standard", packet=8, unroll=2),
    "single": Settings(method="single", packet=4, unroll=1),
}
TIE_REL = 1e-4


def scenes():
    rng = np.random.default_rng(17)
    yield "polydisperse", ParticleSet(rng.random((1200, 3)) * 15, rng.uniform(0.1, 1.0, 1200))
    yield "jp8-analog", make_dataset("jp8", scale=0.004)


@pytest.mark.parametrize(("name", "ps"), list(scenes()))
def test_methods_agree_on_ids(name, ps):
    cam = Camera.auto_frame(*ps.bounds, 64, 48, azimuth=60, elevation=15)
    n = cam.width * cam.height
    ids = {}
    o = d = None
    for label, settings in METHODS.items():
        grid = grid_for_method(settings.method).build(ps)
        rays = cam.generate_rays("tile", settings.packet, settings.unroll)
        hits = trace(grid, rays.o, rays.d, rays.valid, settings)
        valid = rays.valid.numpy()
        pixel = rays.pixel.numpy()[valid]
        per_pixel = np.full(n, 0xFFFFFFFF, np.int64)
        per_pixel[pixel] = hits.ids.numpy()[valid]
        ids[label] = per_pixel
        if o is None:
            scan = cam.generate_rays("scanline")
            o = np.stack([scan.o[i].numpy() for i in range(3)], 1).astype(np.float64)
            d = np.stack([scan.d[i].numpy() for i in range(3)], 1).astype(np.float64)
    pos = ps.positions.astype(np.float64)
    for a, b in itertools.combinations(METHODS, 2):
        diff = ids[a] != ids[b]
        both = diff & (ids[a] != 0xFFFFFFFF) & (ids[b] != 0xFFFFFFFF)
        assert np.array_equal(diff, both), f"{a} vs {b}: one method hits where the other misses"
        if both.any():
            ia, ib = ids[a][both], ids[b][both]
            ta = sphere_roots(o[both] - pos[ia], d[both], ps.radii[ia])
            tb = sphere_roots(o[both] - pos[ib], d[both], ps.radii[ib])
            assert np.all(np.abs(ta - tb) <= TIE_REL * np.minimum(ta, tb)), f"{a} vs {b}"
        # Measured: no differing pixel at all between any two methods (both scenes).
        assert both.sum() <= 0.001 * n, f"{a} vs {b}: {both.sum()} ties"
    # The view must see particles (measured 705 and 409 hit pixels of 3072).
    assert all((v != 0xFFFFFFFF).sum() > 300 for v in ids.values())
