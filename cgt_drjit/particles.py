"""The particle data model: one time step (ParticleSet) and a lazy series (TimeSeries).

A ParticleSet is what every other part consumes: sphere centres, radii and up
to four named scalar attributes, all float32 as the grid stores them (8 floats
a particle: x y z r v0..v3). Validation happens once, here, so that kernels
never see NaN, a non-positive radius or mismatched lengths.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

MAX_ATTRIBUTES = 4
DEFAULT_RADIUS = 0.5  # radius of every particle when a file or caller gives none


class ParticleDataError(ValueError):
    """Invalid particle data; the message names the source, the field and the value."""


class EmptyStepError(ParticleDataError):
    """A time step that holds no particles (e.g. before ``fix pour`` inserts any): a series
    shows it as background instead of stopping."""


def _where(source: str, field_name: str) -> str:
    return f"{source}: field '{field_name}'"


def _as_float32(value: object, source: str, field_name: str) -> np.ndarray:
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nesting, objects numpy cannot convert
        raise ParticleDataError(
            f"{_where(source, field_name)} is not a numeric array ({exc})"
        ) from None
    if array.dtype.kind not in "fiu":
        raise ParticleDataError(
            f"{_where(source, field_name)} has dtype {array.dtype}; expected real numbers (float32)"
        )
    with np.errstate(over="ignore"):
        result = np.ascontiguousarray(array, dtype=np.float32)
    if result.base is not None and np.may_share_memory(result, array):
        # A view of someone else's buffer: freezing the view would not stop writes through
        # its base after validation, so take a copy. (A float32 array that owns its data is
        # adopted without a copy and frozen.)
        result = result.copy()
    if array.dtype.kind == "f" and array.dtype.itemsize > 4:
        overflow = np.isinf(result.reshape(array.shape)) & np.isfinite(array)
        if overflow.any():
            index = tuple(np.argwhere(overflow)[0])
            at = f" at particle {index[0]}" if index else ""
            raise ParticleDataError(
                f"{_where(source, field_name)} holds {float(array[index]):g}{at}, too large "
                f"for float32 (max {float(np.finfo(np.float32).max):g}; "
                f"{int(overflow.sum())} value(s) affected)"
            )
    return result


# Rows of an (N, k) array reduced together as one row of EXTREMA_ROWS * k values: numpy
# reduces along axis 0 with SIMD only over a long inner dimension. 1M rows of 3 float32,
# 2-core Zen 3 EPYC, medians of 21: 0.91 ms against 4.6 ms column by column, and 28 ms for
# ``min(axis=0)`` over the (N, 3) array itself.
EXTREMA_ROWS = 512


def _column_extrema(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum and maximum of each column of an (N, k) array, N >= 1."""
    n, k = a.shape
    whole = n - n % EXTREMA_ROWS
    wide = np.ascontiguousarray(a[:whole]).reshape(-1, EXTREMA_ROWS * k)
    parts_lo, parts_hi = [a[whole:]], [a[whole:]]
    if whole:
        parts_lo.append(wide.min(axis=0).reshape(EXTREMA_ROWS, k))
        parts_hi.append(wide.max(axis=0).reshape(EXTREMA_ROWS, k))
    lo = np.concatenate(parts_lo).min(axis=0).astype(a.dtype)
    hi = np.concatenate(parts_hi).max(axis=0).astype(a.dtype)
    return lo, hi


