"""What the sphere-center and standard grids share: building from particles, reporting."""

from __future__ import annotations

import numpy as np
from drjit.llvm import Float

from ..particles import ParticleSet
from .layout import DEFAULT_LAMBDA, DEFAULT_MACROCELL, resolution
from .particle_data import upload_records


class GridBase:
    """Mixin of the two grid dataclasses (fields: layout, cell_start, n, r_max, phase_ms).

    Subclasses say which bounds their grid spans (``domain``) and implement
    ``build_from_records`` and ``memory_bytes``.
    """

    @staticmethod
    def domain(particles: ParticleSet) -> tuple[np.ndarray, np.ndarray]:
        """The box the grid divides into cells."""
        raise NotImplementedError

    @classmethod
    def build(
        cls,
        particles: ParticleSet,
        lambda_: float = DEFAULT_LAMBDA,
        macrocell: int = DEFAULT_MACROCELL,
        records: Float | None = None,
    ):
        """Build from a ParticleSet (``records`` may pass an already uploaded copy)."""
        lo, hi = cls.domain(particles)
        layout = resolution(lo, hi, particles.n, lambda_, macrocell, particles.r_max)
        if records is None:
            records = upload_records(particles)
        return cls.build_from_records(
            records, layout, particles.n, particles.r_max, particles.attribute_names
        )

    @property
    def build_ms(self) -> float:
        return sum(self.phase_ms.values())

    def cell_counts_numpy(self) -> np.ndarray:
        """Entries (particles or references) per cell, host copy, from the CSR starts."""
        return np.diff(self.cell_start.numpy().astype(np.int64))

    def summary(self) -> dict[str, object]:
        """Plain-number description for CLIs and JSON reports."""
        return {
            "particles": self.n,
            "dims": list(self.layout.dims),
            "cells": self.layout.ncells,
            "cell_size": self.layout.h,
            "macrocell": self.layout.macrocell,
            "macro_dims": list(self.layout.macro_dims),
            "r_max": self.r_max,
            "memory_bytes": self.memory_bytes,
            "bytes_per_particle": self.memory_bytes / self.n,
            "phase_ms": dict(self.phase_ms),
        }
