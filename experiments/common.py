"""Plumbing shared by the experiment scripts: machine description, honest timing, output files.

Every figure a script reports comes from ``time_ms``: the work is evaluated
and Dr.Jit's queue drained (``dr.eval`` + ``dr.sync_thread``) before the clock
stops, warm-up runs (which include JIT compilation) are discarded, and the
median of the timed runs is quoted next to min/max.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import drjit as dr

import cgt_drjit  # noqa: F401  (selects a working libLLVM before drjit loads)

ROOT = Path(__file__).resolve().parent.parent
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
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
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


def time_ms(
    run: Callable[[], Any], repeats: int = 5, warmup: int = 1
) -> dict[str, float | list[float]]:
    """Median/min/max wall ms of ``run()`` whose result is evaluated and synced each time."""
    for _ in range(warmup):
        dr.eval(run())
        dr.sync_thread()
    samples = []
    for _ in range(repeats):
        dr.sync_thread()
        start = time.perf_counter()
        dr.eval(run())
        dr.sync_thread()
        samples.append((time.perf_counter() - start) * 1e3)
    return {
        "median_ms": statistics.median(samples),
        "min_ms": min(samples),
        "max_ms": max(samples),
        "samples_ms": samples,
    }


def compile_ms(run: Callable[[], Any]) -> tuple[float, int]:
    """(JIT codegen + backend ms, kernels launched) of one call, read off the kernel history."""
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        dr.eval(run())
        dr.sync_thread()
        history = dr.kernel_history((dr.KernelType.JIT,))
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    ms = sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0) for k in history)
    return ms, len(history)


def write_json(path: Path, payload: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2, default=float) + "\n")


def markdown_table(header: list[str], rows: list[list[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:,.2f}" if abs(v) >= 0.01 or v == 0 else f"{v:.2e}"
        if isinstance(v, int):
            return f"{v:,}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)
