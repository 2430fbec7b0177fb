"""Table III: frame rate against image resolution (1024^2 and 2048^2), single thread.

Four columns as in the paper (1024^2 with 4x4 and 8x8 packets, 2048^2 with 8x8 and
16x16), each with our best mapping (2x2 rays unrolled per lane), and the ratio of the
best 2048^2 rate to the best 1024^2 rate. Four times the pixels at a ratio above 0.25
is what the paper calls sublinear in image resolution.
"""

from __future__ import annotations

from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.render import Settings

from ..lib.claims import Claim, load, noise_note, range_verdict, span
from ..lib.common import ratio
from ..lib.describe import caption, describe, packets_of
from ..lib.paper_values import TABLE_III, paper_range
from ..lib.tables import camera_for, datasets, fps, frames_ms, parse_mode, threads, write_table

CAPTION = caption(__doc__)  # the table's heading and --help

UNROLL = 2
PAPER_RATIO = paper_range("III", "ratio")  # best 2048^2 fps / best 1024^2 fps


def main() -> None:
    mode = parse_mode(CAPTION)
    small, large = mode.size, 2 * mode.size
    columns = ((small, 4), (small, 8), (large, 8), (large, 16))  # (image edge, packet)
    rows: list[list[object]] = []
    ratios: dict[str, tuple[float, float]] = {}  # dataset -> (ours, paper)
    wins: dict[str, tuple[int, int]] = {}  # dataset -> best packet (small, large image)
    with threads(1):
        for name, ps in datasets(mode):
            grid = SphereCenterGrid.build(ps)
            configs = {i: (grid, camera_for(ps, size), Settings(packet=packet, unroll=UNROLL))
                       for i, (size, packet) in enumerate(columns)}  # fmt: skip
            times, _ = frames_ms(configs, mode.repeats)  # the four columns interleaved
            rates = [fps(times[i]) for i in range(len(columns))]
            lo_best = max((0, 1), key=rates.__getitem__)
            hi_best = max((2, 3), key=rates.__getitem__)
            wins[name] = (columns[lo_best][1], columns[hi_best][1])
            ratio_ = ratio(rates[hi_best], rates[lo_best])
            paper = TABLE_III[name]
            ratios[name] = (ratio_, paper[4])
            row: list[object] = [name]
            for ours, theirs in zip(rates, paper[:4], strict=True):
                row += [ours, theirs]
            rows.append([*row, ratio_, paper[4]])
            print(name, f"ratio {ratio_:.2f}", flush=True)
            del grid, ps
        header = ["dataset"]
        for (size, packet), paper_size in zip(columns, (1024, 1024, 2048, 2048), strict=True):
            header += [f"{size}^2 {packet}x{packet}", f"paper {paper_size}^2 {packet}x{packet}"]
        header += ["ratio", "paper ratio"]
        packets = ", ".join(f"{p}x{p} at {s}^2" for s, p in columns)
        write_table(3, CAPTION, header, rows, mode,
                    {"images": f"{small}^2 and {large}^2 (paper: 1024^2 and 2048^2)",
                     **describe(Settings(unroll=UNROLL), packets=packets),
                     "mapping": packets_of(Settings(unroll=UNROLL)).split(" ", 1)[1],
                     "ratio": f"best {large}^2 fps / best {small}^2 fps",
                     "frames": "the four columns interleaved"},
                    reading(ratios, wins, small, large), "1 (single thread)")  # fmt: skip


def reading(ratios: dict[str, tuple[float, float]], wins: dict[str, tuple[int, int]],
            small: int, large: int) -> str:  # fmt: skip
    """Two to four sentences computed from the measured ratios and winning packets."""
    n = len(ratios)
    ours = [r for r, _ in ratios.values()]
    sub = [d for d, (r, _) in ratios.items() if r > 0.25]
    above = sum(r > p for r, p in ratios.values())
    theirs = [p for _, p in ratios.values()]
    mean_ours, mean_paper = sum(ours) / n, sum(theirs) / n
    paper_8 = sum(TABLE_III[d][2] > TABLE_III[d][3] for d in ratios)
    small_wins = {p: sum(w[0] == p for w in wins.values()) for p in (4, 8)}
    large_wins = {p: sum(w[1] == p for w in wins.values()) for p in (8, 16)}
    text = (
        f"For 4x the pixels ({small}^2 to {large}^2) our best rate falls to "
        f"{min(ours):.2f}-{max(ours):.2f} of the {small}^2 rate (paper, 1024^2 to 2048^2: "
        f"{min(theirs):.2f}-{max(theirs):.2f}); the ratio is above 0.25, i.e. sublinear in "
        "image resolution, for "
        f"{len(sub)} of {n} datasets"
        + (f" (not for {', '.join(d for d in ratios if d not in sub)})" if len(sub) < n else "")
        + f". Our ratio exceeds the paper's for {above} of {n} datasets (mean {mean_ours:.2f} "
        f"vs {mean_paper:.2f}). "
        f"The better packet with us is 4x4 for {small_wins[4]} and 8x8 for {small_wins[8]} "
        f"datasets at {small}^2, 8x8 for {large_wins[8]} and 16x16 for {large_wins[16]} at "
        f"{large}^2 (the paper: 8x8 beats 16x16 at 2048^2 for {paper_8} of {n}). "
        "A ratio above 0.25 can come from ray coherence (more rays per cell and per "
        "particle test) and from per-frame costs that do not scale with the pixel count."
    )
    return text


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_resolution() -> tuple[str, str]:
    ratio = load("table03").values("ratio")
    t = load("table03")
    verdict = range_verdict(ratio, *PAPER_RATIO, lambda v: v > 0.25)
    return verdict, (f"best-fps ratio at 4x the pixels {span(ratio)} (linear: 0.25)"
                     + noise_note(t, "ratio", 0.25))  # fmt: skip


CLAIMS = [Claim("Frame rate scales sublinearly with image resolution (4x pixels: "
                f"{PAPER_RATIO[0]:.2f}-{PAPER_RATIO[1]:.2f} of the fps)", "Table III", "table03",
                claim_resolution)]  # fmt: skip


if __name__ == "__main__":
    main()
