"""Loading speed of a LAMMPS text step: pandas' C tokenizer against numpy's loadtxt.

Scene: one ``dump custom`` step of 1,000,000 atoms with the columns LAMMPS users write
most (``id type x y z vx vy vz``, ids shuffled as a parallel run writes them), made once
in a temporary folder; also gzip-compressed. Each run is a whole ``load_scene`` (scan,
parse, id order, validation into a ParticleSet), timed round-robin with the numpy path
(the reader before, kept as the fallback that judges malformed rows) and the ``.gz``
file. Rate = the text file's size / wall time. The cold import of pandas (once per
process) is measured apart, in a fresh interpreter.

Goal (issue "For simulation users", item 4): a 1M-atom text step loads at >= 50 MB/s.
Writes paper_tables/bench_loading.{json,md}.
"""

from __future__ import annotations

import argparse
import gzip
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cgt_drjit.io import _text, load_scene

from ..lib import common

COLUMNS = "id type x y z vx vy vz"
WARMUP = 1


def write_step(path: Path, n: int, seed: int = 0) -> None:
    """One dump step of ``n`` atoms in LAMMPS' own number format (%g-like, 6 digits)."""
    rng = np.random.default_rng(seed)
    side = (n / 0.8442) ** (1 / 3)  # an LJ liquid's density
    table = np.column_stack([rng.permutation(n) + 1, rng.integers(1, 3, n),
                             rng.uniform(0, side, (n, 3)), rng.normal(0, 1, (n, 3))])  # fmt: skip
    with open(path, "w") as f:
        f.write(f"ITEM: TIMESTEP\n1000\nITEM: NUMBER OF ATOMS\n{n}\n"
                f"ITEM: BOX BOUNDS pp pp pp\n0 {side}\n0 {side}\n0 {side}\n"
                f"ITEM: ATOMS {COLUMNS}\n")  # fmt: skip
        np.savetxt(f, table, fmt=["%d", "%d"] + ["%.6g"] * 6)


def timed_load(path: Path, fast: bool = True):
    def once() -> float:
        original = _text._read_csv
        if not fast:
            _text._read_csv = lambda data, usecols: None  # the numpy loadtxt path
        try:
            start = time.perf_counter()
            ps = load_scene(path)
            ms = (time.perf_counter() - start) * 1e3
        finally:
            _text._read_csv = original
        assert ps.n > 0
        return ms

    return once


def pandas_import_ms() -> float:
    code = (
        "import time; t = time.perf_counter(); import pandas; "
        "print((time.perf_counter() - t) * 1e3)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--atoms", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=common.REPEATS)
    parser.add_argument("--quick", action="store_true", help="100k atoms (a smoke test)")
    args = parser.parse_args()
    load_before = common.load_average()
    n = 100_000 if args.quick else args.atoms
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "step.lammpstrj"
        write_step(path, n)
        packed = path.with_name("step.lammpstrj.gz")
        with open(path, "rb") as f, gzip.open(packed, "wb", compresslevel=6) as g:
            shutil.copyfileobj(f, g)
        size_mb = path.stat().st_size / 1e6
        runs = {"pandas C tokenizer": timed_load(path), "numpy loadtxt": timed_load(path, False),
                "pandas, .gz file": timed_load(packed)}  # fmt: skip
        times = common.interleave(runs, args.repeats, WARMUP)
        gz_mb = packed.stat().st_size / 1e6
    imports = common.Spread([pandas_import_ms() for _ in range(3)])
    rates = {name: t.map(lambda ms: size_mb / (ms / 1e3)) for name, t in times.items()}
    info = common.machine_info()
    loads = [load_before, common.load_average()]
    payload = {"machine": info, "load_average_before_after": loads, "atoms": n, "columns": COLUMNS,
               "text_mb": size_mb, "gz_mb": gz_mb, "load_ms": times, "mb_per_s": rates,
               "pandas_import_ms": imports, "goal_mb_per_s": 50.0}  # fmt: skip
    common.write_json(common.TABLES / "bench_loading.json", payload)
    lines = [
        f"# Loading a {n:,}-atom LAMMPS text step ({size_mb:.1f} MB, `{COLUMNS}`)",
        "",
        common.machine_markdown(info)
        + " "
        + common.load_note(loads, info["cores"])
        + " The rows were timed round-robin in one loop.",
        "",
        "| reader | load ms median (min-max) | MB/s median (min-max) |",
        "|---|---|---|",
    ]
    for name in times:
        t, r = times[name], rates[name]
        lines.append(f"| {name} | {t:,.0f} ({t.lo:,.0f}-{t.hi:,.0f}) | "
                     f"{r:.1f} ({r.lo:.1f}-{r.hi:.1f}) |")  # fmt: skip
    lines += [
        "",
        f"Rate = text size / wall time of a whole `load_scene` (scan, parse, order by id, "
        f"validate); the .gz file ({gz_mb:.1f} MB) is rated by its text size. "
        f"{args.repeats} timed runs after {WARMUP} warm-up, round-robin. Importing pandas "
        f"costs {imports:.0f} ms ({imports.lo:.0f}-{imports.hi:.0f}) once per process (not in "
        "the rows). Goal: >= 50 MB/s.",
    ]
    common.write_markdown("bench_loading", lines, echo=True)


if __name__ == "__main__":
    main()
