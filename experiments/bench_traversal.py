"""Traversal benchmark: CGT mappings and packet sizes, standard grid, single ray, Mitsuba 3.

Scenes (1024^2 unless ``--quick``): (a) 1M uniform random spheres r = 0.5 in a
cube of side L = 100 * 5^(1/3), seen from (2.5L, 2.5L, 2.5L) towards the
centre, up +z, 40 degree fov; (b) the Cylinder and JP8 analogs, auto-framed.
Every configuration traces the same rays; render ms is the median of
``--repeats`` frames after a warm-up frame (whose JIT compile time is
reported apart), each evaluated and synced; a second frame must compile
nothing. Mitsuba 3's ``ray_intersect_preliminary`` over an ``ellipsoids``
shape (extent 1.0) on the same rays is the peer. Writes
paper_tables/bench_traversal.{json,md}.
"""

from __future__ import annotations

import argparse

import drjit as dr
import numpy as np
from common import (
    TABLES,
    compile_ms,
    machine_info,
    machine_markdown,
    markdown_table,
    time_ms,
    write_json,
)

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.mitsuba_scene import build_scene, ensure_variant
from cgt_drjit.render import Settings, trace

# (label, method, packet P, unroll U, culling)
CONFIGS = [
    ("CGT ray-lanes 1x1", "cgt", 1, 1, True),
    ("CGT ray-lanes 2x2", "cgt", 2, 1, True),
    ("CGT ray-lanes 4x4", "cgt", 4, 1, True),
    ("CGT ray-lanes 4x4 no cull", "cgt", 4, 1, False),
    ("CGT ray-lanes 8x8", "cgt", 8, 1, True),
    ("CGT ray-lanes 16x16", "cgt", 16, 1, True),
    ("CGT unrolled-2x2 2x2 (a lane is a packet)", "cgt", 2, 2, True),
    ("CGT unrolled-2x2 4x4", "cgt", 4, 2, True),
    ("CGT unrolled-2x2 8x8", "cgt", 8, 2, True),
    ("CGT unrolled-2x2 8x8 no cull", "cgt", 8, 2, False),
    ("CGT unrolled-2x2 16x16", "cgt", 16, 2, True),
    ("CGT standard grid 4x4", "standard", 4, 1, True),
    ("CGT standard grid unrolled-2x2 8x8", "standard", 8, 2, True),
    ("single ray, sphere-center grid", "single", 4, 1, True),
    ("single ray, standard grid", "single-standard", 4, 1, True),
]


def uniform_scene() -> tuple[ParticleSet, Camera]:
    side = 100 * 5 ** (1 / 3)
    rng = np.random.default_rng(0)
    ps = ParticleSet((rng.random((1_000_000, 3)) * side).astype(np.float32), 0.5)
    cam = Camera(origin=(2.5 * side,) * 3, target=(side / 2,) * 3, up=(0, 0, 1), fov=40,
                 width=1024, height=1024)  # fmt: skip
    return ps, cam


def analog_scene(name: str, scale: float, size: int) -> tuple[ParticleSet, Camera]:
    ps = make_dataset(name, scale=scale)
    return ps, Camera.auto_frame(*ps.bounds, size, size)


def bench_config(grids, camera, label, method, packet, unroll, culling, repeats) -> dict:
    grid = grids["standard" if method in ("standard", "single-standard") else "sc"]
    settings = Settings(method="single" if method.startswith("single") else method,
                        packet=packet, unroll=unroll, culling=culling)  # fmt: skip
    rays = camera.generate_rays("tile", settings.ray_tile, unroll)
    dr.eval(rays.o, rays.d, rays.valid)

    def frame():
        h = trace(grid, rays.o, rays.d, rays.valid, settings)
        return h.t, h.ids, h.normal

    first_compile_ms, _ = compile_ms(frame)
    timing = time_ms(frame, repeats=repeats, warmup=1)
    second_compile_ms, kernels = compile_ms(frame)
    stats_settings = Settings(**{**vars(settings), "stats": True})
    stats = trace(grid, rays.o, rays.d, rays.valid, stats_settings).stats
    n = camera.width * camera.height
    hits = trace(grid, rays.o, rays.d, rays.valid, settings)
    return {
        "config": label,
        "method": method,
        "packet": packet,
        "unroll": unroll,
        "culling": culling,
        "render_ms": timing["median_ms"],
        "render_ms_min": timing["min_ms"],
        "render_ms_max": timing["max_ms"],
        "compile_ms": first_compile_ms,
        "second_frame_compile_ms": second_compile_ms,
        "mrays_per_s": n / timing["median_ms"] / 1e3,
        "ray_sphere_tests_per_ray": stats.get("ray_sphere_tests", 0) / n,
        "sphere_visits_per_ray": stats.get("sphere_visits", 0) / n,
        "stats": stats,
        "hit_pixels": int(dr.count(hits.ids != 0xFFFFFFFF)[0]),
    }


