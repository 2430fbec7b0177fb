"""Table VII: frame rate with the sphere/frustum cull mask off and on, all cores.

CGT over the sphere-center grid with the per-particle frustum test on or off (off:
every particle in a visited cell is intersected by every active ray of the packet), at
the paper's 8x8 packets (2x2 rays unrolled per lane) and with ray lanes at 4x4 packets
(one lane per ray); speed-up = culling fps / no-culling fps.
"""

from __future__ import annotations

from statistics import geometric_mean

import drjit as dr

from cgt_drjit.render import Settings

from ..lib.claims import Claim, noise_note, span, speedup_verdict
from ..lib.common import ratio
from ..lib.describe import caption, describe, packets_of, speedups_in_words
from ..lib.paper_values import TABLE_VII, paper_range
from ..lib.tables import fps, framed_datasets, frames_ms, parse_mode, threads, write_table

CAPTION = caption(__doc__)  # the table's heading and --help

CONFIGS = {"8x8 unrolled": (8, 2), "4x4 lanes": (4, 1)}  # label -> (packet, unroll)
PAPER_SPEEDUP = paper_range("VII", "speed-up")  # culling fps / no-culling fps


def main() -> None:
    mode = parse_mode(CAPTION)
    rows: list[list[object]] = []
    speedups: dict[str, dict[str, float]] = {}  # dataset -> config label | "paper" -> x
    with threads(None):
        for name, ps, grid, cam in framed_datasets(mode):
            row: list[object] = [name]
            speedups[name] = {}
            configs = {(label, culling): (grid, cam, Settings(packet=packet, unroll=unroll,
                                                              culling=culling))
                       for label, (packet, unroll) in CONFIGS.items()
                       for culling in (False, True)}  # fmt: skip
            times, _ = frames_ms(configs, mode.repeats)  # all four interleaved
            for label in CONFIGS:
                rate = {culling: fps(times[label, culling]) for culling in (False, True)}
                speedups[name][label] = ratio(rate[True], rate[False])
                row += [rate[False], rate[True], speedups[name][label]]
            paper_off, paper_on, paper_x = TABLE_VII[name]
            speedups[name]["paper"] = paper_x
            rows.append([*row, paper_off, paper_on, paper_x])
            print(name, {k: f"{v:.2f}x" for k, v in speedups[name].items()}, flush=True)
            del grid, ps
        header = ["dataset"]
        for label in CONFIGS:
            header += [f"no culling {label}", f"culling {label}", f"speed-up {label}"]
        header += ["paper no culling", "paper culling", "paper speed-up"]
        configurations = "; ".join(packets_of(Settings(packet=p, unroll=u))
                                   for p, u in CONFIGS.values())  # fmt: skip
        write_table(7, CAPTION, header, rows, mode,
                    {"image": f"{mode.size}^2",
                     **describe(Settings(), packets=configurations,
                                culling="Settings.culling off / on"),
                     "paper": "8x8 packets, 16 threads",
                     "frames": "all four of a dataset interleaved"},
                    reading(speedups), f"all cores ({dr.thread_count()})")  # fmt: skip


def reading(speedups: dict[str, dict[str, float]]) -> str:
    """Two to four sentences computed from the measured speed-ups."""
    parts = []
    means = {}
    for label in (*CONFIGS, "paper"):
        xs = [s[label] for s in speedups.values()]
        means[label] = geometric_mean(xs)
        who = "the paper (8x8, 4-wide SSE)" if label == "paper" else f"ours at {label}"
        parts.append(f"{who} {speedups_in_words(xs, 'faster with culling')}")
    ours = [means[label] for label in CONFIGS]
    verdict = (
        "culling pays off with both mappings, as in the paper"
        if min(ours) > 1.0
        else "culling pays off with one mapping only"
        if max(ours) > 1.0
        else "culling does not pay off here, unlike in the paper"
    )
    big, small = CONFIGS
    low_paper = min(speedups, key=lambda d: speedups[d]["paper"])
    low_ours = min(speedups, key=lambda d: speedups[d][big])
    return (
        f"Speed-up from the sphere/frustum cull mask: {'; '.join(parts)}: {verdict}. "
        f"The gain is {'larger' if means[big] > means[small] else 'smaller'} at {big} than "
        f"at {small} ({means[big]:.2f}x vs {means[small]:.2f}x), and our {big} gain is "
        f"{'above' if means[big] > means['paper'] else 'below'} the paper's "
        f"{means['paper']:.2f}x. The smallest gain at {big} is on {low_ours} (the paper's: "
        f"{low_paper})."
    )


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_cull_speed() -> tuple[str, str]:
    verdict, t, speed = speedup_verdict("table07", "speed-up", PAPER_SPEEDUP, lambda v: v > 1.0)
    i = t.col("speed-up")
    others = [h for h in t.header if "speed-up" in h and "paper" not in h and h != t.header[i]]
    extra = "".join(f"; {h}: {span(t.values(h))}x{noise_note(t, h)}" for h in others)
    return verdict, f"{t.header[i]}: {span(speed)}x{noise_note(t, t.header[i])}{extra}"


CLAIMS = [Claim(f"Frustum culling speeds frames up {PAPER_SPEEDUP[0]:.2f}-{PAPER_SPEEDUP[1]:.2f}x",
                "Table VII", "table07", claim_cull_speed)]  # fmt: skip


if __name__ == "__main__":
    main()
