"""Validation of every traversal against Mitsuba 3 on the same rays (shared by tests and
``experiments/bench/validate_mitsuba.py``).

Three scene kinds: uniform random spheres, a packed paper analog (the Cylinder
lattice), and polydisperse radii. Mitsuba renders them as ``sphere`` shapes (its
exact float32 path); the camera stays close to the data so that float32 error
far from the eye does not dominate. Metrics: ``mitsuba_scene.agreement``.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from .camera import Camera
from .datasets import make_dataset
from .mitsuba_scene import agreement, build_scene, trace_mitsuba
from .particles import ParticleSet
from .render import Settings, grid_for_method, render
from .traversal import NO_HIT


def validation_scene(kind: str) -> ParticleSet:
    """One of the three validation scenes (a few thousand particles each)."""
    if kind == "uniform":
        rng = np.random.default_rng(21)
        return ParticleSet(rng.random((2500, 3)) * 20, 0.45, {"a": rng.random(2500)})
    if kind == "polydisperse":
        rng = np.random.default_rng(22)
        return ParticleSet(rng.random((1500, 3)) * 20, rng.uniform(0.1, 1.0, 1500))
    if kind == "packed-analog":
        return make_dataset("cylinder", scale=0.012, seed=3)
    raise ValueError(f"validation scene {kind!r}; expected uniform, polydisperse, packed-analog")


SCENE_KINDS = ("uniform", "polydisperse", "packed-analog")


@cache
def _prepared(kind: str, width: int, height: int):
    ps = validation_scene(kind)
    framed = Camera.auto_frame(*ps.bounds, width, height, azimuth=35, elevation=20)
    eye = np.asarray(framed.target) + 0.7 * (np.asarray(framed.origin) - framed.target)
    cam = Camera(tuple(eye), framed.target, framed.up, framed.fov, framed.fov_axis, width,
                 height)  # fmt: skip
    rays = cam.generate_rays("scanline")
    o = np.stack([rays.o[i].numpy() for i in range(3)], 1).astype(np.float64)
    d = np.stack([rays.d[i].numpy() for i in range(3)], 1).astype(np.float64)
    return ps, cam, trace_mitsuba(build_scene(ps, "sphere"), o, d)


def validate(kind: str, settings: Settings, width: int = 96, height: int = 80) -> dict:
    """Agreement of one traversal (``settings``) with Mitsuba on scene ``kind``."""
    ps, cam, ref = _prepared(kind, width, height)
    frame = render(grid_for_method(settings.method).build(ps), cam, settings)
    ids = frame.ids.reshape(-1).astype(np.int64)
    ids[ids == NO_HIT] = -1
    return agreement(ids, frame.depth.reshape(-1).astype(np.float64), ref.ids, ref.t)