def bench_mitsuba(ps: ParticleSet, camera: Camera, repeats: int) -> dict:
    mi = ensure_variant()
    scene = build_scene(ps, "ellipsoids")
    rays = camera.generate_rays("scanline")
    o = [rays.o[i].numpy() for i in range(3)]
    d = [rays.d[i].numpy() for i in range(3)]
    ray = mi.Ray3f(mi.Point3f(*(mi.Float(v) for v in o)), mi.Vector3f(*(mi.Float(v) for v in d)))
    dr.eval(ray)

    def frame():
        pi = scene.ray_intersect_preliminary(ray)
        return pi.t, pi.prim_index

    first_compile_ms, _ = compile_ms(frame)
    timing = time_ms(frame, repeats=repeats, warmup=1)
    pi = scene.ray_intersect_preliminary(ray)
    n = camera.width * camera.height
    return {
        "config": "Mitsuba 3 ray_intersect_preliminary (ellipsoids, Embree)",
        "method": "mitsuba",
        "render_ms": timing["median_ms"],
        "render_ms_min": timing["min_ms"],
        "render_ms_max": timing["max_ms"],
        "compile_ms": first_compile_ms,
        "mrays_per_s": n / timing["median_ms"] / 1e3,
        "hit_pixels": int(dr.count(dr.isfinite(pi.t))[0]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="small scenes and images")
    parser.add_argument("--scenes", nargs="*", default=["uniform", "cylinder", "jp8"])
    args = parser.parse_args()
    size, scale = (256, 0.05) if args.quick else (1024, 1.0)
    results = []
    for name in args.scenes:
        if name == "uniform" and not args.quick:
            ps, camera = uniform_scene()
        else:
            ps, camera = analog_scene("cylinder" if name == "uniform" else name, scale, size)
        grids = {"sc": SphereCenterGrid.build(ps), "standard": StandardGrid.build(ps)}
        rows = [bench_config(grids, camera, *c, args.repeats) for c in CONFIGS]
        rows.append(bench_mitsuba(ps, camera, args.repeats))
        peer = rows[-1]["render_ms"]
        # The fairer single-ray peer: the faster of its two grids.
        single = min(r["render_ms"] for r in rows if r["method"].startswith("single"))
        for r in rows:
            r["vs_mitsuba"] = peer / r["render_ms"]
            r["vs_single_ray"] = single / r["render_ms"]
        best = min((r for r in rows if r["method"] == "cgt"), key=lambda r: r["render_ms"])
        results.append({"scene": name, "particles": ps.n, "width": camera.width,
                        "height": camera.height, "best_cgt": best["config"],
                        "rows": rows})  # fmt: skip
        for r in rows:
            print(f"{name:9s} {r['config']:40s} {r['render_ms']:8.1f} ms  "
                  f"x{r['vs_mitsuba']:.2f} vs Mitsuba", flush=True)  # fmt: skip
    info = machine_info()
    payload = {"machine": info, "repeats": args.repeats, "quick": args.quick, "results": results}
    write_json(TABLES / "bench_traversal.json", payload)
    md = ["# Traversal benchmark", "", machine_markdown(info), "",
          f"Median of {args.repeats} frames after a warm-up (compile time apart), all cores, "
          "same rays for every row; speed-ups are Mitsuba's (or the faster single-ray "
          "baseline's) time over the row's. Tests per ray: ray/sphere intersections "
          "actually evaluated (culled ones excluded), per primary ray.", ""]  # fmt: skip
    for res in results:
        md += [f"## {res['scene']} ({res['particles']:,} particles, {res['width']}x"
               f"{res['height']})", ""]  # fmt: skip
        rows = [[r["config"], r["render_ms"], r.get("compile_ms", 0.0), r["mrays_per_s"],
                 r.get("ray_sphere_tests_per_ray", float("nan")), r["vs_mitsuba"],
                 r["vs_single_ray"]] for r in res["rows"]]  # fmt: skip
        md.append(markdown_table(["configuration", "render ms", "compile ms", "Mrays/s",
                                  "tests/ray", "vs Mitsuba", "vs single-ray"], rows))  # fmt: skip
        md += ["", f"Fastest CGT configuration: {res['best_cgt']}.", ""]
    (TABLES / "bench_traversal.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
