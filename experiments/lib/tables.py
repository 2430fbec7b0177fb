"""What every table script shares: datasets at the chosen size, cameras, timed frames,
thread control, and writing ``paper_tables/tableNN.{md,json}`` with the machine.

``--quick`` shrinks every dataset (``QUICK_SCALE``) and the images, so that all ten
tables run in a few minutes; full mode uses the paper's particle counts (BulletTorso's
34.9 M included) and 1024^2 images. Both time ``REPEATS`` (7) frames per figure after
``WARMUP`` (2) untimed ones unless ``--repeats`` says otherwise; the configurations a
table compares are timed round-robin in one loop (``frames_ms``).
"""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

import drjit as dr

from cgt_drjit.camera import Camera, Rays
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.grid.particle_data import upload_records
from cgt_drjit.grid.phases import PhaseTimer
from cgt_drjit.particles import ParticleSet
from cgt_drjit.render import Frame, Settings, _scatter_image, render, shade_hits, trace

from .common import (
    REPEATS,
    TABLES,
    WARMUP,
    Spread,
    interleave,
    machine_info,
    machine_markdown,
    markdown_table,
    timing_note,
    write_json,
)
from .paper_values import DATASETS, PAPER_MACHINE

QUICK_SCALE = {"Cylinder": 0.05, "JP8": 0.02, "Bullet": 0.01, "Thunder": 0.01, "Foam": 0.003,
               "BulletTorso": 0.0006}  # fmt: skip
QUICK_SIZE = 256


@dataclass
class Mode:
    """Full (the paper's sizes) or quick (a smoke test of every table)."""

    quick: bool
    repeats: int
    args: argparse.Namespace | None = None  # the script's own options, if it added any

    @property
    def size(self) -> int:
        return QUICK_SIZE if self.quick else 1024

    def scale(self, dataset: str) -> float:
        return QUICK_SCALE[dataset] if self.quick else 1.0


def parse_mode(
    description: str, add_arguments: Callable[[argparse.ArgumentParser], None] | None = None
) -> Mode:
    """--quick and --repeats (and the script's own options, via ``add_arguments``)."""
    parser = argparse.ArgumentParser(description=description)
    if add_arguments is not None:
        add_arguments(parser)
    parser.add_argument("--quick", action="store_true", help="small scales, a few seconds")
    parser.add_argument("--repeats", type=int, default=REPEATS,
                        help=f"timed frames per figure (default {REPEATS})")  # fmt: skip
    args = parser.parse_args()
    return Mode(quick=args.quick, repeats=args.repeats, args=args)


def bench_scene(doc: str, dataset: str = "jp8", quick_scale: float = 0.05
                ) -> tuple[argparse.Namespace, ParticleSet, SphereCenterGrid, Camera]:  # fmt: skip
    """The set-up of a one-scene benchmark: ``--repeats`` and ``--quick``; ``dataset`` at full
    scale and 1024^2 (or ``quick_scale`` and 256^2), its grid and the tables' camera."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=REPEATS)
    parser.add_argument("--quick", action="store_true", help="small scene and image")
    args = parser.parse_args()
    scale, args.size = (quick_scale, QUICK_SIZE) if args.quick else (1.0, 1024)
    ps = make_dataset(dataset, scale=scale)
    return args, ps, SphereCenterGrid.build(ps), camera_for(ps, args.size)


def datasets(mode: Mode, names: tuple[str, ...] = DATASETS) -> Iterator[tuple[str, ParticleSet]]:
    """(name, particles) of each dataset at the mode's scale, one at a time (memory)."""
    for name in names:
        yield name, make_dataset(name, scale=mode.scale(name))


def framed_datasets(mode: Mode, names: tuple[str, ...] = DATASETS
                    ) -> Iterator[tuple[str, ParticleSet, SphereCenterGrid, Camera]]:  # fmt: skip
    """(name, particles, sphere-center grid, the tables' camera) of each dataset at the
    mode's scale, one dataset alive at a time (the caller drops its references at the end
    of its loop)."""
    for name in names:
        ps = make_dataset(name, scale=mode.scale(name))
        grid = SphereCenterGrid.build(ps)
        yield name, ps, grid, camera_for(ps, mode.size)
        del ps, grid


