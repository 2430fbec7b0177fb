"""Float64 reference tracer: hand-made cases, invariances, and agreement with Mitsuba 3.

Metrics against Mitsuba (stated per test): every hit/miss or particle difference must be a
float32 tie or graze as tests/hit_checks.py classifies them (except where a test states
Mitsuba's ellipsoids err), hit-mask agreement over all pixels, same particle id over the
pixels both hit, relative t error and normal error over the pixels with the same id.
"""

from __future__ import annotations

from decimal import Decimal, getcontext

import numpy as np
import pytest
from hit_checks import MAX_T_MODEL, classify
from hypothesis import given, settings
from hypothesis import strategies as st

import cgt_drjit  # noqa: F401  (selects a working libLLVM before drjit loads)
from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.mitsuba_scene import build_scene, trace_mitsuba
from cgt_drjit.reference import ReferenceHits, sphere_roots, trace_reference

Z = np.array([[0.0, 0.0, 1.0]])
ORIGIN = np.zeros((1, 3))


def _one(o, d, centres, radii, **kw) -> ReferenceHits:
    return trace_reference(
        np.atleast_2d(o), np.atleast_2d(d), (np.atleast_2d(centres), radii), **kw
    )


# -- hand-computed cases -----------------------------------------------------------------


def test_sphere_ahead() -> None:
    hits = _one(ORIGIN, Z, [0, 0, 10], 1.0)
    assert hits.t[0] == 9.0 and hits.ids[0] == 0 and hits.hit[0]
    np.testing.assert_array_equal(hits.normals[0], [0, 0, -1])
    # a non-unit direction: t is the parameter of o + t d
    assert _one(ORIGIN, 2 * Z, [0, 0, 10], 1.0).t[0] == 4.5


def test_ray_from_inside_hits_exit_point() -> None:
    hits = _one([0, 0, 10], Z, [0, 0, 10], 2.0)
    assert hits.t[0] == 2.0 and hits.ids[0] == 0
    np.testing.assert_array_equal(hits.normals[0], [0, 0, 1])  # outward, along the ray
    # starting on the surface: inward hits the far side, outward misses (t > t_min = 0)
    assert _one([0, 0, 8], Z, [0, 0, 10], 2.0).t[0] == 4.0
    assert not _one([0, 0, 8], -Z, [0, 0, 10], 2.0).hit[0]


def test_miss_behind_and_t_min() -> None:
    miss = _one([1.0001, 0, 0], Z, [0, 0, 10], 1.0)
    assert miss.t[0] == np.inf and miss.ids[0] == -1 and (miss.normals[0] == 0).all()
    assert not _one(ORIGIN, Z, [0, 0, -10], 1.0).hit[0]  # behind the ray
    assert _one(ORIGIN, Z, [0, 0, 10], 1.0, t_min=9.5).t[0] == 11.0  # near root excluded
    assert not _one(ORIGIN, Z, [0, 0, 10], 1.0, t_min=11.0).hit[0]


def test_grazing_ray_is_accurate() -> None:
    """Offsets up to 1 - 1e-9 r from the axis: t against a 50-digit evaluation.

    Grazing is ill-conditioned (rounding 1 - x^2 costs eps / (2 sqrt(1 - x^2)) in t), so the
    bound is 2 eps (t + 1 / sqrt(1 - x^2)).
    """
    getcontext().prec = 50
    for offset in (1 - 1e-9, 1 - 1e-6, 0.999, 0.5, 0.0):
        hits = _one([offset, 0, 0], Z, [0, 0, 10], 1.0)
        exact = Decimal(10) - (Decimal(1) - Decimal(offset) ** 2).sqrt()
        bound = 2 * np.finfo(float).eps * (10 + 1 / np.sqrt(1 - offset**2))
        assert hits.hit[0] and abs(Decimal(hits.t[0]) - exact) < Decimal(bound)
    assert not _one([1 + 1e-12, 0, 0], Z, [0, 0, 10], 1.0).hit[0]


def test_far_sphere_is_accurate() -> None:
    """Eye 1e6 radii away, off-axis: the stable root keeps ~1e-15 relative accuracy."""
    getcontext().prec = 50
    c = np.array([3.0e5, -4.0e5, 1.0e6])
    o = np.array([0.0, 0.0, 0.0])
    d = (c + [0.3, 0.2, 0.0]) - o  # aim 0.36 off the centre, non-unit direction
    hits = _one(o, d, c, 1.0)
    dd = [Decimal(x) for x in d]
    f = [Decimal(-x) for x in c]
    a = sum(x * x for x in dd)
    b = sum(x * y for x, y in zip(f, dd, strict=True))
    cc = sum(x * x for x in f) - 1
    exact = (-b - (b * b - a * cc).sqrt()) / a
    assert abs(Decimal(hits.t[0]) - exact) / exact < Decimal(1e-14)


