"""Real LAMMPS output as users render it (runs ``lmp`` in seconds; skipped without it).

An LJ melt of two atom types dumps ``id type x y z vx vy vz c_pe c_ke`` (the per-atom
energies lie beyond the reader's default first four columns), and a granular ``fix
pour`` whose first dump step holds no atoms yet.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from lammps_runs import GRANULAR_PHYSICS, granular_box, run_inputs

from cgt_drjit.cli import main
from cgt_drjit.io import load_scene

MELT = """
units lj
atom_style atomic
lattice fcc 0.8442
region box block 0 5 0 5 0 5
create_box 2 box
create_atoms 1 box
set type 1 type/fraction 2 0.3 4321
mass * 1.0
velocity all create 3.0 87287 loop geom
pair_style lj/cut 2.5
pair_coeff * * 1.0 1.0 2.5
fix 1 all nve
compute pe all pe/atom
compute ke all ke/atom
dump d all custom 20 melt.lammpstrj id type x y z vx vy vz c_pe c_ke
run 40
"""

POUR = f"""{granular_box(10, 12, types=1)}region ins block 1 9 1 9 6 11
fix ins all pour 60 1 4767548 region ins diam one 0.8
{GRANULAR_PHYSICS}dump d all custom 200 pour.lammpstrj id type x y z diameter
run 600
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return run_inputs(tmp_path_factory.mktemp("lammps_users"), {"melt": MELT, "pour": POUR})


def call(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_melt_colour_by_energy_and_type(runs, capsys, tmp_path):
    dump = runs / "melt.lammpstrj"
    ps = load_scene(dump, step=-1, attributes=["c_pe", "type"])
    assert ps.n == 500 and set(np.unique(ps.attribute("type"))) == {1.0, 2.0}
    assert np.median(ps.attribute("c_pe")) < -2  # LJ potential energies of a dense liquid
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        code, out, err = call(capsys, dump, "--attr", "c_pe", "--cull", "c_ke:0:3", "--step",
                              "-1", "--size", "48x48", "--timing-json")  # fmt: skip
        assert code == 0, err
        assert json.loads(out)["hit_pixels"] > 0
        options = ["--type-radius", "1:0.3,2:0.6", "--colorbar", "--view", "top", "--ortho"]
        code, out, err = call(capsys, dump, "--attr", "type", *options, "--size", "64x48")
        assert code == 0, err
        assert "-> melt.png" in out and (tmp_path / "melt.png").exists()
    finally:
        os.chdir(here)


def test_pour_starts_empty(runs, capsys, tmp_path):
    dump = runs / "pour.lammpstrj"
    code, out, err = call(capsys, dump, "--frames", ":", "--size", "24x24", "--out",
                          tmp_path / "f%02d.png")  # fmt: skip
    assert code == 0, err
    assert "holds no atoms; rendered as background" in err
    assert (tmp_path / "f00.png").exists() and (tmp_path / "f03.png").exists()
