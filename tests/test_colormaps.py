"""Colour maps: the shipped tables against matplotlib, interpolation, clamping, compile-once."""

from __future__ import annotations

import drjit as dr
import numpy as np
import pytest
from drjit.llvm import Array3f, Float
from jit_checks import compiled_kernels

from cgt_drjit.colormaps import (
    apply_colormap,
    apply_colormap_numpy,
    colormap,
    colormap_names,
    colormap_srgb,
    lut_to_drjit,
    srgb_to_linear,
)
from cgt_drjit.image_io import linear_to_srgb8

REQUIRED = ("viridis", "magma", "coolwarm", "gray", "plasma", "inferno", "turbo")


def _rgb(c: Array3f) -> np.ndarray:
    return np.stack([c[i].numpy() for i in range(3)], axis=-1)


def _encode_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear RGB to sRGB-encoded floats (IEC 61966-2-1)."""
    c = np.asarray(linear, dtype=np.float64)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)


def test_names_and_table_shape():
    assert set(REQUIRED) <= set(colormap_names())
    for name in colormap_names():
        table = colormap(name)
        assert table.shape == (256, 3) and table.dtype == np.float32
        assert 0.0 <= table.min() and table.max() <= 1.0


def test_table_is_a_fresh_copy():
    table = colormap("viridis")
    table[:] = 0.0
    assert colormap("viridis").max() > 0.5


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown colour map 'virdis'") as info:
        colormap("virdis")
    for name in REQUIRED:
        assert name in str(info.value)


@pytest.mark.parametrize("name", REQUIRED)
def test_tables_equal_matplotlib(name):
    """colormap_srgb is matplotlib's (sRGB) table; colormap is it decoded to linear RGB."""
    matplotlib = pytest.importorskip("matplotlib")
    expected = matplotlib.colormaps[name](np.linspace(0.0, 1.0, 256))[:, :3]
    assert np.abs(colormap_srgb(name) - expected).max() < 1e-6
    assert np.abs(colormap(name) - srgb_to_linear(expected)).max() < 1e-6


def test_srgb_decoding():
    """The sRGB transfer function (IEC 61966-2-1) at known points, and the inverse of the
    PNG writer's encoding."""
    np.testing.assert_allclose(srgb_to_linear([0.0, 0.04045, 0.5, 1.0]),
                               [0.0, 0.04045 / 12.92, 0.21404114, 1.0], rtol=1e-6)  # fmt: skip
    codes = np.arange(256)
    assert np.array_equal(linear_to_srgb8(srgb_to_linear(codes / 255.0)), codes)


@pytest.mark.parametrize("name", REQUIRED)
def test_encoded_tables_are_matplotlibs_colours(name):
    """What a PNG shows of an unshaded table entry is matplotlib's 8-bit colour, within 1."""
    matplotlib = pytest.importorskip("matplotlib")
    expected = np.round(matplotlib.colormaps[name](np.linspace(0.0, 1.0, 256))[:, :3] * 255)
    shown = linear_to_srgb8(colormap(name)).astype(np.int64)
    assert np.abs(shown - expected).max() <= 1


@pytest.mark.parametrize("name", ["viridis", "coolwarm"])
def test_entries_and_midpoints(name):
    """Entry i sits at i / 255; halfway between two entries is their mean."""
    table = colormap(name).astype(np.float64)
    at_entries = _rgb(apply_colormap(Float(np.arange(256) / 255.0), 0.0, 1.0, table))
    assert np.abs(at_entries - table).max() < 1e-6
    mid = _rgb(apply_colormap(Float((np.arange(255) + 0.5) / 255.0), 0.0, 1.0, table))
    assert np.abs(mid - 0.5 * (table[:-1] + table[1:])).max() < 1e-6


