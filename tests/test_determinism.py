"""Determinism: a frame is bit-identical across runs and across Dr.Jit thread counts.

Each run builds the grid again (the standard grid files its references with atomic
increments, whose order depends on thread scheduling) and renders the frame with
``render()``. ids, depth, normals and rgb must then agree bit for bit (compared as raw
32-bit patterns, so -0.0 vs +0.0 or a NaN would count) between two runs at the default
thread count and runs with 1, 2 and all cores (``dr.set_thread_count``; restored
afterwards), for every method, with a headlight and with soft shadows (rectangle light,
2 x 2 shadow rays per hit).

A scene of duplicated particles puts an exact tie on every hit: the sphere reported
then depends on the order the traversal meets them, i.e. on the grid's cell order, which
the sphere-center build makes independent of the thread schedule (a stable sort by cell:
``grid/cell_sort.py``, or ``grid/counting_sort.py`` above 3M particles);
on the standard grid the traversals give an exact tie to the lower record (input index).

Sizes: Dr.Jit's LLVM backend splits a kernel into blocks of 16,384 lanes that threads
share, so the scene (27,000 and 30,000 particles) and the image (144 x 121 = 17,424 rays,
odd height: a partial row of tiles) are large enough for every build and traversal
kernel to run on more than one block, i.e. on several threads at once.
"""

from __future__ import annotations

import os

import drjit as dr
import numpy as np
import pytest

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.render import Settings, grid_for_method, render
from cgt_drjit.shading import RectangleLight

W, H = 144, 121
THREADS = sorted({1, 2, os.cpu_count() or 1})
LIGHT = RectangleLight(center=(6.0, -4.0, 22.0), edge_u=(0.0, 6.0, 0.0), edge_v=(6.0, 0.0, 0.0),
                       radiance=(4.0, 4.0, 4.0))  # fmt: skip
# (method, packet, unroll, flat): the default mapping, a wide flat one, CGT on the
# standard grid, and the single-ray DDA.
METHODS = [
    ("cgt", 2, 2, False),
    ("cgt", 8, 1, True),
    ("standard", 4, 2, False),
    ("single", 2, 2, False),
]


def scene(kind: str) -> ParticleSet:
    rng = np.random.default_rng(3)
    if kind == "lattice":  # touching spheres: exact ties at every contact
        g = np.arange(30) * 0.4
        pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        return ParticleSet(pos, 0.2, {"a": rng.random(len(pos))})
    if kind == "duplicates":  # every particle twice: exact ties on every hit
        pos = rng.random((15_000, 3)) * 12
        return ParticleSet(np.concatenate([pos, pos[::-1]]), 0.2, {"a": rng.random(30_000)})
    # Polydisperse (radii vary 10x) and coloured by an attribute.
    n = 30_000
    return ParticleSet(rng.random((n, 3)) * 12, rng.uniform(0.03, 0.3, n), {"a": rng.random(n)})


def camera(ps: ParticleSet) -> Camera:
    lo, hi = ps.bounds
    return Camera.auto_frame(lo, hi, W, H, azimuth=35, elevation=30)


def frame_bits(ps: ParticleSet, settings: Settings) -> dict[str, np.ndarray]:
    """Build the grid and render; every buffer as raw 32-bit patterns."""
    grid = grid_for_method(settings.method).build(ps)
    f = render(grid, camera(ps), settings)
    out = {"ids": f.ids, "t": f.depth, "normal": f.normal, "rgb": f.rgb}
    return {k: np.ascontiguousarray(v).view(np.uint32) for k, v in out.items()}


def assert_same(a: dict, b: dict, what: str) -> None:
    for key in a:
        differ = int((a[key] != b[key]).sum())
        assert differ == 0, f"{what}: {differ} {key} values differ"


@pytest.fixture
def restore_threads():
    before = dr.thread_count()
    yield
    dr.set_thread_count(before)


@pytest.mark.parametrize("kind", ["polydisperse", "lattice", "duplicates"])
@pytest.mark.parametrize("shadows", [0, 2], ids=["headlight", "soft-shadows"])
@pytest.mark.parametrize(("method", "packet", "unroll", "flat"), METHODS)
def test_01_frame_is_bit_identical_across_runs_and_thread_counts(
    restore_threads, kind, shadows, method, packet, unroll, flat
):
    ps = scene(kind)
    settings = Settings(method=method, packet=packet, unroll=unroll, flat=flat,
                        attribute="a", light=LIGHT if shadows else None,
                        shadows=shadows)  # fmt: skip
    first = frame_bits(ps, settings)
    assert (first["ids"] != 0xFFFFFFFF).mean() > 0.3  # the frame sees the scene
    assert_same(first, frame_bits(ps, settings), "second run")
    for n in THREADS:
        dr.set_thread_count(n)
        assert dr.thread_count() == n
        assert_same(first, frame_bits(ps, settings), f"{n} thread(s)")


def test_02_thread_count_is_restored(restore_threads):
    # The fixture above puts the thread count back; check the mechanism itself once.
    before = dr.thread_count()
    dr.set_thread_count(1)
    assert dr.thread_count() == 1
    dr.set_thread_count(before)
    assert dr.thread_count() == before


def test_03_sphere_center_order_is_the_same_for_every_thread_count(restore_threads):
    """The cell order of the sphere-center grid's particles must not follow the thread
    schedule: each cell lists them by input index (a stable sort). (The
    standard grid's references keep the atomic order; its traversals break exact ties
    by record, which test_01's duplicated particles check.)"""
    ps = scene("polydisperse")
    order = []
    for n in THREADS + THREADS:
        dr.set_thread_count(n)
        grid = grid_for_method("cgt").build(ps)
        order.append((grid.ids.numpy(), grid.cell_start.numpy()))
    for listed, starts in order[1:]:
        np.testing.assert_array_equal(listed, order[0][0])
        np.testing.assert_array_equal(starts, order[0][1])
    listed, starts = order[0]
    crowded = np.flatnonzero(np.diff(starts) > 1)
    assert crowded.size > 100
    for c in crowded[:500]:
        assert np.all(np.diff(listed[starts[c] : starts[c + 1]].astype(np.int64)) > 0)
