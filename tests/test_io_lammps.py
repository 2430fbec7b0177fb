"""LAMMPS text dumps: column mapping, boxes, lazy series, and errors located to the line."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cgt_drjit.io.lammps as lammps_mod
from cgt_drjit.io import (
    FormatError,
    open_lammps_series,
    read_lammps_dump,
    scan_lammps_dump,
    write_lammps_dump,
)
from cgt_drjit.particles import ParticleDataError, ParticleSet

ORTHO = "ITEM: BOX BOUNDS pp pp pp\n0 10\n0 20\n0 30\n"


def block(
    rows: list[str],
    columns: str = "id type x y z",
    timestep: int = 0,
    natoms: int | None = None,
    box: str = ORTHO,
) -> str:
    n = len(rows) if natoms is None else natoms
    body = "".join(r + "\n" for r in rows)
    return (
        f"ITEM: TIMESTEP\n{timestep}\nITEM: NUMBER OF ATOMS\n{n}\n{box}ITEM: ATOMS {columns}\n"
        + body
    )


def write(tmp_path: Path, text: str, name: str = "dump.lammpstrj") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def raises_at(path: Path, line: int | None, pattern: str):
    """pytest.raises for a FormatError that names the file, the line and the problem."""
    where = re.escape(f"{path}:{line}: ") if line is not None else re.escape(f"{path}: ")
    return pytest.raises(FormatError, match="^" + where + pattern)


ROWS = ["1 1 1.0 2.0 3.0", "2 2 4.0 5.0 6.0", "3 1 7.0 8.0 9.0", "4 2 1.5 2.5 3.5"]


# -- round trips and column mapping ------------------------------------------------------------


def test_round_trip_multi_step(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    steps = [
        ParticleSet(
            rng.normal(size=(40, 3)) * 100,
            rng.uniform(0.1, 1, 40),
            {"type": rng.integers(1, 4, 40), "energy": rng.normal(size=40)},
        )
        for _ in range(3)
    ]
    path = tmp_path / "rt.lammpstrj"
    write_lammps_dump(path, steps, timesteps=[0, 500, 1000])
    series = open_lammps_series(path)
    assert len(series) == 3 and series.times == [0, 500, 1000]
    for a, b in zip(steps, series, strict=True):
        assert np.array_equal(a.positions, b.positions)
        assert np.array_equal(a.radii, b.radii)
        assert b.attribute_names == ("type", "energy")
        assert np.array_equal(a.attributes, b.attributes)
    one = read_lammps_dump(path, step=1)
    assert np.array_equal(one.positions, steps[1].positions)
    assert one.source == f"{path} (step 1, timestep 500)"


def test_write_single_particle_set(tmp_path: Path) -> None:
    ps = ParticleSet(np.eye(3), 0.5)
    path = tmp_path / "one.dump"
    write_lammps_dump(path, ps)
    back = read_lammps_dump(path)
    assert np.array_equal(back.positions, ps.positions) and back.attribute_names == ()


def test_writer_rejects_reserved_attribute_names(tmp_path: Path) -> None:
    ps = ParticleSet(np.eye(3), 0.5, {"radius": np.ones(3)})
    with pytest.raises(ValueError, match="'radius' cannot be a dump column"):
        write_lammps_dump(tmp_path / "bad.dump", ps)


def test_reorders_by_id(tmp_path: Path) -> None:
    rows = ["3 1 7 8 9", "1 1 1 2 3", "4 2 1.5 2.5 3.5", "2 2 4 5 6"]
    ps = read_lammps_dump(write(tmp_path, block(rows)))
    assert np.array_equal(ps.positions[:, 0], [1, 4, 7, 1.5])
    assert np.array_equal(ps.attribute("type"), [1, 2, 1, 2])


def test_no_id_keeps_file_order(tmp_path: Path) -> None:
    rows = ["7 8 9", "1 2 3"]
    ps = read_lammps_dump(write(tmp_path, block(rows, columns="x y z")))
    assert np.array_equal(ps.positions[:, 0], [7, 1])


def test_scaled_coordinates_orthogonal(tmp_path: Path) -> None:
    box = "ITEM: BOX BOUNDS pp pp pp\n-5 5\n0 20\n1 2\n"
    rows = ["1 0 0 0", "2 0.5 0.25 1", "3 1 1 0.5"]
    ps = read_lammps_dump(write(tmp_path, block(rows, "id xs ys zs", box=box)))
    assert np.allclose(ps.positions, [[-5, 0, 1], [0, 5, 2], [5, 20, 1.5]])


def test_scaled_coordinates_triclinic(tmp_path: Path) -> None:
    # Box edges a=(10,0,0), b=(-2,5,0), c=(1,0.5,4) at the origin; the header holds the
    # bounding box: x in [0 + min(0,-2,1,-1), 10 + max(0,-2,1,-1)] = [-2, 11], y in [0, 5.5].
    box = "ITEM: BOX BOUNDS xy xz yz pp pp pp\n-2 11 -2\n0 5.5 1\n0 4 0.5\n"
    rows = ["1 1 1 1", "2 0.5 0 0", "3 0 1 0", "4 0 0 1"]
    ps = read_lammps_dump(write(tmp_path, block(rows, "id xs ys zs", box=box)))
    assert np.allclose(ps.positions, [[9, 5.5, 4], [5, 0, 0], [-2, 5, 0], [1, 0.5, 4]])
    assert scan_lammps_dump(tmp_path / "dump.lammpstrj")[0].box.kind == "triclinic"


def test_scaled_coordinates_general_triclinic(tmp_path: Path) -> None:
    box = "ITEM: BOX BOUNDS abc origin pp pp pp\n3 0.6 0 1\n0.9 3 0.3 2\n0.6 0.9 3 3\n"
    rows = ["1 1 1 1", "2 0 0 0", "3 0.5 0 0"]
    ps = read_lammps_dump(write(tmp_path, block(rows, "id xsu ysu zsu", box=box)))
    assert np.allclose(ps.positions, [[5.5, 6.5, 6.3], [1, 2, 3], [2.5, 2.3, 3]])


def test_unwrapped_coordinates(tmp_path: Path) -> None:
    rows = ["1 1 12.5 -3 31", "2 1 0 0 0"]
    ps = read_lammps_dump(write(tmp_path, block(rows, "id type xu yu zu")))
    assert np.array_equal(ps.positions, [[12.5, -3, 31], [0, 0, 0]])


@pytest.mark.parametrize(
    ("columns", "expected_x"),
    [
        ("id x y z xu yu zu xs ys zs", 1.0),  # x beats xu and xs
        ("id xs ys zs xu yu zu ix iy iz", 2.0),  # xu beats xs
        ("id xsu ysu zsu xs ys zs ix iy iz", 3.0),  # xs beats xsu
    ],
)
def test_coordinate_preference(tmp_path: Path, columns: str, expected_x: float) -> None:
    values = {
        "id x y z xu yu zu xs ys zs": "1 1 0 0 2 0 0 0.3 0 0",
        "id xs ys zs xu yu zu ix iy iz": "1 0.3 0 0 2 0 0 0 0 0",
        "id xsu ysu zsu xs ys zs ix iy iz": "1 0.9 0 0 0.3 0 0 0 0 0",
    }
    ps = read_lammps_dump(write(tmp_path, block([values[columns]], columns)))
    assert ps.positions[0, 0] == pytest.approx(expected_x)
    assert ps.attribute_names == (("ix", "iy", "iz") if "ix" in columns else ())


def test_diameter_gives_radius(tmp_path: Path) -> None:
    ps = read_lammps_dump(write(tmp_path, block(["1 0 0 0 0.8", "2 1 1 1 2"], "id x y z diameter")))
    assert np.allclose(ps.radii, [0.4, 1.0])
    assert ps.attribute_names == ()


def test_radius_beats_diameter(tmp_path: Path) -> None:
    text = block(["1 0 0 0 3 0.25"], "id x y z diameter radius")
    assert read_lammps_dump(write(tmp_path, text)).radii[0] == 0.25


def test_default_radius(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS))
    assert read_lammps_dump(path).radius_scalar == 0.5
    assert read_lammps_dump(path, default_radius=1.25).radius_scalar == 1.25


def test_default_attributes_first_four_numeric(tmp_path: Path) -> None:
    columns = "id element type x y z mol vx vy vz q radius"
    rows = ["1 Cu 1 0 0 0 5 0.1 0.2 0.3 -1 0.5", "2 Au 2 1 1 1 6 0.4 0.5 0.6 1 0.5"]
    path = write(tmp_path, block(rows, columns))
    ps = read_lammps_dump(path)
    assert ps.attribute_names == ("type", "mol", "vx", "vy")
    assert np.array_equal(ps.attribute("mol"), [5, 6])


def test_chosen_attributes(tmp_path: Path) -> None:
    columns = "id type x y z vx vy vz q"
    path = write(tmp_path, block(["1 1 0 0 0 0.1 0.2 0.3 -1", "2 2 1 1 1 0.4 0.5 0.6 1"], columns))
    ps = read_lammps_dump(path, attributes=["q", "vz"])
    assert ps.attribute_names == ("q", "vz")
    assert np.allclose(ps.attributes, [[-1, 0.3], [1, 0.6]])
    assert read_lammps_dump(path, attributes=[]).attribute_names == ()


def test_unknown_attribute_requested(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS))
    with raises_at(path, 9, r"no column 'charge' to use as an attribute"):
        read_lammps_dump(path, attributes=["charge"])


def test_too_many_attributes_requested(tmp_path: Path) -> None:
    path = write(tmp_path, block(["1 0 0 0 1 2 3 4 5"], "id x y z a b c d e"))
    with pytest.raises(ValueError, match="at most 4"):
        read_lammps_dump(path, attributes=["a", "b", "c", "d", "e"])


def test_string_column_requested(tmp_path: Path) -> None:
    path = write(tmp_path, block(["1 Cu 0 0 0", "2 Au 1 1 1"], "id element x y z"))
    assert read_lammps_dump(path).attribute_names == ()
    with raises_at(path, 10, r"column 'element' holds 'Cu', not a number"):
        read_lammps_dump(path, attributes=["element"])


def test_units_and_time_items(tmp_path: Path) -> None:
    text = "ITEM: UNITS\nlj\nITEM: TIME\n0.5\n" + block(ROWS, timestep=100)
    steps = scan_lammps_dump(write(tmp_path, text))
    assert steps[0].timestep == 100 and steps[0].atoms_line == 14


def test_old_box_header_without_flags(tmp_path: Path) -> None:
    text = block(ROWS, columns="id type xs ys zs", box="ITEM: BOX BOUNDS\n0 2\n0 2\n0 2\n")
    ps = read_lammps_dump(write(tmp_path, text))
    assert ps.positions[0].tolist() == [2, 4, 6]


def test_negative_step_and_out_of_range(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS[:1], timestep=0) + block(ROWS[1:2], timestep=10))
    assert read_lammps_dump(path, step=-1).positions[0, 0] == 4
    assert read_lammps_dump(path, step=-2).positions[0, 0] == 1
    with pytest.raises(IndexError, match=r"dump\.lammpstrj: step 2 out of range; .* 2 step"):
        read_lammps_dump(path, step=2)
    with pytest.raises(IndexError, match="step -3 out of range"):
        read_lammps_dump(path, step=-3)


def test_trailing_blank_lines_and_crlf(tmp_path: Path) -> None:
    text = (block(ROWS) + "\n\n").replace("\n", "\r\n")
    path = tmp_path / "crlf.lammpstrj"
    path.write_bytes(text.encode())
    assert read_lammps_dump(path).n == 4


def test_last_line_without_newline(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS).rstrip("\n"))
    assert read_lammps_dump(path).positions[-1].tolist() == [1.5, 2.5, 3.5]


# -- lazy series -------------------------------------------------------------------------------


def _ten_steps(tmp_path: Path, good: int) -> Path:
    """Ten steps whose atom lines are garbage except in step ``good`` (line counts intact)."""
    text = ""
    for k in range(10):
        rows = ROWS if k == good else [r.replace("2.0", "bad") for r in ROWS]
        text += block(rows, timestep=10 * k)
    return write(tmp_path, text, "ten.lammpstrj")


def test_series_loads_only_the_step_asked_for(tmp_path: Path, monkeypatch) -> None:
    path = _ten_steps(tmp_path, good=5)
    parsed = []
    real = lammps_mod.parse_columns

    def spy(path_, data, first_line, *args, **kwargs):
        parsed.append(first_line)
        return real(path_, data, first_line, *args, **kwargs)

    monkeypatch.setattr(lammps_mod, "parse_columns", spy)
    series = open_lammps_series(path)  # scanning must not parse atoms: the others are garbage
    assert len(series) == 10 and series.times == list(range(0, 100, 10))
    assert parsed == []
    ps = series[5]
    assert ps.positions[0].tolist() == [1, 2, 3]
    step5 = scan_lammps_dump(path)[5]
    assert parsed == [step5.atoms_line] == [5 * 13 + 10]
    raw = path.read_bytes()[step5.atoms_start : step5.atoms_end]
    assert raw.decode().splitlines() == ROWS
    with raises_at(path, 3 * 13 + 10, r"column 'y' holds 'bad', not a number"):
        series[3]


def test_series_checks_every_header_up_front(tmp_path: Path) -> None:
    path = write(
        tmp_path, block(ROWS, timestep=0) + block(ROWS, columns="id type a b c", timestep=1)
    )
    with raises_at(path, 22, r"'ITEM: ATOMS' has no coordinate columns"):
        open_lammps_series(path)


def test_series_needs_increasing_timesteps(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS, timestep=10) + block(ROWS, timestep=10))
    with raises_at(path, 14, r"timestep 10 does not follow 10 \(line 1\)"):
        open_lammps_series(path)
    assert read_lammps_dump(path, step=1).n == 4  # one step is still readable


def test_file_changed_after_indexing(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS))
    series = open_lammps_series(path)
    path.write_text(block(ROWS + ROWS[:1]))
    with raises_at(path, None, "the file changed after it was indexed"):
        series[0]


# -- errors: each names the file, the line and the problem -------------------------------------


def test_truncated_in_atoms(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS[:2], natoms=4))
    with raises_at(
        path, 11, r"expected 4 atoms \(ITEM: NUMBER OF ATOMS, line 4\), the file ends after 2"
    ):
        read_lammps_dump(path)


def test_truncated_in_header(tmp_path: Path) -> None:
    path = write(
        tmp_path, "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n4\nITEM: BOX BOUNDS pp pp pp\n0 1\n"
    )
    with raises_at(
        path, 6, r"the file ends inside the step that starts at line 1; expected the y line"
    ):
        read_lammps_dump(path)


def test_truncated_second_step_is_found_by_the_series(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS) + "ITEM: TIMESTEP\n1\nITEM: NUMBER OF ATOMS\n")
    assert read_lammps_dump(path, step=0).n == 4  # scanning stops at the step asked for
    with raises_at(path, 16, r"the file ends inside the step that starts at line 14"):
        open_lammps_series(path)


def test_fewer_atoms_than_declared(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS[:3], natoms=4, timestep=0) + block(ROWS, timestep=1))
    with raises_at(path, 13, r"expected 4 atoms .*line 4\), found 3 before the next ITEM header"):
        read_lammps_dump(path)


def test_more_atoms_than_declared(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS, natoms=3))
    with raises_at(path, 13, r"expected 3 atoms .*found more: '4 2 1.5 2.5 3.5' follows"):
        read_lammps_dump(path)


def test_blank_line_between_steps(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS, timestep=0) + "\n" + block(ROWS, timestep=1))
    with raises_at(path, 14, r"blank line after the 4 atoms of the step at line 1"):
        read_lammps_dump(path)


def test_non_numeric_field(tmp_path: Path) -> None:
    rows = list(ROWS)
    rows[2] = "3 1 7.0 eight 9.0"
    path = write(tmp_path, block(rows))
    with raises_at(path, 12, r"column 'y' holds 'eight', not a number"):
        read_lammps_dump(path)


def test_wrong_field_count(tmp_path: Path) -> None:
    rows = list(ROWS)
    rows[1] = "2 2 4.0 5.0"
    path = write(tmp_path, block(rows))
    with raises_at(path, 11, r"expected 5 fields \(id type x y z\), found 4"):
        read_lammps_dump(path)


def test_blank_line_in_atoms(tmp_path: Path) -> None:
    path = write(tmp_path, block([ROWS[0], "", ROWS[1], ROWS[2]]))
    with raises_at(path, 11, r"blank line inside a block of 4 rows"):
        read_lammps_dump(path)


def test_missing_coordinates(tmp_path: Path) -> None:
    path = write(tmp_path, block(["1 1 0 0"], columns="id type x y"))
    with raises_at(path, 9, r"'ITEM: ATOMS' has no coordinate columns .*columns: id type x y"):
        read_lammps_dump(path)


def test_unknown_box_format(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS, box="ITEM: BOX BOUNDS qq pp pp\n0 1\n0 1\n0 1\n"))
    with raises_at(path, 5, r"unknown box format 'ITEM: BOX BOUNDS qq pp pp'"):
        read_lammps_dump(path)


def test_box_line_with_wrong_width(tmp_path: Path) -> None:
    box = "ITEM: BOX BOUNDS xy xz yz pp pp pp\n0 1 0\n0 1\n0 1 0\n"
    path = write(tmp_path, block(ROWS, box=box))
    with raises_at(path, 7, r"a triclinic box line holds 3 numbers, found '0 1'"):
        read_lammps_dump(path)


def test_missing_item_header(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS).replace("ITEM: NUMBER OF ATOMS", "NUMBER OF ATOMS"))
    with raises_at(
        path, 3, r"expected the header 'ITEM: NUMBER OF ATOMS', found 'NUMBER OF ATOMS'"
    ):
        read_lammps_dump(path)


def test_out_of_order_item_header(tmp_path: Path) -> None:
    path = write(tmp_path, "ITEM: TIMESTEP\n0\n" + ORTHO)
    with raises_at(path, 3, r"expected 'ITEM: NUMBER OF ATOMS', found 'ITEM: BOX BOUNDS pp pp pp'"):
        read_lammps_dump(path)


def test_unknown_item_header(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS).replace("ITEM: NUMBER OF ATOMS", "ITEM: NUMBER OF BONDS"))
    with raises_at(path, 3, r"unknown header 'ITEM: NUMBER OF BONDS'"):
        read_lammps_dump(path)


def test_unknown_item_between_steps(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS) + "ITEM: BONDS\n")
    with raises_at(
        path, 14, r"unknown header 'ITEM: BONDS'; expected 'ITEM: TIMESTEP' to start a new step"
    ):
        open_lammps_series(path)


def test_not_a_dump(tmp_path: Path) -> None:
    path = write(tmp_path, "hello\nworld\n")
    with raises_at(path, 1, r"found 'hello'; expected 'ITEM: TIMESTEP' to start a LAMMPS dump"):
        read_lammps_dump(path)


def test_empty_file(tmp_path: Path) -> None:
    path = write(tmp_path, "")
    with raises_at(path, None, r"no 'ITEM: TIMESTEP' block: the file is empty"):
        read_lammps_dump(path)


def test_non_integer_timestep(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS).replace("TIMESTEP\n0", "TIMESTEP\n1.5e3"))
    with raises_at(path, 2, r"ITEM: TIMESTEP must be followed by an integer, found '1.5e3'"):
        read_lammps_dump(path)


def test_negative_atom_count(tmp_path: Path) -> None:
    path = write(tmp_path, block([], natoms=-1))
    with raises_at(path, 4, r"ITEM: NUMBER OF ATOMS is -1; it must be >= 0"):
        read_lammps_dump(path)


def test_duplicate_column(tmp_path: Path) -> None:
    path = write(tmp_path, block(["1 0 0 0 0"], columns="id x y z x"))
    with raises_at(path, 9, r"'ITEM: ATOMS' names the column 'x' twice"):
        read_lammps_dump(path)


def test_duplicate_ids(tmp_path: Path) -> None:
    rows = ["1 1 0 0 0", "2 1 1 1 1", "3 1 2 2 2", "2 1 3 3 3"]
    path = write(tmp_path, block(rows))
    with raises_at(path, 13, r"duplicate atom id 2 \(also on line 11\)"):
        read_lammps_dump(path)


def test_empty_step_is_a_particle_error(tmp_path: Path) -> None:
    path = write(tmp_path, block([]))
    with pytest.raises(ParticleDataError, match=rf"^{re.escape(str(path))} \(step 0, timestep 0\)"):
        read_lammps_dump(path)


def test_nan_coordinate_is_a_particle_error(tmp_path: Path) -> None:
    path = write(tmp_path, block(["1 1 nan 0 0"]))
    with pytest.raises(ParticleDataError, match="field 'positions' holds a non-finite value"):
        read_lammps_dump(path)


def test_format_error_is_a_value_error_and_pickles() -> None:
    import pickle

    e = FormatError("dump.lammpstrj", "expected 4 atoms, the file ends after 2", 17)
    assert isinstance(e, ValueError)
    assert str(e) == "dump.lammpstrj:17: expected 4 atoms, the file ends after 2"
    back = pickle.loads(pickle.dumps(e))
    assert (back.path, back.line, back.problem, str(back)) == (e.path, 17, e.problem, str(e))


# -- real LAMMPS output ------------------------------------------------------------------------

MELT = """
units lj
atom_style atomic
lattice fcc 0.8442
region box block 0 4 0 4 0 4
create_box 1 box
create_atoms 1 box
mass 1 1.0
velocity all create 3.0 87287 loop geom
pair_style lj/cut 2.5
pair_coeff 1 1 1.0 1.0 2.5
neighbor 0.3 bin
fix 1 all nve
dump wrapped all custom 10 melt.lammpstrj id type x y z vx vy vz
dump unwrapped all custom 10 melt_u.lammpstrj id xu yu zu ix iy iz
dump scaled all custom 10 melt_s.lammpstrj id xs ys zs
run 50
"""

GRANULAR = """
units lj
atom_style sphere
boundary p p fm
comm_modify vel yes
region box block 0 8 0 8 0 12
create_box 2 box
region ins block 0.5 7.5 0.5 7.5 1 11
create_atoms 1 random 75 12345 ins overlap 1.0 maxtry 100
create_atoms 2 random 75 54321 ins overlap 1.0 maxtry 100
set type 1 diameter 0.8
set type 2 diameter 0.5
set group all density 1.0
pair_style gran/hooke 2000.0 NULL 50.0 NULL 0.5 0
pair_coeff * *
neighbor 0.2 bin
fix 1 all nve/sphere
fix 2 all gravity 1.0 vector 0 0 -1
fix 3 all wall/gran hooke 2000.0 NULL 50.0 NULL 0.5 0 zplane 0.0 NULL
timestep 0.001
dump r all custom 100 gran.lammpstrj id type x y z radius
dump d all custom 100 gran_d.lammpstrj id type xs ys zs diameter
run 300
"""

TRICLINIC = """
units lj
atom_style atomic
lattice custom 1.1 a1 1 0.2 0 a2 -0.4 1 0.1 a3 0.2 -0.5 1 basis 0 0 0 triclinic/general
create_box 1 NULL 0 3 0 3 0 3
create_atoms 1 box
mass 1 1.0
pair_style lj/cut 2.5
pair_coeff 1 1 1.0 1.0 2.5
dump r all custom 1 tri_r.lammpstrj id x y z
dump rs all custom 1 tri_rs.lammpstrj id xs ys zs
dump g all custom 1 tri_g.lammpstrj id x y z
dump_modify g triclinic/general yes
dump gs all custom 1 tri_gs.lammpstrj id xs ys zs
dump_modify gs triclinic/general yes
run 0
"""


def _lmp() -> str | None:
    import importlib.util
    import shutil
    import sys

    if importlib.util.find_spec("lammps") is None:
        return None
    beside = Path(sys.executable).parent / "lmp"
    return str(beside) if beside.exists() else shutil.which("lmp")


@pytest.fixture(scope="module")
def lammps_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Run three tiny LAMMPS inputs (well under a second each) and return their folder."""
    import subprocess

    lmp = _lmp()
    if lmp is None:
        pytest.skip("LAMMPS not installed ('pip install lammps mpich' provides the lmp binary)")
    folder = tmp_path_factory.mktemp("lammps")
    for name, script in (("melt", MELT), ("gran", GRANULAR), ("tri", TRICLINIC)):
        (folder / f"in.{name}").write_text(script)
        run = subprocess.run(
            [lmp, "-in", f"in.{name}", "-log", "none", "-screen", "none", "-nocite"],
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=120,
        )
        if run.returncode != 0:
            pytest.skip(f"lmp failed on in.{name} (rc {run.returncode}): {run.stderr[-300:]}")
    return folder