@pytest.mark.parametrize("name", ["gray", "coolwarm"])
def test_interpolation_follows_a_continuous_map(name):
    """For matplotlib's piecewise-linear maps, interpolating 256 (linear RGB) entries is
    nearly exact in what is shown (sRGB, compared with matplotlib's own values)."""
    matplotlib = pytest.importorskip("matplotlib")
    x = np.linspace(0.0, 1.0, 4097)
    fine = matplotlib.colormaps[name].resampled(4097)(x)[:, :3]
    ours = _encode_srgb(_rgb(apply_colormap(Float(x), 0.0, 1.0, colormap(name))))
    assert np.abs(ours - fine).max() < 1e-3


def test_drjit_matches_numpy_twin():
    rng = np.random.default_rng(3)
    values = np.concatenate(
        [rng.uniform(-5.0, 15.0, 2000), [np.nan, np.inf, -np.inf, -2.0, 10.0, 4.0]]
    ).astype(np.float32)
    table = colormap("turbo")
    for lo, hi in [(-2.0, 10.0), (10.0, -2.0), (3.5, 3.5), (0.0, 1e-3)]:
        ours = _rgb(apply_colormap(Float(values), lo, hi, table))
        twin = apply_colormap_numpy(values, lo, hi, table)
        assert np.isfinite(ours).all()
        assert np.abs(ours - twin).max() < 1e-5, (lo, hi)


def test_clamping_outside_the_range():
    table = colormap("magma")
    values = Float([-1e30, -3.0, 2.0 - 1e-3, 7.0 + 1e-3, 9.0, 1e30, np.inf, -np.inf])
    c = _rgb(apply_colormap(values, 2.0, 7.0, table))
    np.testing.assert_allclose(c[:3], np.repeat(table[:1], 3, axis=0), atol=1e-7)
    np.testing.assert_allclose(c[3:7], np.repeat(table[-1:], 4, axis=0), atol=1e-7)
    np.testing.assert_allclose(c[7], table[0], atol=1e-7)


def test_empty_range_maps_to_the_first_entry_like_matplotlib():
    table = colormap("viridis")
    c = _rgb(apply_colormap(Float([-1.0, 2.0, 3.0, np.inf, np.nan]), 2.0, 2.0, table))
    np.testing.assert_allclose(c, np.repeat(table[:1], 5, axis=0), atol=1e-7)
    matplotlib = pytest.importorskip("matplotlib")
    assert np.all(matplotlib.colors.Normalize(2.0, 2.0)(np.array([1.0, 2.0, 3.0])) == 0.0)


def test_reversed_range_reverses_the_map():
    table = colormap("viridis")
    values = Float(np.linspace(0.0, 1.0, 101))
    forward = _rgb(apply_colormap(values, 0.0, 1.0, table))
    backward = _rgb(apply_colormap(values, 1.0, 0.0, table))
    assert np.abs(forward[::-1] - backward).max() < 1e-6


def test_bad_tables_and_bounds_are_rejected():
    with pytest.raises(ValueError, match="expected \\(K, 3\\)"):
        apply_colormap(Float([0.5]), 0.0, 1.0, np.zeros((256, 4)))
    with pytest.raises(ValueError, match="expected 3 K"):
        apply_colormap(Float([0.5]), 0.0, 1.0, Float([0.0, 1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="one value"):
        apply_colormap(Float([0.5]), Float([0.0, 1.0]), 1.0, colormap("gray"))


def test_new_range_or_map_compiles_nothing():
    values = Float(np.linspace(-1.0, 2.0, 1000, dtype=np.float32))
    viridis, magma = lut_to_drjit(colormap("viridis")), lut_to_drjit(colormap("magma"))
    dr.eval(values)

    def run(lo: float | Float, hi: float, lut: Float) -> None:
        dr.eval(apply_colormap(values, lo, hi, lut))

    history, fresh = compiled_kernels(
        lambda: run(0.0, 1.0, viridis),
        lambda: (run(-0.5, 1.5, viridis), run(0.25, 0.75, magma), run(Float(0.3), 0.9, magma)),
    )
    assert len(history) == 3 and fresh == []
