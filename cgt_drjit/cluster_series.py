"""A long time series over a Dask distributed cluster: one task a frame.

Frames of a series are independent once the camera and the colour range are fixed, so
they are tasks for an existing cluster engine (Dask distributed), not a home-made one.
The client fixes the camera and the colour range once (as ``playback.play`` does: the
first step with particles) and sends each task a ``SeriesJob`` (a few KiB: the options
that say how to open the series, the Settings, the Camera, the output pattern) and a
step index, never particle data. The task opens the series in its worker process (kept
there, so a JP8 series generates its intact state once a process, a dump is scanned
once), loads only its own step, builds the grid, renders and writes its frame.

What a worker process keeps: its Dr.Jit kernels. Tasks of one process run one at a time
(a process lock), so Dr.Jit's thread pool is the parallelism inside a process and its
kernel cache makes every task after the first compile nothing (``render_step`` returns
the kernels it compiled, from Dr.Jit's kernel history).

Faults: each frame is written to a temporary name in its own folder and renamed
(``os.replace``, atomic on POSIX), so a worker killed mid-write never leaves a partial
frame; the scheduler reruns a lost worker's tasks, a rerun renders the same frame and
replaces it whole. ``remove_partials`` deletes the temporary files such a kill leaves.
A step that fails to load comes back as a record with its ``error``; the rest render.

The job is passed by value with every task rather than scattered once: a scattered copy
lives only on workers, and one lost with them would fail every task that needs it.
"""

from __future__ import annotations

import os
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .camera import Camera
from .particles import ParticleSet, TimeSeries
from .render import Frame, Settings

PARTIAL_TAG = ".part"  # temporary frame names: .NAME.<random>.part.SUFFIX


@dataclass(frozen=True)
class SeriesJob:
    """What every frame task of one run shares (pickled with each task, a few KiB).

    ``open_series`` opens the series lazily (picklable: a module-level function or a
    ``functools.partial`` of one); ``series_key`` names it, so that a worker process
    opens it once for all its tasks. ``frame_camera``, when given, frames each step
    itself (``--camera-per-frame``); ``camera`` is used otherwise and for empty steps.
    ``threads``: Dr.Jit threads of each worker process (None: leave its default, one
    per core).
    """

    open_series: Callable[[], TimeSeries]
    series_key: str
    settings: Settings
    camera: Camera
    pattern: str
    lambda_: float
    macrocell: int
    frame_camera: Callable[[ParticleSet], Camera] | None = None
    threads: int | None = None
    load_errors: tuple[type[BaseException], ...] = (ValueError, OSError)


# --- the worker process's state: kept across the tasks it runs -----------------------
_LOCK = threading.Lock()  # one render at a time in a process: Dr.Jit's pool is the parallelism
_SERIES: dict[str, TimeSeries] = {}  # opened series by key (a few; each is lazy)
_KEEP_SERIES = 4


def _opened(job: SeriesJob) -> TimeSeries:
    series = _SERIES.get(job.series_key)
    if series is None:
        while len(_SERIES) >= _KEEP_SERIES:
            _SERIES.pop(next(iter(_SERIES)))
        series = _SERIES[job.series_key] = job.open_series()
    return series


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):  # not inside a Dask worker (a direct call)
        return "local"


