"""What every table script shares: datasets at the chosen size, cameras, timed frames,
thread control, and writing ``paper_tables/tableNN.{md,json}`` with the machine.

``--quick`` shrinks every dataset (``QUICK_SCALE``) and the images, so that all ten
tables run in a few minutes; full mode uses the paper's particle counts (BulletTorso's
34.9 M included) and 1024^2 images.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
from collections.abc import Iterator
from dataclasses import dataclass

import drjit as dr
from common import TABLES, machine_info, machine_markdown, markdown_table, write_json
from paper_values import DATASETS, PAPER_MACHINE

from cgt_drjit.camera import Camera
from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.particles import ParticleSet
from cgt_drjit.render import Frame, Settings, render

QUICK_SCALE = {"Cylinder": 0.05, "JP8": 0.02, "Bullet": 0.01, "Thunder": 0.01, "Foam": 0.003,
               "BulletTorso": 0.0006}  # fmt: skip
QUICK_SIZE = 256


@dataclass
class Mode:
    """Full (the paper's sizes) or quick (a smoke test of every table)."""

    quick: bool
    repeats: int

    @property
    def size(self) -> int:
        return QUICK_SIZE if self.quick else 1024

    def scale(self, dataset: str) -> float:
        return QUICK_SCALE[dataset] if self.quick else 1.0


def parse_mode(description: str) -> Mode:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--quick", action="store_true", help="small scales, a few seconds")
    parser.add_argument("--repeats", type=int, default=None, help="timed frames per figure")
    args = parser.parse_args()
    return Mode(quick=args.quick, repeats=args.repeats or 3)


def datasets(mode: Mode, names: tuple[str, ...] = DATASETS) -> Iterator[tuple[str, ParticleSet]]:
    """(name, particles) of each dataset at the mode's scale, one at a time (memory)."""
    for name in names:
        yield name, make_dataset(name, scale=mode.scale(name))


def camera_for(particles: ParticleSet, size: int) -> Camera:
    """The tables' camera: auto-framed, the default view, square image."""
    return Camera.auto_frame(*particles.bounds, size, size)


def paper_settings(**changes: object) -> Settings:
    """The paper's configuration (8x8 packets, Lambertian headlight), with changes."""
    base = {"packet": 8, "unroll": 2}
    base.update(changes)
    return Settings(**base)


def frame_ms(grid: SphereCenterGrid | StandardGrid, camera: Camera, settings: Settings,
             repeats: int) -> tuple[float, Frame]:  # fmt: skip
    """Median render ms of ``repeats`` frames after two warm-up frames (the first compiles,
    the second still pays first-touch costs of freshly allocated buffers)."""
    render(grid, camera, settings)
    render(grid, camera, settings)
    frames = [render(grid, camera, settings) for _ in range(repeats)]
    return statistics.median(f.render_ms for f in frames), frames[-1]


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
) -> None:
    """paper_tables/tableNN.md (our numbers beside the paper's) and tableNN.json."""
    info = machine_info()
    stem = f"table{number:02d}"
    payload = {"table": number, "title": title, "quick": mode.quick, "machine": info,
               "threads": threads_used, "settings": settings, "header": header, "rows": rows,
               **(extra or {})}  # fmt: skip
    write_json(TABLES / f"{stem}.json", payload)
    md = [f"# Table {roman(number)}: {title}", "",
          ("**Quick mode** (small scales, a smoke test; not comparable to the paper). "
           if mode.quick else ""),
          machine_markdown(info), f"Threads: {threads_used}.",
          f"Paper machine: {PAPER_MACHINE}.", "",
          "Settings: " + ", ".join(f"{k} = {v}" for k, v in settings.items()) + ".", "",
          markdown_table(header, rows), "", "## Reading", "", reading]  # fmt: skip
    (TABLES / f"{stem}.md").write_text("\n".join(line for line in md) + "\n")
    print(f"wrote paper_tables/{stem}.md")


def roman(n: int) -> str:
    return ["", "I", "II", "III", "IV", "V", "VI", "VII", "VIII", "IX", "X"][n]
