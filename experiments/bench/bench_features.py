"""Feature benchmark: soft-shadow cost and run-time parameter range culling on the JP8 analog.

* frame time at 1024^2 with no shadows and 2x2 / 4x4 / 8x8 shadow rays per pixel, and 4x4
  with at most 4 shadow rays a lane (the other mapping; 8 a lane is the default)
  (area light at 5 % of the data's solid angle, ``--light auto``);
* range culling keeping ~40 % of the particles (a temperature range), during
  traversal, against rendering a grid built from only the kept particles; the traversal
  both in its default form (whole rows of cells, macrocells passed over slab by slab) and
  with each row cut at macrocell bounds (``run_macrocells``, the paper's form).
Median (min-max) of ``--repeats`` frames after a warm-up, each section's frames timed
round-robin in one loop, all cores. Writes
paper_tables/bench_features.{json,md}.

Goals (issue "Visualization features"): 4x4 shadows <= 6x the unshadowed frame (the paper:
3.8-9.6x); range culling within 1.4x of the preprocessed set (the paper: 1.38-2.28x).
"""

from __future__ import annotations

import numpy as np

from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.hit_rays import lane_rays_for
from cgt_drjit.render import Settings
from cgt_drjit.shading import auto_rectangle_light

from ..lib import common
from ..lib.tables import bench_scene, frames_ms

SHADOW_GOAL = 6.0  # 4x4 shadowed frame over the unshadowed one
RANGE_GOAL = 1.4  # range-culled frame over the preprocessed set's


def main() -> None:
    args, ps, grid, cam = bench_scene(__doc__)
    size = args.size
    light = auto_rectangle_light(*ps.bounds, cam.origin, cam.up)

    # (n, the shadow rays a lane at most): the default 8, and 4 a lane as the other mapping.
    shadow_configs = [(0, 8), (2, 8), (4, 8), (8, 8), (4, 4)]
    times, _ = frames_ms({key: (grid, cam, Settings(light=light, shadows=key[0],
                                                    shadow_lane_rays=key[1]))
                          for key in shadow_configs}, args.repeats)  # fmt: skip
    shadows = [{"shadows": n, "lane_rays": lane_rays_for(n * n, most) if n else 0,
                "rays_per_hit": n * n, "frame_ms": ms,
                "cost_vs_unshadowed": common.ratio(ms, times[(0, 8)])}
               for (n, most), ms in times.items()]  # fmt: skip
    lanes_of_4 = common.ratio(times[(4, 4)], times[(4, 8)])  # 4x4: 4 a lane over 8 a lane
    default_4x4 = common.ratio(times[(4, 8)], times[(0, 8)])  # the goal's frame, default lanes

    temperature = ps.attribute("temperature")
    lo, hi = (float(v) for v in np.quantile(temperature, [0.0, 0.40]))
    keep = (temperature >= np.float32(lo)) & (temperature <= np.float32(hi))
    subset_grid = SphereCenterGrid.build(ps.subset(keep))
    cull = (("temperature", lo, hi),)
    times, _ = frames_ms({"culled": (grid, cam, Settings(cull=cull)),
                          "culled, rows cut": (grid, cam, Settings(cull=cull, run_macrocells=True)),
                          "pre": (subset_grid, cam, Settings()),
                          "full": (grid, cam, Settings())}, args.repeats)  # fmt: skip
    culled_ms, cut_ms, pre_ms = times["culled"], times["culled, rows cut"], times["pre"]
    culling = {"attribute": "temperature", "range": [lo, hi], "kept_fraction": float(keep.mean()),
               "culled_frame_ms": culled_ms, "preprocessed_frame_ms": pre_ms,
               "full_frame_ms": times["full"],
               "culled_vs_preprocessed": common.ratio(culled_ms, pre_ms),
               "culled_rows_cut_frame_ms": cut_ms,
               "culled_rows_cut_vs_preprocessed": common.ratio(cut_ms, pre_ms)}  # fmt: skip

    info = common.machine_info()
    payload = {"machine": info, "particles": ps.n, "size": size, "shadows": shadows,
               "shadows_4x4_four_a_lane_vs_eight": lanes_of_4,
               "range_culling": culling}  # fmt: skip
    common.write_json(common.TABLES / "bench_features.json", payload)
    md = ["# Feature benchmark (JP8 analog)", "", common.machine_markdown(info), "",
          f"{ps.n:,} particles, {size}x{size}, default traversal; each section's frames "
          "interleaved in one loop.", "", common.timing_note(args.repeats), "",
          "## Soft shadows (area light, 5 % solid angle)", "",
          common.markdown_table(["shadow rays per hit", "rays a lane", "frame ms",
                                 "x unshadowed"],
                         [[f"{r['shadows']}x{r['shadows']}" if r["shadows"] else "none",
                           r["lane_rays"] or "-", r["frame_ms"], r["cost_vs_unshadowed"]]
                          for r in shadows]),
          "", f"Goal: 4x4 <= {SHADOW_GOAL:g}x the unshadowed frame (paper: 3.8-9.6x): "
          f"{_verdict(default_4x4, SHADOW_GOAL)}. Rays a lane: the "
          "shadow rays of one hit a Dr.Jit lane traces (``Settings.shadow_lane_rays``, "
          "8 at most by default: 8 where the rays a hit are a multiple of 8, else 4); "
          f"4x4 with 4 a lane takes {float(lanes_of_4):.2f}x the time of 8 a lane "
          f"({lanes_of_4.lo:.2f}-{lanes_of_4.hi:.2f}).", "",
          "## Run-time parameter range culling", "",
          common.markdown_table(["traversal", "kept", "culled during traversal ms",
                                 "preprocessed ms", "culled / preprocessed",
                                 "all particles ms"],
                         [["whole rows (default)", f"{100 * culling['kept_fraction']:.1f} %",
                           culled_ms, pre_ms, culling["culled_vs_preprocessed"], times["full"]],
                          ["rows cut at macrocells", f"{100 * culling['kept_fraction']:.1f} %",
                           cut_ms, pre_ms, culling["culled_rows_cut_vs_preprocessed"],
                           times["full"]]]),
          "", f"Range: temperature in [{lo:.1f}, {hi:.1f}]. Goal: within {RANGE_GOAL:g}x of the "
          f"preprocessed set (paper: 1.38-2.28x): "
          f"{_verdict(culling['culled_vs_preprocessed'], RANGE_GOAL)}. "
          "Whole rows: a row of a slice's cells is one run, macrocells whose attributes "
          "miss the range are passed over a slab (M slices) at a time, and a sphere's "
          "attributes are read only where the frustum keeps it; rows cut at macrocells: "
          "every macrocell a row crosses is tested (``Settings.run_macrocells``)."]  # fmt: skip
    (common.TABLES / "bench_features.md").write_text("\n".join(md) + "\n")
    print("\n".join(md[-12:]))


def _verdict(ratio: float, goal: float) -> str:
    """Whether the (median) ratio meets its goal (at most ``goal``)."""
    return f"{'met' if float(ratio) <= goal else 'not met'} ({float(ratio):.2f}x)"


if __name__ == "__main__":
    main()
