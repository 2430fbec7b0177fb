"""Time-varying data: render a TimeSeries frame by frame, rebuilding the grid every step.

As in the paper, no per-step structure is kept: each frame loads its step, builds the
sphere-center grid, renders and lets both go. Loading step k+1 (file parsing or
procedural generation, host work) runs on a background thread while step k renders.
Colours keep their meaning across frames: a colour map's range is fixed from the first
frame unless the settings give one. A step without particles (EmptyStepError, e.g. a
granular pour before its first insertion) becomes a background frame with a note.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from .camera import Camera
from .grid import DEFAULT_LAMBDA, DEFAULT_MACROCELL, SphereCenterGrid
from .particles import EmptyStepError, ParticleSet, TimeSeries
from .render import Frame, Settings, empty_frame, render


@dataclass
class PlaybackFrame:
    """One rendered step and where its time went (ms)."""

    step: int
    time: float
    particles: int
    frame: Frame
    load_ms: float  # time the render loop waited for the step (0 when prefetched in time)
    build_ms: float  # the whole grid build from the step's particles (GridBase.total_ms)
    render_ms: float
    note: str | None = None  # why the frame is empty, when it is

    @property
    def frame_ms(self) -> float:
        """Build plus render: the cost of a new time step on screen."""
        return self.build_ms + self.render_ms


def parse_frames(text: str, count: int) -> range:
    """``a:b[:step]`` (Python slice syntax, b exclusive, blanks allowed) as a range of steps."""
    parts = text.split(":")
    if not 1 <= len(parts) <= 3:
        raise ValueError(f"--frames {text!r}: expected a:b[:step]")
    try:
        numbers = [int(p) if p.strip() else None for p in parts]
    except ValueError:
        raise ValueError(f"--frames {text!r}: expected integers a:b[:step]") from None
    if len(numbers) == 1:
        numbers = [numbers[0], None if numbers[0] is None else numbers[0] + 1]
    if len(numbers) == 3 and numbers[2] is not None and numbers[2] <= 0:
        raise ValueError(f"--frames {text!r}: the step must be positive")
    steps = range(count)[slice(*numbers)]
    if len(steps) == 0:
        raise ValueError(f"--frames {text!r}: no step of the {count} in the series")
    return steps


def play(
    series: TimeSeries,
    settings: Settings,
    camera: Camera | Callable[[ParticleSet], Camera],
    steps: Sequence[int] | None = None,
    lambda_: float = DEFAULT_LAMBDA,
    macrocell: int = DEFAULT_MACROCELL,
    prefetch: bool = True,
) -> Iterator[PlaybackFrame]:
    """Render ``steps`` of ``series`` one after another (a generator: one frame at a time).

    ``camera`` is fixed, or a function of the step's particles (per-frame framing).
    Each frame is rendered with the one before as ``previous``, so that with
    ``settings.lane_order == "work"`` a step's packets are ordered by the last step's work.
    """
    steps = list(range(len(series)) if steps is None else steps)
    if not steps:
        return
    pool = ThreadPoolExecutor(max_workers=1) if prefetch else None
    pending = pool.submit(series.__getitem__, steps[0]) if pool else None
    frame = None  # the last rendered frame: ``previous`` of the next render
    fixed, last_camera = False, None
    try:
        for n, k in enumerate(steps):
            start = time.perf_counter()
            try:
                particles = pending.result() if pool else series[k]
            except EmptyStepError as exc:
                particles, note = None, str(exc)
            load_ms = (time.perf_counter() - start) * 1e3
            if pool and n + 1 < len(steps):
                pending = pool.submit(series.__getitem__, steps[n + 1])
            if particles is None:
                if last_camera is None and callable(camera):
                    continue  # no camera yet: nothing framed, nothing to show
                cam = last_camera if callable(camera) else camera
                yield PlaybackFrame(k, float(series.times[k]), 0, empty_frame(cam, settings),
                                    load_ms, 0.0, 0.0, note)  # fmt: skip
                continue
            if not fixed:
                settings, fixed = _fix_colour_range(settings, particles), True
            cam = camera(particles) if callable(camera) else camera
            last_camera = cam
            grid = SphereCenterGrid.build(particles, lambda_, macrocell)
            frame = render(grid, cam, settings, frame)
            yield PlaybackFrame(
                step=k,
                time=float(series.times[k]),
                particles=particles.n,
                frame=frame,
                load_ms=load_ms,
                build_ms=grid.total_ms,
                render_ms=frame.render_ms,
            )
            del grid, particles
    finally:
        if pool:
            pool.shutdown(wait=True, cancel_futures=True)


def _fix_colour_range(settings: Settings, particles: ParticleSet) -> Settings:
    """The first frame's attribute range, so that a colour means one value in every frame."""
    if settings.attribute is None or settings.value_range is not None:
        return settings
    values = particles.attribute(settings.attribute)
    return replace(settings, value_range=(float(np.min(values)), float(np.max(values))))
