"""Compile-once checks: which kernels a piece of work needed that an earlier run did not."""

from __future__ import annotations

from collections.abc import Callable

import drjit as dr


def kernel_history(work: Callable[[], object]) -> list[dict]:
    """The JIT kernel launches of ``work`` (Dr.Jit's kernel history)."""
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        work()
        return dr.kernel_history((dr.KernelType.JIT,))
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)


def compiled_kernels(
    warmup: Callable[[], object], work: Callable[[], object]
) -> tuple[list[dict], list[dict]]:
    """(launches of ``work``, those that ``warmup`` did not already launch).

    A kernel counts as new if it was compiled (no cache hit) or if its hash, which
    covers every literal baked into it, never ran during the warm-up. Hashes are used
    rather than Dr.Jit's disk-cache flag, which also marks kernels that a warm-up had
    already loaded.
    """
    seen = {k["hash"] for k in kernel_history(warmup)}
    history = kernel_history(work)
    fresh = [k for k in history if not k.get("cache_hit") or k["hash"] not in seen]
    return history, fresh
