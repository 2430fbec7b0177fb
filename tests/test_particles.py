"""ParticleSet validation and the lazy TimeSeries.

Every bad input gets its own test; each checks that the error is a
ParticleDataError whose message names the source, the field and the offending
value or particle index, so that a user can find the bad record in a file.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from cgt_drjit.particles import MAX_ATTRIBUTES, ParticleDataError, ParticleSet, TimeSeries

SRC = "frames/step-0042.xyz"
N = 5


def positions(n: int = N) -> np.ndarray:
    return np.arange(3 * n, dtype=np.float64).reshape(n, 3) / 4


def error(*args: object, **kwargs: object) -> str:
    """Construct a ParticleSet from SRC that must fail; return the message."""
    with pytest.raises(ParticleDataError) as info:
        ParticleSet(*args, source=SRC, **kwargs)
    message = str(info.value)
    assert SRC in message
    return message


# -- positions -------------------------------------------------------------------


def test_nan_in_positions():
    pos = positions()
    pos[2, 1] = np.nan
    message = error(pos, 0.1)
    assert "'positions'" in message and "particle 2" in message and "nan" in message


@pytest.mark.parametrize("value", [np.inf, -np.inf], ids=["+inf", "-inf"])
def test_inf_in_positions(value):
    pos = positions()
    pos[3, 0] = value
    message = error(pos, 0.1)
    assert "'positions'" in message and "particle 3" in message
    assert ("-inf" in message) == (value < 0) and "inf" in message


@pytest.mark.parametrize("shape", [(N, 2), (N,), (N, 3, 1)])
def test_positions_wrong_shape(shape):
    message = error(np.zeros(shape), 0.1)
    assert "'positions'" in message and str(shape) in message and "(N, 3)" in message


def test_no_particles():
    message = error(np.zeros((0, 3)), 0.1)
    assert "'positions'" in message and "empty" in message and "N >= 1" in message


def test_ragged_positions():
    message = error([[0, 0, 0], [1, 1]], 0.1)
    assert "'positions'" in message and "not a numeric array" in message


# -- radii -----------------------------------------------------------------------


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf], ids=str)
def test_non_finite_scalar_radius(value):
    message = error(positions(), value)
    assert "'radii'" in message and str(np.float32(value)) in message


@pytest.mark.parametrize("value", [np.nan, np.inf], ids=str)
def test_non_finite_radius_per_particle(value):
    radii = np.full(N, 0.1)
    radii[1] = value
    message = error(positions(), radii)
    assert "'radii'" in message and "particle 1" in message and str(np.float32(value)) in message


@pytest.mark.parametrize("value", [0.0, -0.5], ids=["zero", "negative"])
def test_non_positive_scalar_radius(value):
    message = error(positions(), value)
    assert "'radii'" in message and f"is {value}" in message and "> 0" in message


@pytest.mark.parametrize("value", [0.0, -0.5], ids=["zero", "negative"])
def test_non_positive_radius_per_particle(value):
    radii = np.full(N, 0.1)
    radii[3] = value
    message = error(positions(), radii)
    assert "'radii'" in message and f"is {value} at particle 3" in message


def test_radii_length_mismatch():
    message = error(positions(), np.full(N - 1, 0.1))
    assert "'radii'" in message and f"({N - 1},)" in message and f"{N} positions" in message


# -- attributes ------------------------------------------------------------------


def test_attribute_column_length_mismatch_dict():
    message = error(positions(), 0.1, {"speed": np.zeros(N), "type": np.zeros(N - 1)})
    assert "'attributes['type']'" in message and f"({N - 1},)" in message


def test_attribute_column_length_mismatch_array():
    message = error(positions(), 0.1, np.zeros((N - 1, 2)))
    assert "'attributes'" in message and f"({N - 1}, 2)" in message


def test_too_many_attributes():
    names = [f"a{i}" for i in range(MAX_ATTRIBUTES + 1)]
    message = error(positions(), 0.1, {name: np.zeros(N) for name in names})
    assert "'attributes'" in message and f"{MAX_ATTRIBUTES + 1} attributes" in message
    assert str(names) in message


def test_too_many_attribute_columns():
    message = error(positions(), 0.1, np.zeros((N, MAX_ATTRIBUTES + 1)))
    assert "'attributes'" in message and f"at most {MAX_ATTRIBUTES}" in message


def test_duplicate_attribute_names():
    message = error(positions(), 0.1, np.zeros((N, 2)), ["q", "q"])
    assert "'attribute_names'" in message and "['q', 'q']" in message


def test_duplicate_attribute_names_after_str():
    message = error(positions(), 0.1, {1: np.zeros(N), "1": np.zeros(N)})
    assert "'attribute_names'" in message and "['1', '1']" in message


def test_empty_attribute_name():
    message = error(positions(), 0.1, {"speed": np.zeros(N), "": np.zeros(N)})
    assert "'attribute_names'" in message and "['speed', '']" in message


def test_attribute_names_count_mismatch():
    message = error(positions(), 0.1, np.zeros((N, 2)), ["speed"])
    assert "'attribute_names'" in message and "1 names for 2 columns" in message


def test_attribute_names_with_dict():
    error(positions(), 0.1, {"speed": np.zeros(N)}, ["speed"])


def test_attribute_names_without_attributes():
    message = error(positions(), 0.1, None, ["speed"])
    assert "attribute_names" in message


def test_nan_in_attribute():
    speed = np.zeros(N)
    speed[4] = np.nan
    message = error(positions(), 0.1, {"speed": speed})
    assert "'attributes['speed']'" in message and "particle 4" in message and "nan" in message


# -- dtypes ----------------------------------------------------------------------

BAD_DTYPES = {
    "strings": np.array([["a", "b", "c"]] * N),
    "object": np.array([[0.0, 1.0, None]] * N, dtype=object),
    "complex": np.zeros((N, 3), dtype=np.complex128),
    "bool": np.zeros((N, 3), dtype=bool),
}


@pytest.mark.parametrize("name", BAD_DTYPES)
def test_non_numeric_positions(name):
    bad = BAD_DTYPES[name]
    message = error(bad, 0.1)
    assert "'positions'" in message and f"dtype {bad.dtype}" in message


@pytest.mark.parametrize("name", BAD_DTYPES)
def test_non_numeric_radii(name):
    bad = BAD_DTYPES[name][:, 0]
    message = error(positions(), bad)
    assert "'radii'" in message and f"dtype {bad.dtype}" in message


@pytest.mark.parametrize("name", BAD_DTYPES)
def test_non_numeric_attribute(name):
    bad = BAD_DTYPES[name][:, 0]
    message = error(positions(), 0.1, {"speed": bad})
    assert "attributes['speed']" in message and f"dtype {bad.dtype}" in message


def test_non_numeric_scalar_radius():
    message = error(positions(), "0.1")
    assert "'radii'" in message and "dtype <U3" in message


# -- float64 overflow: reported with the value as given, never turned into inf ---


@pytest.mark.parametrize("value", [1e39, -1e39])
def test_position_too_large_for_float32(value):
    pos = positions()
    pos[3, 2] = value
    message = error(pos, 0.1)
    assert "'positions'" in message and f"{value:g}" in message and "particle 3" in message
    assert "too large for float32" in message


def test_scalar_radius_too_large_for_float32():
    message = error(positions(), 1e39)
    assert "'radii'" in message and "1e+39" in message and "too large for float32" in message


def test_radius_per_particle_too_large_for_float32():
    radii = np.full(N, 0.1)
    radii[2] = 1e300
    message = error(positions(), radii)
    assert "'radii'" in message and "1e+300" in message and "particle 2" in message


def test_attribute_too_large_for_float32():
    speed = np.zeros(N)
    speed[1] = 5e38
    message = error(positions(), 0.1, {"speed": speed})
    assert "attributes['speed']" in message and "5e+38" in message and "particle 1" in message


def test_largest_float32_is_accepted():
    pos = positions()
    pos[0, 0] = float(np.finfo(np.float32).max)
    ps = ParticleSet(pos, 0.1)
    assert ps.positions[0, 0] == np.finfo(np.float32).max


# -- valid input -----------------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.float64, np.int64, np.int32, np.uint16, np.float16])
def test_input_converted_to_float32(dtype):
    pos = (np.arange(3 * N).reshape(N, 3) % 7).astype(dtype)
    radii = np.arange(1, N + 1).astype(dtype)
    attrs = (np.arange(2 * N).reshape(N, 2) % 5).astype(dtype)
    ps = ParticleSet(pos, radii, attrs)
    for array, given_ in ((ps.positions, pos), (ps.radii, radii), (ps.attributes, attrs)):
        assert array.dtype == np.float32 and array.flags.c_contiguous
        np.testing.assert_array_equal(array, given_.astype(np.float64))
    assert ps.attribute_names == ("attr0", "attr1")


def test_scalar_radius_kept_as_scalar():
    ps = ParticleSet(positions(), 0.25)
    assert ps.radius_scalar == 0.25 and ps.r_max == 0.25
    assert ps.radii.shape == (N,) and ps.radii.dtype == np.float32
    assert ps.radii.strides == (0,)  # a broadcast view of one float, not N copies
    assert not ps.radii.flags.writeable
    np.testing.assert_array_equal(ps.radii, np.full(N, 0.25, np.float32))


def test_one_element_radii_is_a_scalar():
    assert ParticleSet(positions(), np.array([0.5])).radius_scalar == 0.5


def test_per_particle_radii():
    radii = np.array([0.1, 0.4, 0.2, 0.3, 0.1])
    ps = ParticleSet(positions(), radii)
    assert ps.radius_scalar is None
    assert ps.r_max == pytest.approx(0.4)
    np.testing.assert_array_equal(ps.radii, radii.astype(np.float32))


def test_bounds_and_center_bounds():
    pos = np.array([[0, 0, 0], [1, 2, 3], [-1, 5, 1]], np.float32)
    radii = np.array([0.5, 1.0, 0.25], np.float32)
    ps = ParticleSet(pos, radii)
    lo, hi = ps.center_bounds
    np.testing.assert_array_equal(lo, [-1, 0, 0])
    np.testing.assert_array_equal(hi, [1, 5, 3])
    lo, hi = ps.bounds
    np.testing.assert_array_equal(lo, [-1.25, -0.5, -0.5])
    np.testing.assert_array_equal(hi, [2, 5.25, 4])
    lo, hi = ParticleSet(pos, 0.5).bounds
    np.testing.assert_array_equal(lo, [-1.5, -0.5, -0.5])
    np.testing.assert_array_equal(hi, [1.5, 5.5, 3.5])


@pytest.mark.parametrize("n", [1, 2, 511, 512, 513, 1024, 1537, 20_000])
def test_center_bounds_in_blocks_of_rows_equal_numpys_own(n):
    """Bounds reduce EXTREMA_ROWS rows at a time, then the rest: every row counts once,
    wherever the extremes lie (first row, last row, inside a block, in the tail)."""
    rng = np.random.default_rng(n)
    for row in {0, n - 1, n // 2}:
        pos = (rng.standard_normal((n, 3)) * 50).astype(np.float32)
        pos[row] = [1e4, -1e4, 2e4]
        lo, hi = ParticleSet(pos, 0.5).center_bounds
        np.testing.assert_array_equal(lo, pos.min(axis=0))
        np.testing.assert_array_equal(hi, pos.max(axis=0))
        assert lo.dtype == np.float32


def test_attribute_by_name():
    speed, kind = np.arange(N) * 1.5, np.arange(N) % 2
    ps = ParticleSet(positions(), 0.1, {"speed": speed, "type": kind}, source=SRC)
    assert ps.attribute_names == ("speed", "type")
    np.testing.assert_array_equal(ps.attribute("speed"), speed.astype(np.float32))
    np.testing.assert_array_equal(ps.attribute("type"), kind.astype(np.float32))
    with pytest.raises(KeyError) as info:
        ps.attribute("mass")
    assert "'mass'" in str(info.value) and SRC in str(info.value) and "speed" in str(info.value)


def test_no_attributes():
    ps = ParticleSet(positions(), 0.1)
    assert ps.attribute_names == () and ps.attributes.shape == (N, 0)
    assert len(ps) == ps.n == N


@pytest.mark.parametrize("scalar_radius", [True, False])
def test_subset_keeps_order_and_names(scalar_radius):
    radii = 0.3 if scalar_radius else np.arange(1, N + 1) / 10
    attrs = {"speed": np.arange(N) * 2.0, "type": np.arange(N) % 3}
    ps = ParticleSet(positions(), radii, attrs, source=SRC)
    keep = np.array([3, 0, 4])
    sub = ps.subset(keep)
    assert sub.attribute_names == ("speed", "type") and SRC in sub.source
    np.testing.assert_array_equal(sub.positions, ps.positions[keep])
    np.testing.assert_array_equal(sub.radii, ps.radii[keep])
    np.testing.assert_array_equal(sub.attributes, ps.attributes[keep])
    assert (
        sub.radius_scalar == ps.radius_scalar == (float(np.float32(0.3)) if scalar_radius else None)
    )
    mask = np.array([False, True, True, False, True])
    np.testing.assert_array_equal(ps.subset(mask).positions, ps.positions[[1, 2, 4]])


@pytest.mark.parametrize("radii", [0.1, np.full(N, 0.1, np.float32)], ids=["scalar", "array"])
def test_arrays_read_only(radii):
    ps = ParticleSet(positions(), radii, np.zeros((N, 2), np.float32))
    for array in (ps.positions, ps.radii, ps.attributes, ps.attribute("attr1")):
        assert not array.flags.writeable
        with pytest.raises(ValueError):
            array[0] = 1


def test_float32_arrays_adopted_without_copy_and_frozen():
    """Owned float32 input is kept as is (no second copy of a large scene), but frozen."""
    pos = positions().astype(np.float32)
    radii = np.full(N, 0.1, np.float32)
    speed = np.arange(N, dtype=np.float32)
    ps = ParticleSet(pos, radii, speed)
    assert ps.positions is pos and ps.radii is radii and np.shares_memory(ps.attributes, speed)
    for array in (pos, radii, speed):
        assert not array.flags.writeable
        with pytest.raises(ValueError):
            array[0] = np.nan  # cannot bypass validation through the caller's reference


def test_views_of_caller_buffers_are_copied():
    """A view is copied: freezing it would leave its base writable."""
    table = np.zeros((2 * N, 4), np.float32)
    pos = np.ascontiguousarray(table[:, :3])[:N]  # contiguous float32 views: no conversion
    radii = np.full(2 * N, 0.1, np.float32)[N:]
    speed = np.zeros(N + 1, np.float32)[1:]
    ps = ParticleSet(pos, radii, {"speed": speed})
    for view in (pos, radii, speed):
        assert view.flags.writeable
        view[0] = np.nan  # after validation
    assert ps.positions[0, 0] == 0 and ps.radii[0] == np.float32(0.1)
    assert ps.attribute("speed")[0] == 0


finite32 = st.floats(allow_nan=False, allow_infinity=False, width=32)
positive32 = st.floats(min_value=0, exclude_min=True, allow_infinity=False, width=32)


@st.composite
def particle_data(draw):
    n = draw(st.integers(1, 20))
    pos = draw(hnp.arrays(np.float32, (n, 3), elements=finite32))
    scalar = draw(st.booleans())
    radii = draw(positive32) if scalar else draw(hnp.arrays(np.float32, n, elements=positive32))
    attrs = draw(hnp.arrays(np.float32, (n, draw(st.integers(0, 4))), elements=finite32))
    return pos, radii, attrs


@settings(max_examples=60, deadline=None)
@given(particle_data())
def test_finite_float32_round_trips_exactly(data):
    pos, radii, attrs = data
    ps = ParticleSet(pos, radii, attrs)
    assert np.array_equal(ps.positions.view(np.uint32), pos.view(np.uint32))
    assert np.array_equal(ps.attributes.view(np.uint32), attrs.view(np.uint32))
    expected = np.broadcast_to(np.float32(radii), (len(pos),))
    assert np.array_equal(ps.radii.view(np.uint32), expected.view(np.uint32))
    assert ps.r_max == float(np.max(expected))
    # float64 copies of float32 values convert back exactly too
    again = ParticleSet(pos.astype(np.float64), np.float64(radii) if np.ndim(radii) == 0 else radii)
    assert np.array_equal(again.positions.view(np.uint32), pos.view(np.uint32))


# -- TimeSeries ------------------------------------------------------------------


class Loaders:
    """Step loaders that count their calls."""

    def __init__(self, names_per_step):
        self.names = list(names_per_step)
        self.calls = [0] * len(self.names)

    def loader(self, k):
        def load():
            self.calls[k] += 1
            names = self.names[k]
            attrs = {name: np.full(N, k, np.float32) for name in names}
            return ParticleSet(positions() + k, 0.1, attrs, source=f"step{k}")

        return load

    def series(self, times=None):
        return TimeSeries([self.loader(k) for k in range(len(self.names))], times, source=SRC)


def test_series_is_lazy():
    steps = Loaders([("a",)] * 4)
    series = steps.series()
    assert len(series) == 4 and steps.calls == [0, 0, 0, 0]
    step = series[2]
    assert steps.calls == [0, 0, 1, 0] and step.source == "step2"
    assert series.attribute_names == ("a",)
    assert steps.calls == [0, 0, 1, 0]  # known from step 2 already
    series[2]
    assert steps.calls == [0, 0, 2, 0]  # steps are not kept in memory


def test_series_attribute_names_read_from_first_step_once():
    steps = Loaders([("a", "b")] * 3)
    series = steps.series()
    assert series.attribute_names == ("a", "b") and series.attribute_names == ("a", "b")
    assert steps.calls == [1, 0, 0]


def test_series_len_iteration_and_indexing():
    steps = Loaders([("a",)] * 3)
    series = steps.series([0.5, 1.0, 4.0])
    assert series.times == [0.5, 1.0, 4.0]
    assert [s.source for s in series] == ["step0", "step1", "step2"]
    assert steps.calls == [1, 1, 1]
    assert series[-1].source == "step2" and series[-3].source == "step0"
    for k in (3, -4):
        with pytest.raises(IndexError, match=f"step {k} out of range 0..2"):
            series[k]


def test_series_default_times():
    assert Loaders([()] * 3).series().times == [0, 1, 2]


@pytest.mark.parametrize(
    "times, bad", [([0, 1, 1], 2), ([0, 2, 1], 2), ([3, 1, 2], 1), ([0, math.nan, 2], 1)]
)
def test_series_times_strictly_increasing(times, bad):
    with pytest.raises(ParticleDataError) as info:
        Loaders([()] * 3).series(times)
    message = str(info.value)
    assert SRC in message and "strictly increasing" in message and f"step {bad}" in message


def test_series_times_count_mismatch():
    with pytest.raises(ParticleDataError, match="2 times for 3 steps"):
        Loaders([()] * 3).series([0, 1])


def test_empty_series():
    with pytest.raises(ParticleDataError, match="at least one step") as info:
        TimeSeries([], source=SRC)
    assert SRC in str(info.value)


def test_series_attribute_names_must_match():
    series = Loaders([("a", "b"), ("a", "b"), ("a", "c")]).series([0.0, 0.5, 1.0])
    series[0], series[1]
    with pytest.raises(ParticleDataError) as info:
        series[2]
    message = str(info.value)
    assert SRC in message and "step 2 (time 1.0)" in message
    assert "['a', 'c']" in message and "['a', 'b']" in message
    with pytest.raises(ParticleDataError, match="step 2"):
        list(series)


def test_series_attribute_mismatch_names_normalised_step():
    series = Loaders([("a",), ("a",), ("b",)]).series()
    series[0]
    with pytest.raises(ParticleDataError, match=r"step 2 \(time 2\)"):
        series[-1]


def test_series_attribute_mismatch_names_reference_step():
    series = Loaders([("a",), ("a",), ("b",)]).series()
    series[2]  # the odd one out, loaded first
    with pytest.raises(ParticleDataError, match=r"step 0 .*\(read from step 2\)"):
        series[0]
