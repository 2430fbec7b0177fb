"""Impostor splatting against the float64 oracle, CGT and Mitsuba 3, on the same rays.

Metric and tolerance (oracle and CGT): every hit/miss and particle-id difference must be
a float32 tie or graze as tests/hit_checks.py classifies them, and ids agree on at least
99.9 % of the oracle's hits counting ties as agreement (measured: no difference at all,
tie or otherwise, on every scene below); depth within the per-ray float32 error model
(MAX_T_MODEL) and normals within MAX_N_MODEL, the bounds the CGT tests use. Against
Mitsuba: the bounds of tests/test_mitsuba_validation.py. Where impostors and CGT hit the
same sphere they run the same float32 root on the same ray, so t, normal and shaded
colour must be bit-identical there.
"""

from __future__ import annotations

import drjit as dr
import numpy as np
import pytest
from hit_checks import MAX_N_MODEL, MAX_T_MODEL, classify, compare_with_reference
from jit_checks import compiled_kernels
from scenes import KINDS, framing, scene
from test_mitsuba_validation import MAX_NORMAL, MAX_REL_DEPTH, MEDIAN_REL_DEPTH, mitsuba_view

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.image_io import read_exr
from cgt_drjit.impostor import Projection, array_module, splat
from cgt_drjit.io import save_scene
from cgt_drjit.render import Settings, render
from cgt_drjit.shading import PointLight
from cgt_drjit.validation import SCENE_KINDS

NO_HIT = 0xFFFFFFFF
MODES = [("atomic", 8), ("tiles", 8), ("tiles", 1)]


