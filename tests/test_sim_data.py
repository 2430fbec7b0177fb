"""Simulation data as its users have it: any column, types and elements, radii, .gz, speed path.

The fast parser (pandas' C tokenizer) must read exactly what numpy's loadtxt reads; the
colours of a categorical attribute are checked pixel by pixel against the palette (albedo
ratio per channel equal within 1e-5, i.e. the hue is the type's).
"""

from __future__ import annotations

import gzip
import io
import shutil

import numpy as np
import pytest

from cgt_drjit.camera import Camera
from cgt_drjit.categories import categories, parse_type_radius, with_type_radii
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.io import FormatError, load_scene, load_series, scene_columns
from cgt_drjit.io._text import parse_columns
from cgt_drjit.particles import ParticleSet
from cgt_drjit.render import Settings, render

COLUMNS = "id type x y z vx vy vz fx fy fz c_pe c_ke"


def _dump(path, n=60, steps=(0, 100), seed=0) -> np.ndarray:
    """A LAMMPS-style dump (shuffled ids, 13 columns); returns the table of the first step."""
    rng = np.random.default_rng(seed)
    first = None
    with open(path, "w") as f:
        for t in steps:
            ids, kinds = rng.permutation(n) + 1, rng.integers(1, 4, n)
            table = np.column_stack(
                [ids, kinds, rng.uniform(0, 8, (n, 3)), rng.normal(size=(n, 8))]
            )
            f.write(f"ITEM: TIMESTEP\n{t}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n"
                    f"0 8\n0 8\n0 8\nITEM: ATOMS {COLUMNS}\n")  # fmt: skip
            np.savetxt(f, table, fmt=["%d", "%d"] + ["%.6g"] * 11)
            first = table if first is None else first
    return first


def test_any_column_loads(tmp_path) -> None:
    table = _dump(tmp_path / "d.lammpstrj")
    ps = load_scene(tmp_path / "d.lammpstrj", attributes=["c_pe", "c_ke", "type"])
    assert ps.attribute_names == ("c_pe", "c_ke", "type")
    order = np.argsort(table[:, 0])
    np.testing.assert_allclose(ps.attribute("c_pe"), table[order, 11], rtol=1e-5, atol=1e-6)
    roles = dict(scene_columns(tmp_path / "d.lammpstrj"))
    assert roles["c_pe"] == roles["type"] == "attribute" and roles["x"] == "position"
    assert roles["id"] == "id"
    with pytest.raises(FormatError, match="c_nope"):
        load_scene(tmp_path / "d.lammpstrj", attributes=["c_nope"])


def test_gzip_reads_like_the_plain_file(tmp_path) -> None:
    _dump(tmp_path / "d.lammpstrj")
    with open(tmp_path / "d.lammpstrj", "rb") as f:
        with gzip.open(tmp_path / "d.lammpstrj.gz", "wb") as g:
            shutil.copyfileobj(f, g)
    plain = load_series(tmp_path / "d.lammpstrj", attributes=["c_pe"])
    packed = load_series(tmp_path / "d.lammpstrj.gz", attributes=["c_pe"])
    assert packed.times == plain.times == [0, 100]
    for k in range(2):
        assert np.array_equal(packed[k].positions, plain[k].positions)
        assert np.array_equal(packed[k].attributes, plain[k].attributes)
    (tmp_path / "bad.lammpstrj.gz").write_bytes(b"\x1f\x8b not gzip at all")
    with pytest.raises(FormatError, match="decompress"):
        load_scene(tmp_path / "bad.lammpstrj.gz")


@pytest.mark.parametrize(
    "text",
    [
        b"1 2 3\n4 5 6\n",
        b"  1  2   3 \n\t4 5 6\r\n",
        b"1.5e3 -2 nan\n1 2 3\n",
        b"1 2\n3 4 5\n",
        b"1 2 3\n4 x 6\n",
        b"1 2 3\n4 5 6 7\n",
    ],  # fmt: skip
)
def test_fast_parser_agrees_with_numpy(text: bytes) -> None:
    """Same table as numpy's loadtxt, or the same FormatError; NaN tokens left to numpy."""
    try:
        expected = np.loadtxt(io.BytesIO(text), ndmin=2, comments=None, usecols=[0, 2])
        expected = expected if expected.shape == (2, 2) else None
    except ValueError:
        expected = None
    if expected is None:
        with pytest.raises(FormatError):
            parse_columns("t.txt", text, 1, 2, ["a", "b", "c"], [0, 2])
    else:
        got = parse_columns("t.txt", text, 1, 2, ["a", "b", "c"], [0, 2])
        np.testing.assert_array_equal(got, expected)


def test_xyz_species_are_labelled_types(tmp_path) -> None:
    path = tmp_path / "m.xyz"
    path.write_text("4\nProperties=species:S:1:pos:R:3\nO 0 0 0\nH 1 0 0\nH 0 1 0\nCu 3 3 3\n")
    ps = load_scene(path, attributes=["species_id"])
    assert ps.labels == {"species_id": ("Cu", "H", "O")}
    assert ps.attribute("species_id").tolist() == [2, 1, 1, 0]
    cats = categories(ps, "species_id")
    assert cats.labels == ("Cu", "H", "O")
    bigger = with_type_radii(ps, "species_id", parse_type_radius("Cu:1.2,H:0.3"))
    assert bigger.radii.tolist() == pytest.approx([0.5, 0.3, 0.3, 1.2])
    pytest.importorskip("ase", reason="element colours and radii come from ase.data")
    from cgt_drjit.categories import with_element_radii

    assert cats.source == "jmol"
    covalent = with_element_radii(ps, "species_id", "covalent")
    assert covalent.radii.tolist() == pytest.approx([0.66, 0.31, 0.31, 1.32], abs=0.01)


def test_type_radius_errors() -> None:
    ps = ParticleSet(np.zeros((3, 3)) + np.arange(3)[:, None], 0.5, {"type": [1, 2, 2]})
    with pytest.raises(ValueError, match="TYPE:RADIUS"):
        parse_type_radius("1=0.4")
    with pytest.raises(ValueError, match="no particle has type 7"):
        with_type_radii(ps, "type", {"7": 1.0})
    out = with_type_radii(ps, "type", {"2": 0.25})
    assert out.radii.tolist() == [0.5, 0.25, 0.25]
    with pytest.raises(ValueError, match="not an integer"):
        categories(ParticleSet(np.zeros((2, 3)), 0.5, {"type": [1.0, 1.5]}), "type")


def test_types_render_in_their_palette_colour() -> None:
    rng = np.random.default_rng(4)
    ps = ParticleSet(rng.uniform(0, 10, (400, 3)), 0.7, {"type": rng.integers(1, 5, 400)})
    cats = categories(ps, "type")
    assert cats.source == "tab10" and cats.base == 1 and cats.values == (1, 2, 3, 4)
    settings = Settings(attribute="type", palette=cats.table, value_range=(1.0, 4.0))
    frame = render(SphereCenterGrid.build(ps), Camera.auto_frame(*ps.bounds, 48, 48), settings)
    hit = frame.hit
    kind = ps.attribute("type")[frame.ids[hit]].astype(int)
    albedo = np.asarray(cats.table)[kind - 1]
    ratio = frame.rgb[hit] / albedo
    assert np.abs(ratio / ratio[:, :1] - 1).max() < 1e-5  # same hue as the type's colour
    assert len(np.unique(kind)) == 4
