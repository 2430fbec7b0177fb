"""The data a viewer shows: one scene or a time series, with one grid per time step.

A step's sphere-center grid is built the first time a frame of that step is rendered and
kept while the step is on screen (a small LRU, so that two tabs on two steps do not
rebuild each other's grid every frame); changing the camera, colours, ranges or lights
never rebuilds it. While a series plays, the next step is loaded on a background thread.
The attribute bounds, the mean radius (the scale of the AO distance), the bounding box
and the auto-placed area light come from the first step, so a colour and a slider
position mean the same value on every step.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..grid import DEFAULT_LAMBDA, DEFAULT_MACROCELL, SphereCenterGrid
from ..particles import ParticleSet, TimeSeries
from .state import Limits

GRID_CACHE = 2  # grids kept (steps)


@dataclass
class StepGrid:
    """A step's grid and what its build cost (build_ms is 0 when it came from the cache)."""

    step: int
    grid: SphereCenterGrid
    particles: int
    build_ms: float
    load_ms: float


@dataclass(eq=False)
class SceneSource:
    """A TimeSeries (one step for a single scene) with per-step grids built on demand."""

    series: TimeSeries
    name: str
    lambda_: float = DEFAULT_LAMBDA
    macrocell: int = DEFAULT_MACROCELL

    def __post_init__(self) -> None:
        series = self.series
        first = series[0]
        self.bounds = tuple(np.asarray(b, dtype=float) for b in first.bounds)
        self.limits = Limits(
            {n: _bounds(first.attribute(n)) for n in first.attribute_names},
            len(series),
            _mean_radius(first),
        )
        self.first_count = first.n
        self._grids: OrderedDict[int, StepGrid] = OrderedDict()
        self._loaded: dict[int, ParticleSet] = {0: first}
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="cgt-view-load")
        self._pending: dict[int, Future] = {}
        self._lock = threading.Lock()

    @classmethod
    def single(cls, particles: ParticleSet, name: str, **kwargs) -> SceneSource:
        """A one-step source holding ``particles`` in memory."""
        return cls(TimeSeries([lambda: particles], source=particles.source), name, **kwargs)

    @property
    def steps(self) -> int:
        return len(self.series)

    def grid(self, step: int) -> StepGrid:
        """The grid of ``step`` (built now unless cached). Call from the render thread."""
        cached = self._grids.get(step)
        if cached is not None:
            self._grids.move_to_end(step)
            return StepGrid(step, cached.grid, cached.particles, 0.0, 0.0)
        start = time.perf_counter()
        particles = self._particles(step)
        load_ms = (time.perf_counter() - start) * 1e3
        grid = SphereCenterGrid.build(particles, self.lambda_, self.macrocell)
        entry = StepGrid(step, grid, particles.n, grid.total_ms, load_ms)
        self._grids[step] = entry
        while len(self._grids) > GRID_CACHE:
            self._grids.popitem(last=False)
        return entry

    def prefetch(self, step: int) -> None:
        """Start loading ``step`` on the background thread (a no-op if loaded or cached)."""
        if not 0 <= step < self.steps:
            return
        with self._lock:
            if step in self._grids or step in self._loaded or step in self._pending:
                return
            self._pending[step] = self._pool.submit(self.series.__getitem__, step)

    def _particles(self, step: int) -> ParticleSet:
        with self._lock:
            if step in self._loaded:
                return self._loaded.pop(step) if step else self._loaded[0]
            pending = self._pending.pop(step, None)
        return pending.result() if pending is not None else self.series[step]

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def _bounds(values: np.ndarray) -> tuple[float, float]:
    lo, hi = float(np.min(values)), float(np.max(values))
    return (lo, hi) if hi > lo else (lo, lo + 1.0)


def _mean_radius(particles: ParticleSet) -> float:
    """Mean radius in float64 (1 for a step without particles)."""
    if particles.n == 0:
        return 1.0
    return float(np.mean(np.asarray(particles.radii, dtype=np.float64)))
