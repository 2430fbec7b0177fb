"""Single-ray 3D-DDA baseline against the float64 oracle and against CGT, over both grids.

Tolerance (see hit_checks): the same particle id as the oracle except near-ties, where
the float64 t of our sphere lies within 1e-4 (relative) of the oracle's nearest t; a
hit/miss difference only for a graze (the sphere passes the ray line within 1e-5 |o - c|
of its radius). Depth against the oracle's own t, nothing forgiven: median relative error
<= 1e-6 (measured <= 7.3e-8, 14x), max relative error per test (stated at ``check_rays``),
and per ray t and normal within the hit_checks error models; normals also within 1e-3
(measured <= 2.8e-4, the far camera of test 08; 1.0e-4 elsewhere).
"""

from __future__ import annotations

from functools import partial

import drjit as dr
import numpy as np
import pytest
from drjit.llvm import Array3f, Bool
from hit_checks import MAX_N_MODEL, MAX_T_MODEL, MEDIAN_T_MODEL, classify, compare_with_reference
from hypothesis import HealthCheck, given, settings
from jit_checks import compiled_kernels
from scenes import GRIDS, TINY_SCENES, framing, host, tiny_camera, tiny_scene
from scenes import scene as shared_scene

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.traversal import NO_HIT, trace_cgt, trace_single_ray

# This file's scenes: 1,200 uniform spheres (test 10 needs its grid's dims to differ from
# the polydisperse scene's) and the 8^3 lattice (test 04's bounds were measured on it).
scene = partial(shared_scene, n_uniform=1200, lattice_edge=8)


def check_rays(
    ps: ParticleSet,
    grid,
    o: Array3f,
    d: Array3f,
    active: Bool | None = None,
    median_rel: float | None = 1e-6,
    max_rel: float = 3e-5,
):
    """Trace (o, d) and compare with the oracle on the same float32 rays; return the hits.

    ``max_rel``: measured <= 2.5e-6 (tests 01-03, 06, 08), so 3e-5 (12x) by default.
    """
    if active is None:
        active = dr.full(Bool, True, dr.width(d))
    hits = trace_single_ray(grid, o, d, active)
    h = hits.numpy()
    a = compare_with_reference(
        h["ids"], h["t"], host(o), host(d), ps.positions.astype(np.float64), ps.radii,
        normals=h["normal"],
    )  # fmt: skip
    assert a.errors == 0, a
    if median_rel is not None:
        assert a.median_rel_t <= median_rel, a
    assert a.max_rel_t <= max_rel, a
    assert a.median_t_model <= MEDIAN_T_MODEL and a.max_t_model <= MAX_T_MODEL, a
    assert a.max_n_model <= MAX_N_MODEL, a
    # Unit outward normals within 1e-3 of the oracle's where both hit the same sphere.
    assert a.max_normal <= 1e-3, a
    return a, h


def check(ps: ParticleSet, grid, camera: Camera, **bounds):
    rays = camera.generate_rays()
    return check_rays(ps, grid, rays.o, rays.d, rays.valid, **bounds)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
@pytest.mark.parametrize(
    "kind", ["uniform", "polydisperse", "single", "coincident", "flat", "lattice"]
)
def test_01_matches_oracle(grid_kind, kind):
    ps = scene(kind)
    grid = GRIDS[grid_kind].build(ps)
    a, _ = check(ps, grid, framing(ps, azimuth=30, elevation=25))
    assert a.hits > 0


@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_02_all_particles_in_one_cell(grid_kind):
    ps = scene("polydisperse", 2)
    grid = GRIDS[grid_kind].build(ps, lambda_=1e-4 / ps.n)
    assert grid.layout.dims == (1, 1, 1)
    check(ps, grid, framing(ps, azimuth=-60, elevation=10))


@pytest.mark.parametrize("grid_kind", list(GRIDS))
@pytest.mark.parametrize("kind", ["uniform", "polydisperse"])
def test_03_camera_inside_the_grid(grid_kind, kind):
    ps = scene(kind, 3)
    grid = GRIDS[grid_kind].build(ps)
    cam = Camera(origin=(6.0, 6.1, 5.9), target=(0.0, 1.0, 2.0), up=(0, 0, 1), fov=90,
                 width=40, height=30)  # fmt: skip
    a, _ = check(ps, grid, cam)
    assert a.hits > a.rays // 2


