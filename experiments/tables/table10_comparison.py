"""Table X: CGT beside single-ray traversal, Mitsuba 3 and OVITO, fps on the same frames.

All cores; every dataset at the mode's scale, the tables' camera and image size, measured
in one run. Rows: our CGT (default Settings(): 2x2 packets unrolled in one lane); our
single-ray 3D-DDA over the sphere-center grid and over the standard grid; Mitsuba 3's
``ray_intersect_preliminary`` on the same primary rays (one ``ellipsoids`` shape, extent
1.0, Embree BVH); a full Mitsuba render (``mi.render``, 1 spp at pixel centres, ``direct``
integrator with one emitter sample and no BSDF sample, a diffuse 0.8 grey BSDF and a point
light at the camera: primary visibility, one shadow ray per hit, Lambertian headlight
shading); OVITO's Tachyon and OSPRay renderers (when the ``ovito`` package and a
Vulkan loader are present) with anti-aliasing, shadows and ambient occlusion off; and
impostor splatting, the paper's GPU method rebuilt in Dr.Jit on this machine
(``Settings(method="impostor")``: the atomic (t, id) minimum, the default, and tile
binning as the ablation; cgt_drjit/impostor.py).

Every peer gets its best ray order: the single-ray DDA and Mitsuba's traversal run on the
same primary rays in scanline order and in CGT's tile order (8x8 tiles of 2x2 blocks, the
same rays reordered; Mitsuba also with and without its ``coherent`` flag), and the faster
one enters the ratios. Three interleaved loops per dataset, each with CGT in it: (A) CGT
and the four single-ray frames; (B) CGT, Mitsuba's four traversals and mi.render; (C) CGT
and OVITO's two renderers; (D) CGT and the two impostor modes. Each ratio pairs CGT
with the peer of the same loop.

Each dataset is measured in a process of its own, which saves its loops as it finishes
them: a dataset whose process dies (the out-of-memory killer, on a machine too small for
BulletTorso's peers) keeps the loops it finished, its row says where it stopped and why,
and the other datasets are measured as usual. Each process's peak memory is in the JSON.

``--impostor-only`` measures loop D alone and merges it into the existing
``paper_tables/table10.json`` (its other loops, with every sample, are kept as they
were measured), so the new column costs minutes instead of the full table's quarter hour.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import drjit as dr
import numpy as np

from cgt_drjit.camera import Camera
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.mitsuba_scene import ensure_variant
from cgt_drjit.particles import ParticleSet
from cgt_drjit.render import Settings, grid_for_method, render

from ..lib.claims import Claim, Missing, load, noise_note, span, speedup_verdict
from ..lib.common import ROOT, TABLES, Spread, interleave, machine_info, plain, ratio, revive, timed
from ..lib.describe import caption, packets_of
from ..lib.paper_values import DATASETS, TABLE_X, paper_range, ratios
from ..lib.tables import (
    Mode,
    camera_for,
    datasets,
    fps,
    parse_mode,
    rays_frame,
    time_builds,
    write_table,
)

CAPTION = caption(__doc__)  # the table's heading and --help

# Mitsuba's ellipsoids BVH builds at ~1 M particles/s on 2 cores, so even BulletTorso
# (34.9 M) stays within a minute or two; above this count the Mitsuba rows are skipped.
MITSUBA_MAX_PARTICLES = 40_000_000
# OVITO prepares its renderer's scene in every render_image call (Tachyon: ~2 s a frame per
# million particles on 2 cores), so BulletTorso would take minutes a frame and several GB;
# above this count its rows are skipped.
OVITO_MAX_PARTICLES = 10_000_000
ABSENT = "n/a"
PAPER_SINGLE_RAY = paper_range(ratios("X", "CGT", "RTRT"))  # the paper's CGT over RTRT
PAPER_RTRT = "{:.2f}-{:.2f}".format(*PAPER_SINGLE_RAY)
PAPER_GPU = paper_range(ratios("X", "CGT", "GPU impostors"))


def mitsuba_scene_dict(ps: ParticleSet, camera: Camera) -> dict[str, Any]:
    """One ellipsoids shape (extent 1.0), grey diffuse BSDF, point headlight, our sensor."""
    mi = ensure_variant()
    data = np.zeros((ps.n, 10), dtype=np.float32)
    data[:, 0:3] = ps.positions
    data[:, 3:6] = np.asarray(ps.radii, dtype=np.float32)[:, None]
    data[:, 9] = 1.0  # identity quaternion (x, y, z, w)
    lo, hi = (np.asarray(b, dtype=np.float64) for b in ps.bounds)
    distance2 = float(np.sum((np.asarray(camera.origin) - (lo + hi) / 2) ** 2))
    far = 2.0 * (np.sqrt(distance2) + float(np.linalg.norm(hi - lo)))
    return {
        "type": "scene",
        "particles": {
            "type": "ellipsoids",
            "data": mi.TensorXf(data),
            "extent": 1.0,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8] * 3}},
        },
        "headlight": {
            "type": "point",
            "position": list(map(float, camera.origin)),
            "intensity": {"type": "rgb", "value": [distance2] * 3},  # irradiance ~1 at centre
        },
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "sensor": camera.to_mitsuba(far_clip=max(far, 1e4)),
    }


def mitsuba_loop(ps: ParticleSet, camera: Camera, cgt: Callable[[], float],
                 repeats: int) -> dict[str, Any]:  # fmt: skip
    """Loop B: CGT, Mitsuba's ray_intersect_preliminary (scanline / tile order, coherent
    flag off / on, the same rays) and mi.render, interleaved; plus Mitsuba's scene build."""
    if ps.n > MITSUBA_MAX_PARTICLES:
        return {"skipped": f"{ps.n:,} particles > {MITSUBA_MAX_PARTICLES:,}"}
    mi = ensure_variant()
    start = time.perf_counter()
    scene = mi.load_dict(mitsuba_scene_dict(ps, camera))
    build_ms = (time.perf_counter() - start) * 1e3
    best = Settings()
    orders = {"scanline": camera.generate_rays("scanline"),
              "tile": camera.generate_rays("tile", best.ray_tile, best.unroll)}  # fmt: skip
    runs: dict[str, Callable[[], float]] = {"cgt": cgt}
    for order, rays in orders.items():
        ray = mi.Ray3f(mi.Point3f(*(mi.Float(rays.o[i]) for i in range(3))),
                       mi.Vector3f(*(mi.Float(rays.d[i]) for i in range(3))))  # fmt: skip
        valid = mi.Bool(rays.valid)
        dr.eval(ray, valid)
        for coherent in (False, True):

            def intersect(ray=ray, valid=valid, coherent=coherent) -> tuple:
                pi = scene.ray_intersect_preliminary(ray, coherent=coherent, active=valid)
                return pi.t, pi.prim_index

            runs[f"preliminary_{order}{'_coherent' if coherent else ''}"] = timed(intersect)
        if order == "scanline":
            t = scene.ray_intersect_preliminary(ray).t
            hit_pixels = int(dr.count(dr.isfinite(t))[0])
    runs["render"] = timed(lambda: mi.render(scene, spp=1))
    times = interleave(runs, repeats)
    prelim = {k: v for k, v in times.items() if k.startswith("preliminary_")}
    best_order = min(prelim, key=prelim.__getitem__)
    return {"build_ms": build_ms, "hit_pixels": hit_pixels, **times,
            "best_preliminary": best_order, "preliminary": times[best_order]}  # fmt: skip


