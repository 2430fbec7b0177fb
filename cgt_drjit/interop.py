"""ASE and OVITO in and out of a ParticleSet (the ``interop`` extra: ``ase``, ``ovito``).

* :func:`from_ase`: an ``ase.Atoms``: positions; radii from ``ase.data`` (covalent by
  default, ``"vdw"``, or one ``radius``); attribute ``species_id`` (index into the sorted
  chemical symbols, kept in ``labels``) plus per-atom arrays asked for by name.
* :func:`from_ovito`: an OVITO ``DataCollection`` (what ``pipeline.compute()`` gives):
  positions, the ``Radius`` property (else ``radius``), attribute ``type`` (OVITO's
  numeric type ids, their names in ``labels``) plus properties asked for by name.
* :func:`read_with_ase` / :func:`read_with_ovito`: any file those packages read, one
  frame; their errors come back as one FormatError line naming the file.

Neither package is a dependency of cgt_drjit; each function says how to install it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from .io.errors import FormatError
from .particles import DEFAULT_RADIUS, MAX_ATTRIBUTES, ParticleSet


def _need(package: str):
    try:
        if package == "ase":
            import ase.data
            import ase.io

            return ase
        import ovito.io

        return ovito
    except ImportError as exc:
        raise ImportError(
            f"{package} is not installed: pip install 'cgt_drjit[interop]' ({exc})"
        ) from None


def _numeric_column(values: Any, n: int, name: str, source: str) -> np.ndarray:
    column = np.asarray(values)
    if column.shape != (n,) or column.dtype.kind not in "biuf":
        raise ValueError(
            f"{source}: {name!r} is not one number per particle (shape {column.shape}, "
            f"dtype {column.dtype}); only scalar per-particle values can be attributes"
        )
    return column.astype(np.float64)


def from_ase(
    atoms: Any,
    radius: float | None = None,
    radii: str = "covalent",
    attributes: Sequence[str] = (),
    source: str = "<ase.Atoms>",
) -> ParticleSet:
    """A ParticleSet of an ``ase.Atoms`` (module notes); ``attributes`` names per-atom
    arrays (``atoms.arrays``, e.g. "initial_charges", "tags") to keep besides species_id."""
    ase = _need("ase")
    n = len(atoms)
    symbols = np.asarray(atoms.get_chemical_symbols())
    kinds, index = np.unique(symbols, return_inverse=True)
    values: dict[str, np.ndarray] = {"species_id": index.reshape(-1)}
    if len(attributes) + 1 > MAX_ATTRIBUTES:
        raise ValueError(f"{source}: at most {MAX_ATTRIBUTES - 1} attributes besides species_id")
    for name in attributes:
        if name not in atoms.arrays:
            raise ValueError(f"{source}: no per-atom array {name!r}; it has {sorted(atoms.arrays)}")
        values[name] = _numeric_column(atoms.arrays[name], n, name, source)
    if radius is None:
        if radii not in ("covalent", "vdw"):
            raise ValueError(f"radii is {radii!r}; expected 'covalent' or 'vdw'")
        table = ase.data.covalent_radii if radii == "covalent" else ase.data.vdw_radii
        per_atom = np.asarray(table)[atoms.numbers]
        if not np.isfinite(per_atom).all():
            missing = sorted(set(symbols[~np.isfinite(per_atom)]))
            raise ValueError(f"{source}: ase.data has no {radii} radius for {missing}")
        r: np.ndarray | float = per_atom
    else:
        r = float(radius)
    labels = {"species_id": tuple(str(k) for k in kinds)}
    return ParticleSet(np.asarray(atoms.positions), r, values, source=source, labels=labels)


def from_ovito(
    data: Any,
    radius: float = DEFAULT_RADIUS,
    attributes: Sequence[str] = (),
    source: str = "<ovito.DataCollection>",
) -> ParticleSet:
    """A ParticleSet of an OVITO DataCollection (module notes); ``attributes`` names
    particle properties (e.g. "Potential Energy") to keep besides ``type``."""
    particles = data.particles
    n = int(particles.count)
    positions = np.asarray(particles.positions)
    keys = list(particles.keys())
    r: np.ndarray | float = float(radius)
    for name in ("Radius", "radius"):
        if name in keys:
            r = np.asarray(particles[name], dtype=np.float64)
            if (r <= 0).any():  # OVITO's "use the type's radius" marker is 0
                r = np.where(r > 0, r, radius)
            break
    values: dict[str, np.ndarray] = {}
    labels: dict[str, tuple[str, ...]] = {}
    if "Particle Type" in keys:
        types = particles["Particle Type"]
        ids = np.asarray(types, dtype=np.int64)
        values["type"] = ids
        names = {t.id: (t.name or str(t.id)) for t in types.types}
        if names:
            labels["type"] = tuple(names.get(i, str(i)) for i in range(max(names) + 1))
    if len(values) + len(attributes) > MAX_ATTRIBUTES:
        raise ValueError(f"{source}: at most {MAX_ATTRIBUTES} attributes in all")
    for name in attributes:
        if name not in keys:
            raise ValueError(f"{source}: no particle property {name!r}; it has {keys}")
        values[name] = _numeric_column(particles[name], n, name, source)
    return ParticleSet(positions, r, values, source=source, labels=labels)


def read_with_ase(path: str | os.PathLike[str], index: int | None = None, **options) -> ParticleSet:
    """Frame ``index`` (default the first) of any file ``ase.io.read`` reads, via from_ase."""
    ase = _need("ase")
    name = os.fspath(path)
    try:
        atoms = ase.io.read(name, index=0 if index is None else index)
    except Exception as exc:  # ase raises many types; all mean "cannot read this file"
        raise FormatError(name, f"ase cannot read it: {type(exc).__name__}: {exc}") from None
    frame = 0 if index is None else index
    return from_ase(atoms, source=f"{name} (frame {frame}, read by ase)", **options)


def read_with_ovito(
    path: str | os.PathLike[str], index: int | None = None, **options
) -> ParticleSet:
    """Frame ``index`` (default the first) of any file OVITO's ``import_file`` reads."""
    ovito = _need("ovito")
    name = os.fspath(path)
    try:
        pipeline = ovito.io.import_file(name)
        frames = pipeline.source.num_frames
        frame = 0 if index is None else (index if index >= 0 else frames + index)
        if not 0 <= frame < frames:
            raise IndexError(f"{name}: step {index} out of range; the file holds {frames}")
        data = pipeline.compute(frame)
    except IndexError:
        raise
    except Exception as exc:  # OVITO raises RuntimeError and others
        raise FormatError(name, f"OVITO cannot read it: {type(exc).__name__}: {exc}") from None
    return from_ovito(data, source=f"{name} (frame {frame}, read by OVITO)", **options)
