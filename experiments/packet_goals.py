"""The packet study's goals (issue "Packets that pay"), each beside the measured value and
the profile that says where the time goes; then every CGT mapping of the traversal
benchmark against the default, scene by scene (each hypothesis's measured gain).

Built from the benchmarks' JSON only (it times nothing): ``bench_traversal``,
``profile_cgt``, ``bench_features``, ``bench_timeseries``, ``bench_build``, ``table02`` and
``table10``. Writes paper_tables/packet_goals.{md,json}; ``run_all`` rebuilds it with the
claims page. A goal reads 'met' when its median meets the target, 'within noise' when the
measured range spans the target, else 'missed'; a missing benchmark reads "not measured
yet".
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from statistics import median
from typing import Any

from .bench.bench_timeseries import series_rate
from .lib import claims
from .lib.claims import Missing

DEFAULT_ROW = "CGT unrolled-2x2 2x2 (a lane is a packet)"  # Settings()' mapping
PROFILE_MAPPING = "unrolled 2x2 (lane = packet), nested"  # the same mapping in profile_cgt
SCENE_NAMES = {"uniform": "1M uniform", "cylinder": "Cylinder", "jp8": "JP8",
               "heap": "LAMMPS heap", "slab": "LAMMPS slab"}  # fmt: skip


@dataclass(frozen=True)
class Goal:
    """One goal of the issue: its words, the target, how it is judged from the JSON."""

    text: str
    target: str
    sources: tuple[str, ...]
    judge: Callable[[], tuple[str, str, str]]  # (verdict, measured, profile)


def spread(v: Any, fmt: str = "{:.2f}") -> str:
    """'1.01 (0.86-1.16)' of a timed JSON value, or the plain number."""
    if isinstance(v, dict):
        return f"{fmt.format(v['median'])} ({fmt.format(v['min'])}-{fmt.format(v['max'])})"
    return fmt.format(float(v))


def verdict_at_least(v: Any, target: float) -> str:
    """'met' / 'within noise' / 'missed' for a goal of at least ``target``."""
    value, (lo, hi) = claims.median(v), claims.span_of(v)
    if value >= target:
        return "met" if lo >= target or hi == value else "met (within noise)"
    return "within noise" if hi >= target else "missed"


def verdict_at_most(v: Any, target: float) -> str:
    """'met' / 'within noise' / 'missed' for a goal of at most ``target``."""
    value, (lo, hi) = claims.median(v), claims.span_of(v)
    if value <= target:
        return "met" if hi <= target or lo == value else "met (within noise)"
    return "within noise" if lo <= target else "missed"


def worst(verdicts: list[str]) -> str:
    for v in ("missed", "within noise", "met (within noise)"):
        if v in verdicts:
            return v
    return "met"


def paired(a: dict[str, Any], b: dict[str, Any]) -> dict[str, float]:
    """Median (min, max) of b / a over the rounds of one interleaved loop (a's speed-up
    over b when both are times)."""
    r = [y / x for x, y in zip(a["samples"], b["samples"], strict=True) if x > 0]
    return {"median": median(r), "min": min(r), "max": max(r), "n": len(r), "samples": r}


# --- the traversal benchmark ---------------------------------------------------------


def traversal_scenes() -> list[dict[str, Any]]:
    return claims.load("bench_traversal").data["results"]


def row_of(scene: dict[str, Any], config: str) -> dict[str, Any]:
    for r in scene["rows"]:
        if r["config"] == config:
            return r
    raise Missing(f"bench_traversal has no row {config!r} for {scene['scene']}")


def scene_name(scene: dict[str, Any]) -> str:
    return SCENE_NAMES.get(scene["scene"], scene["scene"])


def profile_mapping() -> dict[str, Any]:
    for r in claims.load("profile_cgt").data["results"]:
        if r["mapping"] == PROFILE_MAPPING:
            return r
    raise Missing(f"profile_cgt has no mapping {PROFILE_MAPPING!r}")


def goal_mitsuba_uniform() -> tuple[str, str, str]:
    scene = next(s for s in traversal_scenes() if s["scene"] == "uniform")
    default = row_of(scene, DEFAULT_ROW)
    best = row_of(scene, scene["best_cgt"])
    mitsuba_ms = claims.median(row_of(scene, scene["best_mitsuba"])["render_ms"])
    prof = profile_mapping()
    ns, ns_uniform = prof["ns_per_lane_iteration"], prof["ns_per_lane_iteration_uniform"]
    no_wait_ms = claims.median(default["render_ms"]) * ns_uniform / ns
    per_ray = prof["per_ray"]
    measured = (f"default {spread(default['vs_mitsuba'])}x; fastest CGT row "
                f"({best['config']}) {spread(best['vs_mitsuba'])}x")  # fmt: skip
    why = (
        f"3x needs a {mitsuba_ms / 3:.1f} ms trace (Mitsuba's best order: "
        f"{mitsuba_ms:.1f} ms); ours takes {claims.median(default['render_ms']):.1f} ms. "
        f"A lane-iteration costs {ns:.2f} ns, {ns_uniform:.2f} ns where every lane of a "
        f"vector runs the same packet (profile_cgt): with no lane waiting in its vector the "
        f"trace would still take about {no_wait_ms:.1f} ms, because the walk itself is the "
        f"work: a ray's share of {per_ray['slices']:.2f} slices, {per_ray['cells']:.2f} cells "
        f"and {per_ray['sphere_visits']:.2f} sphere visits, {per_ray['culled']:.2f} of them "
        f"culled, for {per_ray['ray_sphere_tests']:.2f} ray/sphere tests"
    )
    return verdict_at_least(default["vs_mitsuba"], 3.0), measured, why


def goal_mitsuba_scenes() -> tuple[str, str, str]:
    verdicts, parts, culled = [], [], []
    for scene in traversal_scenes():
        if scene["scene"] == "uniform":
            continue
        default = row_of(scene, DEFAULT_ROW)
        verdicts.append(verdict_at_least(default["vs_mitsuba"], 2.0))
        parts.append(f"{scene_name(scene)} {spread(default['vs_mitsuba'])}x")
        st = default["stats"]
        culled.append(f"{scene_name(scene)} {st['culled'] / max(st['sphere_visits'], 1):.0%}")
    t = claims.load("table10")
    column = t.header[t.col("CGT / Mitsuba traversal")]
    analogs = t.values(column)
    spans = t.ranges(column)
    verdicts += [verdict_at_least({"median": v, "min": spans.get(k, (v, v))[0],
                                   "max": spans.get(k, (v, v))[1]}, 2.0)
                 for k, v in analogs.items()]  # fmt: skip
    measured = ("trace only (bench_traversal): " + ", ".join(parts)
                + "; Table X's six analogs (our frame with shading over Mitsuba's trace): "
                + ", ".join(f"{k} {v:.2f}x" for k, v in analogs.items()))  # fmt: skip
    why = ("most of a packet's sphere visits are to spheres its frustum misses (the culled "
           "share, default mapping: " + ", ".join(culled) + "), and each costs a record "
           "fetch and the frustum test, where Mitsuba's BVH passes over whole subtrees by "
           "their boxes before it reads a sphere")  # fmt: skip
    return worst(verdicts), measured, why


def goal_single_ray() -> tuple[str, str, str]:
    verdicts, parts, work = [], [], []
    for scene in traversal_scenes():
        default = row_of(scene, DEFAULT_ROW)
        single = row_of(scene, scene["best_single"])
        verdicts.append(verdict_at_least(default["vs_single_ray"], 3.0))
        parts.append(f"{scene_name(scene)} {spread(default['vs_single_ray'])}x")
        work.append(f"{scene_name(scene)} {single['ray_sphere_tests_per_ray']:.2f} against "
                    f"{default['ray_sphere_tests_per_ray']:.2f}")  # fmt: skip
    t = claims.load("table10")
    analogs = t.values(t.header[t.col("CGT / best single-ray")])
    simd = t.data.get("machine", {}).get("simd", "SIMD")
    measured = ("trace only (bench_traversal): " + ", ".join(parts) + "; Table X (frames): "
                + ", ".join(f"{k} {v:.2f}x" for k, v in analogs.items()))  # fmt: skip
    why = (f"the single-ray DDA is vectorised too ({simd}, one ray a lane), where the paper's "
           "RTRT was scalar, so CGT gains only the work its packets share: ray/sphere tests "
           "a ray, single ray against CGT: " + "; ".join(work))  # fmt: skip
    verdicts += [verdict_at_least(v, 3.0) for v in analogs.values()]
    return worst(verdicts), measured, why


def goal_packet_size() -> tuple[str, str, str]:
    t = claims.load("table02").data
    fastest = t.get("fastest_unrolled") or {}
    if not fastest:
        raise Missing("table02 has no fastest_unrolled")
    sizes = {k: int(v["packet"]) for k, v in fastest.items()}
    measured = "fastest packet over the unrolled mappings (Table II, one thread): " + ", ".join(
        f"{k} {p}x{p}" for k, p in sizes.items()
    )
    scene = next(s for s in traversal_scenes() if s["scene"] == "uniform")
    steps = []
    for edge in (2, 4, 8):
        config = DEFAULT_ROW if edge == 2 else f"CGT unrolled-2x2 {edge}x{edge}"
        r = row_of(scene, config)
        steps.append(f"{edge}x{edge} {r['sphere_visits_per_ray']:.2f} visits and "
                     f"{r['ray_sphere_tests_per_ray']:.2f} tests a ray, "
                     f"{claims.median(r['render_ms']):.1f} ms")  # fmt: skip
    why = ("each lane walks its packet's frustum on its own and shares a sphere visit only "
           "among the 2x2 rays it holds, so a bigger packet's wider frustum adds cells and "
           "spheres to every lane and saves none of them (1M uniform, all cores: "
           + "; ".join(steps) + ")")  # fmt: skip
    verdict = "met" if all(p >= 4 for p in sizes.values()) else "missed"
    return verdict, measured, why


def goal_shadows() -> tuple[str, str, str]:
    f = claims.load("bench_features").data
    rows = {(r["shadows"], r["lane_rays"]): r for r in f["shadows"]}
    if (4, 8) not in rows:
        raise Missing("bench_features has no 4x4 shadow row")
    cost = rows[(4, 8)]["cost_vs_unshadowed"]
    measured = f"JP8 4x4, 8 rays a lane (the default) {spread(cost)}x"
    if (4, 4) in rows:
        measured += f"; 4 rays a lane {spread(rows[(4, 4)]['cost_vs_unshadowed'])}x"
    none = rows[(0, 0)]["frame_ms"] if (0, 0) in rows else None
    why = ("16 any-hit rays a hit, each lane's 8 rays one frustum from the hit point towards "
           "half of the light: in JP8's dense neighbourhoods that frustum takes in many "
           "spheres near its apex, and lanes whose rays split between occluded and open "
           "walk on for the open ones")  # fmt: skip
    if none is not None:
        why += f" (the unshadowed frame: {spread(none)} ms)"
    return verdict_at_most(cost, 6.0), measured, why


def goal_series() -> tuple[str, str, str]:
    t = claims.load("bench_timeseries").data
    big = max(t["results"], key=lambda r: r["size"])
    rate, wall = series_rate(big["per_step"]), float(big["wall_frames_per_s_mean"])
    budget = 1000.0 / 15.0
    build = claims.median(big["build_ms"])
    timed = big["per_step"][2:]  # the first two compile
    over = [s["step"] for s in timed if s["render_ms"] + s["build_ms"] > budget]
    measured = (f"{big['size']}^2, across the series: {rate:.2f} frames/s (build + render), "
                f"wall {wall:.2f} frames/s; the median step {spread(big['frames_per_s'])} "
                "frames/s (the range is the data's growth over the steps)")  # fmt: skip
    work = "; ".join(
        f"step {p['step']}: {p['per_packet']['slices']:.1f} slices, "
        f"{p['per_packet']['sphere_visits']:.1f} visits ({p['per_packet']['culled']:.1f} culled) "
        f"a packet, CGT / Mitsuba {spread(p['cgt_over_mitsuba'])}"
        for p in t.get("peers", [])
    )
    why = (f"15 frames/s leaves {budget:.1f} ms a frame; the build takes {build:.1f} ms of it "
           f"(the median step), and {len(over)} of the {len(timed)} timed steps exceed the "
           f"budget (the first at step {min(over) if over else '-'}) as the spreading data "
           f"makes every packet walk farther: {work}")  # fmt: skip
    met = rate >= 15.0 and wall >= 10.0
    return ("met" if met else "missed"), measured, why


def goal_build() -> tuple[str, str, str]:
    t = claims.load("bench_build").data
    first = t["results"][0]
    sc = first["sphere_center"]
    measured = (f"{first['scene']}: {spread(sc['build_ms'])} ms (insert "
                f"{sc['phase_ms']['insert']:.1f}, merge {sc['phase_ms']['merge']:.1f}, "
                f"macrocells {sc['phase_ms']['macrocells']:.1f})")  # fmt: skip
    if "whole_ms" in sc:
        measured += (f"; from the particles (bounds, layout, upload too) "
                     f"{spread(sc['whole_ms'])} ms")  # fmt: skip
    prof = t.get("kernels")
    if prof:
        kernels = prof["kernels"]
        mkperm = sum(k[3] for k in kernels if k[0] == "MkPerm")
        largest = max(kernels, key=lambda k: k[3])
        why = (f"{len(kernels)} kernels, {prof['kernels_ms']:.1f} ms of execution: the radix "
               f"passes' bucket permutations (Dr.Jit's own) {mkperm:.1f} ms, the largest "
               f"kernel {largest[3]:.1f} ms (the records stored at random in cell order; a "
               f"sequential copy of the same {prof['record_bytes'] / 1e6:.0f} MB takes "
               f"{claims.median(prof['copy_records_ms']):.1f} ms); every other kernel is a "
               "pass over the 4-byte cells, ids or cell starts")  # fmt: skip
    else:
        why = "bench_build has no kernel profile yet"
    return verdict_at_most(sc["build_ms"], 20.0), measured, why


def goal_floors() -> tuple[str, str, str]:
    f = claims.load("profile_cgt").data["floors"]
    frame, empty = f["full_frame_ms"], f["empty_frame_ms"]
    floor = f["intersection_floor_ms"]
    measured = (f"frame {spread(frame)} ms; empty scene {spread(empty)} ms; intersection "
                f"floor {floor:.2f} ms ({f['ray_sphere_tests']:,.0f} tests x "
                f"{f['ns_per_ray_sphere_test']:.2f} ns)")  # fmt: skip
    why = (f"the frame is {claims.median(frame) / claims.median(empty):.1f}x the empty scene "
           f"and {claims.median(frame) / floor:.0f}x the intersection floor: the rest is "
           "finding the spheres (slices, cell runs, culled visits) and lanes waiting in their "
           "vector")  # fmt: skip
    return "reported", measured, why


GOALS = [
    Goal("CGT full frame >= 3x Mitsuba's ray_intersect_preliminary on 1M uniform spheres "
         "(trace only, its best ray order, the same rays)", ">= 3x", ("bench_traversal",
         "profile_cgt"), goal_mitsuba_uniform),
    Goal("CGT >= 2x Mitsuba on the analogs and the real LAMMPS scenes", ">= 2x",
         ("bench_traversal", "table10"), goal_mitsuba_scenes),
    Goal("CGT >= 3x the best single-ray DDA on each scene", ">= 3x",
         ("bench_traversal", "table10"), goal_single_ray),
    Goal("The best packet size >= 4x4 (Table II's claim)", ">= 4x4", ("table02",
         "bench_traversal"), goal_packet_size),
    Goal("Soft shadows 4x4 on JP8 <= 6x the unshadowed frame", "<= 6x", ("bench_features",),
         goal_shadows),
    Goal("JP8 series at 1024^2, grid rebuilt every step: >= 15 frames/s, wall >= 10",
         ">= 15 and >= 10 frames/s", ("bench_timeseries",), goal_series),
    Goal("1M uniform sphere-center grid build <= 20 ms", "<= 20 ms", ("bench_build",),
         goal_build),
    Goal("Floors: the empty scene's frame and the intersection work at full SIMD occupancy",
         "reported", ("profile_cgt",), goal_floors),
]  # fmt: skip


def mapping_gains() -> list[dict[str, Any]]:
    """Every CGT row of bench_traversal against the default, paired per round, per scene."""
    out = []
    for scene in traversal_scenes():
        default = row_of(scene, DEFAULT_ROW)
        for r in scene["rows"]:
            if r["method"] != "cgt" or r["config"] == DEFAULT_ROW:
                continue
            out.append({"scene": scene_name(scene), "config": r["config"],
                        "speedup": paired(r["render_ms"], default["render_ms"])})  # fmt: skip
    return out


def judge(goal: Goal) -> tuple[str, str, str]:
    try:
        return goal.judge()
    except Missing as exc:
        return "not measured yet", str(exc), ""


def write() -> None:
    """paper_tables/packet_goals.{md,json} from the benchmarks' JSON."""
    results = []
    for goal in GOALS:
        verdict, measured, why = judge(goal)
        results.append({"goal": goal.text, "target": goal.target, "verdict": verdict,
                        "measured": measured, "profile": why,
                        "sources": list(goal.sources)})  # fmt: skip
    try:
        gains = mapping_gains()
    except Missing:
        gains = []
    lines = [
        "# The packet study's goals", "",
        "Generated by `python -m experiments.run_all --readme-only` (module "
        "`experiments/packet_goals.py`) from the benchmarks' JSON beside this file; do not "
        "edit. Each goal: the target, what the latest runs measured (median and min-max of "
        "paired per-round ratios or of the timed frames), and the profile that says where "
        "the time goes. 'within noise': the measured range spans the target.", "",
        "| goal | target | verdict | measured | profile | from |", "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in results:
        cells = [r["goal"], r["target"], f"**{r['verdict']}**", r["measured"], r["profile"],
                 ", ".join(f"[{s}]({s}.md)" for s in r["sources"])]  # fmt: skip
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    if gains:
        lines += [
            "", "## Every CGT mapping against the default", "",
            f"Speed-up of each CGT row of [bench_traversal](bench_traversal.md) over the "
            f"default ({DEFAULT_ROW}), paired round by round in the scene's one interleaved "
            "loop (trace only, the same rays); above 1 is faster. The rows are the issue's "
            "hypotheses as built: ray-lanes (a packet's rays in consecutive lanes, control "
            "shared by the packet), unrolled packets of 2x2 or 4x4 rays a lane, ordered by "
            "work (hypothesis a, the previous frame's iterations), plain index reads, runs "
            "cut at macrocells, the standard grid, no culling, Python tracing every frame.", "",
            "| scene | configuration | speed-up over the default |", "|---|---|---|",
        ]  # fmt: skip
        lines += [f"| {g['scene']} | {g['config']} | {spread(g['speedup'])} |" for g in gains]
    claims.TABLES.mkdir(parents=True, exist_ok=True)
    (claims.TABLES / "packet_goals.md").write_text("\n".join(lines) + "\n")
    payload = {"goals": results, "mapping_gains": gains}
    (claims.TABLES / "packet_goals.json").write_text(json.dumps(payload, indent=2) + "\n")
    print("wrote paper_tables/packet_goals.md")


if __name__ == "__main__":
    write()
