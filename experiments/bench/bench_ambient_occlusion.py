"""Ambient-occlusion benchmark on the JP8 analog: frame cost, and cost per AO ray against N and D.

* frames at 1024^2 (default traversal, headlight): no AO against 4 x 4 AO rays per hit at
  the default reach D (4 mean radii), interleaved in one loop;
* the AO pass alone (the AO rays of the frame's hits, traced and summed) for N x N =
  1, 2x2, 4x4, 8x8 at the default D, and for D = 1, 2, 4, 8 mean radii at 4 x 4, against
  the primary traversal alone on the same frame; cost per ray = pass time / rays traced;
* the method and mapping, 4 x 4 at the default D: the two-phase lists (each hit's nearby
  spheres, then its rays against them; the default, four rays a lane) against one ray a
  lane, and CGT (each ray its own packet) one and four rays a lane; the frame with CGT's
  AO rays is timed beside the default's.
Each section's runs are interleaved in one loop, all cores; median (min-max) of
``--repeats`` runs after 2 untimed ones; JIT compile time apart, and a check that a
later run compiled nothing. Writes paper_tables/ambient_occlusion.{md,json}.

Goals (issue "Ambient occlusion through CGT packets"): AO 4x4 <= 8x the unshadowed frame;
an AO ray cheaper than a primary ray.
"""

from __future__ import annotations

from collections.abc import Callable

import drjit as dr

from cgt_drjit.ambient_occlusion import AO_DISTANCE_RADII, ambient_occlusion, mean_radius
from cgt_drjit.render import Settings, render, trace

from ..lib import common
from ..lib.tables import bench_scene, frames_ms

EDGES = (1, 2, 4, 8)
REACHES = (1.0, 2.0, 4.0, 8.0)  # in mean radii


def compiled_after_warmup(run: Callable[[], object]) -> int:
    """Kernels a further run compiled (0 expected: every per-frame value is opaque)."""
    _, history = common.jit_history(lambda: dr.eval(run()))
    return sum(1 for k in history if not k.get("cache_hit") or k.get("cache_disk"))


