"""Shadows against Mitsuba 3's ``direct`` integrator on the same rays.

Scene: small spheres floating over a large "ground" sphere, diffuse albedo 0.5.

* hard shadows (point light, one shadow ray per hit): Mitsuba's estimate is exact for
  a point light, so the images must agree ray for ray up to float rounding: mean
  absolute error below 0.5 % of the mean, and 99 % of rays within 1e-3 relative;
* soft shadows (rectangle light, 8 x 8 stratified samples): Mitsuba at 512 spp is
  noisy, so: image means within 1.5 %, and the mean squared error in units of
  Mitsuba's per-ray standard error (z^2) below 2 (1 = pure Mitsuba noise; ours adds a
  little noise of its own);
* soft shadows with odd n (3, 5, 7: n^2 is no multiple of the 4 rays a lane traces):
  ours averaged over 16 seeds, z^2 in units of both estimates' standard errors
  (Mitsuba's over its 512 samples, ours over the 16 seeds): mean below 1.3 (pure noise
  gives 1; rays traced from a neighbour's hit point gave 23, 5.7 and 2.5) and z^2 > 9 on
  under 1 % of the rays (0.27 % for pure noise; 13 %, 8 % and 4 % with that bug).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from jit_checks import compiled_kernels

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.mitsuba_scene import ensure_variant
from cgt_drjit.render import Settings, render, trace
from cgt_drjit.shading import PointLight, RectangleLight
from cgt_drjit.shadows import shadow_visibility

ALBEDO = 0.5


def scene() -> ParticleSet:
    rng = np.random.default_rng(51)
    n = 40
    pos = np.c_[rng.uniform(-3, 3, (n, 2)), rng.uniform(0.8, 3.0, n)]
    radii = rng.uniform(0.25, 0.6, n)
    ground = np.array([[0.0, 0.0, -100.0]])
    return ParticleSet(np.r_[pos, ground], np.r_[radii, 100.0])


CAMERA = Camera(origin=(0.0, -9.0, 6.0), target=(0.0, 0.0, 0.5), up=(0, 0, 1), fov=45,
                width=48, height=40)  # fmt: skip
POINT = PointLight(position=(1.0, -1.0, 8.0), intensity=(60.0, 60.0, 60.0))
RECT = RectangleLight(center=(1.0, -1.0, 7.0), edge_u=(0.0, 2.5, 0.0), edge_v=(2.5, 0.0, 0.0),
                      radiance=(12.0, 12.0, 12.0))  # fmt: skip


def mitsuba_samples(ps: ParticleSet, emitter: dict, spp: int) -> np.ndarray:
    """(rays, spp, 3) radiance samples of Mitsuba's direct integrator on our camera rays."""
    mi = ensure_variant()
    desc = {"type": "scene", "integrator": {"type": "direct"}, "light": emitter}
    bsdf = {"type": "diffuse", "reflectance": {"type": "rgb", "value": ALBEDO}}
    for i, (c, r) in enumerate(zip(ps.positions.tolist(), ps.radii.tolist(), strict=True)):
        desc[f"p{i}"] = {"type": "sphere", "center": c, "radius": r, "bsdf": bsdf}
    scene_mi = mi.load_dict(desc)
    rays = CAMERA.generate_rays("scanline")
    o = np.stack([rays.o[i].numpy() for i in range(3)])
    d = np.stack([rays.d[i].numpy() for i in range(3)])
    m = o.shape[1]
    o_r, d_r = np.repeat(o, spp, axis=1), np.repeat(d, spp, axis=1)
    ray = mi.Ray3f(mi.Point3f(*map(mi.Float, o_r)), mi.Vector3f(*map(mi.Float, d_r)))
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(3, m * spp)
    radiance, _, _ = scene_mi.integrator().sample(scene_mi, sampler, ray)
    return np.array(radiance, dtype=np.float64).T.reshape(m, spp, 3)