def render_step(job: SeriesJob, step: int) -> dict[str, Any]:
    """The task: load step ``step``, build its grid, render, write its frame atomically.

    Returns the step's record: times (ms), the kernels launched and compiled (not an
    in-memory cache hit) in this task, the worker and process, the file written, and
    ``error`` (one line) instead of a frame when the step failed to load.
    """
    import drjit as dr

    from .grid import SphereCenterGrid
    from .particles import EmptyStepError
    from .render import empty_frame, render

    with _LOCK:
        if job.threads is not None and dr.thread_count() != job.threads:
            dr.set_thread_count(job.threads)
        start = time.perf_counter()
        record: dict[str, Any] = {"step": step, "worker": _worker_name(), "pid": os.getpid()}
        note, particles = None, None
        try:
            series = _opened(job)
            record["time"] = float(series.times[step])
            particles = series[step]
        except EmptyStepError as exc:
            note = str(exc)
        except job.load_errors as exc:  # a bad step: reported, the rest of the series renders
            record["error"] = " ".join((str(exc) or type(exc).__name__).split())
            record["task_ms"] = (time.perf_counter() - start) * 1e3
            return record
        load_ms = (time.perf_counter() - start) * 1e3

        dr.set_flag(dr.JitFlag.KernelHistory, True)
        try:
            dr.kernel_history()
            if particles is None:
                frame, build_ms = empty_frame(job.camera, job.settings), 0.0
            else:
                camera = job.frame_camera(particles) if job.frame_camera else job.camera
                grid = SphereCenterGrid.build(particles, job.lambda_, job.macrocell)
                build_ms = grid.total_ms
                frame = render(grid, camera, job.settings)
                del grid
            dr.sync_thread()
            history = dr.kernel_history((dr.KernelType.JIT,))
        finally:
            dr.set_flag(dr.JitFlag.KernelHistory, False)
        fresh = [k for k in history if not k.get("cache_hit") or k.get("cache_disk")]

        t_write = time.perf_counter()
        target = Path(job.pattern % step)
        write_frame(target, frame)
        record.update(
            particles=0 if particles is None else particles.n,
            load_ms=load_ms,
            build_ms=build_ms,
            render_ms=frame.render_ms if particles is not None else 0.0,
            write_ms=(time.perf_counter() - t_write) * 1e3,
            kernels=len(history),
            compiled=len(fresh),
            compile_ms=sum(
                k.get("codegen_time", 0.0) + k.get("backend_time", 0.0) for k in fresh
            ),  # fmt: skip
            out=str(target),
            note=note,
        )
        record["frame_ms"] = record["build_ms"] + record["render_ms"]
        record["task_ms"] = (time.perf_counter() - start) * 1e3
        return record


def noop_task(i: int) -> int:
    """A task that does nothing: its round trip is the scheduler's overhead per task."""
    return i


def partial_name(target: Path) -> Path:
    """A fresh temporary name beside ``target`` (same folder: the rename stays atomic)."""
    token = uuid.uuid4().hex[:12]
    return target.with_name(f".{target.name}.{token}{PARTIAL_TAG}{target.suffix}")


def write_frame(target: Path, frame: Frame) -> None:
    """Write ``frame`` as ``target`` (.png: 8-bit sRGB; .exr: float RGB + AOVs) whole or
    not at all: to a temporary name in the same folder, then ``os.replace``."""
    from .image_io import write_exr, write_png

    tmp = partial_name(target)
    try:
        if target.suffix.lower() == ".png":
            write_png(tmp, frame.rgb)
        else:
            write_exr(tmp, frame.rgb, frame.hit.astype("float32"), frame.depth, frame.normal,
                      frame.ids, ao=frame.ao)  # fmt: skip
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def remove_partials(pattern: str, steps: Sequence[int]) -> int:
    """Delete the temporary files that killed tasks left for these steps; their count."""
    removed = 0
    for step in steps:
        target = Path(pattern % step)
        for tmp in target.parent.glob(f".{target.name}.*{PARTIAL_TAG}{target.suffix}"):
            try:
                tmp.unlink()
                removed += 1
            except FileNotFoundError:
                pass
    return removed


def run_steps(client: Any, job: SeriesJob, steps: Sequence[int]) -> Iterator[dict[str, Any]]:
    """Submit one task a step to ``client`` (a ``distributed.Client``) and yield the
    records as they complete, each with ``done_s`` (seconds since submission).

    A step whose task killed its workers more often than the scheduler allows
    (``KilledWorker``) comes back as a record with ``error``; any other exception in a
    task is a bug: the rest are cancelled and it is raised.
    """
    from distributed import KilledWorker, as_completed

    run = uuid.uuid4().hex[:8]
    start = time.perf_counter()
    futures = {client.submit(render_step, job, k, key=f"cgt-frame-{run}-{k}", pure=False): k
               for k in steps}  # fmt: skip
    try:
        for future in as_completed(futures):
            try:
                record = future.result()
            except KilledWorker as exc:
                record = {"step": futures[future], "error": f"its workers died: {exc}"}
            record["done_s"] = time.perf_counter() - start
            yield record
    finally:
        client.cancel(list(futures))