def ovito_status() -> tuple[bool, str]:
    """(usable, why not): whether OVITO imports and a Vulkan loader is found."""
    try:
        import ovito
    except ImportError as exc:
        return False, f"the ovito package is not installed ({exc}); `pip install ovito`"
    try:
        from ovito.vis import TachyonRenderer, Viewport

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "the scene to be rendered is empty"
            Viewport(type=Viewport.Type.Perspective).render_image(
                size=(8, 8), renderer=TachyonRenderer(antialiasing=False)
            )
    except Exception as exc:  # OVITO raises RuntimeError without a Vulkan loader
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return False, f"ovito {ovito.version_string} cannot render headless: {first}"
    return True, f"ovito {ovito.version_string}"


def ovito_loop(ps: ParticleSet, camera: Camera, cgt: Callable[[], float],
               repeats: int) -> dict[str, Any]:  # fmt: skip
    """Loop C: CGT and Viewport.render_image with Tachyon and OSPRay, interleaved (wall ms
    of the whole call, OVITO's per-call scene preparation included)."""
    if ps.n > OVITO_MAX_PARTICLES:
        return {"skipped": f"{ps.n:,} particles > {OVITO_MAX_PARTICLES:,}"}
    from ovito.data import DataCollection
    from ovito.pipeline import Pipeline, StaticSource
    from ovito.vis import OSPRayRenderer, TachyonRenderer, Viewport

    data = DataCollection()
    particles = data.create_particles(count=ps.n)
    particles.create_property("Position", data=ps.positions)
    particles.create_property("Radius", data=np.asarray(ps.radii, dtype=np.float32))
    particles.create_property("Color", data=np.full((ps.n, 3), 0.8, dtype=np.float32))
    pipeline = Pipeline(source=StaticSource(data=data))
    pipeline.add_to_scene()
    direction = np.subtract(camera.target, camera.origin)
    viewport = Viewport(type=Viewport.Type.Perspective, camera_pos=tuple(camera.origin),
                        camera_dir=tuple(direction), camera_up=tuple(camera.up),
                        fov=2.0 * float(np.arctan(camera.tan_half_fov()[1])))  # fmt: skip
    renderers = {
        "tachyon": TachyonRenderer(antialiasing=False, ambient_occlusion=False, shadows=False),
        "ospray": OSPRayRenderer(
            samples_per_pixel=1, refinement_iterations=1, denoising_enabled=False
        ),  # fmt: skip
    }
    size = (camera.width, camera.height)

    def frame(renderer: Any) -> Callable[[], float]:
        def once() -> float:
            start = time.perf_counter()
            viewport.render_image(size=size, renderer=renderer, background=(1, 1, 1))
            return (time.perf_counter() - start) * 1e3

        return once

    try:
        runs = {"cgt": cgt, **{f"{name}": frame(r) for name, r in renderers.items()}}
        return interleave(runs, repeats, warmup=1)
    finally:
        pipeline.remove_from_scene()


