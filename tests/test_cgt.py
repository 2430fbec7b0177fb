"""CGT packet traversal against the float64 oracle, across packet sizes, grids and cameras."""

from __future__ import annotations

import drjit as dr
import numpy as np
import pytest
from hit_checks import MAX_N_MODEL, MAX_T_MODEL, MEDIAN_T_MODEL, compare_with_reference
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from jit_checks import compiled_kernels
from scenes import GRIDS, TINY_SCENES, framing, host, scene, tiny_camera, tiny_scene

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.reference import trace_reference
from cgt_drjit.traversal import trace_cgt
from cgt_drjit.traversal.frustum import setup_packets


def trace(grid, camera: Camera, packet: int, culling: bool = True, stats: bool = False,
          unroll: int = 1, flat: bool = True):  # fmt: skip
    """CGT with P x P packets; ``unroll`` U > 1 traces U x U rays in each lane."""
    rays = camera.generate_rays("tile", packet, unroll)
    lanes = (packet // unroll) ** 2
    hits = trace_cgt(grid, rays.o, rays.d, rays.valid, packet_lanes=lanes,
                     rays_per_lane=unroll * unroll, culling=culling, stats=stats,
                     flat=flat)  # fmt: skip
    valid = rays.valid.numpy()
    o, d = host(rays.o)[valid], host(rays.d)[valid]
    h = hits.numpy()
    return h["ids"][valid], h["t"][valid], o, d, hits


def check(
    ps: ParticleSet,
    grid,
    camera: Camera,
    packet: int,
    culling=True,
    unroll=1,
    flat=True,
    median_rel: float | None = 1e-6,
    max_rel: float = 2e-5,
):
    """Trace and compare with the float64 oracle on the same float32 rays.

    Tolerance: no difference other than float32 ties/grazes (see hit_checks). Depth against
    the oracle's own t with nothing forgiven: median relative error <= ``median_rel``
    (measured <= 9.9e-8 over tests 01-08, 10x) and max <= ``max_rel`` (measured <= 2.2e-6,
    the 170 degree view of test 05; 6.2e-7 elsewhere; ~10x). Per ray, t and the normal
    within the hit_checks error models (MAX_T_MODEL, MEDIAN_T_MODEL, MAX_N_MODEL), which
    also bound eyes a hair from a sphere's surface, where |o-c|^2 - r^2 cancels in float32.
    """
    ids, t, o, d, hits = trace(grid, camera, packet, culling, unroll=unroll, flat=flat)
    normals = hits.numpy()["normal"][camera.generate_rays("tile", packet, unroll).valid.numpy()]
    agreement = compare_with_reference(
        ids, t, o, d, ps.positions.astype(np.float64), ps.radii, normals=normals
    )
    assert agreement.errors == 0, agreement
    if median_rel is not None:
        assert agreement.median_rel_t <= median_rel, agreement
    assert agreement.max_rel_t <= max_rel, agreement
    assert agreement.median_t_model <= MEDIAN_T_MODEL, agreement
    assert agreement.max_t_model <= MAX_T_MODEL, agreement
    assert agreement.max_n_model <= MAX_N_MODEL, agreement
    return agreement


@pytest.mark.parametrize("offset", [0.0, 1e3])
def test_00_the_checker_catches_depths_3e_6_too_far(offset):
    """The oracle's own answer rounded to float32 passes ``check``'s bounds; the same answer
    with every t inflated by 3e-6 (relative) fails them, also with the scene 1e3 away from
    the origin (where 8 ulps of the coordinates are 1e-3)."""
    base = scene("uniform")
    ps = ParticleSet(base.positions + offset, base.radii)
    rays = framing(ps, azimuth=30, elevation=25).generate_rays()
    o = np.stack([rays.o[i].numpy() for i in range(3)], 1).astype(np.float64)
    d = np.stack([rays.d[i].numpy() for i in range(3)], 1).astype(np.float64)
    pos = ps.positions.astype(np.float64)
    ref = trace_reference(o, d / np.linalg.norm(d, axis=1, keepdims=True), (pos, ps.radii))
    ids = np.where(ref.hit, ref.ids, 0xFFFFFFFF).astype(np.uint32)
    t = ref.t.astype(np.float32)
    good = compare_with_reference(ids, t, o, d, pos, ps.radii)
    assert good.errors == 0 and good.hits > 200
    assert good.median_rel_t <= 1e-6 and good.max_rel_t <= 2e-5, good
    assert good.median_t_model <= MEDIAN_T_MODEL and good.max_t_model <= MAX_T_MODEL, good
    bad = compare_with_reference(ids, t * np.float32(1 + 3e-6), o, d, pos, ps.radii)
    assert bad.errors == 0
    assert bad.median_rel_t > 1e-6, bad
    assert bad.median_t_model > MEDIAN_T_MODEL, bad


@pytest.mark.parametrize("grid_kind", list(GRIDS))
@pytest.mark.parametrize(
    "kind", ["uniform", "polydisperse", "single", "coincident", "flat", "lattice"]
)
@pytest.mark.parametrize("packet", [1, 2, 4, 8, 16])
def test_01_matches_oracle(grid_kind, kind, packet):
    ps = scene(kind)
    grid = GRIDS[grid_kind].build(ps)
    a = check(ps, grid, framing(ps, azimuth=30, elevation=25), packet)
    assert a.hits > 0


@pytest.mark.parametrize("grid_kind", list(GRIDS))
@pytest.mark.parametrize("kind", ["uniform", "polydisperse", "coincident", "flat", "lattice"])
@pytest.mark.parametrize(("packet", "unroll"), [(2, 2), (4, 2), (8, 2), (16, 2), (8, 4)])
def test_01b_unrolled_mapping_matches_oracle(grid_kind, kind, packet, unroll):
    ps = scene(kind)
    grid = GRIDS[grid_kind].build(ps)
    check(ps, grid, framing(ps, azimuth=30, elevation=25), packet, unroll=unroll)


@pytest.mark.parametrize(("packet", "unroll"), [(1, 1), (4, 1), (8, 1), (2, 2), (8, 2)])
@pytest.mark.parametrize("kind", ["uniform", "polydisperse", "single", "flat", "lattice"])
@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_01c_nested_loops_match_oracle(grid_kind, kind, packet, unroll):
    ps = scene(kind)
    cam = framing(ps, azimuth=30, elevation=25)
    grid = GRIDS[grid_kind].build(ps)
    check(ps, grid, cam, packet, unroll=unroll, flat=False)
    ids_flat, t_flat, *_ = trace(grid, cam, packet, unroll=unroll, flat=True)
    ids_nested, t_nested, *_ = trace(grid, cam, packet, unroll=unroll, flat=False)
    assert np.array_equal(ids_flat, ids_nested) and np.array_equal(t_flat, t_nested)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
@pytest.mark.parametrize(("packet", "unroll"), [(4, 1), (8, 2)])
def test_02_culling_does_not_change_hits(grid_kind, packet, unroll):
    """Frustum culling on vs off: bit-identical hits, and culling did cull spheres."""
    ps = scene("uniform", 3)
    grid = GRIDS[grid_kind].build(ps)
    cam = framing(ps)
    ids_on, t_on, *_, on = trace(grid, cam, packet, culling=True, stats=True, unroll=unroll)
    ids_off, t_off, *_, off = trace(grid, cam, packet, culling=False, stats=True, unroll=unroll)
    assert on.stats["culled"] > 0 and off.stats["culled"] == 0
    assert on.stats["ray_sphere_tests"] < off.stats["ray_sphere_tests"]
    assert (ids_on != 0xFFFFFFFF).sum() > 100
    assert np.array_equal(ids_on, ids_off) and np.array_equal(t_on, t_off)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
@pytest.mark.parametrize("packet", [1, 4, 8])
def test_03_camera_inside_the_grid(grid_kind, packet):
    ps = scene("uniform", 4)
    grid = GRIDS[grid_kind].build(ps)
    cam = Camera(origin=(6.0, 6.1, 5.9), target=(0.0, 1.0, 2.0), up=(0, 0, 1), fov=90,
                 width=32, height=24)  # fmt: skip
    check(ps, grid, cam, packet)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_04_axis_aligned_rays_with_zero_components(grid_kind):
    ps = scene("lattice")
    grid = GRIDS[grid_kind].build(ps)
    # Odd image: the central row/column of rays have direction components of exactly 0.
    cam = Camera(origin=(2.25, 2.25, 30.0), target=(2.25, 2.25, 0.0), up=(0, 1, 0), fov=12,
                 width=33, height=33)  # fmt: skip
    rays = cam.generate_rays("tile", 4)
    dx = rays.d.x.numpy()
    assert (dx == 0).any()
    for packet in (1, 4, 8):
        check(ps, grid, cam, packet)


@pytest.mark.parametrize(("packet", "unroll"), [(8, 1), (16, 1), (8, 2), (16, 4)])
def test_05_packets_whose_rays_differ_in_sign_on_the_major_axis(packet, unroll):
    ps = scene("uniform", 5)
    grid = SphereCenterGrid.build(ps)
    # A 170 degree view of odd size: the central packet spans the image centre line.
    cam = Camera(origin=(6.0, 6.0, 6.0), target=(6.0, 0.0, 6.0), up=(0, 0, 1), fov=170,
                 width=20, height=20)  # fmt: skip
    rays = cam.generate_rays("tile", packet, unroll)
    enlarge = dr.opaque(dr.llvm.Float, grid.r_max)
    g = grid.layout.kernel_params()
    frustum = setup_packets(rays.o, rays.d, rays.valid, packet * packet, g, enlarge)
    assert not frustum.coherent.numpy().all(), "the test needs incoherent packets"
    check(ps, grid, cam, packet, unroll=unroll)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_06_rays_that_miss_or_look_away(grid_kind):
    ps = scene("uniform", 6)
    grid = GRIDS[grid_kind].build(ps)
    away = Camera(origin=(30.0, 6, 6), target=(60.0, 6, 6), up=(0, 0, 1), fov=40, width=16,
                  height=16)  # fmt: skip
    ids, t, *_ = trace(grid, away, 4)
    assert np.all(ids == 0xFFFFFFFF) and np.all(np.isinf(t))
    beside = Camera(origin=(30.0, 6, 6), target=(30.0, 60, 6), up=(0, 0, 1), fov=20, width=16,
                    height=16)  # fmt: skip
    ids, *_ = trace(grid, beside, 4)
    assert np.all(ids == 0xFFFFFFFF)


def test_07_far_camera_grazing_rays():
    ps = scene("polydisperse", 7)
    grid = SphereCenterGrid.build(ps)
    cam = framing(ps, w=48, h=48, azimuth=10, elevation=80)
    far = Camera(origin=tuple(np.asarray(cam.origin) * 8 - 7 * np.asarray(cam.target)),
                 target=cam.target, up=cam.up, fov=cam.fov / 8, width=48, height=48)  # fmt: skip
    check(ps, grid, far, 8)


@pytest.mark.parametrize("lambda_", [0.25, 1.0, 4.0])
@pytest.mark.parametrize("macrocell", [1, 6])
def test_08_resolution_and_macrocell_parameters(lambda_, macrocell):
    ps = scene("polydisperse", 8)
    grid = SphereCenterGrid.build(ps, lambda_=lambda_, macrocell=macrocell)
    check(ps, grid, framing(ps), 4)


def test_09_statistics_are_consistent_and_off_by_default():
    ps = scene("uniform", 9)
    grid = SphereCenterGrid.build(ps)
    cam = framing(ps)
    *_, plain = trace(grid, cam, 4)
    assert plain.stats == {}
    *_, on = trace(grid, cam, 4, stats=True)
    *_, off = trace(grid, cam, 4, culling=False, stats=True)
    s = on.stats
    assert s["sphere_visits"] == s["culled"] + s["ray_sphere_tests"]
    assert s["culled"] > 0 and off.stats["culled"] == 0
    assert s["packet_sphere_tests"] <= s["sphere_visits"]
    assert s["packets"] == cam.ray_count("tile", 4) // 16


def test_10_second_frame_and_other_scene_compile_nothing():
    ps = scene("uniform", 10)
    grid = SphereCenterGrid.build(ps)
    std = StandardGrid.build(ps)

    def first_frames():
        for g in (grid, std):
            trace(g, framing(ps), 4)
            trace(g, framing(ps), 8)
            trace(g, framing(ps), 8, stats=True)
            trace(g, framing(ps), 8, unroll=2)
            trace(g, framing(ps), 8, unroll=2, flat=False)

    other = scene("polydisperse", 11)
    other_grid = SphereCenterGrid.build(other, lambda_=2.0)
    other_std = StandardGrid.build(other)
    cam2 = Camera(origin=(-20.0, 3, 4), target=(5.0, 5, 5), up=(0, 1, 0), fov=55, width=24,
                  height=20)  # fmt: skip

    def second_frames():
        for g in (grid, std, other_grid, other_std):
            trace(g, cam2, 4)
            trace(g, cam2, 8)
            trace(g, cam2, 8, stats=True)

    history, compiled = compiled_kernels(first_frames, second_frames)
    assert history
    assert not compiled, f"{len(compiled)} kernels compiled for another camera/scene/packet"


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**TINY_SCENES, packet=st.sampled_from([1, 2, 4, 8]), unroll=st.sampled_from([1, 2]))
def test_11_property_random_tiny_scenes(
    n, seed, spread, r_hi, poly, azimuth, elevation, packet, unroll, inside, grid_kind
):
    ps = tiny_scene(n, seed, spread, r_hi, poly)
    grid = GRIDS[grid_kind].build(ps)
    cam = tiny_camera(ps, inside, azimuth, elevation)
    # Random eyes can sit a hair inside or outside a sphere, where the relative error of
    # every ray is ill-conditioned (raw median measured up to 1.1e-4 over 1400 draws): the
    # per-ray models bound these; max relative t measured <= 1.7e-4 (bound 1e-3, ~6x).
    check(ps, grid, cam, packet, unroll=min(unroll, packet), median_rel=None, max_rel=1e-3)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_12_scene_far_from_the_origin(grid_kind):
    """The uniform scene moved 1e3 away from the origin, the eye with it: the same bounds
    as at the origin (measured median 5.3e-8, max 3.3e-7 relative, model 0.40)."""
    base = scene("uniform")
    ps = ParticleSet(base.positions + 1e3, base.radii)
    grid = GRIDS[grid_kind].build(ps)
    check(ps, grid, framing(ps, azimuth=30, elevation=25), 4)