def main() -> None:
    args, ps, grid, cam = bench_scene(__doc__)
    size = args.size
    r_mean = mean_radius(grid)
    d_default = AO_DISTANCE_RADII * r_mean

    # Frames: no AO against 4 x 4 AO.
    frame_settings = {"no AO": Settings(), "AO 4x4": Settings(ao=4),
                      "AO 4x4, CGT": Settings(ao=4, ao_method="cgt")}  # fmt: skip
    times, last = frames_ms({k: (grid, cam, s) for k, s in frame_settings.items()}, args.repeats)
    frame_recompiles = {k: compiled_after_warmup(lambda s=s: render(grid, cam, s).rgb)
                        for k, s in frame_settings.items()}  # fmt: skip
    hit_pixels = int(last["no AO"].hit.sum())
    ao_values = last["AO 4x4"].ao[last["AO 4x4"].hit]
    frames = {"no_ao_ms": times["no AO"], "ao_4x4_ms": times["AO 4x4"],
              "ao_cost_vs_no_ao": common.ratio(times["AO 4x4"], times["no AO"]),
              "ao_cgt_4x4_ms": times["AO 4x4, CGT"],
              "ao_cgt_cost_vs_no_ao": common.ratio(times["AO 4x4, CGT"], times["no AO"]),
              "lists_over_cgt": common.ratio(times["AO 4x4"], times["AO 4x4, CGT"]),
              "compile_ms": {k: v.compile_ms for k, v in times.items()},
              "kernels_compiled_after_warmup": frame_recompiles,
              "mean_ao_of_hits": float(ao_values.mean())}  # fmt: skip
    print(f"frames: no AO {times['no AO']:.0f} ms, AO 4x4 {times['AO 4x4']:.0f} ms, "
          f"{frames['ao_cost_vs_no_ao']:.2f}x", flush=True)  # fmt: skip

    # The passes alone, on the hits of one frame.
    settings = Settings()
    rays = cam.generate_rays("tile", settings.ray_tile, settings.unroll)
    dr.eval(rays.o, rays.d, rays.valid)
    hits = trace(grid, rays.o, rays.d, rays.valid, settings)
    dr.eval(hits.t, hits.ids, hits.normal, hits.record)

    def primary() -> object:
        h = trace(grid, rays.o, rays.d, rays.valid, settings)
        return h.t, h.ids, h.normal

    def ao_pass(n: int, reach: float, per_lane: int | None = None,
                method: str | None = None) -> Callable[[], object]:  # fmt: skip
        extra = {} if per_lane is None else {"rays_per_lane": per_lane}
        if method is not None:
            extra["method"] = method
        return lambda: ambient_occlusion(grid, hits, rays.o, rays.d, n, reach, **extra)

    def sweep(runs: dict[str, Callable[[], object]]) -> dict:
        spreads = common.interleave({k: common.timed(f) for k, f in runs.items()}, args.repeats)
        recompiles = {k: compiled_after_warmup(f) for k, f in runs.items()}
        return spreads, recompiles

    n_primary = size * size
    by_edge = {f"{n}x{n}": ao_pass(n, d_default) for n in EDGES}
    spreads, recompiles = sweep({"primary": primary, **by_edge})
    primary_ms = spreads["primary"]
    per_primary_ns = primary_ms.map(lambda ms: ms * 1e6 / n_primary)
    per_hit_primary_ns = primary_ms.map(lambda ms: ms * 1e6 / hit_pixels)
    edge_rows = []
    for n in EDGES:
        key, ao_rays_count = f"{n}x{n}", hit_pixels * n * n
        ms = spreads[key]
        edge_rows.append({"n": n, "distance": d_default, "rays": ao_rays_count, "pass_ms": ms,
                          "ns_per_ray": ms.map(lambda v, c=ao_rays_count: v * 1e6 / c),
                          "vs_primary_ray": common.ratio(ms, primary_ms).map(
                              lambda v, c=ao_rays_count: v * n_primary / c),
                          "compile_ms": ms.compile_ms,
                          "kernels_compiled_after_warmup": recompiles[key]})  # fmt: skip
        print(f"{key}: {ms:.0f} ms, {edge_rows[-1]['ns_per_ray']:.0f} ns/ray", flush=True)

    by_reach = {f"D={k:g}": ao_pass(4, k * r_mean) for k in REACHES}
    spreads_d, recompiles_d = sweep(by_reach)
    reach_rows = []
    for k in REACHES:
        key, ao_rays_count = f"D={k:g}", hit_pixels * 16
        ms = spreads_d[key]
        reach_rows.append({"distance_radii": k, "distance": k * r_mean, "rays": ao_rays_count,
                           "pass_ms": ms,
                           "ns_per_ray": ms.map(lambda v, c=ao_rays_count: v * 1e6 / c),
                           "compile_ms": ms.compile_ms,
                           "kernels_compiled_after_warmup": recompiles_d[key]})  # fmt: skip
        print(f"{key}: {ms:.0f} ms", flush=True)

    variants = {(m, k): ao_pass(4, d_default, k, m) for m in ("lists", "cgt") for k in (4, 1)}
    spreads_m, recompiles_m = sweep({f"{m}, {k} a lane": f for (m, k), f in variants.items()})
    base = spreads_m["lists, 4 a lane"]
    mapping = {"rows": [{"method": m, "rays_per_lane": k, "pass_ms": spreads_m[f"{m}, {k} a lane"],
                         "vs_default": common.ratio(spreads_m[f"{m}, {k} a lane"], base),
                         "kernels_compiled_after_warmup": recompiles_m[f"{m}, {k} a lane"]}
                        for m, k in variants],
               "cgt_four_over_one": common.ratio(spreads_m["cgt, 4 a lane"],
                                                 spreads_m["cgt, 1 a lane"])}  # fmt: skip
    for row in mapping["rows"]:
        print(f"{row['method']}, {row['rays_per_lane']} a lane: {row['pass_ms']:.0f} ms, "
              f"{row['vs_default']:.2f}x the default", flush=True)  # fmt: skip

    info = common.machine_info()
    payload = {"machine": info, "particles": ps.n, "size": size,
               "hit_pixels": hit_pixels, "mean_radius": r_mean, "default_distance": d_default,
               "frames": frames, "primary_pass_ms": primary_ms,
               "primary_ns_per_ray": per_primary_ns, "primary_ns_per_hit_ray": per_hit_primary_ns,
               "by_samples": edge_rows, "by_distance": reach_rows, "mapping": mapping,
               "repeats": args.repeats}  # fmt: skip
    common.write_json(common.TABLES / "ambient_occlusion.json", payload)
    write_markdown(payload, args.repeats, args.quick)


