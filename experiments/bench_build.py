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
import statistics
import time

import drjit as dr
import numpy as np
from common import TABLES, machine_info, machine_markdown, markdown_table, write_json

from cgt_drjit import ParticleSet
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid, StandardGrid, resolution
from cgt_drjit.grid.particle_data import upload_records


def uniform_scene(n: int, seed: int = 0) -> ParticleSet:
    side = 100 * 5 ** (1 / 3) * (n / 1e6) ** (1 / 3)
    rng = np.random.default_rng(seed)
    return ParticleSet((rng.random((n, 3)) * side).astype(np.float32), 0.5,
                       {"speed": rng.random(n), "temperature": rng.random(n)})  # fmt: skip


def bench_grid(grid_cls, ps: ParticleSet, repeats: int) -> dict:
    """Median build and phase times of one grid type over ``repeats`` builds."""
    t0 = time.perf_counter()
    records = upload_records(ps)
    dr.eval(records)
    dr.sync_thread()
    upload_ms = (time.perf_counter() - t0) * 1e3
    lo, hi = ps.bounds if grid_cls is StandardGrid else ps.center_bounds
    layout = resolution(lo, hi, ps.n, r_max=ps.r_max)

    def build():
        return grid_cls.build_from_records(records, layout, ps.n, ps.r_max, ps.attribute_names)

    build()  # warm-up: compiles the kernels
    # Each grid is released before the next build, as when a series rebuilds per frame, so
    # Dr.Jit's allocator reuses its memory (fresh pages would add first-touch faults).
    phase_runs = []
    for _ in range(repeats):
        g = build()
        phase_runs.append(dict(g.phase_ms))
        last = g
        del g
    totals = [sum(p.values()) for p in phase_runs]
    phases = {p: statistics.median(run[p] for run in phase_runs) for p in phase_runs[0]}
    g = last
    out = {
        "grid": g.summary()["kind"],
        "dims": list(layout.dims),
        "build_ms": statistics.median(totals),
        "build_ms_min": min(totals),
        "build_ms_max": max(totals),
        "phase_ms": phases,
        "upload_ms": upload_ms,
        "memory_bytes": g.memory_bytes,
        "bytes_per_particle": g.memory_bytes / ps.n,
    }
    if isinstance(g, StandardGrid):
        out["refs_per_particle"] = g.n_refs / ps.n
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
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
        sc = bench_grid(SphereCenterGrid, ps, args.repeats)
        std = bench_grid(StandardGrid, ps, args.repeats)
        results.append({"scene": name, "particles": ps.n, "sphere_center": sc, "standard": std,
                        "speedup": std["build_ms"] / sc["build_ms"]})  # fmt: skip
        print(f"{name}: sc {sc['build_ms']:.1f} ms, std {std['build_ms']:.1f} ms")
    info = machine_info()
    write_json(TABLES / "bench_build.json", {"machine": info, "repeats": args.repeats,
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
        machine_markdown(info),
        "",
        f"Median of {args.repeats} builds after a warm-up, all cores, from records already in "
        "Dr.Jit memory (each grid released before the next build); each phase evaluated and "
        "synced. Bytes per particle count everything a "
        "traversal reads: 32-byte records, CSR cell starts, the id map (sphere-center) or the "
        "4-byte references (standard), and macrocells.",
        "",
        markdown_table(header, rows),
        "",
        "Goal: sphere-center build of 1M particles <= 20 ms, >= 3x faster than the standard "
        "grid, <= 40 bytes per particle.",
    ]
    (TABLES / "bench_build.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
