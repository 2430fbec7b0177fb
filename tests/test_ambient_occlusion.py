"""Ambient occlusion (two-phase lists and CGT packets) against a float64 oracle, Mitsuba 3's
ray_test and each other.

Scene: 150 spheres (radii 0.3-0.55) resting over a large "ground" sphere, so that AO
ranges from fully open to deep crevices; D = 1.5 (3-5 radii).

1. Float64 brute-force estimate (the oracle of cgt_drjit.reference, the same definition:
   cosine-weighted directions about the normal turned to the eye, any sphere but the one
   the ray leaves within D): on 80 sampled hit pixels, 4,096 independent directions each,
   against ours with 16 sets of 4 x 4 samples (256 rays). Test: per pixel
   z = (ours - ref) / sqrt(var_ours + var_ref), both variances binomial p (1 - p) / M with
   p the reference's value (the null hypothesis; binomial is an upper bound for our
   stratified estimate); no bias: |mean difference| below 3 of its standard errors; no
   outlier: every |z| < 4.5 (one pixel in 80 beyond 4.5 sigma has a probability of 5e-4
   under pure noise). Measured: mean difference -0.0016 (standard error 0.0027), max |z|
   2.1, mean z^2 0.40 (under 1: stratification); ours with a 10 % longer D fails.
2. Mitsuba 3: the same AO rays (our hit points and directions, the origin moved 1e-4 along
   the normal so Mitsuba cannot hit the sphere the ray leaves, maxt = D) through
   ``scene.ray_test``: every ray must agree except float ties, a ray being a tie when its
   float64 answer changes with D or every radius scaled by 1 +- 1e-4 or with that origin
   shift; ties are under 0.5 % of the rays (measured: 1 of 28,928 rays; Mitsuba with a
   2 % longer maxt fails). Run for the lists (four and one ray a lane) and for CGT.
3. The lists against CGT: every AO ray's answer equal, bit for bit, over sample counts,
   lane sizes, reaches, overflowing lists, range culling, far offsets and JP8.
"""

from __future__ import annotations

import drjit as dr
import numpy as np
import pytest
from jit_checks import compiled_kernels

from cgt_drjit import ParticleSet
from cgt_drjit.ambient_occlusion import (
    AOAccumulator,
    ambient_occlusion,
    ao_rays,
    cosine_hemisphere,
    default_ao_distance,
    trace_ao_rays,
)
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.hit_rays import slot_fields
from cgt_drjit.mitsuba_scene import build_scene, ensure_variant
from cgt_drjit.reference import trace_reference
from cgt_drjit.render import Settings, render, trace
from cgt_drjit.shading import PointLight

D = 1.5
CAMERA = Camera(origin=(0.0, -8.0, 6.0), target=(0.0, 0.0, 0.8), up=(0, 0, 1), fov=45,
                width=48, height=40)  # fmt: skip
POINT = PointLight(position=(1.0, -1.0, 8.0), intensity=(60.0, 60.0, 60.0))


def scene() -> ParticleSet:
    rng = np.random.default_rng(12)
    n = 150
    pos = np.c_[rng.uniform(-2.5, 2.5, (n, 2)), rng.uniform(0.3, 2.3, n)]
    radii = rng.uniform(0.3, 0.55, n)
    return ParticleSet(np.r_[pos, [[0.0, 0.0, -100.0]]], np.r_[radii, 100.0])


@pytest.fixture(scope="module")
def particles() -> ParticleSet:
    return scene()


@pytest.fixture(scope="module")
def grid(particles) -> SphereCenterGrid:
    return SphereCenterGrid.build(particles)


def _numpy3(v) -> np.ndarray:
    return np.stack([v[i].numpy() for i in range(3)], axis=1).astype(np.float64)


def _occluded64(p, w, reach, centres, radii, own) -> np.ndarray:
    """Float64: does each ray from p along w hit a sphere other than ``own`` within reach?"""
    keep = np.arange(len(radii)) != own
    t = trace_reference(p, w, (centres[keep], radii[keep])).t
    return t <= reach