@pytest.mark.parametrize("grid_kind", list(GRIDS))
def test_13_runs_cut_at_macrocells_hit_the_same(grid_kind):
    """A row of a slice's cells as one run (the default) or cut at macrocells with each
    macrocell's count tested (``run_macrocells``, range culling's form): the same hits on
    scenes with empty macrocells (two clusters far apart, a flat layer), in every loop form;
    only the cut form counts macrocell skips."""
    rng = np.random.default_rng(5)
    clusters = ParticleSet(np.concatenate([rng.random((600, 3)) * 4,
                                           rng.random((600, 3)) * 4 + 20]), 0.3)  # fmt: skip
    for ps in (clusters, scene("flat"), scene("uniform")):
        grid = GRIDS[grid_kind].build(ps, macrocell=2)
        rays = framing(ps, 64, 48).generate_rays("tile", 4, 2)
        for mapping in ({"rays_per_lane": 4}, {"packet_lanes": 4, "rays_per_lane": 4},
                        {"rays_per_lane": 4, "flat": True}):  # fmt: skip
            runs = {cut: trace_cgt(grid, rays.o, rays.d, rays.valid, stats=True,
                                   run_macrocells=cut, **mapping)
                    for cut in (False, True)}  # fmt: skip
            assert np.array_equal(runs[False].ids.numpy(), runs[True].ids.numpy())
            assert np.array_equal(runs[False].t.numpy(), runs[True].t.numpy())
            assert int(dr.count(runs[False].ids != 0xFFFFFFFF)[0]) > 0
            assert runs[False].stats["macrocell_skips"] == 0
        assert ps is not clusters or runs[True].stats["macrocell_skips"] > 0


