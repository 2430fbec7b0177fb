"""Grid build benchmark: sphere-center vs standard grid, phase times and memory per particle.

Scenes: 1M uniform random spheres (r = 0.5, cube of side 100 * 5^(1/3)) and
the Cylinder and JP8 analogs. Each build starts from the particle records
already in Dr.Jit memory (the upload is reported apart), runs once to warm
up (JIT compilation), then ``--repeats`` times; phases are evaluated and
synced before each clock reading. Writes paper_tables/bench_build.{json,md}.

Goal (issue "Foundation"): sphere-center build of 1M particles <= 20 ms,
>= 3x faster than the standard grid, <= 40 bytes per particle all-in.
"""

from __future__ import annotations

import argparse

import numpy as np

from cgt_drjit import ParticleSet
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid, StandardGrid

from ..lib import common
from ..lib.tables import time_builds


def uniform_scene(n: int, seed: int = 0) -> ParticleSet:
    side = 100 * 5 ** (1 / 3) * (n / 1e6) ** (1 / 3)
    rng = np.random.default_rng(seed)
    return ParticleSet((rng.random((n, 3)) * side).astype(np.float32), 0.5,
                       {"speed": rng.random(n), "temperature": rng.random(n)})  # fmt: skip


def bench_grids(ps: ParticleSet, repeats: int) -> dict[str, dict]:
    """Build times of both grids, interleaved build by build (``tables.time_builds``): the
    total as a Spread, the phases of the median build (they add up to it)."""
    timing = time_builds({"sphere_center": SphereCenterGrid, "standard": StandardGrid}, ps,
                         repeats)  # fmt: skip
    for t in timing.values():
        t["build_ms"], t["phase_ms"] = t.pop("total"), t.pop("phases")
    return timing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=common.REPEATS)
    parser.add_argument("--quick", action="store_true", help="small scenes (a smoke test)")
    args = parser.parse_args()
    scale = 0.05 if args.quick else 1.0
    scenes = {
        f"uniform {int(1e6 * scale):,}": uniform_scene(int(1e6 * scale)),
        "Cylinder": make_dataset("cylinder", scale=scale),
        "JP8": make_dataset("jp8", scale=scale),
    }
    results = []
    for name, ps in scenes.items():
        timing = bench_grids(ps, args.repeats)
        sc, std = timing["sphere_center"], timing["standard"]
        results.append({"scene": name, "particles": ps.n, "sphere_center": sc, "standard": std,
                        "speedup": common.ratio(std["build_ms"], sc["build_ms"])})  # fmt: skip
        print(f"{name}: sc {sc['build_ms']:.1f} ms, std {std['build_ms']:.1f} ms")
    info = common.machine_info()
    common.write_json(common.TABLES / "bench_build.json", {"machine": info, "repeats": args.repeats,
                                             "results": results})  # fmt: skip
    rows = []
    for r in results:
        sc, std = r["sphere_center"], r["standard"]
        rows.append([r["scene"], r["particles"],
                     sc["build_ms"], sc["phase_ms"]["insert"], sc["phase_ms"]["merge"],
                     sc["phase_ms"]["macrocells"], sc["bytes_per_particle"],
                     std["build_ms"], std["phase_ms"]["insert"], std["phase_ms"]["merge"],
                     std["phase_ms"]["macrocells"], std["bytes_per_particle"],
                     std["refs_per_particle"], r["speedup"]])  # fmt: skip
    header = ["scene", "N", "sc ms", "sc insert", "sc merge", "sc mcell", "sc B/particle",
              "std ms", "std insert", "std merge", "std mcell", "std B/particle",
              "std refs/particle", "speed-up"]  # fmt: skip
    md = [
        "# Grid build benchmark",
        "",
        common.machine_markdown(info),
        "",
        f"Median (min-max) of {args.repeats} builds after a warm-up, the two grids "
        "alternating, all cores, from records already in "
        "Dr.Jit memory (each grid released before the next build); each phase evaluated and "
        "synced, phases those of the median build. Bytes per particle count everything a "
        "traversal reads: 32-byte records, CSR cell starts, the id map (sphere-center) or the "
        "4-byte references (standard), and macrocells.",
        "",
        common.markdown_table(header, rows),
        "",
        "Goal: sphere-center build of 1M particles <= 20 ms, >= 3x faster than the standard "
        "grid, <= 40 bytes per particle.",
    ]
    (common.TABLES / "bench_build.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
