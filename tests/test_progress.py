"""The CLI progress bar: drawn when forced or on a TTY, silent for quick steps, stderr only."""

from __future__ import annotations

import io
import json
import time

import pytest

from cgt_drjit import progress as progress_mod
from cgt_drjit.cli import main
from cgt_drjit.progress import enabled, progress


class FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_forced_bar_shows_label_time_and_ends_its_line():
    out = io.StringIO()
    with progress("building", stream=out, force=True, delay=0.0):
        time.sleep(0.05)
    text = out.getvalue()
    assert "building ..." in text and " s done" in text and text.endswith("\n")


def test_steps_show_the_fraction_at_once():
    out = io.StringIO()
    with progress("frames", steps=4, stream=out, force=True) as bar:
        bar.advance()
        bar.advance(2)
    text = out.getvalue()
    assert "3/4" in text and "[###############-----]" in text
    assert text.rstrip().endswith("done") and text.count("\n") == 1


def test_quick_step_prints_nothing_even_on_a_tty():
    out = FakeTTY()
    with progress("loading", stream=out):
        pass
    assert out.getvalue() == ""


def test_not_forced_and_not_a_tty_prints_nothing(monkeypatch):
    monkeypatch.delenv("CGT_PROGRESS", raising=False)
    out = io.StringIO()
    with progress("frames", steps=3, stream=out, delay=0.0) as bar:
        bar.advance(3)
    assert out.getvalue() == ""


def test_slow_step_appears_after_the_delay():
    out = FakeTTY()
    with progress("slow", stream=out, delay=0.05):
        time.sleep(0.4)
    assert "slow ..." in out.getvalue() and out.getvalue().endswith("done\n")


def test_failure_ends_the_line():
    out = io.StringIO()
    with pytest.raises(RuntimeError), progress("x", stream=out, force=True, delay=0.0):
        time.sleep(0.05)
        raise RuntimeError("boom")
    assert out.getvalue().endswith("failed\n")


def test_environment_switch(monkeypatch):
    monkeypatch.setenv("CGT_PROGRESS", "1")
    assert enabled(io.StringIO())
    monkeypatch.setenv("CGT_PROGRESS", "0")
    assert not enabled(FakeTTY())
    assert enabled(FakeTTY(), force=True)


def test_cli_bar_goes_to_stderr_and_timing_json_stays_clean(monkeypatch, capsys):
    monkeypatch.setenv("CGT_PROGRESS", "1")
    monkeypatch.setattr(progress_mod, "DEFAULT_DELAY", 0.0)
    code = main(["cylinder", "--scale", "0.01", "--width", "32", "--height", "24",
                 "--timing-json"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0
    report = json.loads(out)  # stdout is exactly one JSON object
    assert report["particles"] > 0 and out.count("\n") == 1
    assert "cgt-render: loading cylinder" in err and "cgt-render: building the grid" in err


def test_cli_prints_no_bar_when_not_forced(monkeypatch, capsys):
    monkeypatch.delenv("CGT_PROGRESS", raising=False)
    code = main(["cylinder", "--scale", "0.01", "--width", "32", "--height", "24",
                 "--timing-json"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0 and json.loads(out)["particles"] > 0
    assert err == ""
