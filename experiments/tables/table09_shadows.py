"""Table IX: soft shadows from an area light, fps per dataset, all cores.

One square light above the data on the eye's side whose solid angle is 5 % of the data's
bounding sphere's seen from it (``auto_rectangle_light``), as in the paper. Frames: the
same light without shadow rays, then n x n = 2x2, 4x4 and 8x8 stratified, jittered shadow
rays per primary hit (any-hit CGT traversals towards the light). The cost ratio is the
frame time with shadows over the frame time without; the paper's "no shadows" column is
its Table I frame (headlight).
"""

from __future__ import annotations

import drjit as dr

from cgt_drjit.shading import auto_rectangle_light

from ..lib.claims import Claim, Missing, load, range_verdict, span
from ..lib.common import ratio
from ..lib.describe import caption, describe, paper_settings
from ..lib.paper_values import TABLE_IX, paper_range, ratios
from ..lib.tables import fps, framed_datasets, frames_ms, parse_mode, threads, write_table

CAPTION = caption(__doc__)  # the table's heading and --help

SHADOW_EDGES = (2, 4, 8)
# n -> (min, max) of the paper's slow-down with n x n shadow rays (no-shadow fps / fps)
PAPER_COST = {n: paper_range(ratios("IX", "no shadows", f"{n}x{n}")) for n in SHADOW_EDGES}


def reading(results: list[dict[str, object]]) -> str:
    """The table's reading, from the measured values."""
    r64 = [r["ratios"][-1] for r in results]
    p64 = [TABLE_IX[r["dataset"]][0] / TABLE_IX[r["dataset"]][3] for r in results]
    r4 = [r["ratios"][0] for r in results]
    p4 = [TABLE_IX[r["dataset"]][0] / TABLE_IX[r["dataset"]][1] for r in results]
    growth = [r["ratios"][-1] / r["ratios"][0] for r in results]
    sub = all(x < 64 for x in r64)
    text = (
        f"64 shadow rays per hit cost {min(r64):.2f}x to {max(r64):.2f}x the frame without "
        f"shadows (paper: {min(p64):.2f}x to {max(p64):.2f}x), and 4 cost {min(r4):.2f}x to "
        f"{max(r4):.2f}x (paper: {min(p4):.2f}x to {max(p4):.2f}x). "
        f"Going from 4 to 64 shadow rays (16x the rays) multiplies the cost by "
        f"{min(growth):.2f} to {max(growth):.2f}: "
    )
    if sub:
        text += (
            "sublinear, as in the paper, because a hit's shadow rays start from one point and "
            "aim at one small light, so they are coherent: they share the cells they walk "
            "and most stop at their first occluder (any hit)."
        )
    else:
        text += f"not sublinear on every dataset, unlike the paper's at most {max(p64):.2f}x."
    return text


def main() -> None:
    mode = parse_mode(CAPTION)
    base = paper_settings()
    rows: list[list[object]] = []
    results: list[dict[str, object]] = []
    with threads(None):
        n_threads = dr.thread_count()
        for name, ps, grid, cam in framed_datasets(mode):
            light = auto_rectangle_light(*ps.bounds, cam.origin, cam.up)
            configs = {n: (grid, cam, paper_settings(light=light, shadows=n))
                       for n in (0, *SHADOW_EDGES)}  # fmt: skip
            times, _ = frames_ms(configs, mode.repeats)  # all four interleaved
            plain_ms, shadow_ms = times[0], [times[n] for n in SHADOW_EDGES]
            del grid, ps, configs
            ratios = [ratio(ms, plain_ms) for ms in shadow_ms]
            results.append({"dataset": name, "plain_ms": plain_ms, "shadow_ms": shadow_ms,
                            "ratios": ratios})  # fmt: skip
            p = TABLE_IX[name]
            rows.append([name, fps(plain_ms), p[0],
                         *(v for ms, pv in zip(shadow_ms, p[1:], strict=True)
                           for v in (fps(ms), pv)),
                         *ratios, *(p[0] / pv for pv in p[1:])])  # fmt: skip
            costs = ", ".join(
                f"{n}x{n} {c:.2f}x" for n, c in zip(SHADOW_EDGES, ratios, strict=True)
            )
            print(f"{name}: {fps(plain_ms):.1f} fps; shadows {costs}", flush=True)
    header = ["dataset", "no shadows", "paper", "2x2", "paper", "4x4", "paper", "8x8",
              "paper", "cost 2x2", "cost 4x4", "cost 8x8", "paper cost 2x2",
              "paper cost 4x4", "paper cost 8x8"]  # fmt: skip
    write_table(9, CAPTION, header, rows, mode,
                {"image": f"{mode.size}^2", **describe(base, shading="Lambertian"),
                 "light": "rectangle, 5 % of the bounding sphere's solid angle "
                 "(auto_rectangle_light)",
                 "shadow rays": "n x n stratified, jittered, any hit, at most "
                 f"{base.shadow_lane_rays} a Dr.Jit lane (8 where n^2 is a multiple of 8, "
                 "else 4; Settings.shadow_lane_rays)",
                 "no shadows": "the same light, no shadow rays"},
                reading(results), f"all cores ({n_threads})", {"results": results})  # fmt: skip


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_shadows() -> tuple[str, str]:
    t = load("table09")
    none = t.values("no shadow")
    cost = {n: {k: none[k] / v for k, v in t.values(n).items() if k in none and v > 0}
            for n in ("2x2", "4x4", "8x8")}  # fmt: skip
    if not cost["8x8"]:
        raise Missing("table09 has no 8x8 shadow rates")
    verdict = range_verdict(cost["8x8"], 1.0, PAPER_COST[8][1], lambda v: v < 64.0)
    return verdict, ("slow-down 2x2 (4 rays) " + span(cost["2x2"]) + "x, 4x4 (16) "
                     + span(cost["4x4"]) + "x, 8x8 (64) " + span(cost["8x8"]) + "x")  # fmt: skip


CLAIMS = [Claim("Soft shadows cost sublinearly in the shadow rays: "
                f"{PAPER_COST[2][0]:.2f}x (4 rays) to at most {PAPER_COST[8][1]:.2f}x (64 rays)",
                "Table IX", "table09", claim_shadows)]  # fmt: skip


if __name__ == "__main__":
    main()
