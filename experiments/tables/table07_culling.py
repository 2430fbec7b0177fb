"""Table VII: frame rate with the sphere/frustum cull mask off and on, all cores.

CGT over the sphere-center grid with the per-particle frustum test on or off (off:
every particle in a visited cell is intersected by every active ray of the packet), at
the paper's 8x8 packets (2x2 rays unrolled per lane) and with ray lanes at 4x4 packets
(one lane per ray); speed-up = culling fps / no-culling fps.
"""

from __future__ import annotations

from statistics import geometric_mean

import drjit as dr

from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.render import Settings

from ..lib.claims import Claim, load, noise_note, noisy_verdict, range_verdict, span
from ..lib.common import ratio, spread_range
from ..lib.paper_values import TABLE_VII, paper_range
from ..lib.tables import camera_for, datasets, fps, frames_ms, parse_mode, threads, write_table

CONFIGS = {"8x8 unrolled": (8, 2), "4x4 lanes": (4, 1)}  # label -> (packet, unroll)
PAPER_SPEEDUP = paper_range("VII", "speed-up")  # culling fps / no-culling fps


def main() -> None:
    mode = parse_mode(__doc__.splitlines()[0])
    rows: list[list[object]] = []
    speedups: dict[str, dict[str, float]] = {}  # dataset -> config label | "paper" -> x
    with threads(None):
        for name, ps in datasets(mode):
            grid = SphereCenterGrid.build(ps)
            cam = camera_for(ps, mode.size)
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
        write_table(7, "frustum culling on and off, all cores", header, rows, mode,
                    {"image": f"{mode.size}^2", "method": "cgt (sphere-center grid)",
                     "configurations": "8x8 packets unroll 2; 4x4 packets unroll 1 (ray lanes)",
                     "culling": "Settings.culling off / on", "paper": "8x8 packets, 16 threads",
                     "shading": "Lambertian headlight", "lambda": 1, "macrocell": 6,
                     "frames": "all four of a dataset interleaved"},
                    reading(speedups), f"all cores ({dr.thread_count()})")  # fmt: skip


def reading(speedups: dict[str, dict[str, float]]) -> str:
    """Two to four sentences computed from the measured speed-ups."""
    n = len(speedups)
    parts = []
    means = {}
    for label in (*CONFIGS, "paper"):
        xs = [s[label] for s in speedups.values()]
        means[label] = geometric_mean(xs)
        wins = sum(spread_range(x)[0] > 1.0 for x in xs)
        noise = sum(spread_range(x)[0] <= 1.0 <= spread_range(x)[1] for x in xs)
        who = "the paper (8x8, 4-wide SSE)" if label == "paper" else f"ours at {label}"
        parts.append(
            f"{who} {min(xs):.2f}-{max(xs):.2f}x (geometric mean {means[label]:.2f}x, "
            f"faster with culling beyond the noise for {wins} of {n}"
            + (f", within noise for {noise}" if noise else "")
            + ")"
        )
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
    t = load("table07")
    i = t.col("speed-up")
    speed = t.values(t.header[i])
    verdict = noisy_verdict(range_verdict(speed, *PAPER_SPEEDUP, lambda v: v > 1.0), t,
                            t.header[i], len(speed))  # fmt: skip
    others = [h for h in t.header if "speed-up" in h and "paper" not in h and h != t.header[i]]
    extra = "".join(f"; {h}: {span(t.values(h))}x{noise_note(t, h)}" for h in others)
    return verdict, f"{t.header[i]}: {span(speed)}x{noise_note(t, t.header[i])}{extra}"


CLAIMS = [Claim(f"Frustum culling speeds frames up {PAPER_SPEEDUP[0]:.2f}-{PAPER_SPEEDUP[1]:.2f}x",
                "Table VII", "table07", claim_cull_speed)]  # fmt: skip


if __name__ == "__main__":
    main()