IMPOSTOR_MODES = {"impostor_atomic": Settings(method="impostor"),
                  "impostor_tiles": Settings(method="impostor", splat_mode="tiles")}  # fmt: skip


def impostor_loop(grid: Any, camera: Camera, cgt: Callable[[], float],
                  repeats: int) -> dict[str, Any]:  # fmt: skip
    """Loop D: CGT and impostor splatting (atomic minimum, tile binning), interleaved."""
    runs = {"cgt": cgt, **{k: frames_run(grid, camera, s) for k, s in IMPOSTOR_MODES.items()}}
    out: dict[str, Any] = interleave(runs, repeats)
    out["fragments"] = render(grid, camera, Settings(method="impostor", stats=True)).stats[
        "fragments"
    ]
    out["best"] = best_of(out, list(IMPOSTOR_MODES))
    out["impostor"] = out[out["best"]]
    return out


LOOPS = {"loop_a": "loop A (CGT and single-ray)", "cgt_build": "the CGT build timing",
         "mitsuba": "loop B (Mitsuba)", "ovito": "loop C (OVITO)",
         "impostor": "loop D (impostors)"}  # fmt: skip


Save = Callable[[dict[str, Any]], None]


def measure(name: str, ps: ParticleSet, mode: Mode, ovito_ok: bool,
            save: Save = lambda result: None) -> dict[str, Any]:  # fmt: skip
    """Every method's frame ms for one dataset, in the interleaved loops; ``save`` is handed
    the result after each loop (so a process that dies later keeps what it measured)."""
    camera = camera_for(ps, mode.size)
    result: dict[str, Any] = {"dataset": name, "particles": ps.n}
    save(result)
    grids = {"sc": grid_for_method("cgt").build(ps), "std": grid_for_method("standard").build(ps)}
    best = Settings()
    cgt = frames_run(grids["sc"], camera, best)
    scanline = camera.generate_rays("scanline")
    dr.eval(scanline.o, scanline.d, scanline.valid, scanline.pixel)
    single = Settings(method="single")
    runs = {"cgt": cgt}
    for key, grid in grids.items():
        runs[f"single_{key}_tile"] = frames_run(grid, camera, single)
        runs[f"single_{key}_scanline"] = rays_frame(grid, scanline, single)
    result["loop_a"] = interleave(runs, mode.repeats)
    save(result)
    del grids["std"], runs, scanline
    dr.flush_malloc_cache()  # the standard grid's memory back to the system, for Mitsuba/OVITO
    result["cgt_build"] = time_builds({"sc": SphereCenterGrid}, ps, mode.repeats)["sc"]
    save(result)
    result["mitsuba"] = mitsuba_loop(ps, camera, cgt, mode.repeats)
    save(result)
    ovito_repeats = mode.args.ovito_repeats or mode.repeats
    result["ovito"] = ovito_loop(ps, camera, cgt, ovito_repeats) if ovito_ok else {}
    save(result)
    result["impostor"] = impostor_loop(grids["sc"], camera, cgt, mode.repeats)
    save(result)
    return result


