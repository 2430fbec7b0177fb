"""Run-time parameter range culling: the same hits as rendering only the kept particles.

Culling happens during traversal (whole macrocells through their attribute min/max,
then each particle), with no rebuild; the reference is a grid built from the subset of
particles inside every range. Ids of the subset are mapped back to the full set; hits
must be bit-identical (same particle, same float32 t).
"""

from __future__ import annotations

import numpy as np
import pytest
from jit_checks import compiled_kernels

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.render import Settings, grid_for_method, render
from cgt_drjit.traversal import NO_HIT


def scene() -> ParticleSet:
    rng = np.random.default_rng(31)
    pos = rng.random((4000, 3)) * [30, 20, 20]
    # "temperature" varies smoothly in space (so whole macrocells fall outside a range),
    # "speed" is noise (so culling happens particle by particle).
    temperature = pos[:, 0] * 10 + rng.normal(0, 5, 4000)
    return ParticleSet(pos, rng.uniform(0.2, 0.6, 4000),
                       {"temperature": temperature, "speed": rng.random(4000)})  # fmt: skip


def camera(ps: ParticleSet) -> Camera:
    return Camera.auto_frame(*ps.bounds, 64, 48, azimuth=25, elevation=20)


def frame_ids(ps, cam, settings):
    frame = render(grid_for_method(settings.method).build(ps), cam, settings)
    return frame.ids, frame.depth, frame.stats


CASES = {
    "one attribute": (("temperature", 80.0, 200.0),),
    "two attributes": (("temperature", 0.0, 250.0), ("speed", 0.2, 0.7)),
    "keeps all": (("speed", -1.0, 2.0),),
}


MAPPINGS = [("cgt", 2, 2), ("cgt", 4, 1), ("cgt", 8, 2), ("standard", 4, 1)]


@pytest.mark.parametrize("rows_cut", [False, True])
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize(("method", "packet", "unroll"), MAPPINGS)
def test_culled_hits_equal_the_preprocessed_subset(case, method, packet, unroll, rows_cut):
    """Both traversal forms: whole rows of cells (the default; macrocells whose
    attributes miss the ranges passed over slab by slab) and rows cut at macrocells."""
    ps = scene()
    cam = camera(ps)
    cull = CASES[case]
    ids, depth, _ = frame_ids(ps, cam, Settings(method=method, packet=packet, unroll=unroll,
                                                cull=cull, run_macrocells=rows_cut))  # fmt: skip
    keep = np.ones(ps.n, bool)
    for name, lo, hi in cull:
        v = ps.attribute(name)
        keep &= (v >= np.float32(lo)) & (v <= np.float32(hi))
    kept = np.flatnonzero(keep)
    plain = Settings(method=method, packet=packet, unroll=unroll)
    sub_ids, sub_depth, _ = frame_ids(ps.subset(keep), cam, plain)
    expect = np.where(sub_ids == NO_HIT, NO_HIT, kept[np.minimum(sub_ids, len(kept) - 1)])
    assert (ids != NO_HIT).sum() > 100
    assert np.array_equal(ids, expect)
    assert np.array_equal(depth, sub_depth)


@pytest.mark.parametrize("rows_cut", [False, True])
def test_whole_macrocells_are_skipped(rows_cut):
    """Out-of-range macrocells are passed over (a slab at a time, or with rows cut at
    macrocells also one by one), so fewer spheres are visited."""
    ps = scene()
    cam = camera(ps)
    base = Settings(stats=True, run_macrocells=rows_cut)
    _, _, off = frame_ids(ps, cam, base)
    cull = (("temperature", 250.0, 400.0),)
    _, _, on = frame_ids(ps, cam, Settings(**{**vars(base), "cull": cull}))
    assert on["macrocell_skips"] + on["slab_skips"] > off["macrocell_skips"] + off["slab_skips"]
    assert on["sphere_visits"] < off["sphere_visits"]


@pytest.mark.parametrize(("method", "packet", "unroll"), MAPPINGS)
def test_without_macrocell_ranges_the_hits_stay_bit_identical(method, packet, unroll):
    """The "without macrocells" ablation culls particle by particle only: same hits, but
    no macrocell is skipped for its attribute range (empty ones still are)."""
    ps = scene()
    grid = grid_for_method(method).build(ps)
    cam = camera(ps)
    cull = (("temperature", 250.0, 400.0),)
    runs = {}
    for macro in (True, False):
        s = Settings(method=method, packet=packet, unroll=unroll, cull=cull,
                     range_macrocells=macro)  # fmt: skip
        frame = render(grid, cam, s)
        stats = render(grid, cam, Settings(**{**vars(s), "stats": True})).stats
        runs[macro] = frame.ids, frame.depth, stats
    assert (runs[True][0] != NO_HIT).sum() > 50
    assert np.array_equal(runs[True][0], runs[False][0])
    assert np.array_equal(runs[True][1], runs[False][1])
    skips = {k: v[2]["macrocell_skips"] + v[2]["slab_skips"] for k, v in runs.items()}
    assert skips[True] > skips[False]
    assert runs[False][2]["sphere_visits"] > runs[True][2]["sphere_visits"]


def test_macrocell_range_switch_compiles_nothing():
    ps = scene()
    grid = grid_for_method("cgt").build(ps)
    cam = camera(ps)
    cull = (("temperature", 80.0, 200.0),)

    history, fresh = compiled_kernels(
        lambda: render(grid, cam, Settings(cull=cull)),
        lambda: render(grid, cam, Settings(cull=cull, range_macrocells=False)),
    )
    assert history and not fresh


def test_other_ranges_compile_nothing():
    ps = scene()
    grid = grid_for_method("cgt").build(ps)
    cam = camera(ps)

    def first():
        render(grid, cam, Settings(cull=(("temperature", 0.0, 100.0),)))

    def other():
        render(grid, cam, Settings(cull=(("speed", 0.1, 0.3), ("temperature", 50.0, 60.0))))
        render(grid, cam, Settings(cull=(("temperature", -5.0, 500.0),)))

    history, fresh = compiled_kernels(first, other)
    assert history and not fresh


def test_bad_ranges_are_clear_errors():
    ps = scene()
    grid = grid_for_method("cgt").build(ps)
    cam = camera(ps)
    with pytest.raises(ValueError, match="no attribute 'pressure'"):
        render(grid, cam, Settings(cull=(("pressure", 0.0, 1.0),)))
    with pytest.raises(ValueError, match="lo <= hi"):
        Settings(cull=(("speed", 1.0, 0.0),))
    with pytest.raises(ValueError, match="single-ray"):
        render(grid, cam, Settings(method="single", cull=(("speed", 0.0, 1.0),)))