def camera_for(particles: ParticleSet, size: int) -> Camera:
    """The tables' camera: auto-framed, the default view, square image."""
    return Camera.auto_frame(*particles.bounds, size, size)


Grid = SphereCenterGrid | StandardGrid


def frames_ms(configs: Mapping[str, tuple[Grid, Camera, Settings]],
              repeats: int) -> tuple[dict[str, Spread], dict[str, Frame]]:  # fmt: skip
    """Render ms of every configuration (label -> grid, camera, settings), round-robin in
    one loop: ``WARMUP`` untimed frames each, then ``repeats`` timed rounds. Each ms is the
    render's own ``render_ms`` (trace + shading + image scatter, evaluated and synced).
    Returns the Spreads and each configuration's last frame."""
    last: dict[str, Frame] = {}

    def run(label: str) -> Callable[[], float]:
        grid, camera, settings = configs[label]

        def once() -> float:
            last[label] = render(grid, camera, settings)
            return last[label].render_ms

        return once

    times = interleave({label: run(label) for label in configs}, repeats, WARMUP)
    return times, last


def rays_frame(grid: Grid, rays: Rays, settings: Settings) -> Callable[[], float]:
    """A frame like ``render``'s (trace + shading + image scatter, timed after eval + sync)
    on given rays, e.g. scanline-ordered ones for a method that accepts any lane order."""
    n_pixels = rays.width * rays.height

    def once() -> float:
        dr.sync_thread()
        start = time.perf_counter()
        hits = trace(grid, rays.o, rays.d, rays.valid, settings)
        rgb = shade_hits(grid, hits, rays.o, rays.d, settings)
        dr.eval(_scatter_image(rays.pixel, rays.valid, n_pixels, rgb, hits))
        dr.sync_thread()
        return (time.perf_counter() - start) * 1e3

    return once


def frame_ms(grid: Grid, camera: Camera, settings: Settings,
             repeats: int) -> tuple[Spread, Frame]:  # fmt: skip
    """Render ms of one configuration alone (``frames_ms`` of one entry)."""
    times, last = frames_ms({"frame": (grid, camera, settings)}, repeats)
    return times["frame"], last["frame"]


GridClass = type[SphereCenterGrid] | type[StandardGrid]


