"""A grid as the traversal kernels read it: Dr.Jit arrays only, never host values.

Every value a kernel needs from a grid (its layout, the frustum shift, the macrocells)
enters as a Dr.Jit array, made once per grid. So a frozen frame (``frozen.py``) can
take the view as its input: a new grid of another layout, as every step of a time
series builds, replays the recorded kernels instead of tracing them again, and no host
value of an old grid can be baked into them.

A traversal that reads index arrays in pairs (``index_gather.py``) takes a second view,
made on first use, whose cell starts, macrocell counts and references are copies of even
length (one entry of padding): ``kernel_grid(grid, pairs=True)``; the grid counts their
bytes as its ``kernel_copy_bytes``.
"""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr
from drjit.llvm import Float, UInt32

from ..grid.layout import GridParams
from ..grid.sphere_center import SphereCenterGrid
from ..grid.standard import StandardGrid
from .frustum import rounding_margin
from .index_gather import padded


@dataclass
class KernelGrid:
    """The arrays of a grid that traversals read (a PyTree: ``dr.freeze`` may take it)."""

    standard: bool  # a standard grid: records in input order, reached through ``refs``
    params: GridParams
    records: Float
    cell_start: UInt32
    refs: UInt32 | None  # standard grid: record index per reference
    ids: UInt32 | None  # sphere-center grid: input index of each sorted record
    macro_count: UInt32
    macro_bounds: Float
    frustum_shift: Float  # CGT's frustum enlargement: r_max (sphere-center) + float32 slack
    ray_reach: Float  # the single-ray DDA's: r_max + float32 slack, on either grid
    even: bool = False  # the index arrays have even lengths (may be read in pairs)


def kernel_grid(
    grid: SphereCenterGrid | StandardGrid | KernelGrid, pairs: bool = False
) -> KernelGrid:
    """The grid's kernel view (made on first use and kept with the grid); ``pairs``: the
    view whose index arrays may be read in pairs."""
    if isinstance(grid, KernelGrid):
        if pairs and not grid.even:
            raise ValueError("kernel_grid: this view's index arrays cannot be read in pairs")
        return grid
    key = "_kernel_view_pairs" if pairs else "_kernel_view"
    view = grid.__dict__.get(key)
    if view is None:
        standard = isinstance(grid, StandardGrid)
        margin = rounding_margin(grid.layout, grid.r_max)
        index = padded if pairs else (lambda array: array)
        view = KernelGrid(
            standard=standard,
            params=grid.layout.kernel_params(),
            records=grid.records,
            cell_start=index(grid.cell_start),
            refs=index(grid.refs) if standard else None,
            ids=None if standard else grid.ids,
            macro_count=index(grid.macrocells.count),
            macro_bounds=grid.macrocells.bounds,
            frustum_shift=dr.opaque(Float, (0.0 if standard else grid.r_max) + margin),
            ray_reach=dr.opaque(Float, grid.r_max + margin),
            even=pairs,
        )
        grid.__dict__[key] = view
        if pairs:  # the copies, counted as the grid's kernel_copy_bytes
            copies = [a for a in (view.cell_start, view.refs, view.macro_count) if a is not None]
            grid.__dict__["_kernel_copy_bytes"] = sum(4 * dr.width(a) for a in copies)
    return view
