"""Frozen traversals: replays equal traced frames bit for bit, and record only when they must.

A recording bakes in every host value its code read, so these tests change everything a
frame's inputs can carry (camera, grid and its layout, image size, ranges, mapping) and
compare each frozen frame with the same frame traced (``Settings(frozen=False)``).
"""

from __future__ import annotations

import drjit as dr
import numpy as np
import pytest
from drjit.llvm import Array3f, Bool
from jit_checks import compiled_kernels

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.render import Settings, render
from cgt_drjit.shading import DirectionalLight
from cgt_drjit.traversal import frozen, trace_cgt
from cgt_drjit.traversal.frozen import trace_cgt_frozen

BUFFERS = ("rgb", "depth", "normal", "ids")


def _particles(seed: int, n: int, side: float, offset: float = 0.0) -> ParticleSet:
    rng = np.random.default_rng(seed)
    pos = (rng.random((n, 3)) * side + offset).astype(np.float32)
    radii = rng.uniform(0.2, 1.0, n).astype(np.float32)
    return ParticleSet(pos, radii, attributes={"v": rng.random(n).astype(np.float32)})


def _assert_same(a, b, what: str) -> None:
    for name in BUFFERS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), f"{what}: {name} differs"


SCENES = [  # (particles, camera): other sizes, layouts, offsets, radii and views
    (_particles(1, 3000, 30.0), dict(width=64, height=48, azimuth=30.0)),
    (_particles(2, 5000, 50.0, 200.0), dict(width=64, height=48, azimuth=120.0)),
    (_particles(3, 800, 10.0, -40.0), dict(width=40, height=70, azimuth=250.0, elevation=60.0)),
]
CONFIGS = [
    dict(method="cgt"),
    dict(method="cgt", packet=4, unroll=2),
    dict(method="cgt", packet=8, unroll=1, flat=True),
    dict(method="standard"),
    dict(method="single"),
    dict(method="cgt", cull=(("v", 0.2, 0.7),)),
    dict(method="cgt", cull=(("v", 0.5, 0.9),), range_macrocells=False),
    dict(
        method="cgt",
        light=DirectionalLight(direction=(-1, -2, -3), irradiance=(3, 3, 3)),
        shadows=1,
    ),
]


@pytest.mark.parametrize(
    "config", CONFIGS, ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items())
)
def test_frozen_frames_equal_traced_frames(config: dict) -> None:
    grid_class = StandardGrid if config["method"] == "standard" else SphereCenterGrid
    for ps, view in SCENES:  # each scene after the first replays the first's recording
        grid = grid_class.build(ps)
        cam = Camera.auto_frame(*ps.bounds, **view)
        settings = dict(config, attribute="v")
        traced = render(grid, cam, Settings(**settings, frozen=False))
        replayed = render(grid, cam, Settings(**settings))
        _assert_same(replayed, traced, f"{config} on {len(ps.radii)} particles")


def test_a_new_grid_and_camera_replay_without_recording_or_compiling() -> None:
    settings = Settings(attribute="v")
    (ps_a, view_a), (ps_b, view_b) = SCENES[0], SCENES[1]
    grid_a, grid_b = SphereCenterGrid.build(ps_a), SphereCenterGrid.build(ps_b)
    assert grid_a.layout.dims != grid_b.layout.dims  # another layout, not just other data
    cam_a = Camera.auto_frame(*ps_a.bounds, **view_a)
    cam_b = Camera.auto_frame(*ps_b.bounds, **view_b)
    recordings = []

    def warmup() -> None:  # (Dr.Jit's flags are part of a recording's key: record here)
        render(grid_a, cam_a, settings)
        recordings.append(frozen.recordings())

    history, compiled = compiled_kernels(warmup, lambda: render(grid_b, cam_b, settings))
    assert history and not compiled
    assert frozen.recordings() == recordings[-1], "a new grid recorded anew"


def test_lanes_whose_rays_disagree_are_retried_after_a_replay() -> None:
    """Lanes of four rays along +x, -x, +y, -y share no axis: the pass outside the
    recording traces them one lane a ray, on the first call and on a replay."""
    ps = _particles(4, 2000, 20.0)
    grid = SphereCenterGrid.build(ps)
    rng = np.random.default_rng(5)
    lanes = 256
    d = rng.normal(size=(lanes * 4, 3))
    d[:64] = np.tile([[1, 0, 0.01], [-1, 0, 0.01], [0, 1, 0.01], [0, -1, 0.01]], (16, 1))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = Array3f(*(np.full(lanes * 4, 10.0, dtype=np.float32) for _ in range(3)))
    rays = Array3f(*(d[:, i].astype(np.float32) for i in range(3)))
    active = Bool(np.ones(lanes * 4, dtype=bool))
    traced = trace_cgt(grid, o, rays, active, rays_per_lane=4).numpy()
    for _ in range(2):  # the recording, then a replay
        replayed = trace_cgt_frozen(grid, o, rays, active, rays_per_lane=4).numpy()
        for name in ("t", "ids", "normal"):
            assert np.array_equal(replayed[name], traced[name]), name
    assert (traced["ids"][:64] != 0xFFFFFFFF).any(), "the retried rays should hit something"


def test_statistics_are_traced_not_frozen() -> None:
    ps, view = SCENES[0]
    grid = SphereCenterGrid.build(ps)
    cam = Camera.auto_frame(*ps.bounds, **view)
    a = render(grid, cam, Settings(stats=True))
    b = render(grid, cam, Settings(stats=True, frozen=False))
    assert a.stats == b.stats and a.stats["ray_sphere_tests"] > 0
    dr.sync_thread()


@pytest.mark.parametrize("option", ["any_hit", "flat", "lane_work", "culling"])
def test_each_option_gets_its_own_recording(option: str) -> None:
    """Options change the kernel; a replay must never run another option's recording (a
    bool option that Dr.Jit's own key missed returned the other recording's outputs)."""
    ps, view = SCENES[0]
    grid = SphereCenterGrid.build(ps)
    rays = Camera.auto_frame(*ps.bounds, **view).generate_rays("tile", 8, 2)
    for value in (False, True, False, True):
        options = {"rays_per_lane": 4, option: value}
        traced = trace_cgt(grid, rays.o, rays.d, rays.valid, **options)
        replayed = trace_cgt_frozen(grid, rays.o, rays.d, rays.valid, **options)
        for name in ("t", "ids"):
            assert np.array_equal(replayed.numpy()[name], traced.numpy()[name]), (option, value)
        assert (replayed.lane_work is None) == (traced.lane_work is None)
        if traced.lane_work is not None:
            assert np.array_equal(replayed.lane_work.numpy(), traced.lane_work.numpy())
