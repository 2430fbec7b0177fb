"""Real LAMMPS runs for the reader tests: find ``lmp``, run tiny inputs, share their physics.

``pip install lammps mpich`` puts an ``lmp`` binary beside the interpreter; without it (or
when a run fails) the tests that need real output are skipped, with the reason.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

# Granular contacts, gravity and a floor: the physics of every granular input here.
GRANULAR_PHYSICS = """pair_style gran/hooke 2000.0 NULL 50.0 NULL 0.5 0
pair_coeff * *
neighbor 0.2 bin
fix 1 all nve/sphere
fix 2 all gravity 1.0 vector 0 0 -1
fix 3 all wall/gran hooke 2000.0 NULL 50.0 NULL 0.5 0 zplane 0.0 NULL
timestep 0.001
"""


def lmp_binary() -> str | None:
    """The ``lmp`` of the ``lammps`` package (beside the interpreter, else on PATH)."""
    if importlib.util.find_spec("lammps") is None:
        return None
    beside = Path(sys.executable).parent / "lmp"
    return str(beside) if beside.exists() else shutil.which("lmp")


def run_inputs(folder: Path, scripts: dict[str, str]) -> Path:
    """Run each input (name -> script) in ``folder``; skip the test if LAMMPS is absent or
    a run fails. Returns the folder holding the dumps."""
    lmp = lmp_binary()
    if lmp is None:
        pytest.skip("LAMMPS not installed ('pip install lammps mpich' provides the lmp binary)")
    for name, script in scripts.items():
        (folder / f"in.{name}").write_text(script)
        run = subprocess.run([lmp, "-in", f"in.{name}", "-log", "none", "-screen", "none",
                              "-nocite"], cwd=folder, capture_output=True, text=True,
                             timeout=120)  # fmt: skip
        if run.returncode != 0:
            pytest.skip(f"lmp failed on in.{name} (rc {run.returncode}): {run.stderr[-300:]}")
    return folder


def granular_box(xy: float, z: float, types: int) -> str:
    """The set-up of a granular input: spheres, a box xy x xy x z open at the top."""
    return f"""
units lj
atom_style sphere
boundary p p fm
comm_modify vel yes
region box block 0 {xy} 0 {xy} 0 {z}
create_box {types} box
"""
