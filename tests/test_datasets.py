"""Procedural dataset analogs: exact counts, determinism, structure, JP8 time series, memory."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cgt_drjit import ParticleSet, TimeSeries
from cgt_drjit import datasets as ds
from cgt_drjit.datasets import (
    DATASETS,
    JP8_STATIC_STEP,
    JP8_STEPS,
    dataset_count,
    jp8_series,
    make_dataset,
)

# Table I of the paper, typed in independently of the module.
PAPER_COUNTS = {
    "cylinder": 212_980,
    "jp8": 815_345,
    "bullet": 2_100_000,
    "thunder": 2_800_000,
    "foam": 7_200_000,
    "bullettorso": 34_900_000,
}
MATERIALS = {  # the discrete values of each dataset's material attribute
    "jp8": {0.0, 1.0},
    "bullet": {0.0, 1.0},
    "thunder": {0.0, 1.0, 2.0},
    "bullettorso": {0.0, 1.0, 2.0, 3.0},
}
SMALL = (0.001, 0.0043, 0.01)


def same(a: ParticleSet, b: ParticleSet) -> bool:
    return (
        np.array_equal(a.positions, b.positions)
        and np.array_equal(a.attributes, b.attributes)
        and a.radius_scalar == b.radius_scalar
        and a.attribute_names == b.attribute_names
    )


def nearest_neighbour(points: np.ndarray) -> np.ndarray:
    d2 = ((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)
    np.fill_diagonal(d2, np.inf)
    return np.sqrt(d2.min(axis=1))


# -- counts and the registry ---------------------------------------------------------------------
def test_registry_matches_the_paper() -> None:
    assert set(DATASETS) == set(PAPER_COUNTS)
    for key, info in DATASETS.items():
        assert info.paper_count == PAPER_COUNTS[key]
        assert info.name.lower() == key
        assert 2 <= len(info.attribute_names) <= 4
        assert info.description.endswith(".") and len(info.description) > 40
        assert info.radius == 0.5


@pytest.mark.parametrize("name", PAPER_COUNTS)
def test_count_at_scale_one_is_the_papers(name: str) -> None:
    assert dataset_count(name) == PAPER_COUNTS[name]
    assert dataset_count(name, 1.0) == PAPER_COUNTS[name]


def test_count_rule() -> None:
    assert dataset_count("jp8", 0.5) == round(815_345 * 0.5)
    assert dataset_count("cylinder", 0.001) == 213
    assert dataset_count("bullettorso", 2) == 69_800_000
    assert dataset_count("cylinder", 1e-9) == 1  # never empty
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="scale"):
            dataset_count("foam", bad)
    with pytest.raises(TypeError):
        dataset_count("foam", "1")  # type: ignore[arg-type]


def test_count_needs_no_generation(monkeypatch: pytest.MonkeyPatch) -> None:
    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("dataset_count generated particles")

    monkeypatch.setattr(ds.lattice, "_lattice_particles", forbidden)
    monkeypatch.setattr(ds, "_jp8_state", forbidden)
    assert [dataset_count(n) for n in PAPER_COUNTS] == list(PAPER_COUNTS.values())


def test_names_are_case_insensitive_and_unknown_ones_list_the_valid() -> None:
    assert dataset_count("BulletTorso") == dataset_count("BULLETTORSO") == 34_900_000
    assert same(make_dataset("JP8", 0.001), make_dataset("jp8", 0.001))
    with pytest.raises(ValueError) as err:
        make_dataset("teapot")
    for key in PAPER_COUNTS:
        assert key in str(err.value)
    with pytest.raises(ValueError, match="seed"):
        make_dataset("cylinder", 0.01, seed=-1)


# -- generation: exact counts, data model --------------------------------------------------------
@pytest.mark.parametrize("scale", SMALL)
@pytest.mark.parametrize("name", PAPER_COUNTS)
def test_small_scales_have_the_exact_count(name: str, scale: float) -> None:
    ps = make_dataset(name, scale, seed=1)
    assert len(ps) == dataset_count(name, scale)
    assert ps.positions.dtype == np.float32 and ps.attributes.dtype == np.float32
    assert ps.radius_scalar is not None and ps.radius_scalar > 0
    assert ps.attribute_names == DATASETS[name].attribute_names
    assert ps.source == f"dataset:{name}(scale={scale:g},seed=1)"
    for i, attr in enumerate(ps.attribute_names):
        column = ps.attributes[:, i]
        assert np.isfinite(column).all()
        assert column.max() > column.min(), f"{name}: {attr} is constant"


@given(scale=st.floats(1e-6, 4e-3), name=st.sampled_from(["cylinder", "jp8", "thunder"]))
@settings(max_examples=25, deadline=None)
def test_any_scale_has_the_exact_count(scale: float, name: str) -> None:
    assert len(make_dataset(name, scale)) == dataset_count(name, scale)


@pytest.mark.parametrize("name", ["cylinder", "jp8"])
def test_scale_one_small_datasets(name: str) -> None:
    ps = make_dataset(name)
    assert len(ps) == PAPER_COUNTS[name]
    assert ps.radius_scalar == 0.5
    assert ps.source == f"dataset:{name}(scale=1,seed=0)"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["bullet", "thunder", "foam", "bullettorso"])
def test_scale_one_large_datasets(name: str) -> None:
    ps = make_dataset(name)
    assert len(ps) == PAPER_COUNTS[name]
    assert ps.radius_scalar == 0.5
    if name in MATERIALS:
        assert set(np.unique(ps.attribute("material")).tolist()) == MATERIALS[name]


@pytest.mark.parametrize("name", PAPER_COUNTS)
def test_same_seed_is_bit_identical_other_seed_differs(name: str) -> None:
    a = make_dataset(name, 0.002, seed=7)
    b = make_dataset(name, 0.002, seed=7)
    c = make_dataset(name, 0.002, seed=8)
    assert same(a, b)
    assert len(c) == len(a)
    assert not np.array_equal(a.positions, c.positions)


# -- structure: lattice spacing, empty space, attributes -----------------------------------------
@pytest.mark.parametrize(
    "name, scale",
    [("cylinder", 0.01), ("bullet", 0.001), ("thunder", 0.001), ("foam", 0.0003)]
    + [("bullettorso", 0.0001)],
)
def test_particles_sit_on_a_jittered_lattice_of_spacing_1_8_r(name: str, scale: float) -> None:
    ps = make_dataset(name, scale)
    h = 1.8 * ps.radius_scalar  # spacing 0.9 diameters
    nn = nearest_neighbour(ps.positions.astype(np.float64))
    assert nn.min() >= (1.0 - 2 * ds.JITTER) * h * 0.999  # jitter at most 0.08 h per axis
    assert 0.9 * h <= np.median(nn) <= 1.1 * h


@pytest.mark.parametrize(
    "name, limit", [("cylinder", 0.3), ("jp8", 0.45), ("bullet", 0.3)] + [("thunder", 0.45)]
)
def test_solids_leave_much_of_the_box_empty(name: str, limit: float) -> None:
    ps = make_dataset(name, 0.01)
    lo, hi = ps.center_bounds
    cells = np.floor((ps.positions - lo) / (hi - lo) * 15.999).astype(np.int64)
    occupied = np.unique(cells @ np.array([256, 16, 1])).size / 16**3
    assert occupied < limit


def test_cylinder_is_hollow() -> None:
    ps = make_dataset("cylinder", 0.05)
    x, y, z = ps.positions.T
    rho = np.hypot(x, y)
    above_floor = z > 10.0
    assert above_floor.mean() > 0.7
    assert rho[above_floor].min() > 40.0  # the wall: nothing inside the container
    assert (rho[~above_floor] < 20.0).any()  # the floor closes the bottom


def test_foam_has_voids_and_struts() -> None:
    ps = make_dataset("foam", 0.01)
    lo, hi = ps.center_bounds
    solid = len(ps) * (1.8 * ps.radius_scalar) ** 3 / np.prod(hi - lo)
    assert 0.3 < solid < 0.55  # a porous block
    stress = ps.attribute("stress")
    assert stress.max() > 2.5 * np.median(stress)  # concentrated next to void surfaces


@pytest.mark.parametrize("name", sorted(MATERIALS))
def test_material_attribute_is_discrete_and_all_present(name: str) -> None:
    material = make_dataset(name, 0.01 if name != "bullet" else 0.05).attribute("material")
    assert set(np.unique(material).tolist()) == MATERIALS[name]


def test_range_culling_isolates_parts_as_in_fig_7() -> None:
    torso = make_dataset("bullettorso", 0.002)
    m = torso.attribute("material")
    inner = (m >= 1) & (m <= 2)  # organs and bone
    assert 0.05 < inner.mean() < 0.5
    thunder = make_dataset("thunder", 0.01)
    alloy = thunder.attribute("material") == 0
    assert 0.02 < alloy.mean() < 0.2
    t = thunder.attribute("temperature")
    assert t[thunder.attribute("material") == 2].max() > 1500.0  # the flame is hot


def test_bullet_flies_into_the_plate() -> None:
    ps = make_dataset("bullet", 0.05)
    bullet = ps.attribute("material") == 1
    x = ps.positions[:, 0]
    assert x[bullet].min() < 0.0 < x[bullet].max()  # half-way through the front face
    assert (ps.attribute("speed")[bullet] > 300).all()
    assert (x > 40).any() and (x < -10).any()  # spall and ejecta in the empty space


# -- trimming ------------------------------------------------------------------------------------
def plan(counts: list[list[int]], count: int, absorb: int | None, keys=None):
    lat = ds._Lattice.cover((0, 0, 0), (1, 1, 1), 1.0)
    p = ds._Pass(lat, [], np.array(counts, np.int64), keys)
    return ds._trim_plan(p, count, absorb)


def test_trim_takes_the_top_of_the_absorbing_label_first() -> None:
    keep, select = plan([[0, 5, 0], [0, 5, 3], [0, 2, 4]], 16, absorb=2)
    assert keep.tolist() == [[0, 5, 0], [0, 5, 3], [0, 2, 1]] and not select
    keep, _ = plan([[0, 5, 0], [0, 5, 3], [0, 2, 4]], 10, absorb=2)  # label 2 too small
    assert keep.tolist() == [[0, 5, 0], [0, 5, 0], [0, 0, 0]]
    keep, _ = plan([[0, 5, 0], [0, 5, 3], [0, 2, 4]], 13, absorb=None)
    assert keep.tolist() == [[0, 5, 0], [0, 5, 3], [0, 0, 0]]  # the whole top slice goes


def test_keyed_trim_drops_the_smallest_keys_and_breaks_ties_in_order() -> None:
    keys = [np.array([0.5, 0.1, 0.9], np.float32), np.array([0.3, 0.1, 0.3], np.float32)]
    keep, select = plan([[0, 0, 3], [0, 0, 3]], 3, absorb=2, keys=keys)
    assert keep[:, 2].tolist() == [2, 1]
    assert select[0].tolist() == [True, False, True]
    assert select[1].tolist() == [False, False, True]


@given(
    counts=st.lists(st.lists(st.integers(0, 50), min_size=3, max_size=3), min_size=1, max_size=6),
    frac=st.floats(0.0, 1.0),
    absorb=st.sampled_from([None, 1, 2]),
)
@settings(max_examples=200, deadline=None)
def test_trim_plan_keeps_exactly_count(counts: list[list[int]], frac: float, absorb) -> None:
    for row in counts:
        row[0] = 0
    total = sum(map(sum, counts))
    count = max(0, min(total, round(total * frac)))
    keep, _ = plan(counts, count, absorb)
    assert keep.sum() == count
    assert (keep >= 0).all() and (keep <= np.array(counts)).all()


# -- JP8 time series -----------------------------------------------------------------------------
SERIES_SCALE = 0.02


@pytest.fixture(scope="module")
def series() -> TimeSeries:
    return jp8_series(SERIES_SCALE, seed=3)


def count_state_builds(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Record the particle count of every build of the JP8 series' intact state."""
    calls: list[int] = []
    real = ds._jp8_state

    def counting(count: int, seed: int):
        calls.append(count)
        return real(count, seed)

    monkeypatch.setattr(ds, "_jp8_state", counting)
    return calls