def time_builds(classes: Mapping[str, GridClass], ps: ParticleSet, repeats: int,
                **grid_args: object) -> dict[str, dict[str, object]]:  # fmt: skip
    """Build times of several grid classes, interleaved build by build, one grid alive.

    Each build starts from the particle records already in Dr.Jit memory (the upload is
    timed apart), one untimed warm-up build per class compiles the kernels, then
    ``repeats`` rounds build each class once (the first class alternating), each grid
    released before the next (as a time series rebuilding per frame does). Per class:
    ``total`` (a Spread of the build ms), ``phases`` of the median build (so they add up
    to the median total; the phases' own ranges are in ``phase_ranges``), ``prepare`` (a
    Spread of the host side a build from particles adds, timed warm in every round: the
    class's bounds, the layout, the records' upload), ``whole`` (prepare + build, round by
    round), ``upload_ms`` (the first upload, with its compilation), ``dims``,
    ``bytes_per_particle`` and for the standard grid ``refs_per_particle``.
    """
    dr.sync_thread()
    start = time.perf_counter()
    records = upload_records(ps)
    dr.eval(records)
    dr.sync_thread()
    upload_ms = (time.perf_counter() - start) * 1e3
    layouts = {name: cls.prepare(ps, records=records, **grid_args)[0]
               for name, cls in classes.items()}  # fmt: skip
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in classes}
    prepared: dict[str, list[float]] = {name: [] for name in classes}
    out: dict[str, dict[str, object]] = {}

    def prepare(name: str) -> float:
        """The host side of a build from particles (``GridBase.build``'s prepare_ms)."""
        timer = PhaseTimer()
        timer.start()
        classes[name].prepare(ps, **grid_args)
        timer.stop("prepare")
        return timer.ms["prepare"]

    def build(name: str) -> SphereCenterGrid | StandardGrid:
        return classes[name].build_from_records(records, layouts[name], ps.n, ps.r_max,
                                                ps.attribute_names)  # fmt: skip

    for name in classes:
        grid = build(name)  # warm-up: compiles the kernels
        out[name] = {"dims": "x".join(map(str, layouts[name].dims)), "upload_ms": upload_ms,
                     "bytes_per_particle": grid.memory_bytes / ps.n,
                     "warmup_ms": grid.build_ms}  # fmt: skip
        if isinstance(grid, StandardGrid):
            out[name]["refs_per_particle"] = grid.n_refs / ps.n
        del grid
    names = list(classes)
    for i in range(repeats):
        for k in range(len(names)):
            name = names[(i + k) % len(names)]
            prepared[name].append(prepare(name))
            grid = build(name)
            runs[name].append(dict(grid.phase_ms))
            del grid
    for name, phase_runs in runs.items():
        totals = [sum(r.values()) for r in phase_runs]
        order = sorted(range(len(totals)), key=totals.__getitem__)
        median_run = phase_runs[order[len(order) // 2]]
        out[name]["total"] = Spread(totals)
        out[name]["prepare"] = Spread(prepared[name])
        out[name]["whole"] = Spread([a + b for a, b in zip(prepared[name], totals, strict=True)])
        out[name]["phases"] = dict(median_run)
        out[name]["phase_ranges"] = {p: [min(r[p] for r in phase_runs),
                                         max(r[p] for r in phase_runs)]
                                     for p in median_run}  # fmt: skip
    return out


@contextlib.contextmanager
def threads(n: int | None) -> Iterator[None]:
    """Run with Dr.Jit's thread count set to ``n`` (None: all cores), then restore it."""
    before = dr.thread_count()
    if n is not None:
        dr.set_thread_count(n)
    try:
        yield
    finally:
        dr.set_thread_count(before)


def fps(ms: float) -> float:
    """Frames per second of a frame time (a Spread stays a Spread: fps of every sample)."""
    if isinstance(ms, Spread):
        return ms.map(fps)
    return 1e3 / ms if ms > 0 else float("inf")


def write_table(
    number: int,
    title: str,
    header: list[str],
    rows: list[list[object]],
    mode: Mode,
    settings: dict[str, object],
    reading: str,
    threads_used: str,
    extra: dict[str, object] | None = None,
    warmup: int = WARMUP,
) -> None:
    """paper_tables/tableNN.md (our numbers beside the paper's) and tableNN.json.

    A Spread cell prints as "median (min-max)"; the JSON rows hold the medians, and
    ``ranges`` / ``compile_ms`` (same shape as the rows, null elsewhere) the min-max and
    the JIT compile ms of each measured cell.
    """
    info = machine_info()
    stem = f"table{number:02d}"
    ranges = [[[v.lo, v.hi] if isinstance(v, Spread) else None for v in row] for row in rows]
    compiled = [[v.compile_ms if isinstance(v, Spread) else None for v in row] for row in rows]
    payload = {"table": number, "title": title, "quick": mode.quick, "machine": info,
               "threads": threads_used, "settings": settings, "repeats": mode.repeats,
               "warmup": warmup, "header": header,
               "rows": [[float(v) if isinstance(v, Spread) else v for v in row] for row in rows],
               "ranges": ranges, "compile_ms": compiled, **(extra or {})}  # fmt: skip
    compile_values = [c for row in compiled for c in row if c is not None]
    compile_line = (f" JIT compile of the first warm-up frame: {min(compile_values):.1f}-"
                    f"{max(compile_values):.1f} ms per configuration (not in the times)."
                    if compile_values else "")  # fmt: skip
    write_json(TABLES / f"{stem}.json", payload)
    md = [f"# Table {roman(number)}: {title}", "",
          ("**Quick mode** (small scales, a smoke test; not comparable to the paper). "
           if mode.quick else ""),
          machine_markdown(info), f"Threads: {threads_used}.",
          f"Paper machine: {PAPER_MACHINE}.", "",
          "Settings: " + ", ".join(f"{k} = {v}" for k, v in settings.items()) + ".", "",
          markdown_table(header, rows), "", timing_note(mode.repeats, warmup) + compile_line, "",
          "## Reading", "", reading]  # fmt: skip
    (TABLES / f"{stem}.md").write_text("\n".join(line for line in md) + "\n")
    print(f"wrote paper_tables/{stem}.md")


def roman(n: int) -> str:
    return ["", "I", "II", "III", "IV", "V", "VI", "VII", "VIII", "IX", "X"][n]
