"""A series over Dask distributed: frames/s against the number of local worker processes
(1, 2) on the JP8 series, and a model of what N machines give.

Each configuration renders the same batch of ``--frames`` JP8 steps (spread over the 173)
as ``cgt-render --workers N`` does: one task a frame (``cluster_series.render_step``:
load the step, build the grid, render, write a PNG), the camera and colour range fixed
once; N worker processes of one thread, each with cores // N Dr.Jit threads. The
single-process path (``playback.play``, today's ``cgt-render --frames``, loading the
next step on a background thread) is timed beside them. After a warm-up batch (each
worker compiles, or loads from Dr.Jit's disk cache, and generates the JP8 state once),
``--batches`` rounds time one batch of every configuration round-robin; frames/s of a
batch = frames / wall time from submission to the last result.

The model of N machines (one worker each, all its cores) takes what one worker measured
per task (load + build + render + write, median) and the scheduler's cost per task
(a no-op task's share of 200 submitted at once; also one no-op's round trip):
frames/s(N) = min(N / task, 1 / scheduler), plus each machine's first task (compile and
JP8 set-up) once. It leaves out the network (a frame's PNG goes to a shared folder; the
task's record, a few hundred bytes, to the client) and the shared file system's
bandwidth. Writes paper_tables/distributed.{json,md}
(``python -m experiments.bench.bench_distributed [--quick]``).
"""

from __future__ import annotations

import argparse
import logging
import math
import tempfile
import time
from functools import partial
from pathlib import Path

from cgt_drjit.camera import Camera
from cgt_drjit.cli.cluster import local_threads
from cgt_drjit.cluster_series import SeriesJob, noop_task, run_steps
from cgt_drjit.datasets import JP8_STEPS, jp8_series
from cgt_drjit.image_io import write_png
from cgt_drjit.playback import play
from cgt_drjit.render import Settings

from ..lib.common import (
    TABLES,
    Spread,
    load_average,
    load_note,
    machine_info,
    machine_markdown,
    markdown_table,
    ratio,
    write_json,
    write_markdown,
)

WORKERS = (1, 2)
NOOPS = 200  # no-op tasks submitted at once: the scheduler's throughput cost per task
ROUND_TRIPS = 20  # no-op tasks one after another: the latency of one
MACHINES = (1, 2, 4, 8, 16, 32, 64, 128)
MODEL_FRAMES = 1000  # a long series, for the model's time to render all of it