def _cosine_directions(normal: np.ndarray, m: int, rng) -> np.ndarray:
    """m cosine-weighted unit directions about ``normal`` (float64, independent of ours)."""
    u1, u2 = rng.random(m), rng.random(m)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    local = np.c_[r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1)]
    axis = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(normal, axis)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(normal, t1)
    return local @ np.stack([t1, t2, normal])


def test_ao_matches_a_float64_brute_force_estimate(particles, grid):
    frame = render(grid, CAMERA, Settings(ao=4, ao_sets=16, ao_distance=D))
    o, d, pixel, _ = CAMERA.generate_rays_numpy("scanline")
    ref = trace_reference(o, d, particles)
    ours_ids = frame.ids.reshape(-1)[pixel].astype(np.int64)
    agree = np.flatnonzero(ref.hit & (ours_ids == ref.ids))
    rng = np.random.default_rng(7)
    chosen = rng.choice(agree, 80, replace=False)
    centres = particles.positions.astype(np.float64)
    radii = np.asarray(particles.radii, np.float64)
    m_ref, m_ours = 4096, 256
    diffs, variances, values = [], [], []
    for k in chosen:
        p = o[k] + ref.t[k] * d[k]
        normal = ref.normals[k] if ref.normals[k] @ d[k] < 0 else -ref.normals[k]
        dirs = _cosine_directions(normal, m_ref, rng)
        ao_ref = 1.0 - _occluded64(p, dirs, D, centres, radii, ref.ids[k]).mean()
        ao_ours = float(frame.ao.reshape(-1)[pixel[k]])
        var = ao_ref * (1 - ao_ref) * (1 / m_ref + 1 / m_ours)  # binomial, under the null
        diffs.append(ao_ours - ao_ref)
        variances.append(max(var, 1.0 / m_ref**2))
        values.append(ao_ref)
    diffs, variances, values = map(np.asarray, (diffs, variances, values))
    assert values.min() < 0.6 and values.max() > 0.95, "expected open and occluded hits"
    z = diffs / np.sqrt(variances)
    bias_se = np.sqrt(variances.sum()) / diffs.size
    assert abs(diffs.mean()) < 3 * bias_se, (diffs.mean(), bias_se)
    assert np.abs(z).max() < 4.5, np.abs(z).max()


@pytest.mark.parametrize("method, lane_rays", [("lists", 4), ("lists", 1), ("cgt", 1)])
def test_ao_rays_agree_with_mitsuba_ray_test_except_float_ties(particles, grid, method,
                                                               lane_rays):  # fmt: skip
    mi = ensure_variant()
    settings = Settings()
    rays = CAMERA.generate_rays("tile", settings.ray_tile, settings.unroll)
    hits = trace(grid, rays.o, rays.d, rays.valid, settings)
    ao = ao_rays(hits, rays.o, rays.d, 4, D, rays_per_lane=lane_rays)
    open_ = trace_ao_rays(grid, ao, method=method).numpy()
    active = ao.active.numpy()
    p = _numpy3(ao.rays.point)[active]
    w = _numpy3(ao.direction)[active]
    normal = _numpy3(ao.rays.normal)[active]
    own = hits.ids.numpy()[ao.rays.hit_index.numpy()][active].astype(np.int64)
    ours = open_[active]
    assert 0.1 < ours.mean() < 0.9, ours.mean()

    eps = 1e-4
    start = p + eps * normal
    o32 = np.ascontiguousarray(start.T, dtype=np.float32)  # (3, M): contiguous rows
    d32 = np.ascontiguousarray(w.T, dtype=np.float32)
    ray = mi.Ray3f(mi.Point3f(*map(mi.Float, o32)), mi.Vector3f(*map(mi.Float, d32)))
    ray.maxt = mi.Float(np.full(len(w), D, np.float32))
    scene_mi = build_scene(particles, "sphere")  # alive until the lazy ray_test is read
    theirs = ~np.array(scene_mi.ray_test(ray), dtype=bool)
    differ = np.flatnonzero(ours != theirs)
    assert differ.size <= 0.005 * ours.size, (differ.size, ours.size)

    centres = particles.positions.astype(np.float64)
    radii = np.asarray(particles.radii, np.float64)
    for j in differ:
        answers = {
            bool(_occluded64(origin[None], w[j][None], D * sd, centres, radii * sr, own[j])[0])
            for origin in (p[j], start[j])
            for sd in (1 - 1e-4, 1 + 1e-4)
            for sr in (1 - 1e-4, 1 + 1e-4)
        }
        assert len(answers) == 2, f"ray {j} disagrees with Mitsuba and is no float tie"


