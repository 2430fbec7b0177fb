"""Table X: CGT beside single-ray traversal, Mitsuba 3 and OVITO, fps on the same frames.

All cores; every dataset at the mode's scale, the tables' camera and image size, measured
in one run. Rows: our CGT (default Settings(): 2x2 packets unrolled in one lane); our
single-ray 3D-DDA over the sphere-center grid and over the standard grid; Mitsuba 3's
``ray_intersect_preliminary`` on the same primary rays (one ``ellipsoids`` shape, extent
1.0, Embree BVH); a full Mitsuba render (``mi.render``, 1 spp at pixel centres, ``direct``
integrator with one emitter sample and no BSDF sample, a diffuse 0.8 grey BSDF and a point
light at the camera: primary visibility, one shadow ray per hit, Lambertian headlight
shading); and OVITO's Tachyon and OSPRay renderers (when the ``ovito`` package and a
Vulkan loader are present) with anti-aliasing, shadows and ambient occlusion off.
"""

from __future__ import annotations

import statistics
import time
import warnings
from typing import Any

import drjit as dr
import numpy as np
from common import compile_ms, time_ms
from paper_values import TABLE_X
from tables import Mode, camera_for, datasets, fps, frame_ms, parse_mode, write_table

from cgt_drjit.camera import Camera
from cgt_drjit.mitsuba_scene import ensure_variant
from cgt_drjit.particles import ParticleSet
from cgt_drjit.render import Settings, grid_for_method

# Mitsuba's ellipsoids BVH builds at ~1 M particles/s on 2 cores, so even BulletTorso
# (34.9 M) stays within a minute or two; above this count the Mitsuba rows are skipped.
MITSUBA_MAX_PARTICLES = 40_000_000
# OVITO prepares its renderer's scene in every render_image call (Tachyon: ~2 s a frame per
# million particles on 2 cores), so BulletTorso would take minutes a frame and several GB;
# above this count its rows are skipped.
OVITO_MAX_PARTICLES = 10_000_000
OVITO_SLOW_MS = 5_000.0  # a warm-up frame slower than this: time one frame, not ``repeats``
ABSENT = "n/a"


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


def mitsuba_times(ps: ParticleSet, camera: Camera, repeats: int) -> dict[str, Any]:
    """Scene build ms, ray_intersect_preliminary ms on our rays, and mi.render ms."""
    if ps.n > MITSUBA_MAX_PARTICLES:
        return {"skipped": f"{ps.n:,} particles > {MITSUBA_MAX_PARTICLES:,}"}
    mi = ensure_variant()
    start = time.perf_counter()
    scene = mi.load_dict(mitsuba_scene_dict(ps, camera))
    build_ms = (time.perf_counter() - start) * 1e3
    rays = camera.generate_rays("scanline")
    o = [mi.Float(rays.o[i].numpy()) for i in range(3)]
    d = [mi.Float(rays.d[i].numpy()) for i in range(3)]
    ray = mi.Ray3f(mi.Point3f(*o), mi.Vector3f(*d))
    dr.eval(ray)

    def intersect() -> tuple:
        pi = scene.ray_intersect_preliminary(ray)
        return pi.t, pi.prim_index

    def full_render() -> Any:
        return mi.render(scene, spp=1)

    prelim_compile_ms, _ = compile_ms(intersect)
    prelim = time_ms(intersect, repeats=repeats, warmup=1)
    render_compile_ms, _ = compile_ms(full_render)
    full = time_ms(full_render, repeats=repeats, warmup=1)
    hit_pixels = int(dr.count(dr.isfinite(scene.ray_intersect_preliminary(ray).t))[0])
    return {"build_ms": build_ms, "preliminary_ms": prelim["median_ms"],
            "preliminary_compile_ms": prelim_compile_ms, "render_ms": full["median_ms"],
            "render_compile_ms": render_compile_ms, "hit_pixels": hit_pixels}  # fmt: skip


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


def ovito_times(ps: ParticleSet, camera: Camera, repeats: int) -> dict[str, Any]:
    """Median ms of Viewport.render_image with Tachyon and OSPRay (after a warm-up)."""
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
    out: dict[str, Any] = {}
    try:
        for name, renderer in renderers.items():
            samples: list[float] = []
            while len(samples) < repeats + 1:  # the first frame is a warm-up
                start = time.perf_counter()
                viewport.render_image(size=size, renderer=renderer, background=(1, 1, 1))
                samples.append((time.perf_counter() - start) * 1e3)
                if samples[0] > OVITO_SLOW_MS and len(samples) == 2:
                    break  # slow frames: one timed frame is enough
            out[f"{name}_ms"] = statistics.median(samples[1:])
            out[f"{name}_first_ms"] = samples[0]
            out[f"{name}_frames"] = len(samples) - 1
    finally:
        pipeline.remove_from_scene()
    return out