def _job(scale: float, size: int, folder: Path, threads: int | None) -> SeriesJob:
    series = jp8_series(scale=scale)
    middle = series[JP8_STEPS // 2]
    camera = Camera.auto_frame(*middle.bounds, size, size)
    t = series[0].attribute("temperature")  # the colour range of the first step
    settings = Settings(attribute="temperature", value_range=(float(t.min()), float(t.max())))
    return SeriesJob(open_series=partial(jp8_series, scale=scale), series_key=f"jp8:{scale}",
                     settings=settings, camera=camera, pattern=str(folder / "%04d.png"),
                     lambda_=1.0, macrocell=6, threads=threads)  # fmt: skip


def _batch(client, job: SeriesJob, steps: list[int]) -> tuple[float, list[dict]]:
    """(frames/s, task records) of one batch on the cluster."""
    records = list(run_steps(client, job, steps))
    bad = [r for r in records if r.get("error")]
    if bad:
        raise RuntimeError(f"steps failed: {bad}")
    return len(records) / max(r["done_s"] for r in records), records


def _play_batch(series, job: SeriesJob, steps: list[int], folder: Path) -> float:
    """frames/s of the single-process path (play + the same PNG writes)."""
    start = time.perf_counter()
    for item in play(series, job.settings, job.camera, steps):
        write_png(folder / f"{item.step:04d}.png", item.frame.rgb)
    return len(steps) / (time.perf_counter() - start)


def _first_tasks_ms(records: list[dict]) -> list[float]:
    """Each worker process's first task (ms): its compile (or disk-cache load), set-up."""
    first: dict[tuple[str, int], float] = {}
    for r in sorted(records, key=lambda r: r["done_s"]):
        first.setdefault((r["worker"], r["pid"]), r["task_ms"])
    return list(first.values())


def _scheduler_cost(client) -> tuple[float, float]:
    """(ms a task at throughput: NOOPS submitted at once, ms of one no-op's round trip)."""
    start = time.perf_counter()
    futures = client.map(noop_task, range(NOOPS), pure=False)
    client.gather(futures)
    burst = (time.perf_counter() - start) * 1e3 / NOOPS
    start = time.perf_counter()
    for i in range(ROUND_TRIPS):
        client.submit(noop_task, i, pure=False).result()
    return burst, (time.perf_counter() - start) * 1e3 / ROUND_TRIPS


def main() -> None:
    from distributed import Client, LocalCluster

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=0.25, help="JP8 size factor")
    parser.add_argument("--size", type=int, default=256, help="image side, pixels")
    parser.add_argument("--frames", type=int, default=8, help="frames a batch")
    parser.add_argument("--batches", type=int, default=7, help="timed rounds")
    parser.add_argument("--quick", action="store_true", help="a tiny run of the plumbing")
    args = parser.parse_args()
    logging.getLogger("distributed").setLevel(logging.ERROR)  # no INFO lines on closing
    if args.quick:
        args.scale, args.size, args.frames, args.batches = 0.01, 64, 4, 7
    steps = [round(i * (JP8_STEPS - 1) / (args.frames - 1)) for i in range(args.frames)]
    names = [f"{n} worker{'s' if n > 1 else ''}" for n in WORKERS]

    load_before = load_average()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        clusters, clients, jobs = [], [], []
        try:
            for n in WORKERS:
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",
                    silence_logs=logging.ERROR,
                )
                clusters.append(cluster)  # fmt: skip
                clients.append(Client(cluster))
                jobs.append(_job(args.scale, args.size, folder, local_threads(n)))
            series = jp8_series(scale=args.scale)
            warm = [_batch(c, j, steps)[1] for c, j in zip(clients, jobs, strict=True)]
            _play_batch(series, jobs[0], steps, folder)

            fps: dict[str, list[float]] = {name: [] for name in [*names, "no Dask (play)"]}
            timed: dict[str, list[dict]] = {name: [] for name in names}
            configs = [*range(len(WORKERS)), None]
            for r in range(args.batches):  # round-robin, each round starting one further
                for i in configs[r % 3 :] + configs[: r % 3]:
                    if i is None:
                        fps["no Dask (play)"].append(_play_batch(series, jobs[0], steps,
                                                                 folder))  # fmt: skip
                        continue
                    rate, records = _batch(clients[i], jobs[i], steps)
                    fps[names[i]].append(rate)
                    timed[names[i]] += records
            costs = [[_scheduler_cost(c) for _ in range(args.batches)] for c in clients]
            particles = series[0].n
        finally:
            for c in clients:
                c.close()
            for c in clusters:
                c.close()

    results = []
    for i, name in enumerate(names):
        recs = timed[name]
        row = {
            "config": name, "workers": WORKERS[i], "drjit_threads_per_worker": jobs[i].threads,
            "frames_per_s": Spread(fps[name]),
            **{f"{k}_ms": Spread([r[f"{k}_ms"] for r in recs])
               for k in ("load", "build", "render", "write", "task")},
            "compiled_in_timed_tasks": sum(r["compiled"] for r in recs),
            "first_task_ms": _first_tasks_ms(warm[i]),
            "scheduler_ms_per_task": Spread([c[0] for c in costs[i]]),
            "noop_round_trip_ms": Spread([c[1] for c in costs[i]]),
        }  # fmt: skip
        results.append(row)
    play_fps = Spread(fps["no Dask (play)"])
    one = results[0]
    speedup = ratio(results[1]["frames_per_s"], results[0]["frames_per_s"])  # paired rounds
    task_s = float(one["task_ms"]) / 1e3
    scheduler_s = float(one["scheduler_ms_per_task"]) / 1e3
    first_s = max(one["first_task_ms"]) / 1e3
    model = []
    for n in MACHINES:
        rate = min(n / task_s, 1 / scheduler_s)
        total = first_s + math.ceil(MODEL_FRAMES / n) * max(task_s, n * scheduler_s)
        bound = "scheduler" if n / task_s > 1 / scheduler_s else "frames"
        model.append({"machines": n, "frames_per_s": rate, "series_s": total, "bound": bound})

    info = machine_info()
    load_after = load_average()
    payload = {"machine": info, "quick": args.quick,
               "scale": args.scale, "particles": particles, "size": args.size, "steps": steps,
               "batches": args.batches, "results": results, "play_frames_per_s": play_fps,
               "speedup_2_over_1": speedup, "model": model,
               "model_frames": MODEL_FRAMES,
               "load_average_before_after": [load_before, load_after]}  # fmt: skip
    write_json(TABLES / "distributed.json", payload)
    for r in results:
        print(f"{r['config']}: {r['frames_per_s']:.2f} frames/s ({r['frames_per_s'].lo:.2f}-"
              f"{r['frames_per_s'].hi:.2f}); task {r['task_ms']:.0f} ms; scheduler "
              f"{r['scheduler_ms_per_task']:.2f} ms a task")  # fmt: skip
    print(f"no Dask (play): {play_fps:.2f} frames/s; 2 over 1 worker: {speedup:.2f}x")

    md = ["# A series over Dask distributed (JP8 analog, local workers)", "",
          machine_markdown(info) + " " + load_note([load_before, load_after], info["cores"])
          + " The scheduler, the workers and the client share these cores.",
          "",
          f"{particles:,} particles a step, {args.size}^2 pixels, a batch of {len(steps)} "
          f"steps spread over the {JP8_STEPS}, Lambertian headlight coloured by temperature, "
          f"each frame written as a PNG. frames/s: median (min-max) of {args.batches} batches "
          "after a warm-up batch, the configurations round-robin; per-task times: median "
          "(min-max) over every timed task of the configuration.", "",
          markdown_table(["configuration", "Dr.Jit threads a worker", "frames/s", "load ms",
                          "build ms", "render ms", "write ms", "task ms",
                          "kernels compiled (timed tasks)"],
                         [[r["config"], r["drjit_threads_per_worker"], r["frames_per_s"],
                           r["load_ms"], r["build_ms"], r["render_ms"], r["write_ms"],
                           r["task_ms"], r["compiled_in_timed_tasks"]] for r in results]
                         + [["no Dask (play, one process)", info["drjit_threads"], play_fps,
                             "", "", "", "", "", ""]]), "",
          f"2 workers over 1: {speedup:.2f}x ({speedup.lo:.2f}-{speedup.hi:.2f}, per-round "
          "ratios). **This machine has 2 cores**: 2 workers of 1 Dr.Jit thread against 1 worker "
          "of 2 threads measure how well one process uses both cores (loading, a host "
          "numpy step, runs beside another worker's render instead of beside its own), not "
          "what more hardware gives; that is the model below. The single process (play) "
          "loads step k + 1 on a background thread while step k renders; a task loads, "
          "then builds and renders, in sequence.", "",
          "Scheduler overhead (local scheduler, same machine): "
          + ", ".join(f"{r['config']}: {r['scheduler_ms_per_task']:.2f} ms a task at "
                      f"throughput ({NOOPS} no-op tasks at once), {r['noop_round_trip_ms']:.2f} "
                      "ms one no-op's round trip" for r in results) + ".", "",
          f"## Model: N machines, one worker each (all cores), {MODEL_FRAMES} frames", "",
          f"Per frame on one worker (1-worker row): {one['task_ms']:.0f} ms a task, median "
          f"(medians of its parts: load "
          f"{one['load_ms']:.0f} + build {one['build_ms']:.0f} + render {one['render_ms']:.0f} "
          f"+ write {one['write_ms']:.0f} ms); scheduler {one['scheduler_ms_per_task']:.2f} ms "
          f"a task; a machine's first task {first_s:.1f} s (compile or disk-cache load, JP8 "
          "set-up). frames/s(N) = min(N / task, 1 / scheduler); series time = first task + "
          "ceil(frames / N) tasks. Not modelled: network latency (hidden while each worker "
          "holds a queued task), the shared file system's bandwidth for the frames, machines "
          "of another speed, and this machine's contention (the per-task times above were "
          "taken beside other jobs; a dedicated machine's would be shorter).", "",
          markdown_table(["machines", "frames/s", f"{MODEL_FRAMES} frames, s", "bound by"],
                         [[m["machines"], m["frames_per_s"], m["series_s"], m["bound"]]
                          for m in model])]  # fmt: skip
    write_markdown("distributed", md)


if __name__ == "__main__":
    main()
