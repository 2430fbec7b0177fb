"""Compile-once checks: run code with Dr.Jit's kernel history on and list what it compiled."""

from __future__ import annotations

from collections.abc import Callable

import drjit as dr


def compiled_kernels(work: Callable[[], object]) -> tuple[list[dict], list[dict]]:
    """(all JIT launches, launches that were not served from this process's kernel cache).

    A kernel found in the on-disk cache also reports ``cache_hit``; only an in-memory hit
    (``cache_disk`` false) proves that an identical kernel already ran in this process.
    """
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        work()
        history = dr.kernel_history((dr.KernelType.JIT,))
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    fresh = [k for k in history if not k.get("cache_hit") or k.get("cache_disk")]
    return history, fresh