def test_directions_are_unit_and_in_the_hemisphere():
    import drjit as dr
    from drjit.llvm import Array3f, Float

    rng = np.random.default_rng(3)
    m = 4096
    n = rng.normal(size=(m, 3))
    n[:8] = [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 0], [0, 0, -0.9999999], [-1, 0, 0],
             [0, -1, 0], [0.6, 0, -0.8]]  # fmt: skip
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    u, v = rng.random(m), rng.random(m)
    w = cosine_hemisphere(Float(u), Float(v), Array3f(*(Float(c) for c in n.T)))
    dr.eval(w)
    w = _numpy3(w)
    assert np.allclose(np.linalg.norm(w, axis=1), 1.0, atol=1e-5)
    cos = np.einsum("ij,ij->i", w, n)
    assert cos.min() > -1e-6
    # Cosine-weighted: E[cos] = 2/3 (uniform sampling would give 1/2).
    assert abs(cos.mean() - 2 / 3) < 0.01, cos.mean()


def test_ao_is_one_without_occluders():
    ps = ParticleSet(np.array([[0.0, 0.0, 1.0]]), 1.0)
    grid = SphereCenterGrid.build(ps)
    frame = render(grid, CAMERA, Settings(ao=4, ao_distance=50.0))
    plain = render(grid, CAMERA, Settings())
    assert frame.hit.any()
    assert np.all(frame.ao == 1.0)
    assert np.array_equal(frame.rgb, plain.rgb)


def test_a_frame_without_hits_has_no_occlusion(grid):
    away = Camera(origin=(0.0, -8.0, 6.0), target=(0.0, -16.0, 6.0), up=(0, 0, 1), fov=30,
                  width=16, height=12)  # fmt: skip
    frame = render(grid, away, Settings(ao=3, ao_distance=D, light=POINT, shadows=2))
    assert not frame.hit.any()
    assert np.all(frame.ao == 1.0) and np.all(frame.rgb == 1.0)


def test_a_longer_reach_never_opens_a_ray(grid):
    """The same samples with a larger D: AO can only fall (equal directions, longer rays)."""
    short = render(grid, CAMERA, Settings(ao=4, ao_distance=0.5)).ao
    long = render(grid, CAMERA, Settings(ao=4, ao_distance=3.0)).ao
    assert np.all(long <= short)
    assert np.mean(long < short) > 0.2


def test_ao_scales_the_ambient_term_only(grid):
    """colour x (ambient x AO + direct x visibility), under a point light with shadows."""
    base = 0.8
    on = render(grid, CAMERA, Settings(light=POINT, shadows=1, ao=3, ao_distance=D, ambient=0.3))
    off = render(grid, CAMERA, Settings(light=POINT, shadows=1, ambient=0.3))
    expected = off.rgb + base * 0.3 * (on.ao[..., None] - 1.0)
    assert np.abs(on.rgb - expected).max() < 1e-5
    assert (on.ao[on.hit] < 1).mean() > 0.2


@pytest.mark.parametrize("n, sets", [(1, 1), (1, 3), (2, 1), (3, 1), (4, 2), (5, 1)])
def test_four_rays_a_lane_equal_one_ray_a_lane(grid, n, sets):
    settings = Settings()
    rays = CAMERA.generate_rays("tile", settings.ray_tile, settings.unroll)
    hits = trace(grid, rays.o, rays.d, rays.valid, settings)
    four, one = (ambient_occlusion(grid, hits, rays.o, rays.d, n, D, sets=sets, first_set=2,
                                   rays_per_lane=k).numpy() for k in (4, 1))  # fmt: skip
    assert np.mean(one < 1) > 0.2
    assert np.array_equal(four, one)


