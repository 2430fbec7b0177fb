"""Traversal benchmark: CGT mappings and packet sizes, standard grid, single ray, Mitsuba 3.

Scenes (1024^2 unless ``--quick``): (a) 1M uniform random spheres r = 0.5 in a
cube of side L = 100 * 5^(1/3), seen from (2.5L, 2.5L, 2.5L) towards the
centre, up +z, 40 degree fov; (b) the Cylinder and JP8 analogs, auto-framed;
(c) real simulation output made by LAMMPS (``lammps_scenes.py``: a granular heap
and an LJ slab hit by a projectile), auto-framed from 30 degrees above; skipped,
with a note, where LAMMPS is not installed.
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

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.io import load_scene
from cgt_drjit.mitsuba_scene import build_scene, ensure_variant
from cgt_drjit.render import Settings, trace
from cgt_drjit.traversal.index_gather import resolve_pairs
from cgt_drjit.traversal.work_order import packet_order, packet_work

from ..lib import common
from .lammps_scenes import SCENES, scene_path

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
    ("CGT unrolled-4x4 4x4 (a lane is a packet)", "cgt", 4, 4, True),
    ("CGT unrolled-4x4 8x8", "cgt", 8, 4, True),
    ("CGT standard grid 4x4", "standard", 4, 1, True),
    ("CGT standard grid unrolled-2x2 8x8", "standard", 8, 2, True),
    ("single ray, sphere-center grid", "single", 4, 1, True),
    ("single ray, standard grid", "single-standard", 4, 1, True),
]


# Rows traced a second time with their packets ordered by the previous frame's work.
WORK_ORDERED = ("CGT ray-lanes 4x4", "CGT unrolled-2x2 2x2 (a lane is a packet)",
                "CGT unrolled-2x2 4x4")  # fmt: skip


# Rows run a second time with the other form of index reads than this machine's default
# (plain gathers, or reads in pairs: traversal/index_gather.py).
OTHER_INDEX_READS = ("CGT unrolled-2x2 2x2 (a lane is a packet)", "single ray, sphere-center grid",
                     "single ray, standard grid")  # fmt: skip


# Rows run a second time with each row of a slice's cells cut at macrocells, every
# macrocell tested for emptiness (Settings.run_macrocells).
RUN_MACROCELLS = ("CGT unrolled-2x2 2x2 (a lane is a packet)", "CGT unrolled-2x2 8x8",
                  "CGT standard grid unrolled-2x2 8x8")  # fmt: skip


# Rows run a second time without dr.freeze: the traversal traced by Python every frame.
TRACED = ("CGT unrolled-2x2 2x2 (a lane is a packet)", "single ray, sphere-center grid",
          "single ray, standard grid")  # fmt: skip


def uniform_scene() -> tuple[ParticleSet, Camera]:
    side = 100 * 5 ** (1 / 3)
    rng = np.random.default_rng(0)
    ps = ParticleSet((rng.random((1_000_000, 3)) * side).astype(np.float32), 0.5)
    cam = Camera(origin=(2.5 * side,) * 3, target=(side / 2,) * 3, up=(0, 0, 1), fov=40,
                 width=1024, height=1024)  # fmt: skip
    return ps, cam


def lammps_scene(name: str, size: int) -> tuple[ParticleSet, Camera] | None:
    """A LAMMPS scene (made first if not yet cached), or None without LAMMPS."""
    try:
        path = scene_path(name)
    except RuntimeError as exc:
        print(f"{name}: skipped: {exc}", flush=True)
        return None
    ps = load_scene(path)
    return ps, Camera.auto_frame(*ps.bounds, size, size)


def analog_scene(name: str, scale: float, size: int) -> tuple[ParticleSet, Camera]:
    ps = make_dataset(name, scale=scale)
    return ps, Camera.auto_frame(*ps.bounds, size, size)


def bench_config(grids, camera, label, method, packet, unroll, culling, order="tile",
                 frozen=True, pair_gathers=None, run_macrocells=False) -> dict:  # fmt: skip
    """One configuration: its timed run (trace only, evaluated and synced) and what it hits
    (``pair_gathers``: the form of index reads, None: the machine's default;
    ``run_macrocells``: cell runs cut at macrocells, each tested)."""
    grid = grids["standard" if method in ("standard", "single-standard") else "sc"]
    settings = Settings(method="single" if method.startswith("single") else method,
                        packet=packet, unroll=unroll, culling=culling, frozen=frozen,
                        pair_gathers=pair_gathers, run_macrocells=run_macrocells)  # fmt: skip
    rays = (camera.generate_rays("scanline") if order == "scanline"
            else camera.generate_rays("tile", settings.ray_tile, unroll))  # fmt: skip
    dr.eval(rays.o, rays.d, rays.valid)

    def frame():
        h = trace(grid, rays.o, rays.d, rays.valid, settings)
        return h.t, h.ids, h.normal

    lanes = (packet // unroll) ** 2
    last = {}  # ordered by work: the work of the frame before, per packet in tile order

    def sort():  # this frame's packet order, from the frame before's work
        last["order"] = packet_order(last["work"])
        return last["order"]

    def ordered_rays():
        r = camera.generate_rays("tile", settings.ray_tile, unroll, packet_order=last["order"],
                                 packet_rays=packet * packet)  # fmt: skip
        dr.eval(r.o, r.d, r.valid)
        return r

    def ordered_trace(r):
        h = trace(grid, r.o, r.d, r.valid, settings, lane_work=True)
        last["work"] = packet_work(h.lane_work, lanes, last["order"])
        return h.t, h.ids, h.normal, last["work"]

    def ordered_run() -> float:
        """ms of the sort and the trace of one frame of an animation; the rays are made in
        between, in the new order, off the clock as every row's rays are (as in render())."""
        sort_ms = common.timed(sort)()
        r = ordered_rays()
        return sort_ms + common.timed(lambda: ordered_trace(r))()

    def ordered_frame():  # sort, rays, trace in one call: the compile check's frame
        sort()
        return ordered_trace(ordered_rays())

    run, one_frame = common.timed(frame), frame
    if order == "work":
        first = trace(grid, rays.o, rays.d, rays.valid, settings, lane_work=True)
        last["work"] = packet_work(first.lane_work, lanes, None)
        run, one_frame = ordered_run, ordered_frame

    def describe(timing: common.Spread) -> dict:
        second_compile_ms, _ = common.compile_ms(one_frame)
        stats_settings = Settings(**{**vars(settings), "stats": True})
        stats = trace(grid, rays.o, rays.d, rays.valid, stats_settings).stats
        n = camera.width * camera.height
        hits = trace(grid, rays.o, rays.d, rays.valid, settings)
        return {
            "config": label, "method": method, "packet": packet, "unroll": unroll,
            "culling": culling, "order": order, "render_ms": timing,
            "pair_gathers": resolve_pairs(pair_gathers), "run_macrocells": run_macrocells,
            "compile_ms": timing.compile_ms, "second_frame_compile_ms": second_compile_ms,
            "mrays_per_s": n / timing / 1e3,
            "ray_sphere_tests_per_ray": stats.get("ray_sphere_tests", 0) / n,
            "sphere_visits_per_ray": stats.get("sphere_visits", 0) / n,
            "stats": stats,
            "hit_pixels": int(dr.count(hits.ids != 0xFFFFFFFF)[0]),
        }  # fmt: skip

    return {"run": run, "describe": describe}