@pytest.mark.parametrize("grid_kind", list(GRIDS))
@pytest.mark.parametrize("kind", ["uniform", "polydisperse", "lattice"])
def test_04_axis_aligned_rays_with_zero_components(grid_kind, kind):
    ps = scene(kind, 4)
    grid = GRIDS[grid_kind].build(ps)
    lay = grid.layout
    # Origins outside, inside and exactly on cell walls; directions along axes and face
    # diagonals (exact zero components, some of them -0.0).
    rng = np.random.default_rng(4)
    lo, hi = np.asarray(lay.lo), np.asarray(lay.hi)
    walls = lo + lay.h * rng.integers(0, np.asarray(lay.dims) + 1, (64, 3))
    inner = lo + (hi - lo) * rng.random((64, 3))
    dirs = np.array(
        [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1],
         [1, 1, 0], [0, -1, 1], [-1, 0, -1], [-0.0, 1, -0.0], [1, 1, 1]], float
    )  # fmt: skip
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    o_list, d_list = [], []
    for origins in (walls, inner):
        for dv in dirs:
            back = origins - 30.0 * dv  # the same line started from outside the grid
            o_list += [origins, back]
            d_list += [np.broadcast_to(dv, origins.shape)] * 2
    o = np.concatenate(o_list).astype(np.float32)
    d = np.concatenate(d_list).astype(np.float32)
    assert (d == 0).any() and np.signbit(d[d == 0]).any()
    # Origins on cell walls inside spheres, a hair from their surface: max relative t
    # measured 5.5e-5; bound 1e-4 (the former bound without its floor; the per-ray model,
    # MAX_T_MODEL, is the tight check on these rays).
    a, _ = check_rays(ps, grid, Array3f(o.T), Array3f(d.T), max_rel=1e-4)
    assert a.hits > 0


@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_05_rays_that_miss_the_grid_and_inactive_lanes(grid_kind):
    ps = scene("uniform", 5)
    grid = GRIDS[grid_kind].build(ps)
    for target in ((60.0, 6, 6), (30.0, 60, 6)):  # looking away, looking past the grid
        cam = Camera(origin=(30.0, 6, 6), target=target, up=(0, 0, 1), fov=20, width=16,
                     height=16)  # fmt: skip
        rays = cam.generate_rays()
        h = trace_single_ray(grid, rays.o, rays.d, rays.valid).numpy()
        assert np.all(h["ids"] == NO_HIT) and np.all(np.isinf(h["t"]))
        assert np.all(h["normal"] == 0)
    rays = framing(ps).generate_rays()
    h = trace_single_ray(grid, rays.o, rays.d, dr.zeros(Bool, rays.count)).numpy()
    assert np.all(h["ids"] == NO_HIT)


def test_06_spheres_outside_the_grid_box_are_found():
    # A standard grid over the *centre* bounds: spheres stick out of its box, and rays
    # that graze them never enter the box.
    ps = scene("uniform", 6)
    sc = SphereCenterGrid.build(ps)
    # Built over the sphere-center grid's sorted records: its refs index those records.
    std = StandardGrid.build_from_records(sc.records, sc.layout, ps.n, ps.r_max)
    sc_ids = sc.ids.numpy()
    lo, hi = np.asarray(sc.layout.lo), np.asarray(sc.layout.hi)
    rng = np.random.default_rng(6)
    # Rays parallel to a face, just outside the box but within r_max of it.
    u = rng.random((400, 3))
    o = lo + (hi - lo) * u
    o[:, 2] = hi[2] + 0.5 * ps.r_max * rng.random(400)
    o[:, 0] = lo[0] - 5.0
    d = np.tile([1.0, 0.0, 0.0], (400, 1))
    for grid in (sc, std):
        hits = trace_single_ray(grid, Array3f(o.T.astype(np.float32)), Array3f(d.T), Bool(True))
        h = hits.numpy()
        if grid is std:  # records are in cell order here: map them back to input ids
            found = h["ids"] != NO_HIT
            h["ids"][found] = sc_ids[h["ids"][found]]
        a = compare_with_reference(
            h["ids"], h["t"], o, d, ps.positions.astype(np.float64), ps.radii
        )
        assert a.errors == 0 and a.hits > 20, a
        # Depth as check_rays: measured median 4.9e-8, max 2.4e-7.
        assert a.median_rel_t <= 1e-6 and a.max_rel_t <= 3e-6, a
        assert a.max_t_model <= MAX_T_MODEL, a


@pytest.mark.parametrize("grid_kind", list(GRIDS))
@pytest.mark.parametrize("kind", ["uniform", "polydisperse"])
def test_07_agrees_with_cgt(grid_kind, kind):
    """CGT as the reference: ids differ only on ties/grazes (hit_checks), and t within
    median 1e-7 and max 1e-6 relative. Measured: the same id on every ray and bit-identical
    t (both call intersect.keep_nearest on the same rays)."""
    ps = scene(kind, 7)
    grid = GRIDS[grid_kind].build(ps)
    rays = framing(ps, azimuth=120, elevation=-20).generate_rays("tile", 4)
    single = trace_single_ray(grid, rays.o, rays.d, rays.valid).numpy()
    cgt = trace_cgt(grid, rays.o, rays.d, rays.valid, packet_lanes=16).numpy()
    valid = rays.valid.numpy()
    cgt_ids = np.where(cgt["ids"] == NO_HIT, -1, cgt["ids"].astype(np.int64))[valid]
    a = classify(
        single["ids"][valid], single["t"][valid], cgt_ids, cgt["t"][valid],
        host(rays.o)[valid], host(rays.d)[valid], ps.positions, ps.radii,
    )  # fmt: skip
    assert a.errors == 0 and a.hits > 100, a
    assert a.mismatched_ids + a.mismatched_hit_mask <= 0.005 * a.rays, a
    assert a.median_rel_t <= 1e-7 and a.max_rel_t <= 1e-6, a