def test_k_frames_accumulate_to_one_frame_of_k_sets(grid):
    for n, k in ((2, 4), (3, 3)):
        settings = Settings(light=POINT, shadows=1, ao=n, ao_distance=D, ambient=0.5)
        acc = AOAccumulator()
        first = acc.add(grid, CAMERA, settings)
        for _ in range(k - 1):
            frame = acc.add(grid, CAMERA, settings)
        assert acc.frames == k
        once = render(grid, CAMERA, Settings(**{**vars(settings), "ao_sets": k}))
        assert np.abs(frame.ao - once.ao).max() <= 1e-6
        assert np.abs(frame.rgb - once.rgb).max() <= 1e-6
        assert np.mean(first.ao != frame.ao) > 0.2, "later frames must add new samples"


def test_accumulation_starts_over_when_the_camera_moves(grid):
    acc = AOAccumulator()
    settings = Settings(ao=2, ao_distance=D)
    acc.add(grid, CAMERA, settings)
    acc.add(grid, CAMERA, settings)
    moved = Camera(origin=(0.5, -8.0, 6.0), target=(0.0, 0.0, 0.8), up=(0, 0, 1), fov=45,
                   width=48, height=40)  # fmt: skip
    frame = acc.add(grid, moved, settings)
    assert acc.frames == 1
    assert np.array_equal(frame.ao, render(grid, moved, settings).ao)
    acc.add(grid, moved, settings)
    rebuilt = SphereCenterGrid.build(scene())  # new data (here the same): start over
    acc.add(rebuilt, moved, settings)
    assert acc.frames == 1


def test_new_sample_offsets_distance_or_count_compile_nothing(grid):
    """Offsets (ao_set), D, the set count and n of the same parity are opaque, for either
    AO method (the default takes CGT for one ray a hit, the lists otherwise: D lies far
    below 6 r_max here, r_max 100; odd and even n sample their strata differently, and the
    lists read their rays from memory, so the warm-up meets both parities on both)."""

    def first():
        render(grid, CAMERA, Settings(ao=1, ao_distance=1.0))  # CGT: one ray a hit
        render(grid, CAMERA, Settings(ao=2, ao_distance=1.0, ao_method="cgt"))
        for n in (2, 3):  # lists
            render(grid, CAMERA, Settings(ao=n, ao_distance=1.0))
        render(grid, CAMERA, Settings(ao=6))  # lists, the default distance

    def later():
        render(grid, CAMERA, Settings(ao=4, ao_distance=7.5, ao_set=3))
        render(grid, CAMERA, Settings(ao=2, ao_distance=0.7, ao_set=1, ao_sets=3))
        render(grid, CAMERA, Settings(ao=7, ao_distance=1.2, ao_set=9))
        render(grid, CAMERA, Settings(ao=5, ao_distance=1.0, ao_method="cgt"))
        render(grid, CAMERA, Settings(ao=6, ao_set=4))

    history, fresh = compiled_kernels(first, later)
    assert history and not fresh


def test_default_distance_is_four_mean_radii(particles, grid):
    assert default_ao_distance(grid) == pytest.approx(4 * np.mean(particles.radii), rel=1e-6)


@pytest.mark.parametrize(
    "changes, needle",
    [({"ao": -1}, "n is -1"), ({"ao": 65}, "n is 65"), ({"ao": 2, "ao_distance": 0.0},
     "distance is 0.0"), ({"ao": 2, "ao_distance": float("nan")}, "distance is nan"),
     ({"ao": 2, "ao_sets": 0}, "sets is 0"), ({"ao": 2, "ao_set": -2}, "first_set is -2")],
)  # fmt: skip
def test_bad_ao_settings_are_refused(changes, needle):
    with pytest.raises(ValueError, match=needle):
        Settings(**changes)


