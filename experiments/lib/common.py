"""Plumbing shared by the experiment scripts: machine description, honest timing, output files.

Every time a script reports comes from this module (``time_ms``, ``interleave``,
``time_builds``' callers): the work is evaluated and Dr.Jit's queue drained
(``dr.eval`` + ``dr.sync_thread``) before the clock stops; ``WARMUP`` untimed runs come
first (the first compiles; its JIT codegen + backend time is read off Dr.Jit's kernel
history and reported apart); then ``REPEATS`` timed runs. A comparison of A and B
times them round-robin in one loop (``interleave``), so both see the same machine
state; the result is a ``Spread``: the median, which is what a table prints first, and
the min and max of the timed runs, which decide whether a difference is "within noise".
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import drjit as dr

import cgt_drjit  # noqa: F401  (selects a working libLLVM before drjit loads)

ROOT = Path(__file__).resolve().parents[2]
TABLES = ROOT / "paper_tables"
FIGURES = ROOT / "figures"


def _cpu_flags() -> set[str]:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _cpu_model() -> str:
    """The CPU's model name and, where the kernel gives them, its family and model numbers:
    virtual machines name different generations alike ("AMD EPYC" for Zen 1 and Zen 3)."""
    try:
        fields: dict[str, str] = {}
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if not key.strip() and fields:
                break  # the first processor's block ends
            fields.setdefault(key.strip(), value.strip())
        name = fields.get("model name")
        if name:
            if "cpu family" in fields and "model" in fields:
                name += f" (family {fields['cpu family']}, model {fields['model']})"
            return name
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, Any]:
    """What the numbers were measured on: CPU, cores, SIMD, threads, library versions."""
    import mitsuba

    flags = _cpu_flags()
    simd = (
        "AVX-512 (16 float lanes)"
        if "avx512f" in flags
        else "AVX2 (8 float lanes)"
        if "avx2" in flags
        else "unknown"
    )
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "simd": simd,
        "drjit_threads": dr.thread_count(),
        "drjit": dr.__version__,
        "mitsuba": mitsuba.__version__,
        "llvm": ".".join(map(str, cgt_drjit.LLVM_VERSION)),
        "python": platform.python_version(),
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }


def machine_markdown(info: dict[str, Any]) -> str:
    return (
        f"Machine: {info['cpu']}, {info['cores']} cores, {info['simd']}; Dr.Jit threads: "
        f"{info['drjit_threads']}; drjit {info['drjit']}, mitsuba {info['mitsuba']}, "
        f"LLVM {info['llvm']}, Python {info['python']}; measured {info['date']}."
    )


def load_average() -> float:
    """The machine's 1-minute load average (0.0 where the system reports none)."""
    try:
        return os.getloadavg()[0]
    except OSError:
        return 0.0


def load_note(before_after: Sequence[float] | None, cores: int | None) -> str:
    """What a run's record says of the machine's load: the measured 1-minute load averages
    before and after it, or, for a record made before they were kept, that it was shared."""
    if not before_after:
        return ("Measured on a machine shared with other jobs (this record keeps no load "
                "average): compare the rows of this run with each other only.")  # fmt: skip
    before, after = before_after
    return (f"1-minute load average {before:.1f} before the run and {after:.1f} after it, on "
            f"{cores} cores (the run's own work included): compare the rows of this run with "
            "each other only.")  # fmt: skip


REPEATS = 7  # timed runs per figure (the design's minimum), in quick mode too
WARMUP = 2  # untimed runs first: the first compiles, the second pays first-touch costs


class Spread(float):
    """A measured quantity: its value is the median of ``samples``; ``lo``/``hi`` their range.

    ``compile_ms`` is the JIT compile time (codegen + backend) of the first warm-up run,
    when measured. Arithmetic on a Spread gives a plain float; use ``map`` (one sample at a
    time, e.g. ms -> fps) and ``ratio`` (paired samples of an interleaved loop) to keep
    the spread.
    """

    samples: tuple[float, ...]
    compile_ms: float | None

    def __new__(cls, samples: Sequence[float], compile_ms: float | None = None) -> Spread:
        values = tuple(float(v) for v in samples)
        if not values:
            raise ValueError("Spread: no samples")
        self = super().__new__(cls, statistics.median(values))
        self.samples = values
        self.compile_ms = compile_ms
        return self

    @property
    def lo(self) -> float:
        return min(self.samples)

    @property
    def hi(self) -> float:
        return max(self.samples)

    def map(self, f: Callable[[float], float]) -> Spread:
        """``f`` applied to every sample (the median of the results, their range)."""
        return Spread([f(v) for v in self.samples], self.compile_ms)

    def overlaps(self, other: float) -> bool:
        """Whether the two ranges [lo, hi] share a value (a plain float is a point)."""
        lo, hi = spread_range(other)
        return self.lo <= hi and lo <= self.hi

    def summary(self) -> dict[str, Any]:
        """What the JSON records: median, min, max, every sample and the compile time."""
        out: dict[str, Any] = {"median": float(self), "min": self.lo, "max": self.hi,
                               "n": len(self.samples), "samples": list(self.samples)}  # fmt: skip
        if self.compile_ms is not None:
            out["compile_ms"] = self.compile_ms
        return out


def spread_range(v: float) -> tuple[float, float]:
    """(lo, hi) of a Spread, (v, v) of a plain number."""
    return (v.lo, v.hi) if isinstance(v, Spread) else (float(v), float(v))


def ratio(a: float, b: float) -> float:
    """a / b; for two Spreads of one interleaved loop, the median and range of the per-round
    ratios (paired samples), otherwise the ratio of the medians."""
    if isinstance(a, Spread) and isinstance(b, Spread) and len(a.samples) == len(b.samples):
        return Spread([x / y for x, y in zip(a.samples, b.samples, strict=True)])
    if isinstance(a, Spread) and not isinstance(b, Spread):
        return a.map(lambda x: x / float(b))
    if isinstance(b, Spread) and not isinstance(a, Spread):
        return b.map(lambda y: float(a) / y)
    return float(a) / float(b)


