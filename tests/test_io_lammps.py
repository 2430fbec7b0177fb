"""LAMMPS text dumps: column mapping, boxes, lazy series, and errors located to the line."""

from __future__ import annotations

from pathlib import Path

import format_checks as checks
import numpy as np
import pytest
from hypothesis import given, settings
from lammps_runs import GRANULAR_PHYSICS, granular_box, run_inputs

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


write = checks.write_as("dump.lammpstrj")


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
    checks.assert_read_back(steps, series, ("type", "energy"))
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
    with checks.raises_at(path, 9, r"no column 'charge' to use as an attribute"):
        read_lammps_dump(path, attributes=["charge"])


def test_too_many_attributes_requested(tmp_path: Path) -> None:
    path = write(tmp_path, block(["1 0 0 0 1 2 3 4 5"], "id x y z a b c d e"))
    with pytest.raises(ValueError, match="at most 4"):
        read_lammps_dump(path, attributes=["a", "b", "c", "d", "e"])


def test_string_column_requested(tmp_path: Path) -> None:
    path = write(tmp_path, block(["1 Cu 0 0 0", "2 Au 1 1 1"], "id element x y z"))
    assert read_lammps_dump(path).attribute_names == ()
    with checks.raises_at(path, 10, r"column 'element' holds 'Cu', not a number"):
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
    parsed = checks.record_parses(monkeypatch, lammps_mod)
    series = open_lammps_series(path)  # scanning must not parse atoms: the others are garbage
    assert len(series) == 10 and series.times == list(range(0, 100, 10))
    assert parsed == []
    ps = series[5]
    assert ps.positions[0].tolist() == [1, 2, 3]
    step5 = scan_lammps_dump(path)[5]
    assert parsed == [step5.atoms_line] == [5 * 13 + 10]
    raw = path.read_bytes()[step5.atoms_start : step5.atoms_end]
    assert raw.decode().splitlines() == ROWS
    with checks.raises_at(path, 3 * 13 + 10, r"column 'y' holds 'bad', not a number"):
        series[3]


MALFORMED_DUMPS = [  # (id, the file's text, the reader, the line named or None, the message)
    checks.case("series_checks_every_header_up_front",
                block(ROWS, timestep=0) + block(ROWS, columns="id type a b c", timestep=1),
                open_lammps_series, 22,
                r"'ITEM: ATOMS' has no coordinate columns"),
    checks.case("truncated_in_atoms", block(ROWS[:2], natoms=4), read_lammps_dump, 11,
                r"expected 4 atoms \(ITEM: NUMBER OF ATOMS, line 4\), the file ends after 2"),
    checks.case("truncated_in_header",
                "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n4\nITEM: BOX BOUNDS pp pp pp\n0 1\n",
                read_lammps_dump, 6,
                r"the file ends inside the step that starts at line 1; expected the y line"),
    checks.case("fewer_atoms_than_declared",
                block(ROWS[:3], natoms=4, timestep=0) + block(ROWS, timestep=1),
                read_lammps_dump, 13,
                r"expected 4 atoms .*line 4\), found 3 before the next ITEM header"),
    checks.case("more_atoms_than_declared", block(ROWS, natoms=3), read_lammps_dump, 13,
                r"expected 3 atoms .*found more: '4 2 1.5 2.5 3.5' follows"),
    checks.case("blank_line_between_steps",
                block(ROWS, timestep=0) + "\n" + block(ROWS, timestep=1),
                read_lammps_dump, 14,
                r"blank line after the 4 atoms of the step at line 1"),
    checks.case("blank_line_in_atoms", block([ROWS[0], "", ROWS[1], ROWS[2]]), read_lammps_dump, 11,
                r"blank line inside a block of 4 rows"),
    checks.case("missing_coordinates", block(["1 1 0 0"], columns="id type x y"),
                read_lammps_dump, 9,
                r"'ITEM: ATOMS' has no coordinate columns .*columns: id type x y"),
    checks.case("unknown_box_format", block(ROWS, box="ITEM: BOX BOUNDS qq pp pp\n0 1\n0 1\n0 1\n"),
                read_lammps_dump, 5,
                r"unknown box format 'ITEM: BOX BOUNDS qq pp pp'"),
    checks.case("missing_item_header",
                block(ROWS).replace("ITEM: NUMBER OF ATOMS", "NUMBER OF ATOMS"),
                read_lammps_dump, 3,
                r"expected the header 'ITEM: NUMBER OF ATOMS', found 'NUMBER OF ATOMS'"),
    checks.case("out_of_order_item_header", "ITEM: TIMESTEP\n0\n" + ORTHO, read_lammps_dump, 3,
                r"expected 'ITEM: NUMBER OF ATOMS', found 'ITEM: BOX BOUNDS pp pp pp'"),
    checks.case("unknown_item_header",
                block(ROWS).replace("ITEM: NUMBER OF ATOMS", "ITEM: NUMBER OF BONDS"),
                read_lammps_dump, 3,
                r"unknown header 'ITEM: NUMBER OF BONDS'"),
    checks.case("unknown_item_between_steps", block(ROWS) + "ITEM: BONDS\n", open_lammps_series, 14,
                r"unknown header 'ITEM: BONDS'; expected 'ITEM: TIMESTEP' to start a new step"),
    checks.case("not_a_dump", "hello\nworld\n", read_lammps_dump, 1,
                r"found 'hello'; expected 'ITEM: TIMESTEP' to start a LAMMPS dump"),
    checks.case("empty_file", "", read_lammps_dump, None,
                r"no 'ITEM: TIMESTEP' block: the file is empty"),
    checks.case("non_integer_timestep", block(ROWS).replace("TIMESTEP\n0", "TIMESTEP\n1.5e3"),
                read_lammps_dump, 2,
                r"ITEM: TIMESTEP must be followed by an integer, found '1.5e3'"),
    checks.case("negative_atom_count", block([], natoms=-1), read_lammps_dump, 4,
                r"ITEM: NUMBER OF ATOMS is -1; it must be >= 0"),
    checks.case("duplicate_column", block(["1 0 0 0 0"], columns="id x y z x"), read_lammps_dump, 9,
                r"'ITEM: ATOMS' names the column 'x' twice"),
    checks.case("non_numeric_field", block([*ROWS[:2], "3 1 7.0 eight 9.0", ROWS[3]]),
                read_lammps_dump, 12,
                r"column 'y' holds 'eight', not a number"),
    checks.case("wrong_field_count", block([ROWS[0], "2 2 4.0 5.0", *ROWS[2:]]),
                read_lammps_dump, 11,
                r"expected 5 fields \(id type x y z\), found 4"),
    checks.case("box_line_with_wrong_width",
                block(ROWS, box="ITEM: BOX BOUNDS xy xz yz pp pp pp\n0 1 0\n0 1\n0 1 0\n"),
                read_lammps_dump, 7,
                r"a triclinic box line holds 3 numbers, found '0 1'"),
    checks.case("duplicate_ids", block(["1 1 0 0 0", "2 1 1 1 1", "3 1 2 2 2", "2 1 3 3 3"]),
                read_lammps_dump, 13,
                r"duplicate atom id 2 \(also on line 11\)"),
]  # fmt: skip