def measure_in_process(name: str, mode: Mode, folder: Path) -> dict[str, Any]:
    """``measure`` one dataset in a child process; what it saved, and, where it died, the
    loop it stopped in and why. ``peak_rss_gb``: the child's peak resident memory."""
    path = folder / f"{name}.json"
    command = [sys.executable, "-m", __spec__.name, "--one-dataset", name, "--result",
               str(path), "--repeats", str(mode.repeats)]  # fmt: skip
    if mode.quick:
        command.append("--quick")
    if mode.args.ovito_repeats:
        command += ["--ovito-repeats", str(mode.args.ovito_repeats)]
    child = subprocess.Popen(command, cwd=ROOT)  # where python -m finds the experiments
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = code = os.waitstatus_to_exitcode(status)
    result = revive(json.loads(path.read_text())) if path.exists() else {"dataset": name}
    result["peak_rss_gb"] = round(usage.ru_maxrss / 2**20, 2)  # ru_maxrss: KiB on Linux
    if code != 0:
        unfinished = [loop for loop in LOOPS if loop not in result]
        where = LOOPS[unfinished[0]] if unfinished else "after its last loop"
        why = f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
        if code == -signal.SIGKILL:
            why += f" (the out-of-memory killer?), at a peak of {result['peak_rss_gb']} GB"
        result["stopped"] = f"stopped in {where}: {why}"
        print(name, result["stopped"], flush=True)
    return result


def measure_one(mode: Mode) -> None:
    """The child's side of ``measure_in_process``: one dataset, saved after each loop."""
    name, path = mode.args.one_dataset, Path(mode.args.result)
    ovito_ok, _ = ovito_status()

    def save(result: dict[str, Any]) -> None:
        partial = path.with_suffix(".partial")
        partial.write_text(json.dumps(plain(result)))
        partial.replace(path)

    measure(name, make_dataset(name, scale=mode.scale(name)), mode, ovito_ok, save)


def measure_impostors(name: str, ps: ParticleSet, mode: Mode) -> dict[str, Any]:
    """Loop D alone for one dataset (``--impostor-only``)."""
    camera = camera_for(ps, mode.size)
    grid = grid_for_method("impostor").build(ps)
    return impostor_loop(grid, camera, frames_run(grid, camera, Settings()), mode.repeats)


def frames_run(grid: Any, camera: Camera, settings: Settings) -> Callable[[], float]:
    """One render (tile-ordered rays, as ``render`` makes them) returning its render_ms."""
    return lambda: render(grid, camera, settings).render_ms


def peer_fps(loop: dict[str, Any], key: str) -> float | str:
    return fps(loop[key]) if key in loop else ABSENT


def peer_ratio(loop: dict[str, Any], key: str) -> float | str:
    """CGT fps / the peer's fps, paired within the loop that timed both."""
    return ratio(loop[key], loop["cgt"]) if key in loop and "cgt" in loop else ABSENT


def ovito_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ovito-repeats", type=int, default=None,
                        help="timed OVITO frames (default: --repeats); OVITO's frames take "
                        "seconds per million particles")  # fmt: skip
    parser.add_argument("--one-dataset", choices=DATASETS, default=None,
                        help="measure one dataset into --result (what a full run's child "
                        "processes do)")  # fmt: skip
    parser.add_argument("--result", default=None, help="with --one-dataset: its JSON file")
    parser.add_argument("--impostor-only", action="store_true",
                        help="measure only CGT against impostor splatting (loop D) and merge "
                        "it into the existing paper_tables/table10.json")  # fmt: skip


def best_of(loop: dict[str, Any], keys: list[str]) -> str:
    """The key (of those present) with the smallest median ms."""
    return min((k for k in keys if k in loop), key=lambda k: loop[k])


