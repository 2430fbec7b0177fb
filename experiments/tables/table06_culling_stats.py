"""Table VI: sphere/frustum culling statistics of one frame per dataset.

The paper's mapping: 8x8 packets, one SIMD lane per ray (``packet=8, unroll=1``), so one
packet is 64 rays walking the grid together; a packet/sphere test is one sphere the packet
visits, skipped when the cull mask (its centre farther than its radius outside a frustum
plane) rejects it for the whole packet. Also reported: our default mapping (2x2 packets,
each unrolled in one lane), where a packet is a lane, counted per lane. The paper's counts
are for a 1024^2 frame (16,384 packets of 8x8); per packet they compare across sizes.
"""

from __future__ import annotations

import drjit as dr

from cgt_drjit.render import Settings, render

from ..lib.claims import Claim, load, range_verdict, span
from ..lib.describe import caption, describe, packets_of
from ..lib.paper_values import TABLE_VI, paper_range
from ..lib.tables import framed_datasets, parse_mode, threads, write_table

CAPTION = caption(__doc__)  # the table's heading and --help

PAPER_PACKETS = 16_384  # 1024^2 / 8x8
PAPER_CULLED = paper_range("VI", "% culled")


def pct(part: int, whole: int) -> float:
    return 100.0 * part / whole if whole else 0.0


def reading(results: list[dict[str, object]]) -> str:
    """The table's reading, from the measured values."""
    ours = {r["dataset"]: r["pct8"] for r in results}
    paper = {name: TABLE_VI[name][2] for name in ours}
    diff = [abs(ours[n] - paper[n]) for n in ours]
    close = sum(d <= 5.0 for d in diff)
    worst = max(ours, key=lambda n: abs(ours[n] - paper[n]))
    order_ours = sorted(ours, key=ours.get)
    order_paper = sorted(paper, key=paper.get)
    low, high = order_ours[0], order_ours[-1]
    default = [r["pct_default"] for r in results]
    per_packet = [r["potential8"] / r["packets8"] / (TABLE_VI[r["dataset"]][0] / PAPER_PACKETS)
                  for r in results]  # fmt: skip
    text = (
        f"With the paper's 8x8 packets the cull mask skips {min(ours.values()):.1f} to "
        f"{max(ours.values()):.1f} % of the packet/sphere tests (paper: "
        f"{min(paper.values()):.1f} to {max(paper.values()):.1f} %); {close} of {len(diff)} "
        f"datasets lie within 5 points of the paper's, the farthest is {worst} "
        f"({ours[worst]:.1f} against {paper[worst]:.1f} %); the least culled is {low} "
        f"(paper: {order_paper[0]}) and the most {high} (paper: {order_paper[-1]}). "
        f"Potential tests per packet are {min(per_packet):.2f}x to {max(per_packet):.2f}x "
        f"the paper's, which depends on our procedural geometry and on the image size. "
        f"Our default mapping (a 2x2 packet per lane) culls {min(default):.1f} to "
        f"{max(default):.1f} % per lane: a smaller packet's frustum is tighter, so the mask "
        f"rejects more of the spheres the packet walks past (the enlarged frustum of the "
        f"sphere-center grid visits spheres whose centres lie up to r_max outside it)."
    )
    return text


def main() -> None:
    mode = parse_mode(CAPTION)
    paper8 = Settings(packet=8, unroll=1, stats=True)
    ours = Settings(stats=True)
    rows: list[list[object]] = []
    results: list[dict[str, object]] = []
    with threads(None):
        n_threads = dr.thread_count()
        for name, ps, grid, cam in framed_datasets(mode):
            s8 = render(grid, cam, paper8).stats
            sd = render(grid, cam, ours).stats
            pot8, cul8 = s8["packet_sphere_tests"], s8["packet_culled"]
            potd, culd = sd["sphere_visits"], sd["culled"]
            p_pot, p_cul, p_pct = TABLE_VI[name]
            r = {"dataset": name, "particles": ps.n, "packets8": s8["packets"],
                 "potential8": pot8, "culled8": cul8, "pct8": pct(cul8, pot8),
                 "lanes_default": sd["packets"], "potential_default": potd,
                 "culled_default": culd, "pct_default": pct(culd, potd),
                 "stats8": s8, "stats_default": sd}  # fmt: skip
            results.append(r)
            rows.append([name, s8["packets"], pot8, cul8, r["pct8"], pot8 / s8["packets"],
                         p_pot, p_cul, p_pct, p_pot / PAPER_PACKETS,
                         potd, culd, r["pct_default"]])  # fmt: skip
            print(f"{name}: 8x8 {r['pct8']:.1f} % culled (paper {p_pct:.1f} %), "
                  f"default {r['pct_default']:.1f} %", flush=True)  # fmt: skip
            del grid, ps
    header = ["dataset", "packets", "potential tests", "skipped", "% culled",
              "tests/packet", "paper potential", "paper skipped", "paper % culled",
              "paper tests/packet", "2x2 lanes: potential", "2x2 lanes: skipped",
              "2x2 lanes: % culled"]  # fmt: skip
    write_table(6, CAPTION, header, rows, mode,
                {"image": f"{mode.size}^2", **describe(ours, packets="the two mappings below"),
                 "paper mapping": f"{packets_of(paper8)}: packet_sphere_tests / packet_culled",
                 "default mapping": f"{packets_of(ours)}: sphere_visits / culled",
                 "paper frame": f"1024^2, {PAPER_PACKETS:,} 8x8 packets"},
                reading(results), f"all cores ({n_threads})", {"results": results})  # fmt: skip


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_cull_stats() -> tuple[str, str]:
    culled = load("table06").values("% culled", exclude=("2x2",))
    verdict = range_verdict(culled, *PAPER_CULLED, lambda v: v >= 20.0)
    return verdict, f"{span(culled, '{:.1f}')} % of packet/sphere tests skipped (8x8 packets)"


CLAIMS = [Claim(f"SIMD sphere/frustum culling skips {PAPER_CULLED[0]:.0f}-{PAPER_CULLED[1]:.0f} % "
                "of packet/sphere tests", "Table VI", "table06", claim_cull_stats)]  # fmt: skip


if __name__ == "__main__":
    main()
