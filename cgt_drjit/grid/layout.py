"""Grid geometry shared by the builders and the traversals: resolution rule and cell indexing.

The paper's rule gives cubic cells of side ``h`` with about ``λ`` particles a
cell: ``n_axis = ceil(d_axis * cbrt(λ N / V))`` over the bounds of the sphere
centres. Everything a kernel needs (origin, 1/h, dimensions, macrocell size)
is handed to it as an opaque Dr.Jit variable, so one compiled kernel serves
every scene and every grid resolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import numpy as np
from drjit.llvm import Array3f, Array3u, Float, UInt32

DEFAULT_LAMBDA = 1.0
DEFAULT_MACROCELL = 6
MAX_CELLS = 1 << 31  # cell_start is UInt32-indexed


@dataclass(frozen=True)
class GridLayout:
    """Where the grid lies and how it is divided; plain host numbers.

    ``lo`` is the grid's minimum corner, ``h`` the side of its cubic cells,
    ``dims`` the cells per axis, ``macrocell`` the cells per macrocell side
    (so ``macro_dims = ceil(dims / macrocell)``).
    """

    lo: tuple[float, float, float]
    h: float
    dims: tuple[int, int, int]
    macrocell: int = DEFAULT_MACROCELL

    @property
    def ncells(self) -> int:
        return self.dims[0] * self.dims[1] * self.dims[2]

    @property
    def hi(self) -> tuple[float, float, float]:
        return tuple(self.lo[a] + self.dims[a] * self.h for a in range(3))  # type: ignore[return-value]

    @property
    def macro_dims(self) -> tuple[int, int, int]:
        m = self.macrocell
        return tuple(-(-n // m) for n in self.dims)  # type: ignore[return-value]

    @property
    def nmacrocells(self) -> int:
        d = self.macro_dims
        return d[0] * d[1] * d[2]

    def kernel_params(self) -> GridParams:
        """The layout as opaque Dr.Jit scalars for kernels (no recompilation per grid)."""
        return GridParams(
            lo=dr.opaque(Array3f, self.lo),
            inv_h=dr.opaque(Float, 1.0 / self.h),
            h=dr.opaque(Float, self.h),
            dims=dr.opaque(Array3u, self.dims),
            macrocell=dr.opaque(UInt32, self.macrocell),
            macro_dims=dr.opaque(Array3u, self.macro_dims),
        )


@dataclass
class GridParams:
    """Opaque kernel inputs describing a GridLayout (a PyTree, so loops may carry it)."""

    lo: Array3f
    inv_h: Float
    h: Float
    dims: Array3u
    macrocell: UInt32
    macro_dims: Array3u


def resolution(
    center_lo: np.ndarray,
    center_hi: np.ndarray,
    n: int,
    lambda_: float = DEFAULT_LAMBDA,
    macrocell: int = DEFAULT_MACROCELL,
    r_max: float = 1.0,
) -> GridLayout:
    """The paper's resolution rule with cubic cells, robust to flat and point-like data.

    Axes of zero extent (a plane or line of particles, a single particle)
    are left out of the density ``N / V``; if every extent is zero the cell
    side falls back to ``2 r_max``. A small pad keeps centres on the upper
    bound strictly inside the last cell.
    """
    if not lambda_ > 0 or not math.isfinite(lambda_):
        raise ValueError(f"grid: lambda_ must be a positive number, got {lambda_}")
    if macrocell < 1:
        raise ValueError(f"grid: macrocell size must be >= 1, got {macrocell}")
    lo = np.asarray(center_lo, np.float64)
    extent = np.asarray(center_hi, np.float64) - lo
    scale = max(float(np.abs(lo).max()), float(np.abs(extent).max()), 1e-30)
    spread = extent > 1e-6 * scale
    k = int(spread.sum())
    if k == 0:
        h = 2.0 * r_max
    else:
        volume = float(np.prod(extent[spread]))
        h = (volume / (lambda_ * n)) ** (1.0 / k)
    # ceil of d/h, forgiving the last-bit error of the cube root (5.0 must not round up to 6).
    dims = [
        max(1, math.ceil(e / h - 1e-9)) if s else 1 for e, s in zip(extent, spread, strict=True)
    ]
    if math.prod(dims) >= MAX_CELLS:
        raise ValueError(
            f"grid: {dims} cells exceed the {MAX_CELLS} supported; lower lambda_ ({lambda_})"
        )
    # Centre the grid on the data so the slack of the ceil is shared by both sides.
    slack = np.asarray(dims) * h - extent
    grid_lo = lo - 0.5 * slack
    return GridLayout(
        lo=tuple(float(v) for v in grid_lo), h=float(h), dims=tuple(dims), macrocell=macrocell
    )


# -- cell indexing: the one definition every kernel uses ----------------------


def cell_coords(p: Array3f, g: GridParams) -> Array3u:
    """Integer cell of a point, clamped into the grid (points outside snap to the border)."""
    f = (p - g.lo) * g.inv_h
    upper = Array3f(g.dims - 1)
    return Array3u(dr.clip(dr.floor(f), 0.0, upper))


def linear_cell(c: Array3u, g: GridParams) -> UInt32:
    """Row-major cell index, x fastest: ``x + nx (y + ny z)``."""
    return c.x + g.dims.x * (c.y + g.dims.y * c.z)


def cell_of_linear(cell: UInt32, g: GridParams) -> Array3u:
    """Cell coordinates of a row-major linear index (inverse of :func:`linear_cell`)."""
    yz = cell // g.dims.x
    return Array3u(cell % g.dims.x, yz % g.dims.y, yz // g.dims.y)


def macro_coords(c: Array3u, g: GridParams) -> Array3u:
    """Macrocell containing a cell."""
    return c // g.macrocell


def linear_macrocell(m: Array3u, g: GridParams) -> UInt32:
    """Row-major macrocell index, x fastest."""
    return m.x + g.macro_dims.x * (m.y + g.macro_dims.y * m.z)


def cell_coords_numpy(p: np.ndarray, layout: GridLayout, dtype: type = np.float64) -> np.ndarray:
    """Host twin of :func:`cell_coords`; ``dtype=np.float32`` repeats the kernel's rounding."""
    lo = np.asarray(layout.lo, dtype)
    inv_h = dtype(1.0 / layout.h)
    f = (np.asarray(p, dtype) - lo) * inv_h
    return np.clip(np.floor(f), 0, np.asarray(layout.dims) - 1).astype(np.int64)


def linear_cell_numpy(c: np.ndarray, layout: GridLayout) -> np.ndarray:
    """Host twin of :func:`linear_cell`."""
    nx, ny, _ = layout.dims
    return c[..., 0] + nx * (c[..., 1] + ny * c[..., 2])