def test_ties_go_to_lowest_id_across_chunks() -> None:
    centres = np.array([[0, 0, 20], [0, 0, 10], [5, 5, 5], [0, 0, 10], [0, 0, 10.0]])
    for chunk in (1, 2, 3, 100):
        hits = trace_reference(ORIGIN, Z, (centres, 1.0), sphere_chunk=chunk)
        assert hits.ids[0] == 1 and hits.t[0] == 9.0


def test_inputs_validated() -> None:
    with pytest.raises(ValueError, match="radii"):
        trace_reference(ORIGIN, Z, (np.zeros((1, 3)), 0.0))
    with pytest.raises(ValueError, match="directions"):
        trace_reference(ORIGIN, np.zeros((1, 3)), (np.zeros((1, 3)), 1.0))


# -- invariances ---------------------------------------------------------------------------


def _random_scene(seed: int, n: int, spread: float = 1.0, r=(0.05, 0.15)) -> ParticleSet:
    rng = np.random.default_rng(seed)
    return ParticleSet(rng.uniform(-spread, spread, (n, 3)), rng.uniform(*r, n))


def _all_pairs(o, d, centres, radii):
    """No candidate bound, no chunks: solve every pair and take the first minimum."""
    m, n = len(o), len(centres)
    t = sphere_roots(
        np.repeat(o, n, 0) - np.tile(centres, (m, 1)),
        np.repeat(d, n, 0),
        np.tile(radii, m),
    ).reshape(m, n)
    ids = np.argmin(t, axis=1)
    best = t[np.arange(m), ids]
    return best, np.where(np.isfinite(best), ids, -1)


@settings(max_examples=20, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 60),
    inside=st.booleans(),
    ray_chunk=st.integers(1, 50),
    sphere_chunk=st.integers(1, 70),
)
def test_chunked_candidates_equal_all_pairs(seed, n, inside, ray_chunk, sphere_chunk) -> None:
    """The matrix-product candidate bound and the chunking never lose or change a hit."""
    ps = _random_scene(seed, n, r=(0.1, 0.6))
    rng = np.random.default_rng(seed + 1)
    o = rng.uniform(-0.5, 0.5, (97, 3)) if inside else rng.uniform(-4, 4, (97, 3))
    d = rng.normal(size=(97, 3)) if inside else -o + rng.normal(scale=0.5, size=(97, 3))
    hits = trace_reference(o, d, ps, ray_chunk=ray_chunk, sphere_chunk=sphere_chunk)
    t, ids = _all_pairs(o, d, ps.positions.astype(np.float64), ps.radii.astype(np.float64))
    np.testing.assert_array_equal(hits.t, t)
    np.testing.assert_array_equal(hits.ids, ids)
    hit = hits.hit
    np.testing.assert_allclose(np.linalg.norm(hits.normals[hit], axis=1), 1.0, rtol=1e-12)
    p = o[hit] + hits.t[hit, None] * d[hit]
    c = ps.positions[hits.ids[hit]]
    np.testing.assert_allclose(np.linalg.norm(p - c, axis=1), ps.radii[hits.ids[hit]], rtol=1e-9)


def test_ten_thousand_spheres_and_rays_equal_all_pairs() -> None:
    """10^4 rays x 10^4 spheres (several sphere chunks): every 37th ray equals the all-pairs
    solution exactly, and the view hits a plausible fraction (measured 0.32). Speed is a
    benchmark's business, not a test's."""
    ps = _random_scene(2, 10_000, spread=10, r=(0.1, 0.3))
    cam = Camera.auto_frame(*ps.bounds, width=100, height=100)
    o, d, _, _ = cam.generate_rays_numpy()
    hits = trace_reference(o, d, ps)
    assert 0.2 < hits.hit.mean() < 0.6
    sub = np.arange(0, len(o), 37)
    t, ids = _all_pairs(o[sub], d[sub], ps.positions.astype(np.float64), ps.radii.astype(float))
    np.testing.assert_array_equal(hits.t[sub], t)
    np.testing.assert_array_equal(hits.ids[sub], ids)


# -- against Mitsuba 3 --------------------------------------------------------------------