def test_cli_writes_the_ao_channel_and_shades_with_it(tmp_path, capsys):
    from cgt_drjit.cli import main
    from cgt_drjit.image_io import read_exr
    from cgt_drjit.io import save_scene

    path = tmp_path / "scene.npz"
    save_scene(path, scene())
    cam = tmp_path / "cam.json"
    CAMERA.save(cam)
    outs = {}
    for name, extra in (("plain", []), ("ao", ["--ao", "3", "--ao-distance", str(D)])):
        outs[name] = tmp_path / f"{name}.exr"
        code = main([str(path), "--camera", str(cam), "--out", str(outs[name]), *extra])
        assert code == 0, capsys.readouterr().err
    plain, ao = read_exr(outs["plain"]), read_exr(outs["ao"])
    assert "AO" not in plain and ao["AO"].dtype == np.float32
    hit = ao["id"] != 0xFFFFFFFF
    assert np.all(ao["AO"][~hit] == 1.0) and (ao["AO"][hit] < 1).mean() > 0.2
    frame = render(SphereCenterGrid.build(scene()), CAMERA, Settings(ao=3, ao_distance=D))
    assert np.array_equal(ao["AO"], frame.ao)
    assert np.all(ao["R"] <= plain["R"] + 1e-6) and np.any(ao["R"] < plain["R"] - 1e-3)


