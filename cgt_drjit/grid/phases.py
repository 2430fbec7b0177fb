"""Honest phase timing for grid builds: each phase ends with eval + sync before the clock."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import drjit as dr


@dataclass
class PhaseTimer:
    """Wall-clock milliseconds per named build phase (Table IV: insert / merge / macrocells)."""

    ms: dict[str, float] = field(default_factory=dict)
    _t0: float = field(default=0.0, repr=False)

    def start(self) -> None:
        dr.sync_thread()
        self._t0 = time.perf_counter()

    def stop(self, phase: str, *values: object) -> None:
        """Evaluate ``values``, wait for the kernels, and charge the time to ``phase``."""
        if values:
            dr.eval(*values)
        dr.sync_thread()
        now = time.perf_counter()
        self.ms[phase] = self.ms.get(phase, 0.0) + (now - self._t0) * 1e3
        self._t0 = now

    @property
    def total_ms(self) -> float:
        return sum(self.ms.values())