def _agreement(ours: ReferenceHits, theirs) -> dict[str, float]:
    both = ours.hit & theirs.hit
    same = both & (ours.ids == theirs.ids)
    rel_t = np.abs(theirs.t[same] - ours.t[same]) / ours.t[same]
    out = {
        "hit_agreement": float((ours.hit == theirs.hit).mean()),
        "same_id": float(same.sum() / max(both.sum(), 1)),
        "median_rel_t": float(np.median(rel_t)),
        "max_rel_t": float(rel_t.max()),
    }
    if theirs.normals is not None:
        normal_error = np.linalg.norm(theirs.normals[same] - ours.normals[same], axis=1)
        out["median_normal"] = float(np.median(normal_error))
        out["max_normal"] = float(normal_error.max())
    return out


@pytest.fixture(scope="module")
def small_scene():
    """300 random spheres, a 64x64 camera ~3 box diagonals away, rays rounded to float32."""
    ps = _random_scene(1, 300, r=(0.05, 0.15))
    cam = Camera.auto_frame(*ps.bounds, width=64, height=64)
    o, d, _, _ = cam.generate_rays_numpy()
    o = o.astype(np.float32).astype(np.float64)  # the rays Mitsuba will see, exactly
    d = d.astype(np.float32).astype(np.float64)
    return ps, o, d, trace_reference(o, d, ps)


@pytest.fixture(scope="module")
def sphere_scene(small_scene):
    return build_scene(small_scene[0], "sphere")


@pytest.fixture(scope="module")
def ellipsoids_scene(small_scene):
    return build_scene(small_scene[0], "ellipsoids")


def _classified(ref: ReferenceHits, theirs, o, d, ps: ParticleSet):
    """Mitsuba's hits classified against ``ref`` (float32 ties and grazes, hit_checks)."""
    normals = getattr(theirs, "normals", None)
    return classify(
        theirs.ids, theirs.t, ref.ids, ref.t, o, d, ps.positions, ps.radii,
        normals=normals, ref_normals=ref.normals if normals is not None else None,
    )  # fmt: skip


def _agrees(label: str, ref: ReferenceHits, theirs, o, d, ps: ParticleSet,
            median_rel: float, max_rel: float):  # fmt: skip
    """(metrics, classification) of ``theirs`` against ``ref``, asserted: every difference a
    float32 tie or graze, hit mask and same id >= 99.9 %, relative t median <= ``median_rel``
    and max <= ``max_rel``."""
    m = _agreement(ref, theirs)
    a = _classified(ref, theirs, o, d, ps)
    print(label, m, a)
    assert a.errors == 0, a
    assert m["hit_agreement"] >= 0.999 and m["same_id"] >= 0.999
    assert m["median_rel_t"] <= median_rel and m["max_rel_t"] <= max_rel, m
    return m, a


def test_reference_vs_mitsuba_spheres(small_scene, sphere_scene) -> None:
    """Metric: every hit/id difference a float32 tie or graze (hit_checks; measured: none,
    100 % agreement), hit mask and same id >= 99.9 %; over the same ids relative t median
    <= 2e-7 and max <= 1e-6 (measured 2.0e-8, 1.1e-7: 10x), t within the per-ray error
    model (MAX_T_MODEL; measured 0.12), normal error median <= 6e-6 and max <= 7e-5
    (measured 6.3e-7, 6.8e-6: 10x)."""
    ps, o, d, ref = small_scene
    assert 0.2 < ref.hit.mean() < 0.5
    mitsuba = trace_mitsuba(sphere_scene, o, d, normals=True)
    m, a = _agrees("reference vs Mitsuba sphere shapes:", ref, mitsuba, o, d, ps, 2e-7, 1e-6)
    assert a.max_t_model <= MAX_T_MODEL, a
    assert m["median_normal"] <= 6e-6 and m["max_normal"] <= 7e-5, m


def test_ellipsoids_vs_spheres(small_scene, sphere_scene, ellipsoids_scene) -> None:
    """The ellipsoids shape needs origin_shift to be usable (its float32 solver degrades
    with distance in radii). Metric with the shift, ellipsoids vs sphere shapes: every
    difference a float32 tie or graze (measured: none), hit mask and same id >= 99.9 %,
    relative t median <= 1e-5 and max <= 2.5e-3 (measured 1.3e-6 and 2.5e-4, ~10x)."""
    ps, o, d, _ = small_scene
    spheres = trace_mitsuba(sphere_scene, o, d)
    ellipsoids = trace_mitsuba(ellipsoids_scene, o, d, origin_shift=True)
    as_ref = ReferenceHits(spheres.t, spheres.ids, np.zeros((len(o), 3)))
    _agrees("Mitsuba ellipsoids (shifted) vs sphere shapes:", as_ref, ellipsoids, o, d, ps,
            1e-5, 2.5e-3)  # fmt: skip


