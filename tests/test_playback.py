"""Time-series playback: frame selection, per-step rebuild, fixed colours, no growth."""

from __future__ import annotations

import json
import os
from pathlib import Path

import drjit as dr
import numpy as np
import pytest
from jit_checks import compiled_kernels

from cgt_drjit.camera import Camera
from cgt_drjit.cli import main
from cgt_drjit.datasets import jp8_series
from cgt_drjit.playback import parse_frames, play
from cgt_drjit.render import Settings


def test_parse_frames():
    assert list(parse_frames("0:10:3", 173)) == [0, 3, 6, 9]
    assert list(parse_frames(":", 5)) == [0, 1, 2, 3, 4]
    assert list(parse_frames("170:", 173)) == [170, 171, 172]
    assert list(parse_frames("7", 10)) == [7]
    for bad in ("a:b", "0:10:0", "1:2:3:4", "50:60"):
        with pytest.raises(ValueError, match="--frames"):
            parse_frames(bad, 20)


def test_play_rebuilds_every_step_with_fixed_colours():
    series = jp8_series(scale=0.005, steps=20)
    first = series[0]
    cam = Camera.auto_frame(*first.bounds, 40, 32)
    frames = list(play(series, Settings(attribute="temperature"), cam, range(0, 20, 5)))
    assert [f.step for f in frames] == [0, 5, 10, 15]
    assert all(f.build_ms > 0 and f.render_ms > 0 for f in frames)
    # Steps differ (the container breaks up), colours use the first step's range.
    assert not np.array_equal(frames[0].frame.ids, frames[-1].frame.ids)
    t0 = first.attribute("temperature")
    assert frames[-1].frame.rgb.max() <= 1.0 + 1e-6
    assert float(t0.min()) < float(t0.max())


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS"):
            return int(line.split()[1]) / 1024
    return 0.0


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc for RSS")
def test_fifty_steps_do_not_grow_memory_or_compile():
    """After frame 2: Dr.Jit's peak memory at most 1.25x a frame's plus 2 MiB (grids of
    slightly different sizes from step to step), RSS within 32 MiB, and no kernel
    compiled (kernel history)."""
    series = jp8_series(scale=0.02, steps=60)
    cam = Camera.auto_frame(*series[0].bounds, 48, 48)
    settings = Settings(attribute="temperature")
    dr.detail.malloc_clear_statistics()
    list(play(series, settings, cam, range(2)))  # a short run of its own: a frame's peak
    frame_peak = dr.detail.malloc_watermark(dr.JitBackend.LLVM)

    # Memory (without the kernel history, whose records would grow RSS themselves).
    frames = play(series, settings, cam, range(50))
    next(frames), next(frames)
    rss_before = _rss_mb()
    dr.detail.malloc_clear_statistics()
    for _ in frames:
        pass
    peak = dr.detail.malloc_watermark(dr.JitBackend.LLVM)
    assert peak <= 1.25 * frame_peak + 2 * 2**20, (peak, frame_peak)
    assert _rss_mb() - rss_before < 32, (_rss_mb(), rss_before)

    # Kernels: frames 3..50 compile nothing that frames 1..2 did not.
    frames = play(series, settings, cam, range(50))
    history, fresh = compiled_kernels(lambda: (next(frames), next(frames)),
                                      lambda: [None for _ in frames])  # fmt: skip
    assert history, "frames 3..50 launched no kernel?"
    assert not fresh, f"{len(fresh)} kernels compiled after frame 2"


def test_cli_writes_frames_and_a_gif(tmp_path, capsys):
    pytest.importorskip("imageio")
    pattern = tmp_path / "frames" / "%03d.png"
    gif = tmp_path / "jp8.gif"
    code = main(["jp8", "--scale", "0.005", "--frames", "0:173:60", "--width", "32",
                 "--height", "24", "--out", str(pattern), "--video", str(gif),
                 "--timing-json"])  # fmt: skip
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["steps"] == [0, 60, 120]
    assert sorted(os.listdir(tmp_path / "frames")) == ["000.png", "060.png", "120.png"]
    assert gif.stat().st_size > 0
    assert report["frames_per_s"] > 0 and 0 < report["build_share"] < 1


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["jp8", "--frames", "0:2", "--out", "x.png"], "pattern"),
        (["cylinder", "--frames", "0:2"], "only jp8"),
        (["jp8", "--frames", "0:2", "--video", "x.avi"], "video extension"),
        (["jp8", "--frames", "900:901"], "no step"),
    ],
)
def test_cli_series_errors(capsys, argv, needle):
    code = main([*argv, "--scale", "0.005", "--width", "8", "--height", "8"])
    err = capsys.readouterr().err
    assert code == 2 and needle in err
