"""Time-series benchmark: frames/s of the JP8 analog (815K particles a step) with the grid
rebuilt every step, at 512^2 and 1024^2, and the build time beside the paper's 62.1 ms.

Each size plays ``--frames`` steps spread over the 173 (Lambertian headlight, no shadows,
default traversal, all cores); median (min-max) from the third frame on (the first two
compile and warm up; their frame ms are recorded apart). "frame" = build +
render (the cost of showing a new step); "wall" adds waiting for the next step's data,
which is generated on a background thread while the current step renders.
Writes paper_tables/bench_timeseries.{json,md}. Goal: >= 15 frames/s at 1024^2.
"""

from __future__ import annotations

import argparse
import time

from cgt_drjit.camera import Camera
from cgt_drjit.datasets import JP8_STEPS, jp8_series
from cgt_drjit.playback import play
from cgt_drjit.render import Settings

from ..lib.claims import INTERACTIVE_FPS, Claim, Missing, load, median
from ..lib.common import TABLES, Spread, machine_info, machine_markdown, markdown_table, write_json
from ..lib.paper_values import column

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
    results = []
    for size in sizes:
        cam = Camera.auto_frame(*series[JP8_STEPS // 2].bounds, size, size)
        frames, wall = [], []
        for item in play(series, Settings(), cam, steps):
            frames.append(item)
            wall.append(time.perf_counter())
        later = frames[2:]
        build = Spread([f.build_ms for f in later])
        render = Spread([f.render_ms for f in later])
        frame = Spread([f.frame_ms for f in later])
        gaps = [b - a for a, b in zip(wall[2:], wall[3:], strict=False)]
        wall_fps = Spread([1.0 / g for g in gaps]) if gaps else float("nan")
        row = {"size": size, "particles": frames[0].particles, "frames": len(frames),
               "build_ms": build, "render_ms": render, "frame_ms": frame,
               "frames_per_s": frame.map(lambda ms: 1e3 / ms),
               "build_share": float(build) / float(frame),
               "wall_frames_per_s": wall_fps,
               "wall_frames_per_s_mean": (len(wall) - 3) / (wall[-1] - wall[2]),
               "warmup_frame_ms": [f.frame_ms for f in frames[:2]],
               "goal_frames_per_s": GOAL_FPS, "paper_build_ms": PAPER_BUILD_MS}  # fmt: skip
        results.append(row)
        print(f"{size}^2: {row['frames_per_s']:.1f} frames/s (build {build:.1f} ms, "
              f"render {render:.1f} ms), wall {row['wall_frames_per_s']:.1f} frames/s")  # fmt: skip
    info = machine_info()
    payload = {"machine": info, "quick": args.quick, "steps": steps, "results": results}
    write_json(TABLES / "bench_timeseries.json", payload)
    md = ["# Time-series playback (JP8 analog, grid rebuilt every step)", "",
          machine_markdown(info), "",
          f"{results[0]['particles']:,} particles a step, {len(steps)} steps spread over the "
          f"{JP8_STEPS}; median (min-max) from the third frame on; all cores. Paper: sphere-center "
          f"build of a JP8 step {PAPER_BUILD_MS} ms on 8 threads (Table IV).", "",
          markdown_table(["image", "build ms", "render ms", "frame ms", "frames/s",
                          "build share", "wall frames/s", "paper build ms"],
                         [[f"{r['size']}^2", r["build_ms"], r["render_ms"], r["frame_ms"],
                           r["frames_per_s"], f"{100 * r['build_share']:.0f} %",
                           r["wall_frames_per_s"], PAPER_BUILD_MS] for r in results]), "",
          f"Goal: >= {GOAL_FPS:g} frames/s at 1024^2 (frame = build + render). The wall "
          "rate also waits for the next step's data: the JP8 analog is generated "
          "procedurally on the host (numpy), which competes with the renderer for the two "
          "cores."]  # fmt: skip
    (TABLES / "bench_timeseries.md").write_text("\n".join(md) + "\n")


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_timeseries() -> tuple[str, str]:
    t = load("bench_timeseries")
    results = t.data.get("results", [])
    if not results:
        raise Missing("bench_timeseries.json has no results")
    r = max(results, key=lambda r: r["size"])
    frame_fps, wall_fps = median(r["frames_per_s"]), median(r["wall_frames_per_s"])
    goal = float(r.get("goal_frames_per_s", GOAL_FPS))
    verdict = (("holds" if frame_fps >= INTERACTIVE_FPS else "partly holds")
               + f"; {goal:g} fps goal " + ("met" if wall_fps >= goal else "missed")
               + " at the wall rate")  # fmt: skip
    return verdict, (
        f"{r['size']}^2, {r['particles']:,} particles a step: build "
        f"{median(r['build_ms']):.1f} ms + render {median(r['render_ms']):.1f} ms = "
        f"{frame_fps:.1f} fps (build + render); wall rate {wall_fps:.1f} fps (with waiting "
        f"for the next step's data) against the {goal:g} fps goal; interactive threshold "
        f"{INTERACTIVE_FPS:g} fps (paper build: {r['paper_build_ms']} ms)"
    )


CLAIMS = [Claim(f"Grids build on the fly per time step during rendering (JP8, {JP8_STEPS} steps)",
                "Fig. 8", "bench_timeseries", claim_timeseries)]  # fmt: skip


if __name__ == "__main__":
    main()