def test_series_is_lazy_and_builds_the_intact_state_once(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = count_state_builds(monkeypatch)
    s = jp8_series(0.005)
    assert len(s) == JP8_STEPS and not calls
    s[3], s[170]
    assert calls == [dataset_count("jp8", 0.005)]


def test_series_steps_times_and_counts(series: TimeSeries) -> None:
    assert len(series) == 173
    assert series.times[0] == 0.0 and series.times[-1] == 1.0
    assert series.attribute_names == DATASETS["jp8"].attribute_names
    n = dataset_count("jp8", SERIES_SCALE)
    for k in (0, 1, 86, 172, -1):
        assert len(series[k]) == n  # the count stays constant
    assert series.source == "dataset:jp8_series(scale=0.02,seed=3,steps=173)"
    assert series[5].source == "dataset:jp8(scale=0.02,seed=3,step=5/173)"


def test_series_steps_are_deterministic(series: TimeSeries) -> None:
    again = jp8_series(SERIES_SCALE, seed=3)
    for k in (0, 57, 140):
        assert same(series[k], again[k])
        assert same(series[k], series[k])
    other = jp8_series(SERIES_SCALE, seed=4)
    assert not np.array_equal(series[140].positions, other[140].positions)


def test_static_jp8_is_step_100_of_the_series() -> None:
    assert JP8_STATIC_STEP == 100
    s = jp8_series(SERIES_SCALE, seed=3)
    assert same(make_dataset("jp8", SERIES_SCALE, seed=3), s[JP8_STATIC_STEP])


def test_resampled_series_spans_the_same_evolution(series: TimeSeries) -> None:
    short = jp8_series(SERIES_SCALE, seed=3, steps=5)
    assert short.times == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert same(short[-1], series[-1]) and same(short[0], series[0])
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="steps"):
            jp8_series(0.01, steps=bad)  # type: ignore[arg-type]


