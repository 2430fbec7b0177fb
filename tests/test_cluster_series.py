"""A series over Dask distributed (``--dask`` / ``--workers``): the frames equal the
single-process render bit for bit (PNG pixels: same rays, same kernels; only the worker
differs), a worker's tasks after its first compile nothing, a worker killed mid-run loses
no frame, a step that fails to load is reported by index while the rest render, and the
errors (no scheduler, no ``distributed``, conflicting options) are one line, exit 2.

Small scenes (JP8 at 0.01: 8K particles; 40 x 32 pixels) on local clusters of 2 worker
processes, closed by their fixtures.
"""

from __future__ import annotations

import faulthandler
import json
import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
imageio = pytest.importorskip("imageio.v2")

from cgt_drjit.cli import cluster as cli_cluster  # noqa: E402
from cgt_drjit.cli import main  # noqa: E402
from cgt_drjit.cluster_series import PARTIAL_TAG, partial_name, remove_partials  # noqa: E402
from cgt_drjit.io.npz import write_npz  # noqa: E402
from cgt_drjit.particles import ParticleSet  # noqa: E402

SERIES = ["jp8", "--scale", "0.01", "--width", "40", "--height", "32", "--attr", "temperature"]
STEPS = list(range(0, 173, 12))  # 15 frames: --frames 0:173:12


def _local_cluster() -> distributed.LocalCluster:
    return distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                    dashboard_address=":0",
                                    silence_logs=logging.ERROR)  # fmt: skip


@pytest.fixture(autouse=True)
def stacks_if_stuck():
    """Should a test here ever hang (a cluster that never answers), print every thread's
    stack after 5 minutes, so that the log says where (no time limit is asserted)."""
    faulthandler.dump_traceback_later(300, exit=False)
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture(scope="module")
def cluster():
    """A local cluster of 2 worker processes for the module, and a client of it."""
    with _local_cluster() as c, distributed.Client(c) as client:
        yield c, client


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[int, np.ndarray]:
    """The single-process render of the series (today's path): step -> PNG pixels."""
    folder = tmp_path_factory.mktemp("single")
    code = main([*SERIES, "--frames", "0:173:12", "--out", str(folder / "%03d.png")])
    assert code == 0
    return {k: imageio.imread(folder / f"{k:03d}.png") for k in STEPS}


def _run(argv: list[str], capsys) -> tuple[int, dict, str]:
    code = main([*argv, "--timing-json"])
    out, err = capsys.readouterr()
    return code, json.loads(out) if out.strip() else {}, err


def _frames_of(folder: Path) -> list[str]:
    return sorted(os.listdir(folder))


def test_cluster_frames_equal_single_process_and_compile_once(cluster, reference, tmp_path,
                                                              capsys):  # fmt: skip
    c, _ = cluster
    out = tmp_path / "frames"
    code, report, err = _run([*SERIES, "--frames", "0:173:12", "--out", str(out / "%03d.png"),
                              "--dask", c.scheduler_address], capsys)  # fmt: skip
    assert code == 0, err
    assert _frames_of(out) == [f"{k:03d}.png" for k in STEPS]  # each frame once, no partials
    for k in STEPS:  # metric: every 8-bit sRGB channel of every pixel; tolerance: none
        assert np.array_equal(imageio.imread(out / f"{k:03d}.png"), reference[k]), k
    assert report["steps"] == STEPS and report["failed_steps"] == []
    assert report["cluster"]["workers"] == 2

    # Kernels: every task after a worker process's first compiled (or loaded) nothing.
    by_process: dict[tuple[str, int], list[dict]] = {}
    for r in sorted(report["frames"], key=lambda r: r["done_s"]):
        by_process.setdefault((r["worker"], r["pid"]), []).append(r)
    assert max(len(v) for v in by_process.values()) >= 2  # some worker ran a second task
    for tasks in by_process.values():
        assert all(r["kernels"] > 0 for r in tasks)
        assert [r["compiled"] for r in tasks[1:]] == [0] * (len(tasks) - 1), tasks
    assert report["compiled_after_first"] == 0


