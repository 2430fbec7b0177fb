"""Table IV: grid build phases (insert, merge, macrocells) of the standard and the sphere-center
grid per dataset, all cores.

Each build starts from the particle records already in Dr.Jit memory (the upload is not a
build phase), runs once per grid to warm up (JIT compilation), then ``repeats`` rounds build
the standard and the sphere-center grid alternately (``tables.time_builds``); every phase is
evaluated and synced before its clock reading, and each grid is released before the next
build (as a time series rebuilding per frame does). The total is the median (min-max) of
the builds' totals, and the phases are those of the median build, so phases and total come
from the same build and add up. The paper used 8 threads on its 16 cores.
"""

from __future__ import annotations

import drjit as dr

from cgt_drjit.grid import DEFAULT_LAMBDA, DEFAULT_MACROCELL, SphereCenterGrid, StandardGrid

from ..lib.claims import Claim, noise_note, span, speedup_verdict
from ..lib.common import ratio, spread_range
from ..lib.describe import caption
from ..lib.paper_values import TABLE_IV, paper_range
from ..lib.tables import Mode, datasets, parse_mode, threads, time_builds, write_table

CAPTION = caption(__doc__)  # the table's heading and --help

PHASES = ("insert", "merge", "macrocells")
PAPER_SPEEDUP = paper_range("IV", "speed-up")  # sphere-center over standard build


def flat(timing: dict[str, object]) -> dict[str, object]:
    """One grid's build as the results record it: phases of the median build and the total."""
    return {**timing["phases"], "total": timing["total"],
            **{k: v for k, v in timing.items() if k not in ("phases", "total")}}  # fmt: skip


def reading(results: list[dict[str, object]]) -> str:
    """The table's reading, from the measured values."""
    ours = [r["speedup"] for r in results]
    paper = [TABLE_IV[r["dataset"]][8] for r in results]
    faster = sum(s > 1 for s in ours)
    noisy = [r["dataset"] for r in results if spread_range(r["speedup"])[0] <= 1.0
             <= spread_range(r["speedup"])[1]]  # fmt: skip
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
        f"{min(paper):.2f}x to {max(paper):.2f}x)"
        + (
            f"; within noise (the per-round ratios straddle 1) on {', '.join(noisy)}. "
            if noisy
            else "; every ratio's range lies above 1 (not noise). "
        )
        + f"The standard grid files each particle in every cell it overlaps "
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
    mode: Mode = parse_mode(CAPTION)
    results: list[dict[str, object]] = []
    rows: list[list[object]] = []
    with threads(None):
        n_threads = dr.thread_count()
        for name, ps in datasets(mode):
            timing = time_builds({"std": StandardGrid, "sc": SphereCenterGrid}, ps, mode.repeats)
            std, sc = flat(timing["std"]), flat(timing["sc"])
            speedup = ratio(std["total"], sc["total"])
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
    write_table(4, CAPTION, header, rows, mode,
                {"lambda": DEFAULT_LAMBDA, "macrocell": DEFAULT_MACROCELL,
                 "builds": f"{mode.repeats} rounds after a warm-up, standard and sphere-center "
                 "alternating", "phases": "those of the median build (they add up to its total)",
                 "start": "records already in memory (upload excluded)",
                 "release": "each grid freed before the next build"},
                reading(results), f"all cores ({n_threads}; the paper: 8)",
                {"results": results}, warmup=1)  # fmt: skip


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_build() -> tuple[str, str]:
    verdict, t, speed = speedup_verdict("table04", "speed-up", PAPER_SPEEDUP, lambda v: v > 1.0)
    return verdict, f"sphere-center over standard build {span(speed)}x" + noise_note(t, "speed-up")


CLAIMS = [Claim(f"The sphere-center grid builds {PAPER_SPEEDUP[0]:.2f}-{PAPER_SPEEDUP[1]:.2f}x "
                "faster than the standard grid", "Table IV", "table04", claim_build)]  # fmt: skip


if __name__ == "__main__":
    main()
