"""``cgt-render SERIES --frames a:b --out frames/%04d.png --dask ADDRESS | --workers N``.

The frames of a series as tasks of a Dask distributed cluster (``cgt_drjit.cluster_series``
has the task): ``--dask ADDRESS`` uses a running scheduler (``dask scheduler`` and
``dask worker ADDRESS`` on the machines, each with this package installed and the series
and the output folder at the same path, e.g. a shared file system); ``--workers N``
starts a local cluster of N worker processes of one thread each and closes it after.

Threads: a task renders with Dr.Jit's own thread pool, so a worker runs one task at a
time. A local cluster of N workers gives each worker's pool cores // N threads (at least
one): the N processes together use each core once, where N pools of one thread a core
would run 2N threads on N cores and only add switching. The workers of ``--dask`` keep
Dr.Jit's default (one thread per core of their machine): start one worker a machine.
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Any

from .parser import UsageError

CONNECT_TIMEOUT_S = 10  # seconds to reach a --dask scheduler before giving up
EXTRA = "pip install 'cgt_drjit[dask]'"


def cluster_requested(args: argparse.Namespace) -> bool:
    """Whether the command asks for a Dask cluster (``--dask`` or ``--workers``)."""
    return getattr(args, "dask", None) is not None or getattr(args, "workers", None) is not None


def check_cluster_args(args: argparse.Namespace, pattern: str | None) -> None:
    """Refuse what cannot work before anything is loaded: one line each."""
    if args.dask is not None and args.workers is not None:
        raise UsageError("--dask ADDRESS uses a running cluster, --workers N starts a local "
                         "one: give one of them")  # fmt: skip
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise UsageError(f"--workers must be in 1..256, got {args.workers}")
    if pattern is None:
        raise UsageError("--dask/--workers: each task writes its own frame; give --out with a "
                         "pattern such as frames/%04d.png")  # fmt: skip
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise UsageError(f"--dask/--workers need the distributed package: {EXTRA}") from None


def local_threads(workers: int) -> int:
    """Dr.Jit threads of each of ``workers`` local worker processes: the cores shared out."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, (cores or 1) // workers)


