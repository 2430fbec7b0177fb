"""``cgt-render SCENE``: one image (or timed frames) of one step."""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from .checks import check_grid
from .parser import UsageError
from .scene_inputs import load_particles, make_camera, make_settings, note_camera_inside


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Load, build, render and write one image.

    By default everything happens once: one grid build and one frame, JIT compilation
    included (its share is read off Dr.Jit's kernel history). ``--repeat R`` or
    ``--timing-json`` measure instead: the grid is built twice (the first compiles) and
    a warm-up frame precedes R timed ones, so build_ms and render_ms are run time only.
    """
    import drjit as dr

    from ..progress import progress
    from ..render import Settings, grid_for_method, render

    with progress(f"cgt-render: loading {args.scene}"):
        t0 = time.perf_counter()
        particles = load_particles(args)
        load_ms = (time.perf_counter() - t0) * 1e3
    camera = make_camera(args, particles)
    settings = make_settings(args, particles, camera)
    if args.save_camera is not None:
        camera.save(args.save_camera)
    timed = args.timing_json or args.repeat is not None

    grid_type = grid_for_method(args.method)
    check_grid(grid_type, particles, args)
    note_camera_inside(camera, particles)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    with progress("cgt-render: building the grid"):
        dr.kernel_history()
        grid = grid_type.build(particles, args.lambda_, args.macrocell)
        build_compile_ms = _compile_ms(dr.kernel_history((dr.KernelType.JIT,)))
        if timed:  # the first build compiled the kernels; time a second one
            grid = grid_type.build(particles, args.lambda_, args.macrocell)
    dr.kernel_history()
    frame = render(grid, camera, settings)  # the warm-up when timed, else the frame
    compile_ms = _compile_ms(dr.kernel_history((dr.KernelType.JIT,)))
    first_ms = frame.render_ms
    times = [first_ms]
    if timed:
        times = []
        for _ in range(args.repeat or 1):
            frame = render(grid, camera, settings)
            times.append(frame.render_ms)
    later = dr.kernel_history((dr.KernelType.JIT,))
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    recompiled = sum(1 for k in later if not k.get("cache_hit") or k.get("cache_disk"))
    stats: dict[str, int] = {}
    if args.stats or args.timing_json:
        stats = render(grid, camera, Settings(**{**vars(settings), "stats": True})).stats

    hit_pixels = int(frame.hit.sum())
    if hit_pixels == 0:
        from ..scene_options import nothing_hit_reason

        print(f"cgt-render: warning: 0 of {camera.width * camera.height:,} pixels hit a "
              f"particle: {nothing_hit_reason(particles, camera, settings.cull)}",
              file=sys.stderr)  # fmt: skip
    out = args.out
    if out is None and not args.timing_json:
        from ..scene_options import default_output

        out = default_output(args.scene)
    if out is not None:
        write_image(out, frame, args, particles, settings)
    summary = grid.summary()
    return {
        "scene": str(args.scene),
        "particles": particles.n,
        "method": args.method,
        "packet": settings.packet,
        "unroll": settings.unroll,
        "projection": camera.projection,
        "culling": settings.culling,
        "ao": settings.ao,
        "width": camera.width,
        "height": camera.height,
        "rays": camera.width * camera.height,
        "timed": bool(timed),
        "load_ms": load_ms,
        "build_ms": grid.total_ms,  # from the particles: bounds, upload, then the phases
        "build_prepare_ms": grid.prepare_ms,
        "build_phase_ms": grid.phase_ms,
        "build_compile_ms": build_compile_ms,
        "compile_ms": compile_ms,
        "warmup_ms": first_ms if timed else None,
        "render_ms": statistics.median(times),
        "render_ms_all": times,
        "kernels_compiled_after_warmup": recompiled if timed else None,
        "hit_pixels": hit_pixels,
        "grid": summary,
        "memory_bytes": summary["memory_bytes"],
        "stats": stats,
        "threads": dr.thread_count(),
        "out": str(out) if out else None,
    }


def write_image(out: Path, frame, args: argparse.Namespace, particles, settings) -> None:
    """The frame as PNG (alpha with --transparent, a key with --colorbar) or EXR."""
    from ..image_io import srgb8_pixels, write_exr, write_png8

    if out.suffix.lower() != ".png":
        write_exr(out, frame.rgb, frame.hit.astype("float32"), frame.depth, frame.normal,
                  frame.ids, ao=frame.ao)  # fmt: skip
        return
    pixels = srgb8_pixels(frame.rgb, frame.hit if args.transparent else None)
    if args.colorbar:
        import numpy as np

        from ..legend import LegendError, attach
        from ..scene_options import key_strip

        if settings.attribute is None:
            print("cgt-render: note: --colorbar without --attr: there is nothing to explain",
                  file=sys.stderr)  # fmt: skip
        else:
            try:
                strip = key_strip(particles, settings.attribute, settings.colormap,
                                  settings.value_range, pixels.shape[0])  # fmt: skip
            except LegendError as exc:
                raise UsageError(str(exc)) from None
            if pixels.shape[2] == 3:
                pixels = np.concatenate(
                    [pixels, np.full((*pixels.shape[:2], 1), 255, np.uint8)], axis=-1
                )
            pixels = attach(pixels, strip, args.transparent)
    write_png8(out, pixels)


def _compile_ms(history: list[dict]) -> float:
    """JIT code generation + LLVM compile ms of the kernels in a history."""
    return sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0) for k in history)