def test_killed_worker_loses_no_frame(reference, tmp_path, capsys):
    """SIGKILL of a worker process that holds tasks, once the first frame is written: the
    scheduler reruns its tasks; every frame exists once, whole, equal to the reference."""
    out = tmp_path / "frames"
    out.mkdir()
    killed: dict[str, object] = {}
    with _local_cluster() as c, distributed.Client(c) as client:
        pids = client.run(os.getpid)  # worker address -> process id

        def kill_when_first_frame_is_written() -> None:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                if any(p.suffix == ".png" and not p.name.startswith(".") for p in out.iterdir()):
                    busy = {w: keys for w, keys in client.processing().items() if keys}
                    for worker, keys in busy.items():
                        if worker in pids:
                            steps = sorted(int(str(key).rsplit("-", 1)[1]) for key in keys)
                            killed.update(worker=worker, pid=pids[worker], steps=steps)
                            os.kill(pids[worker], signal.SIGKILL)
                            return
                time.sleep(0.005)

        killer = threading.Thread(target=kill_when_first_frame_is_written, daemon=True)
        killer.start()
        code, report, err = _run([*SERIES, "--frames", "0:173:12", "--out",
                                  str(out / "%03d.png"), "--dask", c.scheduler_address],
                                 capsys)  # fmt: skip
        killer.join(timeout=5)
    assert killed, "no worker held a task once the first frame was written"
    assert code == 0, err
    assert report["failed_steps"] == [] and report["steps"] == STEPS
    assert _frames_of(out) == [f"{k:03d}.png" for k in STEPS]  # each once, no partial left
    for k in STEPS:  # whole and right: bit-identical to the single-process frame
        assert np.array_equal(imageio.imread(out / f"{k:03d}.png"), reference[k]), k
    # Rescheduled: a step the killed worker held was rendered by another process.
    done_by = {r["step"]: (r["worker"], r["pid"]) for r in report["frames"]}
    victim = (killed["worker"], killed["pid"])
    assert any(done_by[k] != victim for k in killed["steps"]), (killed, done_by)
    print(f"killed worker pid {killed['pid']} holding steps {killed['steps']}; "
          f"{len(STEPS)} frames written once", file=sys.stderr)  # fmt: skip


def _step(shift: float) -> ParticleSet:
    rng = np.random.default_rng(7)
    positions = rng.uniform(0, 10, (300, 3)).astype(np.float32)
    positions[:, 0] += shift
    values = positions[:, 1:2].astype(np.float32)
    return ParticleSet(positions, np.full(300, 0.4, np.float32), values, ["height"])


def test_failed_step_is_reported_and_the_video_follows_step_order(tmp_path, capsys):
    """Step 1 of 4 is not an npz: stderr and the JSON name it, the other three frames are
    written, the GIF holds them in step order; exit 2. Runs --workers 2 (own cluster)."""
    series = tmp_path / "series"
    series.mkdir()
    for k in range(4):
        write_npz(series / f"step{k}.npz", _step(3.0 * k))
    (series / "step1.npz").write_bytes(b"not a zip archive")
    out, gif = tmp_path / "frames", tmp_path / "movie.gif"
    code, report, err = _run([str(series), "--frames", ":", "--width", "24", "--height", "16",
                              "--attr", "height", "--view", "front", "--out",
                              str(out / "%02d.png"), "--video", str(gif), "--workers", "2"],
                             capsys)  # fmt: skip
    assert code == 2
    assert [f["step"] for f in report["failed_steps"]] == [1]
    assert "step1.npz" in report["failed_steps"][0]["error"]
    assert "error: step 1:" in err and "1 of 4 steps failed" in err
    assert _frames_of(out) == ["00.png", "02.png", "03.png"]
    assert report["cluster"] == {
        "scheduler": report["cluster"]["scheduler"],
        "workers": 2,
        "local": True,
        "drjit_threads_per_worker": cli_cluster.local_threads(2),
    }
    movie = imageio.mimread(gif)
    frames = [imageio.imread(out / n).astype(float) for n in ("00.png", "02.png", "03.png")]
    assert len(movie) == 3
    for i, shown in enumerate(movie):  # each GIF frame (palette-quantised) is its own step's
        errors = [np.abs(shown[..., :3].astype(float) - f).mean() for f in frames]
        assert int(np.argmin(errors)) == i, errors