def test_lammps_lj_melt(lammps_runs: Path) -> None:
    series = open_lammps_series(lammps_runs / "melt.lammpstrj")
    assert len(series) == 6 and series.times == [0, 10, 20, 30, 40, 50]
    assert series.attribute_names == ("type", "vx", "vy", "vz")
    box = scan_lammps_dump(lammps_runs / "melt.lammpstrj")[0].box
    length = np.diag(box.matrix)
    unwrapped = open_lammps_series(lammps_runs / "melt_u.lammpstrj")
    scaled = open_lammps_series(lammps_runs / "melt_s.lammpstrj")
    for k in (0, 5):
        wrapped = series[k]
        assert wrapped.n == 256
        # LAMMPS re-wraps atoms only when it rebuilds neighbour lists: allow a small overshoot
        assert np.all(wrapped.positions > -0.5) and np.all(wrapped.positions < length + 0.5)
        u = unwrapped[k]
        assert u.attribute_names == ("ix", "iy", "iz")
        assert np.allclose(u.positions - u.attributes[:, :3] * length, wrapped.positions, atol=1e-4)
        assert np.allclose(scaled[k].positions, wrapped.positions, atol=1e-4)
    assert np.abs(series[5].positions - series[0].positions).max() > 0.01  # atoms moved