def main() -> None:
    mode = parse_mode(CAPTION, ovito_arguments)
    if mode.args.one_dataset:
        if not mode.args.result:
            raise SystemExit("--one-dataset needs --result FILE")
        measure_one(mode)
        return
    if mode.args.impostor_only:
        path = TABLES / "table10.json"
        if not path.exists():
            raise SystemExit(f"{path.name} is absent: run the full table first")
        old = json.loads(path.read_text())
        if bool(old.get("quick")) != mode.quick:
            raise SystemExit(f"{path.name} is a {'quick' if old.get('quick') else 'full'} run; "
                             "pass --quick to match it, or neither")  # fmt: skip
        results = revive(old["results"])
        for r, (name, ps) in zip(results, datasets(mode), strict=True):
            r["impostor"] = measure_impostors(name, ps, mode)
            print(name, {k: float(v) for k, v in r["impostor"].items()
                         if isinstance(v, Spread)}, flush=True)  # fmt: skip
        note = old.get("ovito", {})
        dates = old.get("loop_dates") or {"loops A-C": old["machine"]["date"]}
        dates["loop D"] = machine_info()["date"]
        write(results, mode, bool(note.get("available")), str(note.get("note", "")),
              old["settings"], dates)  # fmt: skip
        return
    ovito_ok, ovito_note = ovito_status()
    print("OVITO:", ovito_note, flush=True)
    results = []
    with tempfile.TemporaryDirectory(prefix="table10-") as folder:
        for name in DATASETS:
            results.append(measure_in_process(name, mode, Path(folder)))
            print(name, "measured", flush=True)
    write(results, mode, ovito_ok, ovito_note)