def test_partials_are_temporary_names_beside_the_frame(tmp_path):
    target = tmp_path / "007.png"
    tmp = partial_name(target)
    assert tmp.parent == tmp_path and tmp.name.startswith(".007.png.")
    assert tmp.name.endswith(PARTIAL_TAG + ".png")
    tmp.write_bytes(b"half a frame")  # what a killed task leaves
    (tmp_path / "other.png").write_bytes(b"x")
    assert remove_partials(str(tmp_path / "%03d.png"), [7]) == 1
    assert _frames_of(tmp_path) == ["other.png"]


def test_a_write_that_dies_leaves_the_old_frame_whole(tmp_path, monkeypatch):
    """A writer that fails halfway (as a killed one would) never touches the frame's name:
    the frame already there stays as it was, and the half-written temporary goes."""
    import cgt_drjit.image_io as image_io
    from cgt_drjit.cluster_series import write_frame
    from cgt_drjit.render import Frame

    target = tmp_path / "003.png"
    target.write_bytes(b"the frame of an earlier run")
    frame = Frame(rgb=np.zeros((4, 4, 3), np.float32), depth=np.zeros((4, 4), np.float32),
                  normal=np.zeros((4, 4, 3), np.float32), ids=np.zeros((4, 4), np.uint32),
                  render_ms=0.0)  # fmt: skip

    def dies_halfway(path, rgb, alpha=None):
        Path(path).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(image_io, "write_png", dies_halfway)
    with pytest.raises(KeyboardInterrupt):
        write_frame(target, frame)
    assert _frames_of(tmp_path) == ["003.png"]
    assert target.read_bytes() == b"the frame of an earlier run"
    monkeypatch.undo()
    write_frame(target, frame)  # and a whole write replaces it
    assert imageio.imread(target).shape == (4, 4, 3) and _frames_of(tmp_path) == ["003.png"]


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--dask", "tcp://127.0.0.1:9", "--workers", "2"], "give one of them"),
        (["--workers", "0"], "--workers must be in 1..256"),
        (["--dask", "tcp://127.0.0.1:9"], "cannot reach the scheduler"),
    ],
)
def test_cluster_usage_errors(extra, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli_cluster, "CONNECT_TIMEOUT_S", 1)
    code = main([*SERIES, "--frames", "0:2", "--out", str(tmp_path / "%03d.png"), *extra])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and err.count("\n") == 1, err


def test_scheduler_without_workers_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli_cluster, "CONNECT_TIMEOUT_S", 1)
    with distributed.LocalCluster(n_workers=0, dashboard_address=":0",
                                  silence_logs=logging.ERROR) as empty:  # fmt: skip
        code = main([*SERIES, "--frames", "0:2", "--out", str(tmp_path / "%03d.png"),
                     "--dask", empty.scheduler_address])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "has no workers" in err and err.count("\n") == 1, err


def test_cluster_needs_an_out_pattern(capsys):
    code = main([*SERIES, "--frames", "0:2", "--workers", "2"])
    err = capsys.readouterr().err
    assert code == 2 and "give --out with a pattern" in err and err.count("\n") == 1, err


def test_missing_distributed_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    code = main([*SERIES, "--frames", "0:2", "--out", str(tmp_path / "%03d.png"),
                 "--workers", "2"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "cgt_drjit[dask]" in err and err.count("\n") == 1, err
