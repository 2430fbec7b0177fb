"""One-shot render wall time: ``cgt-render`` against the least it can cost.

Scene: a LAMMPS text dump of 256,000 atoms (``id type x y z``), rendered as a user does
once: ``cgt-render dump --light auto --shadows 4 --out x.png`` at 1024 x 1024. Three
processes are timed round-robin from spawn to exit:

* ``one-shot``: the command as it now runs by default (one build, one frame);
* ``--repeat 1``: the measuring mode (a second build and a warm-up frame before the
  timed one), which is what every one-shot render did before;
* ``floor``: a script doing only the indispensable work in the same interpreter set-up,
  start-up (imports) + load + grid build + one frame (JIT compile included), each
  phase timed inside it; its PNG write is not part of the floor.

Goal (issue "For simulation users", item 11): one-shot wall <= 1.3 x the floor's
start-up + load + compile + one frame. Dr.Jit's kernel cache on disk serves every
process alike after the first (warm-up) round. Writes paper_tables/bench_oneshot.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..lib import common

FLOOR = """
import json, sys, time
t0 = time.time()
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.io import load_scene
from cgt_drjit.render import Settings, render
from cgt_drjit.shading import auto_rectangle_light
import drjit as dr
t1 = time.time()
ps = load_scene(sys.argv[1])
t2 = time.time()
grid = SphereCenterGrid.build(ps)
dr.sync_thread()
t3 = time.time()
cam = Camera.auto_frame(*ps.bounds, int(sys.argv[2]), int(sys.argv[2]))
light = auto_rectangle_light(*ps.bounds, cam.origin, cam.up)
frame = render(grid, cam, Settings(light=light, shadows=4))
t4 = time.time()
print(json.dumps({"imported": t1, "load": t2 - t1, "build": t3 - t2, "frame": t4 - t3,
                  "hit": int(frame.hit.sum())}))
"""


def write_dump(path: Path, n: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    side = (n / 0.8442) ** (1 / 3)
    table = np.column_stack([rng.permutation(n) + 1, rng.integers(1, 3, n),
                             rng.uniform(0, side, (n, 3))])  # fmt: skip
    with open(path, "w") as f:
        f.write(f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n"
                f"0 {side}\n0 {side}\n0 {side}\nITEM: ATOMS id type x y z\n")  # fmt: skip
        np.savetxt(f, table, fmt=["%d", "%d", "%.6g", "%.6g", "%.6g"])


def wall(argv: list[str]) -> tuple[float, float, str]:
    """(spawn time, wall seconds, stdout) of a process run to its end."""
    start = time.time()
    run = subprocess.run(argv, capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"{argv[:3]} failed: {run.stderr[-500:]}")
    return start, time.time() - start, run.stdout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--atoms", type=int, default=256_000)
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=common.REPEATS)
    parser.add_argument("--quick", action="store_true", help="32k atoms at 256 x 256")
    args = parser.parse_args()
    load_before = common.load_average()
    n, size = (32_000, 256) if args.quick else (args.atoms, args.size)
    cli = [sys.executable, "-m", "cgt_drjit.cli"]
    with tempfile.TemporaryDirectory() as folder:
        dump = Path(folder) / "pour.lammpstrj"
        write_dump(dump, n)
        shared = [str(dump), "--light", "auto", "--shadows", "4", "--size", f"{size}x{size}"]
        commands = {
            "one-shot": cli + shared + ["--out", f"{folder}/a.png"],
            "--repeat 1": cli + shared + ["--out", f"{folder}/b.png", "--repeat", "1"],
            "floor": [sys.executable, "-c", FLOOR, str(dump), str(size)],
        }
        samples: dict[str, list[float]] = {k: [] for k in commands}
        phases: dict[str, list[float]] = {"startup": [], "load": [], "build": [], "frame": []}
        for name in commands:  # warm-up round: fills Dr.Jit's kernel cache on disk
            wall(commands[name])
        for i in range(args.repeats):
            names = list(commands)
            for k in range(len(names)):
                name = names[(i + k) % len(names)]
                start, seconds, out = wall(commands[name])
                samples[name].append(seconds)
                if name == "floor":
                    p = json.loads(out)
                    phases["startup"].append(p["imported"] - start)
                    for key in ("load", "build", "frame"):
                        phases[key].append(p[key])
    times = {k: common.Spread(v) for k, v in samples.items()}
    parts = {k: common.Spread(v) for k, v in phases.items()}
    floor_sum = common.Spread([sum(v[i] for v in phases.values()) for i in range(args.repeats)])
    goal = common.ratio(times["one-shot"], floor_sum)
    before = common.ratio(times["--repeat 1"], floor_sum)
    info = common.machine_info()
    loads = [load_before, common.load_average()]
    payload = {"machine": info, "load_average_before_after": loads, "atoms": n, "size": size,
               "wall_s": times, "floor_phases_s": parts, "floor_s": floor_sum,
               "oneshot_over_floor": goal, "repeat1_over_floor": before, "goal": 1.3}  # fmt: skip
    common.write_json(common.TABLES / "bench_oneshot.json", payload)

    def cell(s: common.Spread) -> str:
        return f"{s:.2f} ({s.lo:.2f}-{s.hi:.2f})"

    lines = [
        f"# One-shot render wall time ({n:,} atoms, {size} x {size}, --light auto --shadows 4)",
        "",
        common.machine_markdown(info)
        + " "
        + common.load_note(loads, info["cores"])
        + " The rows were timed round-robin in one loop.",
        "",
        "| process | wall s median (min-max) | / floor |",
        "|---|---|---|",
        f"| cgt-render (one-shot, the default) | {cell(times['one-shot'])} | {cell(goal)} |",
        f"| cgt-render --repeat 1 (the old one-shot) | {cell(times['--repeat 1'])} | "
        f"{cell(before)} |",
        f"| floor: start-up + load + build + one frame | {cell(floor_sum)} | 1 |",
        "",
        "Floor phases (s): " + ", ".join(f"{k} {cell(v)}" for k, v in parts.items()) + ". "
        f"Wall = spawn to exit of the process; {args.repeats} rounds after one warm-up round "
        "(Dr.Jit's disk kernel cache then serves all three alike). Goal: one-shot <= 1.3 x "
        "the floor.",
    ]
    common.write_markdown("bench_oneshot", lines, echo=True)


if __name__ == "__main__":
    main()