@pytest.mark.parametrize("offset", [0.0, 1e5])
@pytest.mark.parametrize(("packet", "unroll", "projection"),
                         [(1, 1, "perspective"), (4, 1, "perspective"), (2, 2, "perspective"),
                          (2, 2, "orthographic")])  # fmt: skip
def test_14_spheres_wholly_behind_the_rays_start_are_culled(offset, packet, unroll, projection):
    """Rays that start among spheres (shadow and AO rays do) test none that lies wholly
    behind the plane of their start along K, but still those that hold their start.

    A lies on the view axis, its far side 0.25 behind the eye, inside the frustum's four
    planes (so only the test of the start plane culls it); B holds the eye (every ray hits
    its far side, t = 0.2); C lies ahead, beyond where the walk stops. Every lane visits A
    and B in the eye's cell and tests only B: as many tests as rays. At 1e5 from the origin
    the start plane's float32 slack (8 ulps, 0.1) is still less than A's 0.25. Depth
    against the float64 oracle on the same rays within 1e-5 relative (7e-8 is seen).
    """
    centres = np.array([[0.0, 0.0, -0.75], [0.0, 0.0, -0.3], [0.0, 0.0, 3.0]]) + offset
    ps = ParticleSet(centres, 0.5)
    grid = SphereCenterGrid.build(ps)
    eye = np.array([0.0, 0.0, 0.0]) + offset
    cam = Camera(origin=tuple(eye), target=tuple(eye + [0.0, 0.0, 1.0]), up=(0, 1, 0), fov=4,
                 width=4, height=4, projection=projection, view_height=0.02)  # fmt: skip
    rays = cam.generate_rays("tile", packet, unroll)
    hits = trace_cgt(grid, rays.o, rays.d, rays.valid, packet_lanes=(packet // unroll) ** 2,
                     rays_per_lane=unroll * unroll, stats=True,
                     parallel=cam.orthographic)  # fmt: skip
    h = hits.numpy()
    ref = trace_reference(host(rays.o), host(rays.d), (ps.positions.astype(np.float64), ps.radii))
    assert np.all(h["ids"] == 1) and np.all(ref.ids == 1)
    # B's far side, about 0.2 ahead: float32 against float64 on the same rays
    assert np.allclose(h["t"], ref.t, rtol=1e-5, atol=0)
    n_rays, lanes = 16, 16 // (unroll * unroll)
    assert hits.stats["sphere_visits"] == 2 * lanes, hits.stats  # A and B, not C
    assert hits.stats["ray_sphere_tests"] == lanes, hits.stats  # B only
    assert hits.stats["culled"] == lanes, hits.stats
    assert dr.width(rays.d) == n_rays


def test_15_a_sphere_every_ray_of_a_lane_ignores_is_culled_untested():
    """Secondary rays ignore the sphere they leave; where every real ray of a lane ignores
    the same record, the cull mask drops it before the test (counted as culled). Where the
    lane's rays ignore different records it is tested as before and each ray keeps its own.

    The scene of test_14 (A behind the eye, B holding it, C ahead), 2 x 2 rays a lane:
    ignoring B, every ray hits C and each lane tests C only; when the first ray of each
    lane ignores C instead, that ray hits B's far side and the lane tests both.
    """
    centres = np.array([[0.0, 0.0, -0.75], [0.0, 0.0, -0.3], [0.0, 0.0, 3.0]])
    ps = ParticleSet(centres, 0.5)
    grid = SphereCenterGrid.build(ps)
    cam = Camera(origin=(0.0, 0.0, 0.0), target=(0.0, 0.0, 1.0), up=(0, 1, 0), fov=4,
                 width=4, height=4)  # fmt: skip
    rays = cam.generate_rays("tile", 2, 2)
    lanes = 4
    ref = trace_reference(host(rays.o), host(rays.d), (centres[[2]], 0.5))

    def run(ignore: np.ndarray):
        hits = trace_cgt(grid, rays.o, rays.d, rays.valid, rays_per_lane=4, stats=True,
                         ignore=dr.llvm.UInt32(ignore))  # fmt: skip
        return hits.numpy(), hits.stats

    h, stats = run(np.full(16, 1, np.uint32))
    assert np.all(h["ids"] == 2) and np.allclose(h["t"], ref.t, rtol=1e-5, atol=0)
    assert stats["ray_sphere_tests"] == lanes and stats["culled"] == 2 * lanes, stats

    mixed = np.full(16, 1, np.uint32)
    mixed[::4] = 2  # the first ray of each lane ignores C, not B
    h, stats = run(mixed)
    assert np.all(h["ids"][::4] == 1) and np.all(np.delete(h["ids"], np.s_[::4]) == 2)
    assert stats["ray_sphere_tests"] == 2 * lanes and stats["culled"] == lanes, stats


@pytest.mark.parametrize("rays_per_lane", [4, 8])
def test_16_origins_and_ignored_records_one_a_lane_hit_as_one_a_ray(rays_per_lane):
    """Rays from shared points (a lane's rays from one point, as shadow rays from a hit):
    passing their origin and the record they ignore once a lane gives the hits of passing
    them once a ray, bit for bit, also for lanes whose rays disagree in sign on their major
    axis (traced again one ray a lane: the per-lane values are spread to their rays)."""
    rng = np.random.default_rng(16)
    ps = scene("uniform")
    grid = SphereCenterGrid.build(ps)
    lo, hi = ps.bounds
    n_lanes = 64
    points = (lo + rng.random((n_lanes, 3)) * (hi - lo)).astype(np.float32)
    toward = rng.normal(size=(n_lanes, 3))
    d = toward[:, None, :] + 0.15 * rng.normal(size=(n_lanes, rays_per_lane, 3))
    d[: n_lanes // 4] = rng.normal(size=(n_lanes // 4, rays_per_lane, 3))  # any direction
    d = (d / np.linalg.norm(d, axis=-1, keepdims=True)).reshape(-1, 3).astype(np.float32)
    leave = rng.integers(0, ps.n, n_lanes).astype(np.uint32)
    Array3f, UInt32 = dr.llvm.Array3f, dr.llvm.UInt32
    per_ray = np.repeat(points, rays_per_lane, axis=0)
    active = dr.llvm.Bool(np.ones(len(d), bool))
    t_max = dr.llvm.Float(np.full(len(d), 50.0, np.float32))
    kw = dict(rays_per_lane=rays_per_lane, t_max=t_max)

    def run(o, ignore):
        return trace_cgt(grid, Array3f(o.T), Array3f(d.T), active, ignore=UInt32(ignore),
                         **kw).numpy()  # fmt: skip

    lane_wise = run(points, leave)
    ray_wise = run(per_ray, np.repeat(leave, rays_per_lane))
    for key in ("t", "ids", "normal"):
        assert np.array_equal(lane_wise[key], ray_wise[key]), key
    assert 0.2 < np.mean(ray_wise["ids"] != 0xFFFFFFFF) < 0.95