def _check_finite(array: np.ndarray, source: str, field_name: str) -> None:
    # One pass over all the values first (815k positions: 0.36 ms; a per-row reduction of
    # the flags, which the error message needs, took 16.8 ms), the details only on failure.
    if np.isfinite(array).all():
        return
    bad = ~np.isfinite(array)
    if bad.ndim > 1:
        bad = bad.any(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParticleDataError(
            f"{_where(source, field_name)} holds a non-finite value at particle {i}: {array[i]} "
            f"({int(bad.sum())} particle(s) affected; NaN/inf, or too large for float32)"
        )


@dataclass(frozen=True, eq=False)
class ParticleSet:
    """Spheres with optional per-particle attributes, validated on construction.

    ===============  =====================  =======================================
    name             type                   meaning
    ===============  =====================  =======================================
    positions        float32 (N, 3)         sphere centres
    radii            float32 (N,) or float  radius per particle, or one for all
    attributes       float32 (N, k), k<=4   scalar attributes (colour maps, culling)
    attribute_names  tuple of k str         names of the attribute columns
    source           str                    where the data came from (for errors)
    labels           dict name -> tuple     categorical attributes: value i means
                                            labels[name][i] (e.g. element symbols)
    ===============  =====================  =======================================

    Example::

        ps = ParticleSet(np.random.rand(1000, 3), 0.01, {"speed": np.random.rand(1000)})
    """

    positions: np.ndarray
    radii: np.ndarray | float
    attributes: np.ndarray | dict[str, np.ndarray] | None = None
    attribute_names: Sequence[str] | None = None
    source: str = "<memory>"
    labels: dict[str, tuple[str, ...]] | None = None
    _radius_scalar: float | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        src = self.source
        positions = _as_float32(self.positions, src, "positions")
        if positions.ndim != 2 or positions.shape[1] != 3:
            raise ParticleDataError(
                f"{_where(src, 'positions')} has shape {positions.shape}; expected (N, 3)"
            )
        n = positions.shape[0]
        if n == 0:
            raise ParticleDataError(f"{_where(src, 'positions')} is empty: a scene needs N >= 1")
        _check_finite(positions, src, "positions")

        radii = _as_float32(self.radii, src, "radii")
        radius_scalar: float | None = None
        if radii.ndim == 0 or radii.shape == (1,):
            radius_scalar = float(radii.reshape(()))
            if not np.isfinite(radius_scalar) or radius_scalar <= 0:
                raise ParticleDataError(
                    f"{_where(src, 'radii')} is {radius_scalar}; a radius must be finite and > 0"
                )
            radii = np.broadcast_to(np.float32(radius_scalar), (n,))
        else:
            if radii.ndim != 1 or radii.shape[0] != n:
                raise ParticleDataError(
                    f"{_where(src, 'radii')} has shape {radii.shape}; expected a scalar or ({n},) "
                    f"to match {n} positions"
                )
            _check_finite(radii, src, "radii")
            bad = radii <= 0
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ParticleDataError(
                    f"{_where(src, 'radii')} is {radii[i]} at particle {i} "
                    f"({int(bad.sum())} non-positive radii); a radius must be > 0"
                )

        names, attributes = self._validated_attributes(n)
        labels = {str(k): tuple(str(x) for x in v) for k, v in (self.labels or {}).items()}
        for name in labels:
            if name not in names:
                raise ParticleDataError(
                    f"{_where(src, 'labels')} names {name!r}, not one of the attributes "
                    f"{list(names)}"
                )
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "radii", radii)
        object.__setattr__(self, "attributes", attributes)
        object.__setattr__(self, "attribute_names", names)
        object.__setattr__(self, "_radius_scalar", radius_scalar)
        for array in (positions, radii, attributes):
            array.setflags(write=False)
            if isinstance(array.base, np.ndarray):  # e.g. a 1-D attribute column as (N, 1)
                array.base.setflags(write=False)

    def _validated_attributes(self, n: int) -> tuple[tuple[str, ...], np.ndarray]:
        src = self.source
        raw = self.attributes
        if isinstance(raw, dict):
            if self.attribute_names is not None:
                raise ParticleDataError(
                    f"{src}: give attribute names either as dict keys or as attribute_names"
                )
            names = tuple(str(k) for k in raw)
            columns = [_as_float32(v, src, f"attributes[{k!r}]") for k, v in raw.items()]
            for name, column in zip(names, columns, strict=True):
                if column.shape != (n,):
                    raise ParticleDataError(
                        f"{_where(src, f'attributes[{name!r}]')} has shape {column.shape}; "
                        f"expected ({n},) to match {n} positions"
                    )
            values = np.stack(columns, axis=1) if columns else np.zeros((n, 0), np.float32)
        elif raw is None:
            if self.attribute_names:
                raise ParticleDataError(f"{src}: attribute_names given without attributes")
            names, values = (), np.zeros((n, 0), np.float32)
        else:
            values = _as_float32(raw, src, "attributes")
            if values.ndim == 1:
                values = values[:, None]
            if values.ndim != 2 or values.shape[0] != n:
                raise ParticleDataError(
                    f"{_where(src, 'attributes')} has shape {values.shape}; expected ({n}, k)"
                )
            k = values.shape[1]
            names = (
                tuple(str(s) for s in self.attribute_names)
                if self.attribute_names is not None
                else tuple(f"attr{i}" for i in range(k))
            )
            if len(names) != k:
                raise ParticleDataError(
                    f"{_where(src, 'attribute_names')} has {len(names)} names for {k} columns"
                )
        if len(names) > MAX_ATTRIBUTES:
            raise ParticleDataError(
                f"{_where(src, 'attributes')} has {len(names)} attributes {list(names)}; "
                f"at most {MAX_ATTRIBUTES} fit the grid's 8-float particle record"
            )
        if len(set(names)) != len(names) or any(not s for s in names):
            raise ParticleDataError(
                f"{_where(src, 'attribute_names')} must be unique and non-empty: {list(names)}"
            )
        for i, name in enumerate(names):
            _check_finite(values[:, i], src, f"attributes[{name!r}]")
        return names, np.ascontiguousarray(values)

    # -- derived quantities ---------------------------------------------------
    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.positions.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def radius_scalar(self) -> float | None:
        """The common radius when every particle has the same one, else None."""
        return self._radius_scalar

    @property
    def r_max(self) -> float:
        """Largest radius (the frustum enlargement and neighbourhood of the grid)."""
        return self._radius_scalar if self._radius_scalar is not None else float(self.radii.max())

    @property
    def center_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds of the sphere centres (the grid's domain)."""
        return _column_extrema(self.positions)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds of the spheres themselves (centres +- radius)."""
        if self._radius_scalar is not None:  # float32 rounding is monotone: the same bounds
            r = np.float32(self._radius_scalar)
            lo, hi = self.center_bounds
            return lo - r, hi + r
        r = self.radii
        columns = [self.positions[:, k] for k in range(3)]
        lo = np.array([(c - r).min() for c in columns], np.float32)
        hi = np.array([(c + r).max() for c in columns], np.float32)
        return lo, hi

    def attribute(self, name: str) -> np.ndarray:
        """The column of one named attribute."""
        try:
            return self.attributes[:, self.attribute_names.index(name)]
        except ValueError:
            raise KeyError(
                f"{self.source}: no attribute {name!r}; available: {list(self.attribute_names)}"
            ) from None

    def subset(self, keep: np.ndarray) -> ParticleSet:
        """The particles selected by a boolean mask or index array (order kept)."""
        radii = self._radius_scalar if self._radius_scalar is not None else self.radii[keep]
        return ParticleSet(
            self.positions[keep],
            radii,
            self.attributes[keep],
            self.attribute_names,
            source=f"{self.source}[subset]",
            labels=self.labels,
        )

    @classmethod
    def from_ase(cls, atoms, **options) -> ParticleSet:
        """From an ``ase.Atoms`` (species as labelled types, radii from ase.data); see
        :func:`cgt_drjit.interop.from_ase`."""
        from .interop import from_ase

        return from_ase(atoms, **options)

    @classmethod
    def from_ovito(cls, data_collection, **options) -> ParticleSet:
        """From an OVITO DataCollection; see :func:`cgt_drjit.interop.from_ovito`."""
        from .interop import from_ovito

        return from_ovito(data_collection, **options)

    def replace(self, **changes) -> ParticleSet:
        """A copy with some fields changed (radii, attributes as a dict, source, labels)."""
        fields = {
            "positions": self.positions,
            "radii": self._radius_scalar if self._radius_scalar is not None else self.radii,
            "attributes": {n: self.attribute(n) for n in self.attribute_names},
            "source": self.source,
            "labels": self.labels,
        }
        fields.update(changes)
        return ParticleSet(**fields)

    def __repr__(self) -> str:
        lo, hi = self.bounds
        return (
            f"ParticleSet(n={self.n}, r_max={self.r_max:g}, "
            f"attributes={list(self.attribute_names)}, "
            f"bounds={lo.tolist()}..{hi.tolist()}, source={self.source!r})"
        )


class TimeSeries:
    """An ordered sequence of time steps, each loaded only when asked for.

    Steps are given as loader callables so that a long series (JP8's 173
    steps, a multi-step LAMMPS dump) never sits in memory at once. Every step
    must carry the attribute names of the first one; a step that does not
    raises ParticleDataError naming the step.
    """

    def __init__(
        self,
        loaders: Sequence[Callable[[], ParticleSet]],
        times: Sequence[float] | None = None,
        source: str = "<memory>",
    ) -> None:
        if len(loaders) == 0:
            raise ParticleDataError(f"{source}: a time series needs at least one step")
        self._loaders = list(loaders)
        self.times = list(times) if times is not None else list(range(len(loaders)))
        if len(self.times) != len(self._loaders):
            raise ParticleDataError(
                f"{source}: {len(self.times)} times for {len(self._loaders)} steps"
            )
        for k in range(1, len(self.times)):
            a, b = self.times[k - 1], self.times[k]
            if not b > a:  # also catches NaN, for which b <= a is False
                raise ParticleDataError(
                    f"{source}: time steps are not strictly increasing: "
                    f"step {k} has time {b} after {a}"
                )
        self.source = source
        self._attribute_names: tuple[str, ...] | None = None
        self._names_step = 0  # the step the shared attribute names were read from

    def __len__(self) -> int:
        return len(self._loaders)

    @property
    def attribute_names(self) -> tuple[str, ...]:
        """Attribute names shared by every step (read from the first step)."""
        if self._attribute_names is None:
            self._attribute_names = tuple(self._loaders[0]().attribute_names)
        return self._attribute_names

    def __getitem__(self, k: int) -> ParticleSet:
        if not -len(self) <= k < len(self):
            raise IndexError(f"{self.source}: step {k} out of range 0..{len(self) - 1}")
        k %= len(self)
        step = self._loaders[k]()
        if self._attribute_names is None:
            self._attribute_names = tuple(step.attribute_names)
            self._names_step = k
        elif tuple(step.attribute_names) != self._attribute_names:
            raise ParticleDataError(
                f"{self.source}: step {k} (time {self.times[k]}) has attributes "
                f"{list(step.attribute_names)}, but the series has {list(self._attribute_names)} "
                f"(read from step {self._names_step})"
            )
        return step

    def __iter__(self) -> Iterator[ParticleSet]:
        for k in range(len(self)):
            yield self[k]
