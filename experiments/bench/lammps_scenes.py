"""Real simulation output for the benchmarks: two scenes made by LAMMPS itself.

* ``heap``: a polydisperse granular heap (diameters 0.5-1.0, 222K grains): grains
  placed on a jittered lattice in a flat cone settle onto a floor under gravity
  (Hooke contacts with history, 1,500 steps); rendered from 30 degrees above.
* ``slab``: an LJ slab (fcc, 548K atoms) hit by a projectile (a ball of 8.6K atoms
  at 10 sigma/tau), 400 steps: it sinks into the slab and splashes a rim.

The input decks sit beside this file (``lammps/*.in``); the dumps are written to a
cache folder (``--cache``, not kept in git) by ``lmp`` (``pip install lammps mpich``)
and reused once made. ``python -m experiments.bench.lammps_scenes`` makes both; the
traversal benchmark (``bench_traversal.py``) makes them when it first needs them.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

DECKS = Path(__file__).with_name("lammps")
CACHE = Path(__file__).resolve().parents[2] / ".cache" / "lammps_scenes"


@dataclass(frozen=True)
class LammpsScene:
    """A LAMMPS run: its deck, the variables it is run with, the dump it writes."""

    name: str
    deck: str
    variables: tuple[tuple[str, str], ...]
    dump: str
    summary: str


SCENES = {
    "heap": LammpsScene(
        "heap", "heap.in",
        (("W", "240"), ("Z", "40"), ("R0", "110"), ("HC", "17"), ("SEED", "7"), ("N", "1500")),
        "heap.dump", "polydisperse granular heap (d 0.5-1.0), settled 1,500 steps",
    ),
    "slab": LammpsScene(
        "slab", "slab.in",
        (("L", "94"), ("H", "60"), ("T", "15"), ("R", "8"), ("V", "10"), ("N", "400")),
        "slab.dump", "LJ fcc slab hit by a projectile at 10 sigma/tau, 400 steps",
    ),
}  # fmt: skip


def find_lmp() -> str | None:
    """The ``lmp`` binary: on PATH, or beside this Python (a virtual environment's)."""
    found = shutil.which("lmp")
    if found:
        return found
    beside = Path(sys.executable).with_name("lmp")
    return str(beside) if beside.exists() else None


def scene_path(name: str, cache: Path = CACHE, lmp: str | None = None) -> Path:
    """The dump of scene ``name``, made by LAMMPS first if the cache lacks it."""
    scene = SCENES[name]
    out = cache / name / scene.dump
    if out.exists():
        return out
    lmp = lmp or find_lmp()
    if lmp is None:
        raise RuntimeError(f"scene {name}: LAMMPS is not installed ('pip install lammps mpich' "
                           "provides the lmp binary)")  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    args = [lmp, "-in", str(DECKS / scene.deck), "-log", "log.lammps", "-screen", "none"]
    for key, value in scene.variables:
        args += ["-var", key, value]
    start = time.perf_counter()
    subprocess.run(args, cwd=out.parent, check=True)
    if not out.exists():
        raise RuntimeError(f"scene {name}: {lmp} ran but wrote no {out}")
    print(f"{name}: made by LAMMPS in {time.perf_counter() - start:.0f} s -> {out}", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", metavar="SCENE", help=f"of {', '.join(SCENES)} (all)")
    parser.add_argument("--cache", type=Path, default=CACHE)
    args = parser.parse_args()
    for name in args.scenes or SCENES:
        if name not in SCENES:
            parser.error(f"unknown scene {name!r}; expected one of {', '.join(SCENES)}")
        print(scene_path(name, args.cache))


if __name__ == "__main__":
    main()