def test_origin_shift_on_far_camera(small_scene, sphere_scene, ellipsoids_scene) -> None:
    """Eye ~780 units away (fov 0.3 degrees). Ellipsoids without the shift pick the oracle's
    particle on only ~39 % of common hits, with it >= 99.5 % (measured 99.9 %: one pixel
    is a wrong particle, one a graze) and relative t median <= 2e-7 (measured 1.8e-8).
    Sphere shapes keep their ids either way: every difference a tie or graze (measured:
    none); relative t median <= 2e-7, max <= 2e-6 unshifted (measured 1.9e-8, 2.2e-7) and
    median <= 1e-7, max <= 5e-7 shifted (measured 1.1e-8, 4.4e-8); the shift cuts their
    worst normal error (measured 1.5e-3 -> 3.1e-5; asserted <= 1e-4)."""
    ps, _, _, _ = small_scene
    cam = Camera.auto_frame(*ps.bounds, width=64, height=64, fov=0.3)
    assert np.linalg.norm(cam.origin) > 500
    o, d, _, _ = cam.generate_rays_numpy()
    o = o.astype(np.float32).astype(np.float64)
    d = d.astype(np.float32).astype(np.float64)
    ref = trace_reference(o, d, ps)
    plain = _agreement(ref, trace_mitsuba(ellipsoids_scene, o, d, normals=True))
    shifted = _agreement(ref, trace_mitsuba(ellipsoids_scene, o, d, True, normals=True))
    print("far camera, ellipsoids:", plain, "shifted:", shifted)
    assert plain["same_id"] < 0.9 <= 0.995 <= shifted["same_id"]
    assert shifted["hit_agreement"] >= 0.995 and shifted["median_rel_t"] <= 2e-7
    sphere_plain = trace_mitsuba(sphere_scene, o, d, normals=True)
    sphere_shifted = trace_mitsuba(sphere_scene, o, d, True, normals=True)
    plain = _agreement(ref, sphere_plain)
    shifted = _agreement(ref, sphere_shifted)
    print("far camera, spheres:", plain, "shifted:", shifted)
    assert min(plain["same_id"], shifted["same_id"]) >= 0.995
    for hits in (sphere_plain, sphere_shifted):
        a = _classified(ref, hits, o, d, ps)
        assert a.errors == 0 and a.max_t_model <= MAX_T_MODEL, a
    assert plain["median_rel_t"] <= 2e-7 and plain["max_rel_t"] <= 2e-6, plain
    assert shifted["median_rel_t"] <= 1e-7 and shifted["max_rel_t"] <= 5e-7, shifted
    assert shifted["max_normal"] < 0.1 * plain["max_normal"]
    assert shifted["max_normal"] <= 1e-4


def test_mitsuba_ids_follow_input_order() -> None:
    """One ray at each particle's centre from outside the data: Mitsuba reports its index."""
    ps = _random_scene(7, 40, spread=10, r=(0.3, 0.4))
    o = ps.positions.astype(np.float64)
    o[:, 2] = 30.0  # above the data, looking straight down at each centre
    d = np.tile([0.0, 0.0, -1.0], (ps.n, 1))
    ref = trace_reference(o, d, ps)
    for shape in ("sphere", "ellipsoids"):
        hits = trace_mitsuba(build_scene(ps, shape), o, d)
        np.testing.assert_array_equal(hits.ids, ref.ids)
        t, ids, hit, normals = hits  # unpacks like a tuple
        assert hit.all() and normals is None


def test_mitsuba_ray_from_inside() -> None:
    """Sphere shapes hit the exit point like the reference; ellipsoids cull back faces."""
    ps = ParticleSet(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 5.0]]), 1.0)
    o, d = np.zeros((1, 3)), Z
    ref = trace_reference(o, d, ps)
    sphere = trace_mitsuba(build_scene(ps, "sphere"), o, d, normals=True)
    assert ref.ids[0] == sphere.ids[0] == 0 and sphere.t[0] == pytest.approx(1.0, rel=1e-6)
    np.testing.assert_allclose(sphere.normals[0], ref.normals[0], atol=1e-6)
    ellipsoids = trace_mitsuba(build_scene(ps, "ellipsoids"), o, d)
    assert ellipsoids.ids[0] == 1 and ellipsoids.t[0] == pytest.approx(4.0, rel=1e-6)


def test_build_scene_rejects_unknown_shape() -> None:
    with pytest.raises(ValueError, match="shape"):
        build_scene(_random_scene(0, 3), "cubes")