def within_noise(a: float, b: float) -> bool:
    """Whether the difference between a and b is smaller than their measured spread."""
    lo_a, hi_a = spread_range(a)
    lo_b, hi_b = spread_range(b)
    return lo_a <= hi_b and lo_b <= hi_a


def jit_history(call: Callable[[], Any], every_kind: bool = False) -> tuple[Any, list[dict]]:
    """(result, the JIT kernels it launched) of one call of ``call`` (Dr.Jit's history);
    ``every_kind``: Dr.Jit's built-in kernels too (sorts' permutations, prefix sums, memsets)."""
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        result = call()
        dr.sync_thread()
        history = dr.kernel_history() if every_kind else dr.kernel_history((dr.KernelType.JIT,))
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    return result, history


def with_kernel_history(call: Callable[[], Any]) -> tuple[Any, float, int]:
    """(result, JIT codegen + backend ms, kernels launched) of one call of ``call``."""
    result, history = jit_history(call)
    ms = sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0) for k in history)
    return result, ms, len(history)


def timed(run: Callable[[], Any]) -> Callable[[], float]:
    """A run that returns its wall ms: ``run()``'s result evaluated and synced in the clock."""

    def once() -> float:
        dr.sync_thread()
        start = time.perf_counter()
        dr.eval(run())
        dr.sync_thread()
        return (time.perf_counter() - start) * 1e3

    return once


def interleave(runs: Mapping[str, Callable[[], float]], repeats: int = REPEATS,
               warmup: int = WARMUP) -> dict[str, Spread]:  # fmt: skip
    """Time several runs round-robin, run by run, in one loop.

    Each entry of ``runs`` does one run and returns the ms it measured (``timed`` wraps a
    Dr.Jit callable; a render returns its own ``render_ms``). ``warmup`` rounds come
    first, untimed (the first one's JIT compile time is kept per run); then ``repeats``
    rounds, each starting at the next entry (so no run always goes first).
    """
    names = list(runs)
    compile_of: dict[str, float] = {}
    for w in range(warmup):
        for name in names:
            if w == 0:
                _, compile_of[name], _ = with_kernel_history(runs[name])
            else:
                runs[name]()
    samples: dict[str, list[float]] = {name: [] for name in names}
    for i in range(repeats):
        for k in range(len(names)):
            name = names[(i + k) % len(names)]
            samples[name].append(float(runs[name]()))
    return {name: Spread(samples[name], compile_of.get(name)) for name in names}


def time_ms(run: Callable[[], Any], repeats: int = REPEATS, warmup: int = WARMUP) -> Spread:
    """Wall ms of ``run()`` (a Dr.Jit callable; its result evaluated and synced each time)."""
    return interleave({"run": timed(run)}, repeats, warmup)["run"]


def compile_ms(run: Callable[[], Any]) -> tuple[float, int]:
    """(JIT codegen + backend ms, kernels launched) of one evaluated call of ``run``."""
    _, ms, kernels = with_kernel_history(lambda: dr.eval(run()))
    return ms, kernels


def plain(obj: Any) -> Any:
    """``obj`` with every Spread replaced by its ``summary()`` dict (for the JSON)."""
    if isinstance(obj, Spread):
        return obj.summary()
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [plain(v) for v in obj]
    return obj


def revive(obj: Any) -> Any:
    """The inverse of ``plain``: every summary dict (median, samples, ...) a Spread again."""
    if isinstance(obj, dict) and "samples" in obj and "median" in obj:
        return Spread(obj["samples"], obj.get("compile_ms"))
    if isinstance(obj, dict):
        return {k: revive(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [revive(v) for v in obj]
    return obj


def median_of(v: Any) -> float:
    """The number a JSON field holds: a plain number or a Spread's summary dict."""
    return float(v["median"]) if isinstance(v, dict) else float(v)


def timing_note(repeats: int, warmup: int = WARMUP) -> str:
    """The sentence every table states under its numbers."""
    return (f"Times: median (min-max) of {repeats} timed runs after {warmup} untimed warm-up "
            "runs (the first compiles; its JIT compile time is in the JSON, apart), each "
            "evaluated and synced before the clock stops; the configurations compared in a "
            "row are timed round-robin in one loop, and ratios are medians (min-max) of the "
            "per-round ratios.")  # fmt: skip


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """``payload`` as JSON; every Spread in it becomes its summary (median, min, max, ...)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(plain(payload), indent=2, default=float) + "\n")


def write_markdown(stem: str, lines: list[str], echo: bool = False) -> None:
    """paper_tables/STEM.md from its lines (and the lines printed, with ``echo``)."""
    text = "\n".join(lines).rstrip("\n") + "\n"
    TABLES.mkdir(parents=True, exist_ok=True)
    (TABLES / f"{stem}.md").write_text(text)
    print(text if echo else f"wrote paper_tables/{stem}.md", end="" if echo else "\n")


def markdown_table(header: list[str], rows: list[list[Any]]) -> str:
    def number(v: float) -> str:
        return f"{v:,.2f}" if abs(v) >= 0.01 or v == 0 else f"{v:.2e}"

    def cell(v: Any) -> str:
        if isinstance(v, Spread):
            return f"{number(v)} ({number(v.lo)}-{number(v.hi)})"
        if isinstance(v, float):
            return f"{v:,.2f}" if abs(v) >= 0.01 or v == 0 else f"{v:.2e}"
        if isinstance(v, int):
            return f"{v:,}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)
