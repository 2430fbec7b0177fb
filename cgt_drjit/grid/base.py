"""What the sphere-center and standard grids share: their fields, the build skeleton, reporting."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import drjit as dr
import numpy as np
from drjit.llvm import Float, UInt32

from ..particles import ParticleSet
from .layout import DEFAULT_LAMBDA, DEFAULT_MACROCELL, GridLayout, GridParams, resolution
from .macrocells import Macrocells
from .particle_data import gather_records, upload_records
from .phases import PhaseTimer


@dataclass(frozen=True, eq=False)
class BuildInput:
    """What a grid's build phases read: the input-order records and their per-lane copy."""

    records: Float  # 8 N floats, input order
    layout: GridLayout
    g: GridParams  # the layout's kernel parameters
    n: int
    n_attributes: int
    timer: PhaseTimer  # started; each phase ends with timer.stop(name, *outputs)
    index: UInt32  # 0 .. n-1
    record: Any  # gather_records(records, index): each particle's 8 floats


@dataclass
class GridBase:
    """The fields both grids hold (each grid adds its index array, ``ids`` or ``refs``).

    ================  ==========================  ==================================
    field             type                        meaning
    ================  ==========================  ==================================
    layout            GridLayout                  origin, cell size, dimensions
    records           Float (8 N)                 x y z r v0..v3 per particle
    cell_start        UInt32 (ncells + 1)         first entry of each cell (CSR)
    macrocells        Macrocells                  count and attribute min/max per block
    n, r_max          int, float                  particle count, largest radius
    attribute_names   tuple of str                names of v0..v{k-1}
    phase_ms          dict                        insert / merge / macrocells times
    prepare_ms        float                       before the phases (``build`` only):
                                                  bounds, layout, records upload
    ================  ==========================  ==================================

    Subclasses say whether their grid spans the spheres or only their centres
    (``spans_spheres``), how the three build phases run (``build_phases``) and which array
    maps a cell's entries to particles (``index_map``).
    """

    spans_spheres: ClassVar[bool] = False  # bounds of the spheres, else of their centres

    layout: GridLayout
    records: Float
    cell_start: UInt32
    macrocells: Macrocells
    n: int
    r_max: float
    attribute_names: tuple[str, ...]
    phase_ms: dict[str, float] = field(default_factory=dict)
    prepare_ms: float = 0.0

    @classmethod
    def domain(cls, particles: ParticleSet) -> tuple[np.ndarray, np.ndarray]:
        """The box the grid divides into cells."""
        return particles.bounds if cls.spans_spheres else particles.center_bounds

    @classmethod
    def build(
        cls,
        particles: ParticleSet,
        lambda_: float = DEFAULT_LAMBDA,
        macrocell: int = DEFAULT_MACROCELL,
        records: Float | None = None,
    ):
        """Build from a ParticleSet (``records`` may pass an already uploaded copy); the host
        side before the phases (``prepare``) is timed as ``prepare_ms``."""
        timer = PhaseTimer()
        timer.start()
        layout, records = cls.prepare(particles, lambda_, macrocell, records)
        timer.stop("prepare")
        grid = cls.build_from_records(
            records, layout, particles.n, particles.r_max, particles.attribute_names
        )
        grid.prepare_ms = timer.ms["prepare"]
        return grid

    @classmethod
    def prepare(
        cls,
        particles: ParticleSet,
        lambda_: float = DEFAULT_LAMBDA,
        macrocell: int = DEFAULT_MACROCELL,
        records: Float | None = None,
    ) -> tuple[GridLayout, Float]:
        """What a build needs before its phases: the layout over the particles' bounds and
        the records in Dr.Jit memory (uploaded here unless given), evaluated."""
        lo, hi = cls.domain(particles)
        layout = resolution(lo, hi, particles.n, lambda_, macrocell, particles.r_max)
        if records is None:
            records = upload_records(particles)
        dr.eval(records)
        return layout, records

    @classmethod
    def build_from_records(
        cls,
        records: Float,
        layout: GridLayout,
        n: int,
        r_max: float,
        attribute_names: tuple[str, ...] = (),
    ) -> Self:
        """Build over ``n`` input-order records (8 floats each) in ``layout``'s cells."""
        timer = PhaseTimer()
        timer.start()
        index = dr.arange(UInt32, n)
        job = BuildInput(records, layout, layout.kernel_params(), n, len(attribute_names),
                         timer, index, gather_records(records, index))  # fmt: skip
        arrays = cls.build_phases(job)
        return cls(layout=layout, n=n, r_max=float(r_max), attribute_names=tuple(attribute_names),
                   phase_ms=dict(timer.ms), **arrays)  # fmt: skip

    @classmethod
    def build_phases(cls, job: BuildInput) -> dict[str, Any]:
        """Run insert, merge and macrocells (``timer.stop`` after each); the grid's arrays."""
        raise NotImplementedError

    @property
    def index_map(self) -> UInt32:
        """The UInt32 array a cell's CSR range indexes or maps to particles."""
        raise NotImplementedError

    @property
    def memory_bytes(self) -> int:
        """Bytes of the structure a traversal reads: records, cell starts, index map, macrocells."""
        return (
            4 * dr.width(self.records)
            + 4 * dr.width(self.cell_start)
            + 4 * dr.width(self.index_map)
            + self.macrocells.memory_bytes
        )

    @property
    def kernel_copy_bytes(self) -> int:
        """Bytes of the index-array copies the traversals' kernel views made of this grid (the
        pair view's even-length copies, ``traversal/kernel_grid.py``): memory held beside
        ``memory_bytes``, 0 until such a view is made."""
        return int(self.__dict__.get("_kernel_copy_bytes", 0))

    @property
    def build_ms(self) -> float:
        """The build phases (insert, merge, macrocells), from records in Dr.Jit memory."""
        return sum(self.phase_ms.values())

    @property
    def total_ms(self) -> float:
        """A whole ``build`` from particles: ``prepare_ms`` and the phases."""
        return self.prepare_ms + self.build_ms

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
            "kernel_copy_bytes": self.kernel_copy_bytes,
            "phase_ms": dict(self.phase_ms),
        }
