"""XYZ and extended XYZ: properties, species, lazy frames, and errors located to the line."""

from __future__ import annotations

from pathlib import Path

import format_checks as checks
import numpy as np
import pytest
from hypothesis import given, settings

from cgt_drjit.io import open_xyz_series, read_xyz, scan_xyz, write_xyz
from cgt_drjit.io import xyz as xyz_mod
from cgt_drjit.io.xyz import parse_comment
from cgt_drjit.particles import ParticleSet

write = checks.write_as("atoms.xyz")


WATER = "3\nwater\nO 0.0 0.0 0.0\nH 0.76 0.59 0.0\nH -0.76 0.59 0.0\n"

# what ASE writes for Atoms with per-atom "radius", "charge" and momenta
ASE_STYLE = (
    "3\n"
    'Lattice="5.0 0.0 0.0 0.0 5.0 0.0 0.0 0.0 5.0" '
    "Properties=species:S:1:pos:R:3:radius:R:1:charge:R:1:momenta:R:3:fixed:L:1:tag:I:1 "
    'energy=-1.5 pbc="T T T"\n'
    "O 0.0 0.0 0.0 0.3 -0.8 1 1 1 T 7\n"
    "H 1.0 0.0 0.0 0.2 0.4 1 1 1 F 8\n"
    "H 0.0 1.0 0.0 0.2 0.4 1 1 1 F 9\n"
)


# -- reading -----------------------------------------------------------------------------------


def test_plain_xyz(tmp_path: Path) -> None:
    ps = read_xyz(write(tmp_path, WATER))
    assert np.allclose(ps.positions, [[0, 0, 0], [0.76, 0.59, 0], [-0.76, 0.59, 0]])
    assert ps.radius_scalar == 0.5 and ps.attribute_names == ()
    assert read_xyz(tmp_path / "atoms.xyz", default_radius=1.5).radius_scalar == 1.5


def test_plain_xyz_extra_fields_ignored(tmp_path: Path) -> None:
    ps = read_xyz(write(tmp_path, "2\n\nC 0 0 0 9 9\nC 1 1 1 9 9\n"))
    assert ps.positions[1].tolist() == [1, 1, 1]


def test_species_id_on_request(tmp_path: Path) -> None:
    ps = read_xyz(write(tmp_path, WATER), attributes=["species_id"])
    assert ps.attribute("species_id").tolist() == [1, 0, 0]  # sorted species: H=0, O=1


def test_extended_xyz_ase_style(tmp_path: Path) -> None:
    path = write(tmp_path, ASE_STYLE, "ase.extxyz")
    ps = read_xyz(path)
    assert np.allclose(ps.radii, [0.3, 0.2, 0.2])
    # default: one-column numeric properties in order; momenta (3 columns) is skipped
    assert ps.attribute_names == ("charge", "fixed", "tag")
    assert np.allclose(ps.attributes, [[-0.8, 1, 7], [0.4, 0, 8], [0.4, 0, 9]])
    frame = scan_xyz(path)[0]
    assert frame.extended and frame.info["Lattice"] == "5.0 0.0 0.0 0.0 5.0 0.0 0.0 0.0 5.0"
    assert frame.info["energy"] == "-1.5"


def test_extended_choose_attributes(tmp_path: Path) -> None:
    path = write(tmp_path, ASE_STYLE, "ase.extxyz")
    ps = read_xyz(path, attributes=["tag", "species_id"])
    assert ps.attribute_names == ("tag", "species_id")
    assert ps.attributes.tolist() == [[7, 1], [8, 0], [9, 0]]


def test_default_attributes_stop_at_four(tmp_path: Path) -> None:
    text = "1\nProperties=pos:R:3:a:R:1:b:R:1:c:I:1:d:R:1:e:R:1\n0 0 0 1 2 3 4 5\n"
    assert read_xyz(write(tmp_path, text)).attribute_names == ("a", "b", "c", "d")


def test_radii_alias_and_no_species(tmp_path: Path) -> None:
    text = "2\nProperties=pos:R:3:radii:R:1\n0 0 0 0.1\n1 1 1 0.2\n"
    ps = read_xyz(write(tmp_path, text))
    assert np.allclose(ps.radii, [0.1, 0.2]) and ps.attribute_names == ()


