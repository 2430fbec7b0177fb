"""Time-series benchmark: frames/s of the JP8 analog (815K particles a step) with the grid
rebuilt every step, at 512^2 and 1024^2, and the build time beside the paper's 62.1 ms.

Each size plays ``--frames`` steps spread over the 173 (Lambertian headlight, no shadows,
default traversal, all cores); median (min-max) from the third frame on (the first two
compile and warm up; their frame ms are recorded apart). "frame" = build +
render (the cost of showing a new step), timed on the steps generated beforehand and kept
in memory, so nothing else runs beside the renderer; "wall" is a second pass as a viewer
plays it, the next step's data generated on a background thread while the current one
renders.
Why frames differ: at the largest size every step's build, render and share of hit pixels
is recorded, and at the first, middle and last step the traversal's work per packet and the
trace time (trace only, same rays, 7 interleaved frames) of CGT, Mitsuba 3
(``ray_intersect_preliminary``, its best order and coherent flag) and the best single-ray
traversal (either grid, tile or scanline order).
Writes paper_tables/bench_timeseries.{json,md}. Goal: >= 15 frames/s at 1024^2.
"""

from __future__ import annotations

import argparse
import time

from cgt_drjit.camera import Camera
from cgt_drjit.datasets import JP8_STEPS, jp8_series
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.particles import TimeSeries
from cgt_drjit.playback import play
from cgt_drjit.render import Settings, render

from ..lib import common
from ..lib.claims import INTERACTIVE_FPS, Claim, Missing, load, median
from ..lib.common import TABLES, Spread, machine_info, machine_markdown, markdown_table, write_json
from ..lib.paper_values import column
from .bench_traversal import bench_config, bench_mitsuba