def measure(name: str, ps: ParticleSet, mode: Mode, ovito_ok: bool) -> dict[str, Any]:
    """Every method's frame ms for one dataset (grids freed before the peers build theirs)."""
    camera = camera_for(ps, mode.size)
    result: dict[str, Any] = {"dataset": name, "particles": ps.n}
    grid = grid_for_method("cgt").build(ps)
    result["cgt_ms"], _ = frame_ms(grid, camera, Settings(), mode.repeats)
    result["single_sc_ms"], _ = frame_ms(grid, camera, Settings(method="single"), mode.repeats)
    del grid
    grid = grid_for_method("standard").build(ps)
    result["single_std_ms"], _ = frame_ms(grid, camera, Settings(method="single"), mode.repeats)
    del grid
    result["mitsuba"] = mitsuba_times(ps, camera, mode.repeats)
    result["ovito"] = ovito_times(ps, camera, mode.repeats) if ovito_ok else {}
    return result


def fps_or_absent(times: dict[str, Any], key: str) -> float | str:
    return fps(times[key]) if key in times else ABSENT


def main() -> None:
    mode = parse_mode(__doc__.splitlines()[0])
    ovito_ok, ovito_note = ovito_status()
    print("OVITO:", ovito_note, flush=True)
    results, rows = [], []
    for name, ps in datasets(mode):
        r = measure(name, ps, mode, ovito_ok)
        results.append(r)
        best_single = min(r["single_sc_ms"], r["single_std_ms"])
        p_cgt, p_rtrt, p_gpu = TABLE_X[name]
        rows.append([name, ps.n, fps(r["cgt_ms"]), fps(r["single_sc_ms"]),
                     fps(r["single_std_ms"]), best_single / r["cgt_ms"],
                     fps_or_absent(r["mitsuba"], "preliminary_ms"),
                     fps_or_absent(r["mitsuba"], "render_ms"),
                     fps_or_absent(r["ovito"], "tachyon_ms"),
                     fps_or_absent(r["ovito"], "ospray_ms"),
                     p_cgt, p_rtrt, p_gpu, p_cgt / p_rtrt])  # fmt: skip
        print(name, " ".join(f"{v:.1f}" if isinstance(v, float) else str(v) for v in rows[-1]),
              flush=True)  # fmt: skip
    header = ["dataset", "particles", "CGT fps", "single-ray fps (sphere-center grid)",
              "single-ray fps (standard grid)", "CGT / best single-ray",
              "Mitsuba ray_intersect_preliminary fps", "Mitsuba render fps",
              "OVITO Tachyon fps", "OVITO OSPRay fps", "paper CGT fps",
              "paper RTRT single-ray fps", "paper GPU impostors fps",
              "paper CGT / RTRT"]  # fmt: skip
    skipped = [f"{r['dataset']}: Mitsuba {r['mitsuba']['skipped']}" for r in results
               if "skipped" in r["mitsuba"]] + [
        f"{r['dataset']}: OVITO {r['ovito']['skipped']}" for r in results
        if "skipped" in r.get("ovito", {})]  # fmt: skip
    reading = (
        "Every column renders the same particles from the same camera at the same size on "
        "all cores. CGT and our single-ray 3D-DDA time trace + shading + image scatter "
        "(Lambertian headlight); 'CGT / best single-ray' is the speed-up over the faster "
        "of the two single-ray grids, our analog of the paper's CGT over RTRT (the paper's "
        "1.35-14.48x). Mitsuba's ray_intersect_preliminary is its traversal alone on the "
        "same primary rays (Embree BVH over one ellipsoids shape, extent 1.0); the Mitsuba "
        "render is mi.render at 1 spp (pixel centres) with the direct integrator (1 emitter "
        "sample, 0 BSDF samples), a diffuse 0.8 grey BSDF and a point light at the camera: "
        "primary visibility plus one shadow ray per hit and film accumulation, so it does "
        "more than our frame. OVITO: "
        + (
            f"{ovito_note}; Viewport.render_image with Tachyon (anti-aliasing, shadows and "
            "ambient occlusion off, direct light on) and OSPRay (1 sample per pixel, 1 "
            "refinement pass, denoiser off), wall ms of the whole call, which includes "
            "OVITO's per-call scene preparation (it grows with the particle count), the "
            "first call discarded (one timed frame where it took "
            f"over {OVITO_SLOW_MS / 1e3:.0f} s)."
            if ovito_ok
            else f"absent: {ovito_note}."
        )
        + " The paper's GPU column is a 2006 GeForce 7800 GT impostor renderer; it cannot "
        "be rerun, and is quoted for reference."
        + (" Skipped: " + "; ".join(skipped) + "." if skipped else "")
    )
    write_table(10, "comparison with other particle renderers", header, rows, mode,
                {"image": f"{mode.size}^2", "CGT": "Settings() (2x2 unrolled)",
                 "single-ray": "Settings(method='single')",
                 "Mitsuba": "llvm_ad_rgb, ellipsoids extent 1.0, direct, 1 spp",
                 "repeats": mode.repeats}, reading, "all cores",
                {"results": results, "ovito": {"available": ovito_ok, "note": ovito_note},
                 "skipped": skipped})  # fmt: skip


if __name__ == "__main__":
    main()