def write_markdown(p: dict, repeats: int, quick: bool) -> None:
    """paper_tables/ambient_occlusion.md from the measured payload."""
    f = p["frames"]
    cost = f["ao_cost_vs_no_ao"]
    four = next(r for r in p["by_samples"] if r["n"] == 4)
    cheaper = four["vs_primary_ray"] < 1
    md = ["# Ambient occlusion (JP8 analog)", "",
          ("**Quick mode** (small scene and image; a smoke test). " if quick else "")
          + common.machine_markdown(p["machine"]),
          "",
          f"{p['particles']:,} particles, {p['size']}x{p['size']} pixels, "
          f"{p['hit_pixels']:,} of them hit; default traversal (2x2 packets, unrolled), "
          f"headlight. D defaults to {AO_DISTANCE_RADII:g} mean radii = "
          f"{p['default_distance']:.3f} (mean radius {p['mean_radius']:.3f}). AO rays: N x N "
          "stratified cosine-weighted per hit, any hit within D, traced in two phases (each "
          "hit's spheres within D + r in its hemisphere listed once, then its rays tested "
          "against the list, four a Dr.Jit lane) unless a row says CGT.", "",
          common.timing_note(repeats), "",
          "## Frame cost", "",
          common.markdown_table(["frame", "ms", "x no AO"],
                         [["no AO", f["no_ao_ms"], 1.0],
                          ["AO 4x4", f["ao_4x4_ms"], cost],
                          ["AO 4x4, CGT AO rays (one a lane)", f["ao_cgt_4x4_ms"],
                           f["ao_cgt_cost_vs_no_ao"]]]), "",
          f"The AO frame with lists takes {f['lists_over_cgt']:.2f}x the time of the one "
          "with CGT's AO rays (paired per round; the same AO: the lists' answers are CGT's, "
          "ray for ray).", "",
          f"Goal: AO 4x4 <= 8x the unshadowed frame: {cost:.2f}x "
          f"({'met' if cost <= 8 else 'not met'}). Mean AO of the hit pixels: "
          f"{f['mean_ao_of_hits']:.3f}. JIT compile of the first frames (apart): "
          + ", ".join(f"{k} {v:.0f} ms" for k, v in f["compile_ms"].items())
          + "; kernels compiled by a later frame: "
          + ", ".join(f"{k} {v}" for k, v in f["kernels_compiled_after_warmup"].items()) + ".",
          "",
          "## Cost per AO ray against N (D = default)", "",
          f"The primary traversal alone: {p['primary_pass_ms']:.1f} ms for "
          f"{p['size'] ** 2:,} rays = {p['primary_ns_per_ray']:.1f} ns per primary ray "
          f"({p['primary_ns_per_hit_ray']:.1f} ns per hit pixel).", "",
          common.markdown_table(["N x N", "AO rays", "AO pass ms", "ns per AO ray",
                          "AO ray / primary ray", "compiled later"],
                         [[f"{r['n']}x{r['n']}", r["rays"], r["pass_ms"], r["ns_per_ray"],
                           r["vs_primary_ray"], r["kernels_compiled_after_warmup"]]
                          for r in p["by_samples"]]), "",
          f"At 4x4 an AO ray costs {four['vs_primary_ray']:.2f}x a primary ray: "
          + ("cheaper, as expected of short rays." if cheaper else
             "not cheaper: the rays are short, but they leave every hit in all directions "
             "(one frustum a ray), while primary rays are coherent and "
             f"{100 * (1 - p['hit_pixels'] / p['size'] ** 2):.0f} % of them miss the data.")
          + f" Counted per hit pixel instead (the primary traversal's time over the pixels "
          f"that hit, which charges the misses to the hits), an AO ray costs "
          f"{four['ns_per_ray'] / p['primary_ns_per_hit_ray']:.2f}x a primary ray." , "",
          "## Cost per AO ray against D (4x4)", "",
          common.markdown_table(["D (mean radii)", "D", "AO pass ms", "ns per AO ray",
                          "compiled later"],
                         [[r["distance_radii"], r["distance"], r["pass_ms"], r["ns_per_ray"],
                           r["kernels_compiled_after_warmup"]] for r in p["by_distance"]]), "",
          "## Method and mapping (4x4, default D)", "",
          common.markdown_table(["method", "AO rays a lane", "AO pass ms", "x default",
                                 "compiled later"],
                         [[r["method"], r["rays_per_lane"], r["pass_ms"], r["vs_default"],
                           r["kernels_compiled_after_warmup"]]
                          for r in p["mapping"]["rows"]]), "",
          "CGT with four rays a lane: "
          f"{p['mapping']['cgt_four_over_one']:.2f}x its time with one (a lane's frustum "
          "spans the hemisphere). The lists fetch each candidate once for the lane's rays "
          "and have no frustum to widen."]  # fmt: skip
    (common.TABLES / "ambient_occlusion.md").write_text("\n".join(md) + "\n")
    print("wrote paper_tables/ambient_occlusion.md")


if __name__ == "__main__":
    main()
