"""Mailboxing on the standard grid: a sphere met again in the next cells is not tested again.

The standard grid references a sphere in every cell its box overlaps, so both traversals
over it (single-ray DDA, CGT) meet the same sphere in several cells. Each lane keeps the
records it dealt with last (``intersect.Mailbox``) and passes over a reference found
there. Testing a sphere twice cannot change a nearest hit, so the hits must be
bit-identical with the mailbox on and off, the references a traversal meets must be the
same, and each of them is either tested (or culled) or counted as a mailbox skip.
"""

from __future__ import annotations

import numpy as np
import pytest
from hit_checks import compare_with_reference
from jit_checks import compiled_kernels

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.traversal import trace_cgt, trace_single_ray
from cgt_drjit.traversal.intersect import MAILBOX_SLOTS

# (packet P, unroll U, flat): CGT with P x P packets and U x U rays a lane; None: single ray.
METHODS = [None, (1, 1, True), (4, 1, True), (8, 1, False), (2, 2, True), (8, 2, False)]


def spanning_scene(seed: int = 0) -> ParticleSet:
    """Radii of 0.2 to 1.2 over cells of about 0.8: most spheres overlap 8 to 27 cells."""
    rng = np.random.default_rng(seed)
    return ParticleSet(rng.random((1500, 3)) * 12, rng.uniform(0.2, 1.2, 1500))


def cameras(ps: ParticleSet) -> list[Camera]:
    lo, hi = ps.bounds
    outside = Camera.auto_frame(lo, hi, 48, 40, azimuth=30, elevation=25)
    inside = Camera(origin=(6.0, 6.1, 5.9), target=(0.0, 1.0, 2.0), up=(0, 0, 1), fov=90,
                    width=40, height=32)  # fmt: skip
    return [outside, inside]


def trace(grid, camera: Camera, method, mailbox: int, stats: bool = True):
    """Hits of the valid rays (host copies) and the traversal statistics."""
    if method is None:
        rays = camera.generate_rays()
        hits = trace_single_ray(grid, rays.o, rays.d, rays.valid, stats=stats, mailbox=mailbox)
    else:
        packet, unroll, flat = method
        rays = camera.generate_rays("tile", packet, unroll)
        lanes = (packet // unroll) ** 2
        hits = trace_cgt(grid, rays.o, rays.d, rays.valid, packet_lanes=lanes, stats=stats,
                         rays_per_lane=unroll**2, flat=flat, mailbox=mailbox)  # fmt: skip
    valid = rays.valid.numpy()
    h = {k: v[valid] for k, v in hits.numpy().items()}
    h["o"] = np.stack([rays.o[i].numpy() for i in range(3)], 1)[valid]
    h["d"] = np.stack([rays.d[i].numpy() for i in range(3)], 1)[valid]
    return h, hits.stats


def test_00_spheres_span_several_cells():
    ps = spanning_scene()
    grid = StandardGrid.build(ps, lambda_=2.0)
    assert grid.n_refs / ps.n > 8


@pytest.mark.parametrize("method", METHODS)
def test_01_identical_hits_with_and_without_the_mailbox(method):
    ps = spanning_scene()
    grid = StandardGrid.build(ps, lambda_=2.0)
    for cam in cameras(ps):
        off, _ = trace(grid, cam, method, 0, stats=False)
        for slots in (1, MAILBOX_SLOTS):
            on, _ = trace(grid, cam, method, slots, stats=False)
            for key in ("ids", "t", "normal"):
                assert np.array_equal(on[key], off[key]), (slots, key)
        # ... and the hits are right (no difference but float32 ties/grazes).
        a = compare_with_reference(
            on["ids"], on["t"], on["o"], on["d"], ps.positions.astype(np.float64), ps.radii
        )
        assert a.errors == 0 and a.hits > 100, a


@pytest.mark.parametrize("method", METHODS)
def test_02_fewer_ray_sphere_tests_and_every_reference_accounted_for(method):
    ps = spanning_scene(2)
    grid = StandardGrid.build(ps, lambda_=2.0)
    tests = {0: 0, 1: 0, MAILBOX_SLOTS: 0}
    for cam in cameras(ps):
        _, off = trace(grid, cam, method, 0)
        _, on = trace(grid, cam, method, MAILBOX_SLOTS)
        _, one = trace(grid, cam, method, 1)
        assert off["mailbox_skips"] == 0
        # A skipped reference is no ray/sphere test. (A ring shorter than a cell's list
        # may catch nothing on a short walk, as for the eye inside the grid here.)
        assert 0 < on["ray_sphere_tests"] <= one["ray_sphere_tests"] <= off["ray_sphere_tests"]
        for slots, s in ((0, off), (1, one), (MAILBOX_SLOTS, on)):
            tests[slots] += s["ray_sphere_tests"]
        if method is None:
            # The same cells and references are walked; each is tested or skipped.
            for key in ("dda_cells", "rows", "cells"):
                assert on[key] == off[key], key
            assert on["ray_sphere_tests"] + on["mailbox_skips"] == off["ray_sphere_tests"]
        else:
            for key in ("slices", "slab_skips", "cells", "macrocell_skips"):
                assert on[key] == off[key], key
            # Visits are the references fetched: each is culled or tested, or (fetched
            # before) skipped by the mailbox.
            assert on["sphere_visits"] == on["culled"] + on["ray_sphere_tests"]
            assert on["sphere_visits"] + on["mailbox_skips"] == off["sphere_visits"]
            assert on["culled"] <= off["culled"]
    # Over both views: strictly fewer tests with a mailbox, and fewer with more slots.
    assert tests[MAILBOX_SLOTS] < tests[1] < tests[0]


def test_03_sphere_center_grid_has_no_mailbox():
    # Sphere-center grids file a sphere once: nothing to skip, the statistics unchanged.
    ps = spanning_scene(3)
    grid = SphereCenterGrid.build(ps)
    cam = cameras(ps)[0]
    for method in (None, (4, 1, True), (8, 2, False)):
        h0, s0 = trace(grid, cam, method, 0)
        h1, s1 = trace(grid, cam, method, MAILBOX_SLOTS)
        assert s1["mailbox_skips"] == 0 and s1 == s0
        assert np.array_equal(h0["ids"], h1["ids"]) and np.array_equal(h0["t"], h1["t"])


def test_04_other_camera_and_scene_compile_nothing():
    ps = spanning_scene(4)
    grid = StandardGrid.build(ps, lambda_=2.0)
    other = ParticleSet(np.random.default_rng(5).random((700, 3)) * 9, 0.4)
    other_grid = StandardGrid.build(other)
    assert other_grid.layout.dims != grid.layout.dims
    cam = cameras(ps)[0]
    cam2 = Camera(origin=(-20.0, 3, 4), target=(5.0, 5, 5), up=(0, 1, 0), fov=55, width=24,
                  height=20)  # fmt: skip

    def frames(grids, camera):
        def work():
            for g in grids:
                for stats in (False, True):
                    for method in (None, (4, 1, True), (8, 2, False)):
                        trace(g, camera, method, MAILBOX_SLOTS, stats)

        return work

    history, compiled = compiled_kernels(frames([grid], cam), frames([grid, other_grid], cam2))
    assert len(history) >= 6
    assert not compiled, f"{len(compiled)} kernels compiled for another camera/scene"