def test_lowercase_properties_key(tmp_path: Path) -> None:
    text = "1\nproperties=species:S:1:pos:R:3\nAr 1 2 3\n"
    assert read_xyz(write(tmp_path, text)).positions[0].tolist() == [1, 2, 3]


def test_parse_comment_quotes() -> None:
    info = parse_comment('a=1 b="x y \\"z\\"" c={1 2} flag Properties=pos:R:3')
    assert info == {"a": "1", "b": 'x y "z"', "c": "{1 2}", "Properties": "pos:R:3"}


def test_unknown_attribute_requested(tmp_path: Path) -> None:
    path = write(tmp_path, WATER)
    with checks.raises_at(path, 2, r"no column 'charge' to use as an attribute"):
        read_xyz(path, attributes=["charge"])


def test_frames_and_negative_index(tmp_path: Path) -> None:
    text = WATER + WATER.replace("O 0.0", "O 9.0")
    path = write(tmp_path, text)
    assert read_xyz(path, frame=1).positions[0, 0] == 9
    assert read_xyz(path, frame=-1).positions[0, 0] == 9
    assert read_xyz(path, frame=-2).positions[0, 0] == 0
    with pytest.raises(IndexError, match=r"atoms\.xyz: frame 2 out of range; .* 2 frame"):
        read_xyz(path, frame=2)


def test_trailing_blank_lines(tmp_path: Path) -> None:
    assert len(open_xyz_series(write(tmp_path, WATER + WATER + "\n\n"))) == 2


# -- writing -----------------------------------------------------------------------------------


def _frames(k: int = 3, n: int = 30) -> list[ParticleSet]:
    rng = np.random.default_rng(7)
    return [
        ParticleSet(
            rng.normal(size=(n, 3)) * 50,
            rng.uniform(0.1, 1, n),
            {"speed": rng.uniform(size=n), "type": rng.integers(0, 3, n)},
        )
        for _ in range(k)
    ]


def test_round_trip_extended(tmp_path: Path) -> None:
    frames = _frames()
    path = tmp_path / "rt.extxyz"
    write_xyz(path, frames)
    series = open_xyz_series(path)
    assert len(series) == 3 and series.times == [0, 1, 2]
    checks.assert_read_back(frames, series, ("speed", "type"))


def test_round_trip_plain(tmp_path: Path) -> None:
    ps = _frames(1)[0]
    path = tmp_path / "plain.xyz"
    write_xyz(path, ps, extended=False)
    back = read_xyz(path)
    assert np.array_equal(back.positions, ps.positions)
    assert back.radius_scalar == 0.5 and back.attribute_names == ()


def test_writer_rejects_bad_property_names(tmp_path: Path) -> None:
    ps = ParticleSet(np.eye(3), 0.5, {"a:b": np.ones(3)})
    with pytest.raises(ValueError, match="'a:b' cannot be an extended XYZ property name"):
        write_xyz(tmp_path / "bad.xyz", ps)


# -- lazy series -------------------------------------------------------------------------------


def test_series_loads_only_the_frame_asked_for(tmp_path: Path, monkeypatch) -> None:
    text = "".join(WATER if k == 5 else WATER.replace("0.59", "bad") for k in range(10))
    path = write(tmp_path, text)
    parsed = checks.record_parses(monkeypatch, xyz_mod)
    series = open_xyz_series(path)
    assert len(series) == 10 and parsed == []
    assert series[5].positions[1].tolist() == pytest.approx([0.76, 0.59, 0])
    frame5 = scan_xyz(path)[5]
    assert parsed == [frame5.atoms_line] == [5 * 5 + 3]
    assert (
        path.read_bytes()[frame5.atoms_start : frame5.atoms_end] == WATER.split("\n", 2)[2].encode()
    )
    with checks.raises_at(path, 3 * 5 + 4, r"column 'pos\[1\]' holds 'bad', not a number"):
        series[3]


def test_file_changed_after_indexing(tmp_path: Path) -> None:
    path = write(tmp_path, WATER)
    series = open_xyz_series(path)
    path.write_text(WATER + WATER)
    with checks.raises_at(path, None, "the file changed after it was indexed"):
        series[0]


