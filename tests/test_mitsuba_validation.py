"""Every traversal against Mitsuba 3 on the same rays (sphere shapes as ground truth).

Metric and tolerance (issue: image validation), per pixel of the 96x80 validation views
(cgt_drjit.validation): every hit/miss and particle-id difference must be a float32 tie
or graze as tests/hit_checks.py classifies them (measured: none, 100 % agreement on all
three scenes, every method and mapping); over pixels with the same particle, relative
depth error median <= 1e-6 (measured <= 8.3e-8, 12x) and max <= 1e-4 (measured <= 9.5e-6,
polydisperse, ~10x), depth within the per-ray float32 error model (hit_checks
MAX_T_MODEL; measured <= 0.67, the sum of both renderers' errors) and unit normals within
5e-3 (Euclidean; measured <= 4.9e-4, polydisperse, ~10x). The camera is kept close to
the data so that Mitsuba's own float32 error does not dominate.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hit_checks import MAX_T_MODEL, classify

from cgt_drjit.mitsuba_scene import build_scene, trace_mitsuba
from cgt_drjit.render import Settings, grid_for_method, render
from cgt_drjit.validation import SCENE_KINDS, _prepared

MEDIAN_REL_DEPTH = 1e-6
MAX_REL_DEPTH = 1e-4
MAX_NORMAL = 5e-3
WIDTH, HEIGHT = 96, 80


@cache
def mitsuba_view(kind: str):
    """The validation scene and camera, its float32 rays and Mitsuba's hits with normals."""
    ps, cam, _ = _prepared(kind, WIDTH, HEIGHT)
    rays = cam.generate_rays("scanline")
    o = np.stack([rays.o[i].numpy() for i in range(3)], 1).astype(np.float64)
    d = np.stack([rays.d[i].numpy() for i in range(3)], 1).astype(np.float64)
    return ps, cam, o, d, trace_mitsuba(build_scene(ps, "sphere"), o, d, normals=True)


@pytest.mark.parametrize("kind", SCENE_KINDS)
@pytest.mark.parametrize("method", ["cgt", "standard", "single"])
@pytest.mark.parametrize(("packet", "unroll"), [(2, 1), (4, 1), (8, 1), (16, 1), (2, 2), (8, 2)])
def test_matches_mitsuba_on_the_same_rays(kind, method, packet, unroll):
    """Metric and tolerance: the module docstring."""
    ps, cam, o, d, mit = mitsuba_view(kind)
    frame = render(
        grid_for_method(method).build(ps),
        cam,
        Settings(method=method, packet=packet, unroll=unroll),
    )
    a = classify(
        frame.ids.reshape(-1), frame.depth.reshape(-1), mit.ids, mit.t, o, d,
        ps.positions, ps.radii, normals=frame.normal.reshape(-1, 3), ref_normals=mit.normals,
    )  # fmt: skip
    assert a.hits > 0.1 * a.rays, "the camera should see plenty of particles"
    assert a.errors == 0, a
    assert a.median_rel_t <= MEDIAN_REL_DEPTH, a
    assert a.max_rel_t <= MAX_REL_DEPTH, a
    assert a.max_t_model <= MAX_T_MODEL, a
    assert a.max_normal <= MAX_NORMAL, a
