"""ASE and OVITO interop (the ``interop`` extra); skipped with a reason without them."""

from __future__ import annotations

import numpy as np
import pytest

from cgt_drjit.categories import categories
from cgt_drjit.io import FormatError, load_scene
from cgt_drjit.particles import ParticleSet


def test_from_ase_species_radii_and_files(tmp_path) -> None:
    pytest.importorskip("ase", reason="ase not installed (pip install 'cgt_drjit[interop]')")
    import ase.build
    import ase.data
    import ase.io

    atoms = ase.build.molecule("CH3CH2OH")
    ps = ParticleSet.from_ase(atoms)
    assert ps.n == len(atoms) and ps.labels["species_id"] == ("C", "H", "O")
    symbols = atoms.get_chemical_symbols()
    assert [ps.labels["species_id"][int(v)] for v in ps.attribute("species_id")] == symbols
    np.testing.assert_allclose(ps.radii, ase.data.covalent_radii[atoms.numbers], rtol=1e-6)
    assert categories(ps, "species_id").source == "jmol"
    atoms.set_initial_charges(np.linspace(-1, 1, len(atoms)))
    with_charge = ParticleSet.from_ase(atoms, radius=0.3, attributes=["initial_charges"])
    assert with_charge.radius_scalar == pytest.approx(0.3)
    assert with_charge.attribute("initial_charges")[-1] == pytest.approx(1.0)
    # any file ase reads: here a CIF-free POSCAR (VASP) of bulk copper
    bulk = ase.build.bulk("Cu", "fcc", a=3.61).repeat((3, 3, 3))
    ase.io.write(tmp_path / "POSCAR", bulk, format="vasp")
    cu = load_scene(tmp_path / "POSCAR", reader="ase", attributes=["species_id"])
    assert cu.n == 27 and cu.labels["species_id"] == ("Cu",)
    (tmp_path / "junk.cif").write_text("data_x\n_cell_length_a oops\n")
    with pytest.raises(FormatError, match="ase cannot read it"):
        load_scene(tmp_path / "junk.cif", reader="ase")


def test_from_ovito_types_and_properties(tmp_path) -> None:
    pytest.importorskip("ovito", reason="ovito not installed (pip install 'cgt_drjit[interop]')")
    from ovito.io import import_file

    dump = tmp_path / "d.lammpstrj"
    dump.write_text(
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n0 4\n0 4\n0 4\n"
        "ITEM: ATOMS id type x y z c_pe\n1 1 0 0 0 -1.5\n2 2 1 1 1 -2.5\n3 2 2 2 2 -3.5\n"
    )
    data = import_file(str(dump)).compute()
    ps = ParticleSet.from_ovito(data, attributes=["c_pe"])
    assert ps.n == 3 and ps.attribute("type").tolist() == [1, 2, 2]
    assert ps.attribute("c_pe").tolist() == [-1.5, -2.5, -3.5]
    same = load_scene(dump, reader="ovito", attributes=["c_pe"])
    np.testing.assert_array_equal(same.positions, ps.positions)
    (tmp_path / "junk.xyz").write_text("three\nnot an xyz\n")
    with pytest.raises(FormatError, match="OVITO cannot read it"):
        load_scene(tmp_path / "junk.xyz", reader="ovito")
