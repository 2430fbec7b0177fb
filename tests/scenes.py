"""The scenes, framings and grids the traversal tests share (one copy, so they cannot drift).

``scene(kind, seed)`` builds the small named scenes every traversal is checked on (each
kind stresses one thing: many spheres, radii spread 10x, one sphere, coincident centres,
a one-cell-thick grid, touching spheres with exact ties); ``framing`` auto-frames a small
image on them; ``TINY_SCENES`` / ``tiny_scene`` / ``tiny_camera`` are the random tiny
scenes of the property tests; ``GRIDS`` names both grid classes.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid, StandardGrid

GRIDS = {"sphere-center": SphereCenterGrid, "standard": StandardGrid}
KINDS = ("uniform", "polydisperse", "single", "coincident", "flat", "lattice")


def scene(kind: str, seed: int = 0, n_uniform: int = 1500, lattice_edge: int = 10) -> ParticleSet:
    """One of ``KINDS``; ``seed`` draws another instance of the random ones; ``n_uniform``
    spheres in the uniform scene, ``lattice_edge`` spheres per side of the lattice."""
    rng = np.random.default_rng(seed)
    if kind == "uniform":  # spheres of radius 0.35 in a 12^3 box, one attribute
        pos = rng.random((n_uniform, 3)) * 12
        return ParticleSet(pos, 0.35, {"a": rng.random(n_uniform)})
    if kind == "polydisperse":  # radii vary 10x, so r_max spans several cells
        return ParticleSet(rng.random((800, 3)) * 12, rng.uniform(0.08, 0.8, 800))
    if kind == "single":
        return ParticleSet(np.array([[0.5, -0.2, 0.3]]), 0.7)
    if kind == "coincident":  # centres within 1e-3 of each other: all in one cell
        return ParticleSet(rng.normal(0, 1e-3, (40, 3)) + 2.0, rng.uniform(0.1, 0.5, 40))
    if kind == "flat":  # a one-cell-thick grid
        return ParticleSet(np.c_[rng.random((600, 2)) * 15, np.zeros(600)], 0.3)
    if kind == "lattice":  # dense MPM-like packing: exact ties at the contact points
        g = np.arange(lattice_edge) * 0.5
        return ParticleSet(np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3), 0.25)
    raise KeyError(kind)


def framing(ps: ParticleSet, w: int = 48, h: int = 32, **view: float) -> Camera:
    """A w x h camera auto-framed on the particles (``view``: azimuth, elevation, fov)."""
    lo, hi = ps.bounds
    return Camera.auto_frame(lo, hi, w, h, **view)


def host(v) -> np.ndarray:
    """A Dr.Jit 3-vector array as an (n, 3) numpy array."""
    return np.stack([v[i].numpy() for i in range(3)], axis=1)


# The property tests' random tiny scenes: up to 60 spheres, seen from outside or inside.
TINY_SCENES = {
    "n": st.integers(1, 60),
    "seed": st.integers(0, 2**16),
    "spread": st.floats(0.5, 20.0),
    "r_hi": st.floats(0.05, 2.0),
    "poly": st.booleans(),
    "azimuth": st.floats(0, 360),
    "elevation": st.floats(-89, 89),
    "inside": st.booleans(),
    "grid_kind": st.sampled_from(list(GRIDS)),
}


def tiny_scene(n: int, seed: int, spread: float, r_hi: float, poly: bool) -> ParticleSet:
    """n spheres in a spread^3 box, radius r_hi (or r_hi/10 .. r_hi when ``poly``)."""
    rng = np.random.default_rng(seed)
    pos = rng.random((n, 3)) * spread
    radii = rng.uniform(r_hi / 10, r_hi, n) if poly else r_hi
    return ParticleSet(pos, radii)


def tiny_camera(ps: ParticleSet, inside: bool, azimuth: float, elevation: float) -> Camera:
    """A 16 x 12 view: from a hair off the centroid looking out at ``azimuth`` (degrees),
    or auto-framed from outside."""
    if inside:
        c = ps.positions.astype(np.float64).mean(0)
        a = np.radians(azimuth)
        return Camera(origin=tuple(c + 1e-3), target=tuple(c + [np.cos(a), np.sin(a), 0.3]),
                      up=(0, 0, 1), fov=100, width=16, height=12)  # fmt: skip
    return framing(ps, 16, 12, azimuth=azimuth, elevation=elevation)