test_malformed_dump_names_file_line_and_problem = checks.malformed_files_test(
    MALFORMED_DUMPS, write
)


def test_series_needs_increasing_timesteps(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS, timestep=10) + block(ROWS, timestep=10))
    with checks.raises_at(path, 14, r"timestep 10 does not follow 10 \(line 1\)"):
        open_lammps_series(path)
    assert read_lammps_dump(path, step=1).n == 4  # one step is still readable


def test_file_changed_after_indexing(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS))
    series = open_lammps_series(path)
    path.write_text(block(ROWS + ROWS[:1]))
    with checks.raises_at(path, None, "the file changed after it was indexed"):
        series[0]


# -- errors: each names the file, the line and the problem -------------------------------------


def test_truncated_second_step_is_found_by_the_series(tmp_path: Path) -> None:
    path = write(tmp_path, block(ROWS) + "ITEM: TIMESTEP\n1\nITEM: NUMBER OF ATOMS\n")
    assert read_lammps_dump(path, step=0).n == 4  # scanning stops at the step asked for
    with checks.raises_at(path, 16, r"the file ends inside the step that starts at line 14"):
        open_lammps_series(path)


def test_empty_step_is_a_particle_error(tmp_path: Path) -> None:
    path = write(tmp_path, block([]))
    with checks.particle_error_in(path, "step 0, timestep 0"):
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

GRANULAR = f"""{granular_box(8, 12, types=2)}region ins block 0.5 7.5 0.5 7.5 1 11
create_atoms 1 random 75 12345 ins overlap 1.0 maxtry 100
create_atoms 2 random 75 54321 ins overlap 1.0 maxtry 100
set type 1 diameter 0.8
set type 2 diameter 0.5
set group all density 1.0
{GRANULAR_PHYSICS}dump r all custom 100 gran.lammpstrj id type x y z radius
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


@pytest.fixture(scope="module")
def lammps_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Run three tiny LAMMPS inputs (well under a second each) and return their folder."""
    scripts = {"melt": MELT, "gran": GRANULAR, "tri": TRICLINIC}
    return run_inputs(tmp_path_factory.mktemp("lammps"), scripts)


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


@settings(max_examples=25, deadline=None)
@given(
    positions=checks.FLOAT32_POSITIONS,
    radius=checks.FLOAT32_RADII,
    extra=checks.FINITE32,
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
