"""Table V: the standard grid against the sphere-center grid, single thread.

CGT over a standard grid (each particle referenced by every cell its sphere overlaps)
and over the sphere-center grid (each particle in the one cell holding its centre, cells
searched one sphere radius beyond the frustum), at the paper's 8x8 packets and at our
best configuration (2x2 packets, each unrolled in one lane); speed-up = sphere-center
fps / standard fps. Both grids are alive at once, and the four frames of a dataset are
timed round-robin in one loop, so each speed-up is a median (min-max) of per-round ratios.
"""

from __future__ import annotations

from statistics import geometric_mean

from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.render import Settings

from ..lib.claims import Claim, Missing, load, noise_note, span, speedup_verdict
from ..lib.common import ratio
from ..lib.describe import caption, describe, packets_of, speedups_in_words
from ..lib.paper_values import TABLE_V, TORSO_REFS_PER_PARTICLE, paper_range
from ..lib.tables import camera_for, datasets, fps, frames_ms, parse_mode, threads, write_table

CAPTION = caption(__doc__)  # the table's heading and --help

CONFIGS = {"8x8": (8, 2), "2x2 unrolled": (2, 2)}  # label -> (packet, unroll)
GRIDS = {"standard": StandardGrid, "cgt": SphereCenterGrid}  # method -> grid class
PAPER_SPEEDUP = paper_range("V", "speed-up")  # sphere-center fps / standard fps


def main() -> None:
    mode = parse_mode(CAPTION)
    rows: list[list[object]] = []
    speedups: dict[str, dict[str, float]] = {}  # dataset -> config label | "paper" -> x
    refs: dict[str, float] = {}  # dataset -> standard-grid references per particle
    with threads(1):
        for name, ps in datasets(mode):
            cam = camera_for(ps, mode.size)
            grids = {method: cls.build(ps) for method, cls in GRIDS.items()}
            refs[name] = grids["standard"].n_refs / ps.n
            configs = {}
            for method in GRIDS:
                for label, (packet, unroll) in CONFIGS.items():
                    settings = Settings(method=method, packet=packet, unroll=unroll)
                    configs[method, label] = (grids[method], cam, settings)
            times, _ = frames_ms(configs, mode.repeats)
            rate = {key: fps(ms) for key, ms in times.items()}
            del grids, configs
            paper_std, paper_sc, paper_x = TABLE_V[name]
            speedups[name] = {lb: ratio(rate["cgt", lb], rate["standard", lb]) for lb in CONFIGS}
            speedups[name]["paper"] = paper_x
            row: list[object] = [name, refs[name]]
            for label in CONFIGS:
                row += [rate["standard", label], rate["cgt", label], speedups[name][label]]
            rows.append([*row, paper_std, paper_sc, paper_x])
            print(name, {k: f"{v:.2f}x" for k, v in speedups[name].items()}, flush=True)
            del ps
        header = ["dataset", "standard refs/particle"]
        for label in CONFIGS:
            header += [f"standard {label}", f"sphere-center {label}", f"speed-up {label}"]
        header += ["paper standard", "paper sphere-center", "paper speed-up"]
        configurations = "; ".join(f"{label}: {packets_of(Settings(packet=p, unroll=u))}"
                                   for label, (p, u) in CONFIGS.items())  # fmt: skip
        write_table(5, CAPTION, header, rows,
                    mode, {"image": f"{mode.size}^2",
                           **describe(Settings(), method="standard (CGT over the standard "
                                      "grid), cgt (sphere-center)", packets=configurations),
                           "paper": "8x8 packets",
                           "frames": f"{mode.repeats} rounds, the four frames interleaved"},
                    reading(speedups, refs), "1 (single thread)")  # fmt: skip


def reading(speedups: dict[str, dict[str, float]], refs: dict[str, float]) -> str:
    """Two to four sentences computed from the measured speed-ups."""
    n = len(speedups)
    parts = []
    for label in (*CONFIGS, "paper"):
        xs = [s[label] for s in speedups.values()]
        who = "the paper" if label == "paper" else f"ours at {label}"
        parts.append(f"{who} {speedups_in_words(xs, 'sphere-center faster')}")
    most = max(refs, key=refs.__getitem__)
    rank = 1 + sorted(speedups, key=lambda d: -speedups[d]["8x8"]).index(most)
    top_ours = max(speedups, key=lambda d: speedups[d]["8x8"])
    top_paper = max(speedups, key=lambda d: speedups[d]["paper"])
    mean_8 = geometric_mean([s["8x8"] for s in speedups.values()])
    mean_2 = geometric_mean([s["2x2 unrolled"] for s in speedups.values()])
    mean_p = geometric_mean([s["paper"] for s in speedups.values()])
    verdict = (
        "so the paper's finding that the sphere-center grid is faster reproduces on average"
        if mean_8 > 1.0 and mean_2 > 1.0
        else "so the paper's finding reproduces only in part"
        if mean_8 > 1.0 or mean_2 > 1.0
        else "so the paper's finding does not reproduce here"
    )
    return (
        f"Speed-up of the sphere-center grid over the standard grid: {'; '.join(parts)}; "
        f"{verdict}. "
        f"Our gain at 8x8 is {'larger' if mean_8 > mean_p else 'smaller'} than the paper's "
        f"on average and {'larger' if mean_2 > mean_8 else 'smaller'} with 2x2 packets than "
        f"with 8x8; the largest gain at 8x8 is on {top_ours} (the paper's: {top_paper}). "
        f"The standard grid holds {min(refs.values()):.2f}-{max(refs.values()):.2f} "
        f"references per particle (every cell a sphere's box overlaps); the most, {most}, "
        f"ranks {rank} of {n} by our 8x8 speed-up."
    )


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_render_grid() -> tuple[str, str]:
    verdict, t, s8 = speedup_verdict("table05", "speed-up 8x8", PAPER_SPEEDUP, lambda v: v >= 1.0)
    try:
        s2 = f"; 2x2 unrolled {span(t.values('speed-up 2x2'))}x" + noise_note(t, "speed-up 2x2")
    except Missing:
        s2 = ""
    return verdict, f"sphere-center over standard, 8x8: {span(s8)}x" + noise_note(
        t, "speed-up 8x8"
    ) + s2


def claim_memory() -> tuple[str, str]:
    refs = load("table05").values("refs/particle")
    name = "BulletTorso" if "BulletTorso" in refs else max(refs, key=refs.get)
    ratio = (32 + 4 * refs[name]) / 32  # standard grid: records + 4-byte references
    verdict = "holds" if ratio >= 2 else "does not hold"
    return verdict, (
        f"{name}: {refs[name]:.2f} cells per particle, standard grid "
        f"{ratio:.2f}x the sphere-center grid's bytes (paper: {TORSO_REFS_PER_PARTICLE}, "
        f"{(32 + 4 * TORSO_REFS_PER_PARTICLE) / 32:.1f}x)"
    )


CLAIMS = [
    Claim(f"The sphere-center grid renders {PAPER_SPEEDUP[0]:.2f}-{PAPER_SPEEDUP[1]:.2f}x faster "
          "than the standard grid", "Table V", "table05", claim_render_grid),
    Claim("The sphere-center grid needs less than half a standard grid's memory",
          "Section IV-C", "table05", claim_memory),
]  # fmt: skip


if __name__ == "__main__":
    main()