@pytest.mark.parametrize(
    "argv, needle",
    [(["--ao", "-1"], "--ao must be in 0..64"), (["--ao", "65"], "--ao must be in 0..64"),
     (["--ao", "2", "--ao-distance", "0"], "--ao-distance must be"),
     (["--ao", "2", "--ao-distance", "inf"], "--ao-distance must be")],
)  # fmt: skip
def test_cli_refuses_bad_ao_options(capsys, argv, needle):
    from cgt_drjit.cli import main

    code = main(["cylinder", "--scale", "0.01", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0]


def test_ao_is_the_same_frozen_or_traced_and_in_any_packet_order(grid):
    """The jitter is keyed by the pixel, so packets sorted by work (lane_order="work")
    give the same AO as tile order, and a replayed (frozen) traversal the same as a traced
    one, bit for bit."""
    base = Settings(ao=3, ao_distance=D, light=POINT, shadows=1)
    tile = render(grid, CAMERA, base)
    traced = render(grid, CAMERA, Settings(**{**vars(base), "frozen": False}))
    assert np.array_equal(tile.ao, traced.ao) and np.array_equal(tile.rgb, traced.rgb)
    by_work = Settings(**{**vars(base), "lane_order": "work"})
    first = render(grid, CAMERA, by_work)
    ordered = render(grid, CAMERA, by_work, previous=first)
    assert np.array_equal(ordered.ao, tile.ao) and np.array_equal(ordered.rgb, tile.rgb)


def _ao_rays_of(grid, particles_camera, n, distance, lane_rays, **sampling):
    settings = Settings(method="standard" if isinstance(grid, StandardGrid) else "cgt")
    rays = particles_camera.generate_rays("tile", settings.ray_tile, settings.unroll)
    hits = trace(grid, rays.o, rays.d, rays.valid, settings)
    return ao_rays(hits, rays.o, rays.d, n, distance, rays_per_lane=lane_rays, **sampling)


@pytest.mark.parametrize("n, distance, lane_rays", [(1, D, 1), (2, D, 4), (3, 0.7, 4),
                                                    (4, D, 1), (4, 3.0, 4), (5, D, 4)])  # fmt: skip
def test_ao_lists_equal_cgt_ray_for_ray(grid, n, distance, lane_rays):
    """The two-phase AO (each hit's candidate spheres, then its rays against them) gives
    every ray CGT's any-hit answer, bit for bit, one or four rays a lane (n = 3, 5: lanes of
    four padded with idle rays)."""
    ao = _ao_rays_of(grid, CAMERA, n, distance, lane_rays)
    lists = trace_ao_rays(grid, ao, method="lists").numpy()
    cgt = trace_ao_rays(grid, ao, method="cgt").numpy()
    real = ao.active.numpy()
    assert 0.1 < np.mean(cgt[real]) < 0.9
    assert np.array_equal(lists, cgt)


@pytest.mark.parametrize("capacity, budget", [(1, None), (32, 0)])
def test_ao_lists_that_overflow_their_capacity_are_laid_end_to_end(particles, monkeypatch,
                                                                   capacity, budget):  # fmt: skip
    """A list longer than the capacity makes a second, exact pass (and raises the next
    frame's capacity); over the memory budget the lists are counted first. Either way the
    answers are CGT's."""
    from cgt_drjit.traversal import near_spheres

    monkeypatch.setattr(near_spheres, "FIRST_CAPACITY", capacity)
    if budget is not None:
        monkeypatch.setattr(near_spheres, "LIST_BUDGET_BYTES", budget)
    fresh = SphereCenterGrid.build(particles)  # no capacity remembered yet
    ao = _ao_rays_of(fresh, CAMERA, 4, D, 4)
    cgt = trace_ao_rays(fresh, ao, method="cgt").numpy()
    for _ in range(2):  # the second frame starts with the capacity the first one found
        assert np.array_equal(trace_ao_rays(fresh, ao, method="lists").numpy(), cgt)
    remembered = fresh.__dict__["_near_capacity"].get(D)
    assert remembered > capacity if budget is None else remembered is None


def test_ao_lists_equal_cgt_under_range_culling_far_from_the_origin_and_on_jp8():
    """Attribute ranges drop the spheres they exclude from the lists as CGT drops them;
    data 1e5 units from the origin and the dense JP8 analog give CGT's answers too."""
    from cgt_drjit.datasets import make_dataset

    base = scene()
    rng = np.random.default_rng(3)
    tagged = ParticleSet(base.positions, base.radii, {"tag": rng.random(base.n)})
    far = ParticleSet(base.positions + 1e5, base.radii)
    far_camera = Camera(origin=tuple(np.add(CAMERA.origin, 1e5)),
                        target=tuple(np.add(CAMERA.target, 1e5)), up=(0, 0, 1), fov=45,
                        width=48, height=40)  # fmt: skip
    jp8 = make_dataset("jp8", scale=0.02)
    cases = [(tagged, CAMERA, {0: (0.0, 0.6)}), (far, far_camera, None),
             (jp8, Camera.auto_frame(*jp8.bounds, 64, 64), None)]  # fmt: skip
    for ps, camera, ranges in cases:
        g = SphereCenterGrid.build(ps)
        ao = _ao_rays_of(g, camera, 4, 4 * float(np.mean(ps.radii)), 4)
        lists = trace_ao_rays(g, ao, method="lists", ranges=ranges).numpy()
        cgt = trace_ao_rays(g, ao, method="cgt", ranges=ranges).numpy()
        real = ao.active.numpy()
        assert 0.05 < np.mean(cgt[real]) < 0.95
        assert np.array_equal(lists, cgt)
        if ranges:  # the ranges open rays that the whole data blocks
            assert np.mean(lists != trace_ao_rays(g, ao, method="lists").numpy()) > 0.02


def test_ao_method_lists_on_the_standard_grid_traces_cgt(particles):
    standard = StandardGrid.build(particles)
    ao = _ao_rays_of(standard, CAMERA, 3, D, 4)
    assert np.array_equal(trace_ao_rays(standard, ao, method="lists").numpy(),
                          trace_ao_rays(standard, ao, method="cgt").numpy())  # fmt: skip
    with pytest.raises(ValueError, match="ao_method is 'splat'"):
        Settings(ao=2, ao_method="splat")


def test_ao_lists_beyond_their_memory_budget_fall_back_to_cgt(particles, monkeypatch):
    """Lists that even laid end to end would pass the budget (a reach that takes in much
    of the data) are not made: those rays go through CGT, with the same answers."""
    from cgt_drjit.traversal import near_spheres
    from cgt_drjit.traversal.kernel_grid import kernel_grid
    from cgt_drjit.traversal.macrocell_skip import skip_test

    monkeypatch.setattr(near_spheres, "LIST_BUDGET_BYTES", 64)
    fresh = SphereCenterGrid.build(particles)
    ao = _ao_rays_of(fresh, CAMERA, 4, D, 4)
    rays, view = ao.rays, kernel_grid(fresh)
    point, normal, leaves, _ = slot_fields(rays.packed, dr.arange(dr.llvm.UInt32, rays.slots))
    origins = near_spheres.Origins(point, normal, leaves)
    assert near_spheres.near_lists(view, origins, D, skip_test(view, ()), None) is None
    assert np.array_equal(trace_ao_rays(fresh, ao, method="lists").numpy(),
                          trace_ao_rays(fresh, ao, method="cgt").numpy())  # fmt: skip