@contextmanager
def open_client(args: argparse.Namespace) -> Iterator[Any]:
    """A ``distributed.Client``: of the --dask scheduler, or of a local cluster of
    --workers processes (one thread each) that is closed on exit."""
    from distributed import Client, LocalCluster

    if args.workers is not None:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)  # fmt: skip
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = Client(args.dask, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:  # refused, timed out
        raise UsageError(f"--dask {args.dask}: cannot reach the scheduler within "
                         f"{CONNECT_TIMEOUT_S} s ({_reason(exc)})") from exc  # fmt: skip
    except ValueError as exc:  # not an address
        raise UsageError(f"--dask {args.dask}: not a scheduler address such as "
                         f"tcp://host:8786 ({_reason(exc)})") from exc  # fmt: skip
    except Exception as exc:  # a protocol whose backend is missing here (e.g. ucx://)
        raise UsageError(f"--dask {args.dask}: cannot connect ({type(exc).__name__}: "
                         f"{_reason(exc)})") from exc  # fmt: skip
    with client:
        try:  # tasks would wait for ever on a scheduler without workers
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            raise UsageError(f"--dask {args.dask}: the scheduler has no workers (start some: "
                             f"dask worker {args.dask} --nthreads 1)") from None  # fmt: skip
        yield client


def _reason(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _absolute(args: argparse.Namespace) -> argparse.Namespace:
    """The options with file paths made absolute: workers need not share our folder."""
    options = argparse.Namespace(**vars(args))
    if Path(options.scene).exists():
        options.scene = str(Path(options.scene).resolve())
    if options.camera is not None:
        options.camera = Path(options.camera).resolve()
    return options


def _frame_camera(options: argparse.Namespace, particles):
    """``--camera-per-frame`` in a task: the step framed by the command's options."""
    from .scene_inputs import make_camera

    return make_camera(options, particles)


def run_on_cluster(args: argparse.Namespace, steps, first, camera, settings,
                   pattern: str) -> dict[str, Any]:  # fmt: skip
    """Render ``steps`` on the cluster. The camera and the colour range are fixed here,
    once, from ``first`` (the first step with particles), as play() fixes them."""
    from ..cluster_series import SeriesJob, remove_partials, run_steps
    from ..playback import _fix_colour_range
    from ..progress import progress
    from . import user_errors
    from .scene_inputs import load_series

    settings = _fix_colour_range(settings, first)
    options = _absolute(args)
    pattern = str(Path(pattern).resolve())
    threads = local_threads(args.workers) if args.workers is not None else None
    job = SeriesJob(open_series=partial(load_series, options), series_key=repr(options),
                    settings=settings, camera=camera, pattern=pattern, lambda_=args.lambda_,
                    macrocell=args.macrocell,
                    frame_camera=partial(_frame_camera, options) if args.camera_per_frame
                    else None, threads=threads,
                    load_errors=(*user_errors(), OSError))  # fmt: skip

    records: list[dict[str, Any]] = []
    with open_client(args) as client:
        workers = len(client.scheduler_info().get("workers", {}))
        address = client.scheduler.address
        label = f"cgt-render: {len(steps)} frames of {args.scene} on {workers} Dask workers"
        with progress(label, len(steps)) as bar:
            for record in run_steps(client, job, steps):
                if record.get("error"):
                    print(f"cgt-render: error: step {record['step']}: {record['error']}; "
                          "skipped", file=sys.stderr)  # fmt: skip
                elif record.get("note"):
                    print(f"cgt-render: note: {record['note']}; rendered as background",
                          file=sys.stderr)  # fmt: skip
                records.append(record)
                bar.advance()
    remove_partials(pattern, steps)
    records.sort(key=lambda r: r["step"])
    failed = [{"step": r["step"], "error": r["error"]} for r in records if r.get("error")]
    written = [r for r in records if not r.get("error")]
    if failed:
        print(f"cgt-render: error: {len(failed)} of {len(steps)} steps failed to load "
              f"(steps {', '.join(str(f['step']) for f in failed)}); the other frames are "
              "written", file=sys.stderr)  # fmt: skip
    if not written:
        raise UsageError(f"{args.scene}: none of the {len(steps)} steps could be loaded")
    if args.video is not None:
        _assemble_video(args.video, [Path(r["out"]) for r in written])
    return _report(args, records, written, failed, camera,
                   {"scheduler": address, "workers": workers, "local": args.workers is not None,
                    "drjit_threads_per_worker": threads})  # fmt: skip


def _assemble_video(path: Path, frames: list[Path]) -> None:
    """``--video`` from the written frames, in step order (read back one at a time)."""
    from .series import _video_writer

    writer = _video_writer(path)
    try:
        for frame in frames:
            writer.append_data(_read_srgb8(frame))
    finally:
        writer.close()


def _read_srgb8(path: Path):
    import numpy as np

    if path.suffix.lower() == ".png":
        import imageio.v2 as imageio

        return np.asarray(imageio.imread(path))[..., :3]
    from ..image_io import linear_to_srgb8, read_exr

    channels = read_exr(path)
    return linear_to_srgb8(np.stack([channels[c] for c in "RGB"], axis=-1))


def _report(args, records, written, failed, camera, cluster) -> dict[str, Any]:
    """The timing JSON: run_series's keys, the cluster, and the steps that failed."""
    from .series import series_report

    full = [r for r in written if r["particles"]] or written
    warm = [r for r in full if r["compiled"] == 0] or full  # tasks that compiled nothing
    done = sorted(r["done_s"] for r in records)

    def median(key: str) -> float | None:
        return statistics.median(r[key] for r in warm) if warm else None

    medians = {key: median(key) for key in ("frame_ms", "build_ms", "render_ms", "load_ms",
                                             "write_ms")}  # fmt: skip
    report = series_report(args, camera, [r["step"] for r in written], records, medians, done,
                           str(args.out))  # fmt: skip
    return {
        **report,
        # The cluster's rate: frames done over the run's wall clock (compiles included).
        "frames_per_s": len(records) / done[-1] if done and done[-1] > 0 else None,
        "compiled_after_first": sum(r["compiled"] for r in _after_first(written)),
        "failed_steps": failed,
        "cluster": cluster,
    }


def _after_first(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The tasks each worker process ran after its first full one (in the order done)."""
    seen, later = set(), []
    for r in sorted(records, key=lambda r: r["done_s"]):
        if not r["particles"]:
            continue
        process = (r["worker"], r["pid"])
        if process in seen:
            later.append(r)
        seen.add(process)
    return later