def test_container_breaks_up_and_fuel_sprays_out(series: TimeSeries) -> None:
    start = series[0]
    fuel = start.attribute("material") == 1
    container = ~fuel
    assert 0.6 < fuel.mean() < 0.85
    assert (start.attribute("speed")[fuel] == 0).all()  # at rest before the rupture
    h = 1.8 * start.radius_scalar
    detached = []
    for k in (30, 60, 90, 120, 150, 172):
        moved = np.linalg.norm(series[k].positions - start.positions, axis=1) > 5.0
        detached.append(moved[container].mean())
    assert detached == sorted(detached) and detached[0] < 0.05 and detached[-1] > 0.5
    end = series[-1]
    spread = np.hypot(*end.positions[fuel, :2].T)
    assert spread.max() > 2 * np.hypot(*start.positions[fuel, :2].T).max()
    assert (end.positions[fuel, 2] < 3 * h).mean() > 0.05  # fuel pools on the ground
    hot = series[60].attribute("temperature")[container].mean()
    assert hot > start.attribute("temperature")[container].mean() + 50  # the fire heats it
    assert series[100].attribute("temperature")[fuel].max() > 1000  # released fuel burns
    assert end.positions[:, 2].min() >= 0.0  # nothing below the ground


@pytest.mark.slow
def test_series_steps_at_scale_one_keep_the_count_and_reuse_the_state(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The paper's 815,345 particles in every step, from one build of the intact state
    (each step is derived from it, never rebuilt). Speed belongs to the benchmarks."""
    calls = count_state_builds(monkeypatch)
    s = jp8_series()
    for k in (0, 50, 100, 172):
        assert len(s[k]) == 815_345
    assert calls == [815_345]


# -- memory --------------------------------------------------------------------------------------
def test_generation_peak_memory_stays_near_the_output() -> None:
    tracemalloc.start()
    try:
        ps = make_dataset("bullettorso", 0.05)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    out = ps.positions.nbytes + ps.attributes.nbytes
    assert peak < 1.8 * out, (peak, out)