def test_lammps_granular_radius_and_diameter(lammps_runs: Path) -> None:
    by_radius = open_lammps_series(lammps_runs / "gran.lammpstrj")
    by_diameter = open_lammps_series(lammps_runs / "gran_d.lammpstrj")
    assert len(by_radius) == len(by_diameter) == 4
    for k in range(4):
        r, d = by_radius[k], by_diameter[k]  # gran_d is unsorted: reading orders both by id
        assert r.n == 150 and np.allclose(np.unique(r.radii), [0.25, 0.4])
        assert np.array_equal(r.radii, d.radii)
        assert np.array_equal(r.radii == 0.4, r.attribute("type") == 1)
        assert np.allclose(r.positions, d.positions, atol=1e-4)
    assert by_radius[3].positions[:, 2].mean() < by_radius[0].positions[:, 2].mean()  # falling


def test_lammps_triclinic_boxes(lammps_runs: Path) -> None:
    for cartesian, scaled, kind in (
        ("tri_r", "tri_rs", "triclinic"),
        ("tri_g", "tri_gs", "general"),
    ):
        box = scan_lammps_dump(lammps_runs / f"{scaled}.lammpstrj")[0].box
        assert box.kind == kind
        x = read_lammps_dump(lammps_runs / f"{cartesian}.lammpstrj")
        s = read_lammps_dump(lammps_runs / f"{scaled}.lammpstrj")
        assert x.n == s.n == 27
        assert np.allclose(s.positions, x.positions, atol=1e-4)
    restricted = scan_lammps_dump(lammps_runs / "tri_rs.lammpstrj")[0].box
    assert restricted.matrix[0, 1] < 0 and restricted.matrix[1, 2] < 0  # negative tilts covered


_BIG = float(np.float32(3e38))
finite32 = st.floats(-_BIG, _BIG, width=32, allow_nan=False, allow_infinity=False)


@settings(max_examples=25, deadline=None)
@given(
    positions=st.lists(st.tuples(finite32, finite32, finite32), min_size=1, max_size=20),
    radius=st.floats(float(np.float32(1e-30)), float(np.float32(1e30)), width=32),
    extra=finite32,
)
def test_round_trip_is_exact_for_any_float32(positions, radius, extra) -> None:
    import tempfile

    ps = ParticleSet(np.array(positions), radius, {"e": np.full(len(positions), extra)})
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "any.lammpstrj"
        write_lammps_dump(path, ps)
        back = read_lammps_dump(path)
    assert np.array_equal(back.positions, ps.positions)
    assert np.array_equal(back.radii, ps.radii)
    assert np.array_equal(back.attributes, ps.attributes)