# -- errors: each names the file, the line and the problem -------------------------------------


MALFORMED_XYZ = [  # (id, the file's text, the reader, the line named or None, the message)
    checks.case("truncated_in_atoms", "4\ncomment\nH 0 0 0\nH 1 1 1\n", read_xyz, 4,
                r"expected 4 atoms \(count on line 1\), the file ends after 2"),
    checks.case("truncated_before_comment", WATER + "3\n", open_xyz_series, 6,
                r"the file ends after the atom count of frame 1; expected a comment"),
    checks.case("more_atoms_than_declared", WATER.replace("3\n", "2\n", 1), open_xyz_series, 5,
                r"expected the atom count of frame 1 \(an integer\), found 'H -0.76 0.59 0.0'; "
                r"frame 0 \(line 1\) declares 2 atoms"),
    # the count swallows the next frame's count line, which then fails as an atom line
    checks.case("fewer_atoms_than_declared", WATER.replace("3\n", "4\n", 1) + WATER, read_xyz, 6,
                r"expected at least 4 fields \(species pos\[0\] pos\[1\] pos\[2\]\), "),
    checks.case("non_numeric_field", WATER.replace("0.76 0.59", "0.76 O.59"), read_xyz, 4,
                r"column 'pos\[1\]' holds 'O.59', not a number"),
    checks.case("wrong_field_count_extended",
                "2\nProperties=species:S:1:pos:R:3:q:R:1\nH 0 0 0 1\nH 1 1 1\n",
                read_xyz, 4,
                r"expected 5 fields \(species pos\[0\] pos\[1\] pos\[2\] q\), found 4"),
    checks.case("missing_pos", "1\nProperties=species:S:1:position:R:3\nH 0 0 0\n", read_xyz, 2,
                r"Properties='species:S:1:position:R:3' has no 'pos' property"),
    checks.case("count_not_an_integer", "three\nwater\n", read_xyz, 1,
                r"expected the atom count of frame 0 \(an integer\), found 'three'$"),
    checks.case("negative_count", "-1\nnothing\n", read_xyz, 1,
                r"atom count -1 of frame 0 is negative"),
    checks.case("bad_logical", "2\nProperties=pos:R:3:fixed:L:1\n0 0 0 T\n1 1 1 maybe\n",
                read_xyz, 4,
                r"column 'fixed' holds 'maybe', not a logical \(T or F\)"),
    checks.case("empty_file", "", read_xyz, None,
                "no frame: the file is empty"),
]  # fmt: skip


test_malformed_xyz_names_file_line_and_problem = checks.malformed_files_test(MALFORMED_XYZ, write)


@pytest.mark.parametrize(
    ("spec", "problem"),
    [
        (
            "species:S:1:pos:R",
            r"malformed Properties='species:S:1:pos:R': expected name:type:count",
        ),
        ("species:S:1:pos:X:3", r"malformed Properties: property 'pos' has type 'X'"),
        ("species:S:1:pos:R:three", r"malformed Properties: property 'pos' has count 'three'"),
        ("pos:R:3:q:R:1:q:R:1", r"malformed Properties: 'q' appears twice"),
        ("pos:R:3:radius:R:2", r"Properties: 'radius' must be one real column, found R:2"),
    ],
)
def test_malformed_properties(tmp_path: Path, spec: str, problem: str) -> None:
    path = write(tmp_path, f"1\nProperties={spec}\n0 0 0 0 0 0\n")
    with checks.raises_at(path, 2, problem):
        read_xyz(path)


def test_empty_frame_is_a_particle_error(tmp_path: Path) -> None:
    path = write(tmp_path, "0\nempty\n")
    with checks.particle_error_in(path, "frame 0"):
        read_xyz(path)


@settings(max_examples=25, deadline=None)
@given(
    positions=checks.FLOAT32_POSITIONS,
    radius=checks.FLOAT32_RADII,
)
def test_round_trip_is_exact_for_any_float32(positions, radius) -> None:
    import tempfile

    ps = ParticleSet(np.array(positions), radius)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "any.xyz"
        write_xyz(path, [ps, ps])
        back = open_xyz_series(path)[1]
    assert np.array_equal(back.positions, ps.positions)
    assert np.array_equal(back.radii, ps.radii)