def write(results: list[dict[str, Any]], mode: Mode, ovito_ok: bool, ovito_note: str,
          old_settings: dict[str, Any] | None = None,
          dates: dict[str, str] | None = None) -> None:  # fmt: skip
    """Rows, reading and paper_tables/table10.{md,json} from every dataset's loops."""
    rows = []
    for r in results:
        name = r["dataset"]
        # a dataset whose process stopped early lacks the loops it did not finish
        a, mit, ov = r.get("loop_a", {}), r.get("mitsuba", {}), r.get("ovito", {})
        imp = r.get("impostor", {})
        singles = [k for k in a if k.startswith("single_")]
        r["best_single"] = best_of(a, singles) if singles else None
        order = {o: best_of(mit, [f"preliminary_{o}", f"preliminary_{o}_coherent"])
                 for o in ("scanline", "tile")} if "preliminary" in mit else {}  # fmt: skip
        build = r["cgt_build"]["total"] if "cgt_build" in r else ABSENT
        # Charged against OVITO's whole call: the build from particles (host side too).
        whole = r["cgt_build"].get("whole", build) if "cgt_build" in r else ABSENT
        ovito_best = best_of(ov, ["tachyon", "ospray"]) if ov.get("tachyon") else None
        r["ovito_best"] = ovito_best
        with_build = (ratio(ov[ovito_best], a["cgt"] + float(whole))
                      if ovito_best and "cgt" in a and whole != ABSENT else ABSENT)  # fmt: skip
        p_cgt, p_rtrt, p_gpu = TABLE_X[name]
        rows.append([name, r.get("particles", ABSENT), peer_fps(a, "cgt"),
                     *(peer_fps(a, f"single_{g}_{o}") for g in ("sc", "std")
                       for o in ("tile", "scanline")),
                     peer_ratio(a, r["best_single"]) if singles else ABSENT, build,
                     peer_fps(mit, "preliminary"),
                     *(peer_fps(mit, order[o]) if order else ABSENT for o in ("scanline", "tile")),
                     peer_ratio(mit, "preliminary"),
                     peer_fps(mit, "render"), peer_ratio(mit, "render"),
                     peer_fps(ov, "tachyon"), peer_fps(ov, "ospray"),
                     peer_ratio(ov, "tachyon"), peer_ratio(ov, "ospray"), with_build,
                     peer_fps(imp, "cgt"),
                     peer_fps(imp, "impostor_atomic"), peer_fps(imp, "impostor_tiles"),
                     peer_ratio(imp, "impostor"),
                     p_cgt, p_rtrt, p_gpu, p_cgt / p_rtrt, p_cgt / p_gpu])  # fmt: skip
        print(name, " ".join(f"{v:.1f}" if isinstance(v, float) else str(v) for v in rows[-1]),
              flush=True)  # fmt: skip
    header = ["dataset", "particles", "CGT fps",
              "single-ray fps (sphere-center grid, tile order)",
              "single-ray fps (sphere-center grid, scanline)",
              "single-ray fps (standard grid, tile order)",
              "single-ray fps (standard grid, scanline)", "CGT / best single-ray",
              "CGT build ms", "Mitsuba ray_intersect_preliminary fps (best order)",
              "Mitsuba traversal fps (scanline)", "Mitsuba traversal fps (tile order)",
              "CGT / Mitsuba traversal", "Mitsuba render fps", "CGT / Mitsuba render",
              "OVITO Tachyon fps", "OVITO OSPRay fps", "CGT / OVITO Tachyon",
              "CGT / OVITO OSPRay", "CGT build + frame / faster OVITO",
              "CGT fps (loop D, beside the impostors)",
              "impostor fps (atomic minimum)", "impostor fps (tile binning)",
              "CGT / impostor (faster mode)", "paper CGT fps",
              "paper RTRT single-ray fps", "paper GPU impostors fps",
              "paper CGT / RTRT", "paper CGT / GPU impostors"]  # fmt: skip
    skipped = [f"{r['dataset']}: Mitsuba {r['mitsuba']['skipped']}" for r in results
               if "skipped" in r.get("mitsuba", {})] + [
        f"{r['dataset']}: OVITO {r['ovito']['skipped']}" for r in results
        if "skipped" in r.get("ovito", {})]  # fmt: skip
    stopped = [f"{r['dataset']} {r['stopped']}" for r in results if "stopped" in r]
    orders = {}
    for r in results:
        if "best_preliminary" in r.get("mitsuba", {}):
            orders[r["dataset"]] = r["mitsuba"]["best_preliminary"].removeprefix("preliminary_")
    single_orders = ", ".join(f"{r['dataset']} {r['best_single'].removeprefix('single_')}"
                              for r in results if r["best_single"])  # fmt: skip
    reading = (
        "Every column renders the same particles from the same camera at the same size on "
        "all cores. CGT and our single-ray 3D-DDA time trace + shading + image scatter "
        "(Lambertian headlight); 'CGT / best single-ray' is the speed-up over the fastest "
        "of the four single-ray frames (two grids, each with tile-ordered and scanline rays; "
        f"fastest: {single_orders}), our analog of the paper's CGT over RTRT (the paper's "
        f"{PAPER_RTRT}x; its RTRT was scalar, our single-ray runs 16 or 8 rays per SIMD "
        "vector). The CGT column is Table I's 'fps (2x2 unrolled)' configuration, timed "
        "here in loop A with the single-ray frames (Table I times it with the 8x8 frame), "
        "so the two differ only by when they ran. Each 'CGT / peer' ratio pairs CGT with "
        "the peer frame by frame in the loop that timed both. Mitsuba's "
        "ray_intersect_preliminary is its traversal alone on the same primary rays (Embree "
        "BVH over one ellipsoids shape, extent 1.0), timed with scanline and with CGT's "
        "tile-ordered rays, each with and without its coherent flag; the best enters the "
        "ratio (fastest: "
        + (", ".join(f"{k} {v}" for k, v in orders.items()) or "none")
        + "). The Mitsuba "
        "render is mi.render at 1 spp (pixel centres) with the direct integrator (1 emitter "
        "sample, 0 BSDF samples), a diffuse 0.8 grey BSDF and a point light at the camera: "
        "primary visibility plus one shadow ray per hit and film accumulation, so it does "
        "more than our frame. OVITO: "
        + (
            f"{ovito_note}; Viewport.render_image with Tachyon (anti-aliasing, shadows and "
            "ambient occlusion off, direct light on) and OSPRay (1 sample per pixel, 1 "
            "refinement pass, denoiser off), wall ms of the whole call, which includes "
            "OVITO's per-call scene preparation (it grows with the particle count) while "
            "'CGT / OVITO' excludes our grid build; 'CGT build + frame / faster OVITO' "
            "charges CGT its sphere-center build from the particles too (the 'CGT build ms' "
            "column, the median of its own builds, plus the host side before them: bounds, "
            "layout and the records' upload, timed warm). The first OVITO call is discarded."
            if ovito_ok
            else f"absent: {ovito_note}."
        )
        + " The paper's GPU column is a 2006 GeForce 7800 GT impostor renderer; it cannot "
        "be rerun, and is quoted for reference. Its method is rebuilt here as impostor "
        "splatting on this CPU (cgt_drjit/impostor.py): per particle its conservative "
        "projected rectangle, per covered pixel the same robust float32 ray/sphere root on "
        "the same rays, the nearest hit by an atomic minimum of a packed (t, id) key per "
        "pixel or by binning particles into 4x4 pixel tiles; the frame is render()'s (splat "
        "+ the same shading and image scatter as CGT), timed in loop D interleaved with CGT"
        + (
            " (fragments per frame: "
            + ", ".join(
                f"{r['dataset']} {r['impostor']['fragments']:,}"
                for r in results
                if "fragments" in r.get("impostor", {})
            )
            + ")"
            if any("impostor" in r for r in results)
            else ""
        )
        + ". 'CGT / impostor' pairs CGT with the faster of the two modes; only this paired "
        "ratio compares with the paper's CGT / GPU ratio (its own GPU, its own CPU)."
        + (
            " Measured: " + "; ".join(f"{k} {v}" for k, v in dates.items()) + " (the machine "
            "line gives the last run)."
            if dates
            else ""
        )
        + (" Skipped: " + "; ".join(skipped) + "." if skipped else "")
        + (
            " Not measured (n/a) where a dataset's process stopped: " + "; ".join(stopped) + "."
            if stopped
            else ""
        )
        + (
            " Peak memory of each dataset's process (all its loops): "
            + ", ".join(
                f"{r['dataset']} {r['peak_rss_gb']:.1f} GB" for r in results if "peak_rss_gb" in r
            )
            + "."
            if any("peak_rss_gb" in r for r in results)
            else ""
        )
    )
    settings = old_settings or {"image": f"{mode.size}^2",
                 "CGT": f"Settings(): {packets_of(Settings())}",
                 "single-ray": "Settings(method='single')",
                 "Mitsuba": "llvm_ad_rgb, ellipsoids extent 1.0, direct, 1 spp",
                 "Mitsuba rays": "scanline and tile order (8x8 tiles of 2x2), coherent off/on",
                 "single-ray rays": "scanline and tile order",
                 "repeats": mode.repeats,
                 "OVITO repeats": mode.args.ovito_repeats or mode.repeats}  # fmt: skip
    settings["impostor"] = ("Settings(method='impostor'): atomic minimum; tile binning "
                            "with splat_tile 4")  # fmt: skip
    settings["impostor repeats"] = mode.repeats
    write_table(10, CAPTION, header, rows, mode, settings, reading, "all cores",
                {"results": results, "ovito": {"available": ovito_ok, "note": ovito_note},
                 "skipped": skipped, "stopped": stopped,
                 **({"loop_dates": dates} if dates else {})})  # fmt: skip


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_single_ray() -> tuple[str, str]:
    verdict, t, speed = speedup_verdict("table10", "CGT / best single-ray", PAPER_SINGLE_RAY,
                                        lambda v: v > 1.0)  # fmt: skip
    lo, hi = PAPER_SINGLE_RAY
    inside = [k for k, v in speed.items() if lo <= v <= hi]
    machine = t.data.get("machine", {}).get("simd", "SIMD")
    return verdict, (
        f"CGT over the fastest of our single-ray frames (two grids, scanline and tile order) "
        f"{span(speed)}x; {len(inside)} of {len(speed)} datasets in the paper's "
        f"{lo:.2f}-{hi:.2f}x"
        + (f" ({', '.join(inside)})" if inside else "")
        + noise_note(t, "CGT / best single-ray")
        + f". Our single-ray DDA is SIMD ({machine}, one ray per lane), the paper's RTRT "
        "was scalar (its CGT gain includes SIMD itself; ours does not)"
    )


