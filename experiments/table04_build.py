"""Table IV: grid build phases (insert, merge, macrocells) of the standard and the sphere-center
grid per dataset, all cores.

Each build starts from the particle records already in Dr.Jit memory (the upload is not a
build phase), runs once to warm up (JIT compilation), then ``repeats`` times; every phase is
evaluated and synced before its clock reading, and each grid is released before the next
build (as a time series rebuilding per frame does). Medians per phase; the total is the
median of the per-build sums. The paper used 8 threads on its 16 cores.
"""

from __future__ import annotations

import statistics

import drjit as dr
from paper_values import TABLE_IV
from tables import Mode, datasets, parse_mode, threads, write_table

from cgt_drjit.grid import SphereCenterGrid, StandardGrid, resolution
from cgt_drjit.grid.particle_data import upload_records
from cgt_drjit.particles import ParticleSet

PHASES = ("insert", "merge", "macrocells")


def time_builds(grid_cls: type[SphereCenterGrid] | type[StandardGrid], ps: ParticleSet,
                repeats: int) -> dict[str, object]:  # fmt: skip
    """Median phase and total ms of ``repeats`` builds after a warm-up, one grid alive."""
    records = upload_records(ps)
    dr.eval(records)
    dr.sync_thread()
    lo, hi = grid_cls.domain(ps)
    layout = resolution(lo, hi, ps.n, r_max=ps.r_max)

    def build() -> SphereCenterGrid | StandardGrid:
        return grid_cls.build_from_records(records, layout, ps.n, ps.r_max, ps.attribute_names)

    grid = build()  # warm-up: compiles the kernels
    del grid
    runs: list[dict[str, float]] = []
    extra: dict[str, object] = {}
    for _ in range(repeats):
        grid = build()
        runs.append({p: grid.phase_ms[p] for p in PHASES})
        extra = {"bytes_per_particle": grid.memory_bytes / ps.n}
        if isinstance(grid, StandardGrid):
            extra["refs_per_particle"] = grid.n_refs / ps.n
        del grid
    out: dict[str, object] = {p: statistics.median(r[p] for r in runs) for p in PHASES}
    out["total"] = statistics.median(sum(r.values()) for r in runs)
    out["dims"] = "x".join(map(str, layout.dims))
    return {**out, **extra}


def reading(results: list[dict[str, object]]) -> str:
    """The table's reading, from the measured values."""
    ours = [r["speedup"] for r in results]
    paper = [TABLE_IV[r["dataset"]][8] for r in results]
    faster = sum(s > 1 for s in ours)
    big = max(results, key=lambda r: r["particles"])
    refs = [r["std"]["refs_per_particle"] for r in results]
    extra = {ph: sum(r["std"][ph] - r["sc"][ph] for r in results) for ph in PHASES}
    paper_extra = {ph: sum(TABLE_IV[r["dataset"]][i] - TABLE_IV[r["dataset"]][4 + i]
                           for r in results) for i, ph in enumerate(PHASES)}  # fmt: skip
    top, paper_top = max(extra, key=extra.get), max(paper_extra, key=paper_extra.get)
    share = 100 * extra[top] / max(sum(extra.values()), 1e-9)
    paper_share = 100 * paper_extra[paper_top] / sum(paper_extra.values())
    text = (
        f"The sphere-center grid builds faster than the standard grid on {faster} of "
        f"{len(results)} datasets, {min(ours):.2f}x to {max(ours):.2f}x (paper: "
        f"{min(paper):.2f}x to {max(paper):.2f}x). "
        f"The standard grid files each particle in every cell it overlaps "
        f"({min(refs):.1f} to {max(refs):.1f} references per particle here); most of its "
        f"extra time is in the {top} phase ({share:.0f} % of the difference summed over the "
        f"datasets), where the paper's is in {paper_top} ({paper_share:.0f} %). "
        f"The dataset with the most particles, {big['dataset']} ({big['particles']:,}), "
        f"gives {big['speedup']:.2f}x against the paper's {TABLE_IV[big['dataset']][8]:.2f}x"
    )
    if all(s > 1 for s in ours):
        text += ", so the paper's claim (the sphere-center grid builds faster) reproduces."
    else:
        text += "; the paper's claim does not reproduce on every dataset here."
    return text


def main() -> None:
    mode: Mode = parse_mode(__doc__.splitlines()[0])
    results: list[dict[str, object]] = []
    rows: list[list[object]] = []
    with threads(None):
        n_threads = dr.thread_count()
        for name, ps in datasets(mode):
            std = time_builds(StandardGrid, ps, mode.repeats)
            sc = time_builds(SphereCenterGrid, ps, mode.repeats)
            speedup = std["total"] / sc["total"]
            results.append({"dataset": name, "particles": ps.n, "std": std, "sc": sc,
                            "speedup": speedup})  # fmt: skip
            p = TABLE_IV[name]
            rows.append([name, "ours", ps.n, *(std[k] for k in (*PHASES, "total")),
                         *(sc[k] for k in (*PHASES, "total")), speedup])  # fmt: skip
            rows.append([name, "paper", "", *p[:4], *p[4:8], p[8]])
            print(f"{name}: std {std['total']:.1f} ms, sc {sc['total']:.1f} ms, "
                  f"{speedup:.2f}x", flush=True)  # fmt: skip
            del ps
    header = ["dataset", "source", "particles", "std insert", "std merge", "std mcell",
              "std total", "sc insert", "sc merge", "sc mcell", "sc total", "speed-up"]  # fmt: skip
    write_table(4, "grid construction (ms)", header, rows, mode,
                {"lambda": 1, "macrocell": 6, "builds": f"median of {mode.repeats} after a "
                 "warm-up", "start": "records already in memory (upload excluded)",
                 "release": "each grid freed before the next build"},
                reading(results), f"all cores ({n_threads}; the paper: 8)",
                {"results": results})  # fmt: skip


if __name__ == "__main__":
    main()