def scanline(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    rays = cam.generate_rays("scanline")
    o = np.stack([rays.o[i].numpy() for i in range(3)], 1).astype(np.float64)
    d = np.stack([rays.d[i].numpy() for i in range(3)], 1).astype(np.float64)
    return o, d


def check_oracle(ps: ParticleSet, cam: Camera, settings: Settings, min_hits: int = 1):
    """Render with impostors and compare with the oracle (module docstring)."""
    frame = render(SphereCenterGrid.build(ps), cam, settings)
    o, d = scanline(cam)
    a = compare_with_reference(
        frame.ids.reshape(-1), frame.depth.reshape(-1), o, d, ps.positions.astype(np.float64),
        ps.radii, normals=frame.normal.reshape(-1, 3),
    )  # fmt: skip
    assert a.hits >= min_hits, a
    assert a.errors == 0, a
    agree = a.hits - (a.mismatched_ids - a.ties) - (a.mismatched_hit_mask - a.grazes)
    assert agree >= 0.999 * a.hits, a
    assert a.max_t_model <= MAX_T_MODEL, a
    assert a.max_n_model <= MAX_N_MODEL, a
    return frame, a


def impostor(mode: str = "atomic", tile: int = 8, **kw) -> Settings:
    return Settings(method="impostor", splat_mode=mode, splat_tile=tile, **kw)


@pytest.mark.parametrize(("mode", "tile"), MODES)
@pytest.mark.parametrize("kind", KINDS)
def test_01_matches_oracle(kind, mode, tile):
    ps = scene(kind)
    check_oracle(ps, framing(ps, azimuth=30, elevation=25), impostor(mode, tile))


@pytest.mark.parametrize(("mode", "tile"), MODES)
def test_02_spheres_crossing_the_image_border(mode, tile):
    """A close camera: big spheres cut by every image edge (and corner)."""
    rng = np.random.default_rng(2)
    ps = ParticleSet(rng.random((60, 3)) * 6, rng.uniform(0.5, 1.5, 60))
    cam = Camera(origin=(3.0, -4.0, 3.0), target=(3.0, 3.0, 3.0), up=(0, 0, 1), fov=60,
                 width=48, height=36)  # fmt: skip
    frame, _ = check_oracle(ps, cam, impostor(mode, tile), min_hits=500)
    edges = np.r_[frame.ids[0], frame.ids[-1], frame.ids[:, 0], frame.ids[:, -1]]
    assert (edges != NO_HIT).mean() > 0.5, "the test needs spheres across the border"


@pytest.mark.parametrize(("mode", "tile"), MODES)
def test_03_spheres_behind_and_beside_the_camera(mode, tile):
    """The eye amid the particles (fov 90): spheres behind it, beside it and crossing the
    plane through the eye, whose projections are unbounded."""
    ps = scene("uniform", 4)
    cam = Camera(origin=(6.0, 6.1, 5.9), target=(0.0, 1.0, 2.0), up=(0, 0, 1), fov=90,
                 width=32, height=24)  # fmt: skip
    v = ps.positions - np.asarray(cam.origin)
    z = v @ cam.basis()[2]
    assert (z < -ps.radii).any() and (np.abs(z) < ps.radii).any()
    check_oracle(ps, cam, impostor(mode, tile), min_hits=300)


@pytest.mark.parametrize(("mode", "tile"), MODES)
def test_04_camera_inside_a_sphere(mode, tile):
    """Every ray starts inside one big sphere and hits spheres inside it or its exit."""
    rng = np.random.default_rng(4)
    pos = np.r_[[[0.0, 0.0, 0.0]], rng.normal(0, 1.5, (80, 3))]
    radii = np.r_[6.0, rng.uniform(0.1, 0.5, 80)]
    ps = ParticleSet(pos, radii)
    cam = Camera(origin=(0.3, -0.2, 0.1), target=(1.0, 2.0, 0.5), up=(0, 0, 1), fov=100,
                 width=32, height=24)  # fmt: skip
    frame, a = check_oracle(ps, cam, impostor(mode, tile))
    assert a.hits == a.rays and (frame.ids != 0).any() and (frame.ids == 0).any()


@pytest.mark.parametrize(("mode", "tile"), MODES)
def test_05_orthographic_and_far_from_the_origin(mode, tile):
    base = scene("polydisperse")
    ps = ParticleSet(base.positions + 1e3, base.radii)
    check_oracle(ps, framing(ps, projection="orthographic"), impostor(mode, tile), 300)
    check_oracle(ps, framing(ps, azimuth=10, elevation=60), impostor(mode, tile), 200)


def test_06_chunks_and_fragment_budget_change_nothing():
    """Tiny chunks and a budget below one image (raised to W H; the host split of a chunk
    into runs) give the default's hits bit for bit, in both modes."""
    ps = scene("polydisperse", 6)
    grid = SphereCenterGrid.build(ps)
    cam = framing(ps, 48, 40)
    rays = cam.generate_rays("scanline")
    dr.eval(rays.d)
    eye = dr.llvm.Array3f(cam.origin)
    proj = Projection.from_camera(cam)
    ref = splat(grid.records, grid.n, proj, rays.d, eye)
    assert (ref.record.numpy() != NO_HIT).sum() > 300
    for mode in ("atomic", "tiles"):
        for chunk, budget in ((1 << 22, 1 << 24), (97, 1), (1, 1)):
            s = splat(grid.records, grid.n, proj, rays.d, eye, mode=mode, chunk=chunk,
                      budget=budget)  # fmt: skip
            assert np.array_equal(s.record.numpy(), ref.record.numpy()), (mode, chunk)
            assert np.array_equal(s.t.numpy(), ref.t.numpy()), (mode, chunk)


@pytest.mark.parametrize("kind", ["uniform", "polydisperse", "lattice"])
def test_07_agrees_with_cgt_and_shades_the_same(kind):
    """Ids as CGT's except ties; where the sphere is the same, depth, normal, colour (a
    point light with its shadow ray, 2x2 AO rays: both traced with the grid's CGT) and
    AO are bit-identical."""
    ps = scene(kind, 7)
    grid = SphereCenterGrid.build(ps)
    cam = framing(ps, 48, 36, azimuth=60, elevation=15)
    light = PointLight(position=tuple(np.asarray(cam.origin) + [3.0, 2.0, 5.0]),
                       intensity=(200.0, 200.0, 200.0))  # fmt: skip
    extra = {"light": light, "shadows": 1, "ao": 2}
    cgt = render(grid, cam, Settings(**extra))
    o, d = scanline(cam)
    for mode, tile in MODES:
        imp = render(grid, cam, impostor(mode, tile, **extra))
        ref_ids = np.where(cgt.hit, cgt.ids.astype(np.int64), -1).reshape(-1)
        a = classify(imp.ids.reshape(-1), imp.depth.reshape(-1), ref_ids,
                     cgt.depth.reshape(-1), o, d, ps.positions, ps.radii)  # fmt: skip
        assert a.errors == 0, a
        same = imp.ids == cgt.ids
        assert same.mean() >= 0.999, a
        for field in ("depth", "normal", "rgb", "ao"):
            assert np.array_equal(getattr(imp, field)[same], getattr(cgt, field)[same]), field


def test_08_range_culling_as_cgt():
    ps = scene("uniform", 8)
    grid = SphereCenterGrid.build(ps)
    cam = framing(ps)
    cull = (("a", 0.2, 0.6),)
    cgt = render(grid, cam, Settings(cull=cull))
    imp = render(grid, cam, impostor(cull=cull))
    assert np.array_equal(imp.ids, cgt.ids)
    assert (imp.ids != NO_HIT).sum() > 100
    kept = (ps.attributes[:, 0] >= 0.2) & (ps.attributes[:, 0] <= 0.6)
    assert kept[imp.ids[imp.hit]].all()


@pytest.mark.parametrize("kind", SCENE_KINDS)
@pytest.mark.parametrize(("mode", "tile"), [("atomic", 8), ("tiles", 8)])
def test_09_matches_mitsuba_on_the_same_rays(kind, mode, tile):
    """Metric and tolerance: tests/test_mitsuba_validation.py's (module docstring)."""
    ps, cam, o, d, mit = mitsuba_view(kind)
    frame = render(SphereCenterGrid.build(ps), cam, impostor(mode, tile))
    a = classify(
        frame.ids.reshape(-1), frame.depth.reshape(-1), mit.ids, mit.t, o, d,
        ps.positions, ps.radii, normals=frame.normal.reshape(-1, 3), ref_normals=mit.normals,
    )  # fmt: skip
    assert a.hits > 0.1 * a.rays
    assert a.errors == 0, a
    assert a.median_rel_t <= MEDIAN_REL_DEPTH, a
    assert a.max_rel_t <= MAX_REL_DEPTH, a
    assert a.max_t_model <= MAX_T_MODEL, a
    assert a.max_normal <= MAX_NORMAL, a


def test_10_another_camera_or_scene_compiles_nothing():
    ps, other = scene("uniform", 10), scene("polydisperse", 11)
    grids = [SphereCenterGrid.build(ps), SphereCenterGrid.build(other)]
    cams = [framing(ps), Camera(origin=(-20.0, 3, 4), target=(5.0, 5, 5), up=(0, 1, 0),
                                fov=55, width=24, height=20)]  # fmt: skip
    modes = [impostor(), impostor("tiles", 8)]

    def first():
        for s in modes:
            render(grids[0], cams[0], s)

    def second():
        for s in modes:
            render(grids[1], cams[1], s)

    history, compiled = compiled_kernels(first, second)
    assert history
    assert not compiled, f"{len(compiled)} kernels compiled for another camera/scene"


def test_11_settings_and_cli(tmp_path, capsys):
    with pytest.raises(ValueError, match="splat_mode|impostor mode"):
        Settings(method="impostor", splat_mode="quad")
    with pytest.raises(ValueError, match="impostor tile"):
        Settings(method="impostor", splat_tile=0)
    from cgt_drjit.cli import main

    ps = scene("uniform", 12)
    path = tmp_path / "s.npz"
    save_scene(path, ps)
    ids = {}
    for method in ("cgt", "impostor"):
        out = tmp_path / f"{method}.exr"
        code = main([str(path), "--method", method, "--size", "40x30", "--out", str(out)])
        assert code == 0, capsys.readouterr()
        ids[method] = read_exr(out)["id"]
    assert np.array_equal(ids["cgt"], ids["impostor"]) and (ids["cgt"] != NO_HIT).any()


@pytest.mark.skipif(not dr.has_backend(dr.JitBackend.CUDA), reason="no CUDA device")
@pytest.mark.parametrize("mode", ["atomic", "tiles"])
def test_12_same_splatter_on_cuda(mode):
    """The backend-generic kernels on CUDA give the LLVM hits (same rays, uploaded)."""
    ps = scene("polydisperse", 13)
    grid = SphereCenterGrid.build(ps)
    cam = framing(ps)
    rays = cam.generate_rays("scanline")
    proj = Projection.from_camera(cam)
    cpu = splat(grid.records, grid.n, proj, rays.d, dr.llvm.Array3f(cam.origin), mode=mode)
    cu = array_module(dr.JitBackend.CUDA)
    d = cu.Array3f(*(cu.Float(rays.d[i].numpy()) for i in range(3)))
    gpu = splat(cu.Float(grid.records.numpy()), grid.n, proj, d, cu.Array3f(cam.origin),
                mode=mode, backend=dr.JitBackend.CUDA)  # fmt: skip
    assert np.array_equal(gpu.record.numpy(), cpu.record.numpy())
    assert np.allclose(gpu.t.numpy(), cpu.t.numpy(), rtol=1e-6)