def ours(ps: ParticleSet, light, shadows: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    frame = render(SphereCenterGrid.build(ps), CAMERA,
                   Settings(base_color=(ALBEDO,) * 3, light=light, shadows=shadows,
                            shadow_seed=seed, ambient=0.0, background=(0, 0, 0)))  # fmt: skip
    return frame.rgb.reshape(-1, 3).astype(np.float64), frame.hit.reshape(-1)


def test_hard_shadows_match_mitsuba_ray_for_ray():
    ps = scene()
    theirs = mitsuba_samples(ps, POINT.to_mitsuba(), 1)[:, 0]
    mine, hit = ours(ps, POINT, 1)
    unshadowed, _ = ours(ps, POINT, 0)
    assert (unshadowed - mine).max() > 0.05, "the scene should cast shadows"
    err = np.abs(mine - theirs)[hit]
    assert err.mean() < 5e-3 * theirs[hit].mean(), err.mean()
    assert np.mean(err.max(axis=1) <= 1e-3 * np.maximum(theirs[hit].max(axis=1), 1e-3)) >= 0.99


@pytest.fixture(scope="module")
def rect_samples() -> np.ndarray:
    """Mitsuba's direct integrator under RECT at 512 spp on the camera rays."""
    return mitsuba_samples(scene(), RECT.to_mitsuba(), 512)


def test_soft_shadows_match_mitsuba_within_noise(rect_samples):
    ps = scene()
    samples = rect_samples
    theirs = samples.mean(axis=1)
    mine, hit = ours(ps, RECT, 8)
    assert abs(mine[hit].mean() - theirs[hit].mean()) < 0.015 * theirs[hit].mean()
    std_err = samples.std(axis=1, ddof=1) / math.sqrt(samples.shape[1])
    noisy = hit[:, None] & (std_err > 1e-6)
    z2 = ((mine - theirs)[noisy] / std_err[noisy]) ** 2
    assert z2.mean() < 2.0, z2.mean()
    # Shadows are soft: some rays are partly lit.
    unshadowed, _ = ours(ps, RECT, 0)
    ratio = mine[hit, 0] / np.maximum(unshadowed[hit, 0], 1e-9)
    assert np.any((ratio > 0.1) & (ratio < 0.9))


@pytest.mark.parametrize("n", [3, 5, 7])
def test_odd_soft_shadow_sample_counts_match_mitsuba(rect_samples, n):
    ps = scene()
    seeds = 16
    runs = np.stack([ours(ps, RECT, n, seed=k)[0] for k in range(seeds)])
    hit = ours(ps, RECT, n)[1]
    mine, mine_err = runs.mean(axis=0), runs.std(axis=0, ddof=1) / math.sqrt(seeds)
    theirs = rect_samples.mean(axis=1)
    theirs_err = rect_samples.std(axis=1, ddof=1) / math.sqrt(rect_samples.shape[1])
    noisy = hit[:, None] & (theirs_err > 1e-6)
    z2 = (mine - theirs)[noisy] ** 2 / (theirs_err[noisy] ** 2 + mine_err[noisy] ** 2)
    assert z2.mean() < 1.3, z2.mean()
    assert np.mean(z2 > 9.0) < 0.01, np.mean(z2 > 9.0)


@pytest.mark.parametrize("n", [1, 2, 4])
def test_soft_shadow_sample_counts_converge(n):
    ps = scene()
    fine, hit = ours(ps, RECT, 8)
    coarse, _ = ours(ps, RECT, n)
    tolerance = {1: 0.15, 2: 0.08, 4: 0.04}[n]
    assert abs(coarse[hit].mean() - fine[hit].mean()) < tolerance * fine[hit].mean()


def test_without_occluders_shadows_change_nothing():
    ps = ParticleSet(np.array([[0.0, 0.0, 1.0]]), 1.0)
    frame_shadow = render(SphereCenterGrid.build(ps), CAMERA, Settings(light=POINT, shadows=1))
    frame_plain = render(SphereCenterGrid.build(ps), CAMERA, Settings(light=POINT))
    assert np.array_equal(frame_shadow.rgb, frame_plain.rgb)


def test_moving_the_light_or_reseeding_compiles_nothing():
    ps = scene()
    grid = SphereCenterGrid.build(ps)

    def first():
        render(grid, CAMERA, Settings(light=RECT, shadows=4))
        render(grid, CAMERA, Settings(light=POINT, shadows=1))

    moved = RectangleLight(center=(-2.0, 1.0, 9.0), edge_u=(0.0, 1.0, 0.5),
                           edge_v=(1.5, 0.0, 0.0), radiance=(5.0, 6.0, 7.0))  # fmt: skip

    def later():
        render(grid, CAMERA, Settings(light=moved, shadows=4, shadow_seed=9))
        render(grid, CAMERA, Settings(light=PointLight((3.0, 2.0, 5.0), (10.0, 10.0, 10.0)),
                                      shadows=1))  # fmt: skip

    history, fresh = compiled_kernels(first, later)
    assert history and not fresh


def test_shadows_need_a_light():
    with pytest.raises(ValueError, match="shadows need"):
        Settings(shadows=2)


def _visibility(ps: ParticleSet, n: int, rays_per_lane: int) -> np.ndarray:
    """Visibility of the rectangle light at every camera ray, shadow rays traced with
    ``rays_per_lane`` rays in one Dr.Jit lane."""
    grid = SphereCenterGrid.build(ps)
    settings = Settings(light=RECT, shadows=n)
    rays = CAMERA.generate_rays("tile", settings.ray_tile, settings.unroll)
    hits = trace(grid, rays.o, rays.d, rays.valid, settings)
    vis = shadow_visibility(grid, hits, rays.o, rays.d, RECT, n, seed=5,
                            rays_per_lane=rays_per_lane)  # fmt: skip
    return vis.numpy()


@pytest.mark.parametrize("lane_rays", [4, 8])
@pytest.mark.parametrize("n", range(1, 9))
def test_wider_lanes_equal_one_ray_a_lane(n, lane_rays):
    """Bit-identical visibility whether a lane traces up to 4 or 8 shadow rays or 1: a
    lane's rays share its first ray's origin, so they must all leave the same hit point
    (8 a lane where n^2 is a multiple of 8: n = 4, 8; 4 a lane for the other n >= 2)."""
    ps = scene()
    wide, one = _visibility(ps, n, lane_rays), _visibility(ps, n, 1)
    assert np.mean(one < 1) > 0.05, "the scene should cast shadows"
    differ = np.flatnonzero(wide != one)
    assert differ.size == 0, f"{differ.size} rays differ, max {np.abs(wide - one).max()}"


def test_another_sample_count_of_the_same_parity_compiles_nothing():
    """n is opaque: only odd vs even (the sample order) and the rays a lane (1 for
    n^2 < 4, 8 where n^2 is a multiple of 8, else 4) pick another kernel; the padding of
    odd n to whole lanes is opaque too."""
    grid = SphereCenterGrid.build(scene())

    def first():
        for n in (2, 3, 4):
            render(grid, CAMERA, Settings(light=RECT, shadows=n))

    def later():
        for n in (5, 6, 7, 8):
            render(grid, CAMERA, Settings(light=RECT, shadows=n))

    history, fresh = compiled_kernels(first, later)
    assert history and not fresh
