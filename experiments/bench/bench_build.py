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

import drjit as dr
import numpy as np
from drjit.llvm import Float

from cgt_drjit import ParticleSet
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.grid.particle_data import upload_records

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
        t["prepare_ms"], t["whole_ms"] = t.pop("prepare"), t.pop("whole")
    return timing


# Kernels listed one by one in the Markdown from this many ms (the rest summed).
LISTED_KERNEL_MS = 0.3


def build_kernels(ps: ParticleSet, repeats: int) -> dict[str, object]:
    """Where a sphere-center build's time goes: Dr.Jit's kernels of one warm build (kind,
    width, operations, ms, in launch order), and beside them a plain sequential copy of the
    same records (``repeats`` times, after a warm-up): the memory reference, since a build
    moves every record's bytes more than once, the sorted records at random."""
    records = upload_records(ps)
    dr.eval(records)
    SphereCenterGrid.build(ps, records=records)  # warm: every kernel compiled
    _, history = common.jit_history(lambda: SphereCenterGrid.build(ps, records=records),
                                    every_kind=True)  # fmt: skip
    kernels = [[str(k["type"]).rsplit(".", 1)[-1], int(k.get("size", 0)),
                int(k.get("operation_count", 0)), float(k.get("execution_time", 0.0))]
               for k in history]  # fmt: skip
    zero = dr.opaque(Float, 0.0)
    copy = common.time_ms(lambda: records + zero, repeats)
    return {
        "kernels": kernels,
        "kernels_ms": sum(k[3] for k in kernels),
        "record_bytes": 4 * dr.width(records),
        "copy_records_ms": copy,
    }


def kernel_lines(scene: str, profile: dict[str, object]) -> list[str]:
    """The Markdown of ``build_kernels``: the larger kernels, the rest summed, the copy."""
    kernels = profile["kernels"]
    big = [k for k in kernels if k[3] >= LISTED_KERNEL_MS]
    rest = [k for k in kernels if k[3] < LISTED_KERNEL_MS]
    rows = [[kind, size, ops, ms] for kind, size, ops, ms in big]
    rows.append([f"{len(rest)} others", "", "", sum(k[3] for k in rest)])
    copy = profile["copy_records_ms"]
    mb = profile["record_bytes"] / 1e6
    return [
        "", f"## Kernels of one {scene} build", "",
        f"Dr.Jit's kernel history of one warm sphere-center build, in launch order "
        f"(execution ms as Dr.Jit reports them; kernels under {LISTED_KERNEL_MS} ms summed): "
        f"{len(kernels)} kernels, {profile['kernels_ms']:.2f} ms in all. 'MkPerm' is a radix "
        "pass's stable bucket permutation, the other kinds Dr.Jit's own memsets and prefix "
        "sums; 'JIT' kernels are the build's code (cells, gathers, scatters, macrocells).",
        "", common.markdown_table(["kind", "width", "ops", "ms"], rows), "",
        f"Reference: a plain sequential copy of the {mb:.0f} MB of records (read and write "
        f"once) takes {copy:.2f} ms ({copy.lo:.2f}-{copy.hi:.2f}) on this machine; a build "
        "reads the records twice (cells, macrocell attributes) and stores them once at "
        "random, beside the sort's passes over the 4-byte cells and ids.",
    ]  # fmt: skip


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
    profile: dict[str, object] = {}
    for name, ps in scenes.items():
        timing = bench_grids(ps, args.repeats)
        if not profile:  # the first scene's, after its timed builds
            profile = {"scene": name, **build_kernels(ps, args.repeats)}
        sc, std = timing["sphere_center"], timing["standard"]
        results.append({"scene": name, "particles": ps.n, "sphere_center": sc, "standard": std,
                        "speedup": common.ratio(std["build_ms"], sc["build_ms"])})  # fmt: skip
        print(f"{name}: sc {sc['build_ms']:.1f} ms, std {std['build_ms']:.1f} ms")
    info = common.machine_info()
    common.write_json(common.TABLES / "bench_build.json", {"machine": info, "repeats": args.repeats,
                                             "results": results,
                                             "kernels": profile})  # fmt: skip
    rows = []
    for r in results:
        sc, std = r["sphere_center"], r["standard"]
        rows.append([r["scene"], r["particles"],
                     sc["build_ms"], sc["phase_ms"]["insert"], sc["phase_ms"]["merge"],
                     sc["phase_ms"]["macrocells"], sc["prepare_ms"], sc["whole_ms"],
                     sc["bytes_per_particle"],
                     std["build_ms"], std["phase_ms"]["insert"], std["phase_ms"]["merge"],
                     std["phase_ms"]["macrocells"], std["bytes_per_particle"],
                     std["refs_per_particle"], r["speedup"]])  # fmt: skip
    header = ["scene", "N", "sc ms", "sc insert", "sc merge", "sc mcell", "sc host ms",
              "sc from particles ms", "sc B/particle",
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
        "4-byte references (standard), and macrocells. 'sc host ms' is what a build from "
        "particles adds before its phases (the bounds, the layout and the records' upload, "
        "timed warm in every round), 'sc from particles ms' both together, round by round: "
        "what a time series pays a step.",
        "",
        common.markdown_table(header, rows),
        "",
        "Goal: sphere-center build of 1M particles <= 20 ms (the build phases, 'sc ms'), "
        ">= 3x faster than the standard grid, <= 40 bytes per particle.",
        *kernel_lines(str(profile["scene"]), profile),
    ]
    (common.TABLES / "bench_build.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