PAPER_BUILD_MS = column("IV", "sc total")["JP8"]  # sphere-center grid of a JP8 step, 8 threads
GOAL_FPS = 15.0  # the project's goal at 1024^2 (frame = build + render)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--quick", action="store_true", help="small scale and images")
    args = parser.parse_args()
    scale, sizes = (0.05, (128, 256)) if args.quick else (1.0, (512, 1024))
    series = jp8_series(scale=scale)
    steps = [round(i * (JP8_STEPS - 1) / (args.frames - 1)) for i in range(args.frames)]
    in_memory = preloaded(series, steps)
    results = []
    for size in sizes:
        cam = Camera.auto_frame(*series[JP8_STEPS // 2].bounds, size, size)
        # Only each frame's numbers are kept, as a player lets a shown frame go: holding every
        # frame's buffers made each new one allocate fresh memory (JP8 at 1024^2: the early
        # steps' render 70-80 ms instead of 34-37).
        per_step = [{"step": f.step, "time": f.time, "particles": f.particles,
                     "hit_share": float(f.frame.hit.mean()), "build_ms": f.build_ms,
                     "render_ms": f.render_ms}
                    for f in play(in_memory, Settings(), cam, steps, prefetch=False)]  # fmt: skip
        wall = [time.perf_counter() for _ in play(series, Settings(), cam, steps)]
        later = per_step[2:]
        build = Spread([f["build_ms"] for f in later])
        render = Spread([f["render_ms"] for f in later])
        frame = Spread([f["build_ms"] + f["render_ms"] for f in later])
        gaps = [b - a for a, b in zip(wall[2:], wall[3:], strict=False)]
        wall_fps = Spread([1.0 / g for g in gaps]) if gaps else float("nan")
        row = {"size": size, "particles": per_step[0]["particles"], "frames": len(per_step),
               "build_ms": build, "render_ms": render, "frame_ms": frame,
               "frames_per_s": frame.map(lambda ms: 1e3 / ms),
               "build_share": float(build) / float(frame),
               "wall_frames_per_s": wall_fps,
               "wall_frames_per_s_mean": (len(wall) - 3) / (wall[-1] - wall[2]),
               "series_frames_per_s": series_rate(per_step),
               "warmup_frame_ms": [f["build_ms"] + f["render_ms"] for f in per_step[:2]],
               "per_step": per_step,
               "goal_frames_per_s": GOAL_FPS, "paper_build_ms": PAPER_BUILD_MS}  # fmt: skip
        results.append(row)
        print(f"{size}^2: {row['frames_per_s']:.1f} frames/s (build {build:.1f} ms, "
              f"render {render:.1f} ms), wall {row['wall_frames_per_s']:.1f} frames/s")  # fmt: skip
    peers = step_peers(series, cam, [steps[0], steps[len(steps) // 2], steps[-1]])
    info = machine_info()
    payload = {"machine": info, "quick": args.quick, "steps": steps, "results": results,
               "peers": peers}  # fmt: skip
    write_json(TABLES / "bench_timeseries.json", payload)
    md = ["# Time-series playback (JP8 analog, grid rebuilt every step)", "",
          machine_markdown(info), "",
          f"{results[0]['particles']:,} particles a step, {len(steps)} steps spread over the "
          f"{JP8_STEPS}; median (min-max) from the third frame on; all cores. Paper: sphere-center "
          f"build of a JP8 step {PAPER_BUILD_MS} ms on 8 threads (Table IV).", "",
          markdown_table(["image", "build ms", "render ms", "frame ms", "frames/s",
                          "build share", "wall frames/s", "series frames/s",
                          "series wall frames/s", "paper build ms"],
                         [[f"{r['size']}^2", r["build_ms"], r["render_ms"], r["frame_ms"],
                           r["frames_per_s"], f"{100 * r['build_share']:.0f} %",
                           r["wall_frames_per_s"], r["series_frames_per_s"],
                           r["wall_frames_per_s_mean"], PAPER_BUILD_MS] for r in results]), "",
          f"Goal: >= {GOAL_FPS:g} frames/s at 1024^2 across the series (frame = build + "
          "render, timed on the steps generated beforehand, in memory). The per-frame "
          "columns are medians (min-max) over the steps, whose spread is the data's growth, "
          "not noise; 'series frames/s' is the frames from the third on over their summed "
          "time, 'series wall frames/s' the same for the wall clock. The wall rate is a "
          "second pass that also waits for the next step's data: the JP8 analog is generated "
          "procedurally on the host (numpy) while the current step renders, competing with "
          "the renderer for the two cores.", "", *step_markdown(results[-1], peers)]  # fmt: skip
    (TABLES / "bench_timeseries.md").write_text("\n".join(md) + "\n")


def preloaded(series: TimeSeries, steps: list[int]) -> TimeSeries:
    """``series`` with ``steps`` generated now and kept in memory (the others still lazy)."""
    kept = {k: series[k] for k in steps}
    loaders = [lambda k=k: kept[k] if k in kept else series[k] for k in range(len(series))]
    return TimeSeries(loaders, series.times, series.source)


def step_peers(series: TimeSeries, camera: Camera, steps: list[int]) -> list[dict]:
    """At each of ``steps``: the traversal's work per packet (a statistics render) and the
    trace time of CGT, Mitsuba and the best single ray, interleaved on the same rays."""
    out = []
    for k in steps:
        ps = series[k]
        grids = {"sc": SphereCenterGrid.build(ps), "standard": StandardGrid.build(ps)}
        stats = render(grids["sc"], camera, Settings(stats=True)).stats
        packets = max(stats.get("packets", 1), 1)
        mitsuba = bench_mitsuba(ps, camera)
        runs = {"cgt": bench_config(grids, camera, "cgt", "cgt", 2, 2, True)["run"],
                **{name: m["run"] for name, m in mitsuba.items()}}  # fmt: skip
        singles = (("single-standard", "standard grid"), ("single", "sphere-center grid"))
        for method, grid_name in singles:
            for order in ("tile", "scanline"):  # the single-ray DDA takes either ray order
                runs[f"single, {grid_name}, {order}"] = bench_config(
                    grids, camera, "single", method, 1, 1, False, order=order)["run"]  # fmt: skip
        timed = common.interleave(runs)
        best_mitsuba = min((n for n in timed if n.startswith("mitsuba")), key=lambda n: timed[n])
        best_single = min((n for n in timed if n.startswith("single")), key=lambda n: timed[n])
        out.append({"step": k, "particles": ps.n,
                    "per_packet": {n: v / packets for n, v in stats.items() if n != "packets"},
                    "cgt_ms": timed["cgt"], "mitsuba_ms": timed[best_mitsuba],
                    "mitsuba_config": best_mitsuba, "single_ms": timed[best_single],
                    "single_config": best_single,
                    # speed ratios paired round by round (the loop interleaves them)
                    "cgt_over_mitsuba": common.ratio(timed[best_mitsuba], timed["cgt"]),
                    "cgt_over_single": common.ratio(timed[best_single], timed["cgt"])})  # fmt: skip
        del grids
    return out


def step_markdown(largest: dict, peers: list[dict]) -> list[str]:
    """Per-step rows at the largest size and the three steps' work and peers, with a reading."""
    steps = largest.get("per_step", [])
    rows = [[r["step"], f"{100 * r['hit_share']:.0f} %", f"{r['build_ms']:.1f}",
             f"{r['render_ms']:.1f}"] for r in steps]  # fmt: skip
    lines = [f"## Step by step at {largest['size']}^2", "",
             "Each step's frame (the first two compile and warm up):", "",
             markdown_table(["step", "hit pixels", "build ms", "render ms"], rows)]  # fmt: skip
    if not peers:
        return lines
    work = ("slices", "cells", "sphere_visits", "culled", "ray_sphere_tests")
    peer_rows = []
    for p in peers:
        peer_rows.append([p["step"], *(f"{p['per_packet'].get(k, 0.0):.1f}" for k in work),
                          p["cgt_ms"], p["mitsuba_ms"], p["cgt_over_mitsuba"], p["single_ms"],
                          p["cgt_over_single"]])  # fmt: skip
    fastest = "; ".join(f"step {p['step']}: {p['mitsuba_config']}, {p['single_config']}"
                        for p in peers)  # fmt: skip
    lines += ["", "Traversal at three steps: work per 2x2 packet (a statistics render) and "
              "trace-only times, median (min-max) of 7 interleaved frames on the same rays:", "",
              markdown_table(["step", "slices", "cells", "sphere visits", "culled",
                              "ray-sphere tests", "CGT ms", "Mitsuba ms", "CGT / Mitsuba",
                              "single-ray ms", "CGT / single"], peer_rows), "",
              "CGT / peer: the peer's time over CGT's, paired round by round. Fastest peer "
              "configurations: " + fastest + "."]  # fmt: skip
    first, last = peers[0], peers[-1]
    share = {r["step"]: r["hit_share"] for r in steps}

    def growth(key: str) -> float:
        return float(last[key]) / float(first[key])

    slices = last["per_packet"].get("slices", 0.0) / max(first["per_packet"].get("slices", 0.0),
                                                         1e-9)  # fmt: skip
    lines += ["", f"Reading: the render time follows the data. From step {first['step']} to "
              f"step {last['step']} the hit pixels go from "
              f"{100 * share.get(first['step'], float('nan')):.0f} % to "
              f"{100 * share.get(last['step'], float('nan')):.0f} % of the image and a packet "
              f"steps through {slices:.0f}x as many slices, as the fragments and the fuel spread; "
              f"CGT's trace grows {growth('cgt_ms'):.1f}x, Mitsuba's {growth('mitsuba_ms'):.1f}x "
              f"and the single-ray traversal's {growth('single_ms'):.1f}x. The spread of the "
              "render column is this growth, not noise."]  # fmt: skip
    return lines


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def series_rate(per_step: list[dict[str, float]]) -> float:
    """Frames a second across the series: the frames from the third on over their summed
    build + render time (the median step's rate overstates it, as later steps are slower)."""
    later = per_step[2:]
    total_ms = sum(f["build_ms"] + f["render_ms"] for f in later)
    return 1e3 * len(later) / total_ms if total_ms > 0 else float("nan")


def claim_timeseries() -> tuple[str, str]:
    t = load("bench_timeseries")
    results = t.data.get("results", [])
    if not results:
        raise Missing("bench_timeseries.json has no results")
    r = max(results, key=lambda r: r["size"])
    frame_fps, wall_fps = median(r["frames_per_s"]), median(r["wall_frames_per_s"])
    series_fps, series_wall = series_rate(r["per_step"]), float(r["wall_frames_per_s_mean"])
    goal = float(r.get("goal_frames_per_s", GOAL_FPS))
    verdict = (("holds" if series_fps >= INTERACTIVE_FPS else "partly holds")
               + f"; {goal:g} fps goal " + ("met" if series_wall >= goal else "missed")
               + " at the wall rate")  # fmt: skip
    return verdict, (
        f"{r['size']}^2, {r['particles']:,} particles a step: across the series "
        f"{series_fps:.1f} fps (build + render), wall {series_wall:.1f} fps (with waiting for "
        f"the next step's data), against the {goal:g} fps goal and the interactive threshold "
        f"{INTERACTIVE_FPS:g} fps; the median step: build {median(r['build_ms']):.1f} ms + "
        f"render {median(r['render_ms']):.1f} ms = {frame_fps:.1f} fps, wall {wall_fps:.1f} "
        f"fps (paper build: {r['paper_build_ms']} ms)"
    )


CLAIMS = [Claim(f"Grids build on the fly per time step during rendering (JP8, {JP8_STEPS} steps)",
                "Fig. 8", "bench_timeseries", claim_timeseries)]  # fmt: skip


if __name__ == "__main__":
    main()