def bench_mitsuba(ps: ParticleSet, camera: Camera) -> dict[str, dict]:
    """Mitsuba's ray_intersect_preliminary on the same rays in scanline and in CGT's tile
    order (8x8 tiles of 2x2 blocks), each with Embree's coherent flag off and on."""
    mi = ensure_variant()
    scene = build_scene(ps, "ellipsoids")
    best = Settings()
    out = {}
    for order in ("scanline", "tile"):
        rays = (camera.generate_rays("scanline") if order == "scanline"
                else camera.generate_rays("tile", best.ray_tile, best.unroll))  # fmt: skip
        ray = mi.Ray3f(mi.Point3f(*(mi.Float(rays.o[i]) for i in range(3))),
                       mi.Vector3f(*(mi.Float(rays.d[i]) for i in range(3))))  # fmt: skip
        valid = mi.Bool(rays.valid)
        dr.eval(ray, valid)
        for coherent in (False, True):

            def frame(ray=ray, valid=valid, coherent=coherent):
                pi = scene.ray_intersect_preliminary(ray, coherent=coherent, active=valid)
                return pi.t, pi.prim_index

            def describe(
                timing: common.Spread, frame=frame, order=order, coherent=coherent
            ) -> dict:
                t, _ = frame()
                n = camera.width * camera.height
                return {"config": f"Mitsuba 3 ray_intersect_preliminary (ellipsoids, Embree), "
                        f"{order}{', coherent' if coherent else ''}", "method": "mitsuba",
                        "order": order, "coherent": coherent, "render_ms": timing,
                        "compile_ms": timing.compile_ms, "mrays_per_s": n / timing / 1e3,
                        "hit_pixels": int(dr.count(dr.isfinite(t))[0])}  # fmt: skip

            key = f"mitsuba {order}{' coherent' if coherent else ''}"
            out[key] = {"run": common.timed(frame), "describe": describe}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=common.REPEATS)
    parser.add_argument("--quick", action="store_true", help="small scenes and images")
    parser.add_argument("--scenes", nargs="*", default=["uniform", "cylinder", "jp8", *SCENES],
                        help=f"of uniform, cylinder, jp8, {', '.join(SCENES)}")  # fmt: skip
    args = parser.parse_args()
    size, scale = (256, 0.05) if args.quick else (1024, 1.0)
    results = []
    for name in args.scenes:
        if name in SCENES:
            scene = lammps_scene(name, size)
            if scene is None:
                continue
            ps, camera = scene
        elif name == "uniform" and not args.quick:
            ps, camera = uniform_scene()
        else:
            ps, camera = analog_scene("cylinder" if name == "uniform" else name, scale, size)
        grids = {"sc": SphereCenterGrid.build(ps), "standard": StandardGrid.build(ps)}
        configs = {c[0]: bench_config(grids, camera, *c) for c in CONFIGS}
        for c in CONFIGS:  # the single-ray DDA accepts any lane order: scanline too
            if c[1].startswith("single"):
                label = c[0] + ", scanline"
                configs[label] = bench_config(grids, camera, label, *c[1:], order="scanline")
        for c in CONFIGS:  # Python traces the traversal every frame (traversal/frozen.py)
            if c[0] in TRACED:
                label = c[0] + ", traced every frame (not frozen)"
                configs[label] = bench_config(grids, camera, label, *c[1:], frozen=False)
        other_reads = not resolve_pairs(None)
        for c in CONFIGS:  # the other form of index reads (traversal/index_gather.py)
            if c[0] in OTHER_INDEX_READS:
                label = c[0] + (", index reads in pairs" if other_reads else ", plain index reads")
                configs[label] = bench_config(grids, camera, label, *c[1:],
                                              pair_gathers=other_reads)  # fmt: skip
        for c in CONFIGS:  # runs cut at macrocells, each macrocell tested (the old default)
            if c[0] in RUN_MACROCELLS:
                label = c[0] + ", runs cut at macrocells"
                configs[label] = bench_config(grids, camera, label, *c[1:], run_macrocells=True)
        for c in CONFIGS:  # packets ordered by the previous frame's work (work_order.py)
            if c[0] in WORK_ORDERED:
                label = c[0] + ", ordered by work"
                configs[label] = bench_config(grids, camera, label, *c[1:], order="work")
        configs.update(bench_mitsuba(ps, camera))
        times = common.interleave({k: v["run"] for k, v in configs.items()}, args.repeats)
        rows = [configs[k]["describe"](times[k]) for k in configs]
        # Every peer at its best ray order (and Mitsuba at its best coherent flag); the
        # fairer single-ray peer is the fastest of its grids and orders.
        peer_row = min((r for r in rows if r["method"] == "mitsuba"), key=lambda r: r["render_ms"])
        single_row = min((r for r in rows if r["method"].startswith("single")),
                         key=lambda r: r["render_ms"])  # fmt: skip
        for r in rows:
            r["vs_mitsuba"] = common.ratio(peer_row["render_ms"], r["render_ms"])
            r["vs_single_ray"] = common.ratio(single_row["render_ms"], r["render_ms"])
        best = min((r for r in rows if r["method"] == "cgt"), key=lambda r: r["render_ms"])
        results.append({"scene": name, "particles": ps.n, "width": camera.width,
                        "height": camera.height, "best_cgt": best["config"],
                        "best_mitsuba": peer_row["config"], "best_single": single_row["config"],
                        "rows": rows})  # fmt: skip
        for r in rows:
            print(f"{name:9s} {r['config']:60s} {r['render_ms']:8.1f} ms  "
                  f"x{r['vs_mitsuba']:.2f} vs Mitsuba", flush=True)  # fmt: skip
    info = common.machine_info()
    payload = {"machine": info, "repeats": args.repeats, "quick": args.quick, "results": results}
    common.write_json(common.TABLES / "bench_traversal.json", payload)
    default_reads = "pairs" if resolve_pairs(None) else "plain"
    md = ["# Traversal benchmark", "", common.machine_markdown(info), "",
          common.timing_note(args.repeats) + " Every row of a scene is in one loop; all cores; "
          "traversal alone (trace, no shading). Same rays for every row: CGT in its tile "
          "order, the single-ray DDA and Mitsuba also in scanline order (Mitsuba with "
          "Embree's coherent flag off and on); speed-ups are the fastest Mitsuba row's (or "
          "the fastest single-ray row's) time over the row's, paired per round. Tests per "
          "ray: ray/sphere intersections actually evaluated (culled ones excluded), per "
          "primary ray. Index reads (cell starts, macrocell counts, references) are plain "
          f"gathers or reads in pairs by this machine's default ({default_reads} here); the "
          "rows marked otherwise use the other form. A CGT cell run is a whole row of a "
          "slice's cells (empty space is passed over slab by slab); 'runs cut at "
          "macrocells' rows cut each row at macrocell bounds and test each macrocell's "
          "count.", ""]  # fmt: skip
    for res in results:
        md += [f"## {res['scene']} ({res['particles']:,} particles, {res['width']}x"
               f"{res['height']})", ""]  # fmt: skip
        rows = [[r["config"], r["render_ms"], r.get("compile_ms", 0.0), r["mrays_per_s"],
                 r.get("ray_sphere_tests_per_ray", float("nan")), r["vs_mitsuba"],
                 r["vs_single_ray"]] for r in res["rows"]]  # fmt: skip
        md.append(common.markdown_table(["configuration", "render ms", "compile ms", "Mrays/s",
                                  "tests/ray", "vs Mitsuba", "vs single-ray"], rows))  # fmt: skip
        md += [
            "",
            f"Fastest CGT configuration: {res['best_cgt']}; fastest Mitsuba: "
            f"{res['best_mitsuba']}; fastest single-ray: {res['best_single']}.",
            "",
        ]
    (common.TABLES / "bench_traversal.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