def test_08_far_camera():
    # 8x further away with an 8x narrower view: the entry shift keeps float32 precision.
    ps = scene("polydisperse", 8)
    cam = framing(ps, azimuth=10, elevation=80)
    far = Camera(origin=tuple(np.asarray(cam.origin) * 8 - 7 * np.asarray(cam.target)),
                 target=cam.target, up=cam.up, fov=cam.fov / 8, width=48, height=32)  # fmt: skip
    for kind in GRIDS.values():
        check(ps, kind.build(ps), far)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_09_statistics(grid_kind):
    ps = scene("uniform", 9)
    grid = GRIDS[grid_kind].build(ps)
    rays = framing(ps).generate_rays()
    plain = trace_single_ray(grid, rays.o, rays.d, rays.valid)
    assert plain.stats == {}
    on = trace_single_ray(grid, rays.o, rays.d, rays.valid, stats=True)
    assert np.array_equal(on.ids.numpy(), plain.ids.numpy())
    s = on.stats
    assert s["rays"] == rays.count
    assert 0 < s["rows"] <= s["cells"] and s["ray_sphere_tests"] > 0
    hits = int((plain.ids.numpy() != NO_HIT).sum())
    assert s["dda_cells"] >= hits  # every hit ray visited at least one cell
    if grid_kind == "standard":
        assert s["rows"] == s["cells"] <= s["dda_cells"]
    # Hits.record indexes the grid's records; ids are input order.
    record, ids = plain.record.numpy(), plain.ids.numpy()
    found = record != NO_HIT
    assert np.array_equal(found, ids != NO_HIT)
    expect = record[found] if grid_kind == "standard" else grid.ids.numpy()[record[found]]
    assert np.array_equal(ids[found], expect)


def test_10_other_camera_and_scene_compile_nothing():
    ps = scene("uniform", 10)
    grids = [SphereCenterGrid.build(ps), StandardGrid.build(ps)]
    rays = _rays(framing(ps))
    other = scene("polydisperse", 11)
    others = [
        SphereCenterGrid.build(other, lambda_=2.0),
        StandardGrid.build(other),
    ]
    assert others[0].layout.dims != grids[0].layout.dims
    cam2 = Camera(origin=(-20.0, 3, 4), target=(5.0, 5, 5), up=(0, 1, 0), fov=55, width=24,
                  height=20)  # fmt: skip
    rays2 = _rays(cam2)
    dr.eval(*rays, *rays2)

    def frames(grid_list, r):
        def work():
            for g in grid_list:
                for stats in (False, True):
                    trace_single_ray(g, *r, stats=stats).numpy()

        return work

    history, compiled = compiled_kernels(frames(grids, rays), frames(grids + others, rays2))
    assert len(history) >= 4
    assert not compiled, f"{len(compiled)} kernels compiled for another camera/scene"


def _rays(cam: Camera) -> tuple[Array3f, Array3f, Bool]:
    rays = cam.generate_rays()
    return rays.o, rays.d, rays.valid


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**TINY_SCENES)
def test_11_property_random_tiny_scenes(
    n, seed, spread, r_hi, poly, azimuth, elevation, inside, grid_kind
):
    ps = tiny_scene(n, seed, spread, r_hi, poly)
    grid = GRIDS[grid_kind].build(ps)
    cam = tiny_camera(ps, inside, azimuth, elevation)
    # Random eyes can sit a hair from a sphere's surface, where every ray's relative error
    # is ill-conditioned (raw median measured up to 2.2e-5 over 1400 draws): the per-ray
    # models bound these; max relative t measured <= 1.7e-4 (bound 1e-3, ~6x).
    check(ps, grid, cam, median_rel=None, max_rel=1e-3)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_12_scene_far_from_the_origin(grid_kind):
    """The uniform scene moved 1e3 away from the origin, the eye with it: the same bounds
    as at the origin (measured median 5.5e-8, max 3.2e-7 relative, model 0.47)."""
    base = scene("uniform")
    ps = ParticleSet(base.positions + 1e3, base.radii)
    check(ps, GRIDS[grid_kind].build(ps), framing(ps, azimuth=30, elevation=25))