def claim_gpu() -> tuple[str, str]:
    """The 2006 GPU cannot be rerun, but its method can: the verdict is CGT over impostor
    splatting on this machine (the 'CGT / impostor' column) against the paper's range;
    then the datasets where CGT beats modern peers (beyond the noise) on the same frames."""
    t = load("table10")
    parts, wins, total = [], 0, 0
    impostor_verdict = None
    try:
        speed = t.values("CGT / impostor")
    except Missing:
        speed = {}
    if speed:
        impostor_verdict, _, speed = speedup_verdict("table10", "CGT / impostor", PAPER_GPU,
                                                     lambda v: v > 1.0)  # fmt: skip
        lo, hi = PAPER_GPU
        inside = [k for k, v in speed.items() if lo <= v <= hi]
        parts.append(f"CGT / impostor splatting on this CPU (the faster of atomic minimum and "
                     f"tile binning) {span(speed)}x; {len(inside)} of {len(speed)} datasets in "
                     f"the paper's {lo:.2f}-{hi:.2f}x"
                     + noise_note(t, "CGT / impostor"))  # fmt: skip
    for label, needle in (("Mitsuba traversal (best ray order)", "CGT / Mitsuba traversal"),
                          ("Mitsuba render", "CGT / Mitsuba render"),
                          ("OVITO Tachyon, its per-call scene preparation included, our "
                           "build excluded", "CGT / OVITO Tachyon"),
                          ("OVITO OSPRay, the same", "CGT / OVITO OSPRay"),
                          ("faster OVITO, our build + frame against its call",
                           "CGT build + frame / faster OVITO")):  # fmt: skip
        try:
            ratio = t.values(needle)
        except Missing:
            continue
        if not ratio:
            continue
        try:
            spans = t.ranges(needle)
        except Missing:
            spans = {}
        above = [k for k in ratio if spans.get(k, (ratio[k], ratio[k]))[0] > 1.0]
        wins, total = wins + len(above), total + len(ratio)
        parts.append(f"CGT / {label} {span(ratio)}x (faster beyond the noise on {len(above)} "
                     f"of {len(ratio)})")  # fmt: skip
    ovito = t.data.get("ovito", {})
    if not ovito.get("available", True):
        parts.append(f"OVITO absent: {ovito.get('note', '')}")
    if not total:
        raise Missing("table10 has no peer ratios")
    verdict = (f"not reproducible (2006 GPU); against modern peers CGT is faster in {wins} of "
               f"{total} dataset/peer pairs")  # fmt: skip
    if impostor_verdict is not None:
        verdict = (f"{impostor_verdict} against impostors rebuilt on this CPU (the 2006 GPU "
                   f"itself is not reproducible); against modern peers CGT is faster in {wins} "
                   f"of {total} dataset/peer pairs")  # fmt: skip
    return verdict, "; ".join(parts)


def check_same_configuration() -> tuple[str, str]:
    """Table I's 'fps (2x2 unrolled)' and Table X's 'CGT fps' are one configuration (Settings(),
    all cores, the tables' camera): do their ranges overlap per dataset?"""
    t1, t10 = load("table01"), load("table10")
    a, b = t1.values("fps (2x2"), t10.values("CGT fps")
    ra, rb = t1.ranges("fps (2x2"), t10.ranges("CGT fps")
    common = [k for k in a if k in b]
    if not common:
        raise Missing("no dataset in both tables")
    apart = [k for k in common if k in ra and k in rb
             and not (ra[k][0] <= rb[k][1] and rb[k][0] <= ra[k][1])]  # fmt: skip
    unknown = [k for k in common if k not in ra or k not in rb]
    cpus = [t.data.get("machine", {}).get("cpu") for t in (t1, t10)]
    cause = ("measured on different machines" if cpus[0] != cpus[1]
             else "machine drift between the runs")  # fmt: skip
    verdict = ("no ranges recorded" if len(unknown) == len(common) else
               "consistent (ranges overlap)" if not apart else
               f"differ beyond the noise on {len(apart)} of {len(common)} ({cause})")  # fmt: skip
    return verdict, "; ".join(f"{k} {a[k]:.1f} vs {b[k]:.1f} fps" for k in common)


CLAIMS = [
    Claim(f"CGT is {PAPER_SINGLE_RAY[0]:.2f}-{PAPER_SINGLE_RAY[1]:.2f}x faster than optimized "
          "single-ray grid traversal", "Table X", "table10", claim_single_ray),
    Claim(f"CGT outperforms GPU impostor rendering by about {PAPER_GPU[0]:.0f} to almost "
          f"{PAPER_GPU[1]:.0f}x", "Table X", "table10", claim_gpu),
]  # fmt: skip
CHECKS = [Claim("The same configuration (Settings(), all cores) in Table I and Table X",
                "table01, table10", "table10", check_same_configuration)]  # fmt: skip


if __name__ == "__main__":
    main()
