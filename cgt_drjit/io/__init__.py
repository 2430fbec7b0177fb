"""Scene files in and out: one entry point per job, dispatching on the file.

* ``load_scene(path, step=None)``: one ParticleSet.
* ``load_series(path)``: a lazy TimeSeries (a folder of ``.npz`` files in
  natural name order, a multi-step LAMMPS dump, a multi-frame XYZ file).
* ``save_scene(path, particles)``: write by extension.
* ``scene_columns(path)``: what a file holds (its first step), as (name, role) pairs;
  every ``attribute`` may be loaded with ``load_scene(path, attributes=[...])``.

Formats: ``.npz`` (the native format, see :mod:`.npz`); LAMMPS text dumps
(``.lammpstrj``, ``.dump``, ``.lammps``, or any file starting with ``ITEM:``,
see :mod:`.lammps`); XYZ and extended XYZ (``.xyz``, ``.extxyz``, see
:mod:`.xyz`), each also gzip-compressed (``.gz``, read transparently). Readers
raise FormatError (a ValueError) naming the file, the line and the problem.
"""

from __future__ import annotations

import errno
import os
import re
from collections.abc import Sequence
from functools import partial
from pathlib import Path

from ..particles import DEFAULT_RADIUS, ParticleSet, TimeSeries
from ._text import gunzipped, is_gzip
from .errors import FormatError
from .lammps import open_lammps_series, read_lammps_dump, scan_lammps_dump, write_lammps_dump
from .npz import read_npz, write_npz
from .xyz import open_xyz_series, read_xyz, scan_xyz, write_xyz

__all__ = [
    "FormatError",
    "detect_format",
    "load_scene",
    "load_series",
    "open_lammps_series",
    "open_xyz_series",
    "read_lammps_dump",
    "read_npz",
    "read_xyz",
    "save_scene",
    "scene_columns",
    "scan_lammps_dump",
    "scan_xyz",
    "write_lammps_dump",
    "write_npz",
    "write_xyz",
]

LAMMPS_SUFFIXES = (".lammpstrj", ".dump", ".lammps")
XYZ_SUFFIXES = (".xyz", ".extxyz")
_SUPPORTED = (
    "supported: .npz, LAMMPS dumps (.lammpstrj, .dump, .lammps), XYZ (.xyz, .extxyz), "
    "the text formats also as .gz"
)


def detect_format(path: str | os.PathLike[str]) -> str:
    """'npz', 'lammps', 'xyz' or 'folder', from the extension, else from the first bytes."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(errno.ENOENT, "no such scene file or folder", os.fspath(path))
    if p.is_dir():
        return "folder"
    compressed = is_gzip(p)
    suffix = (p.with_suffix("") if compressed else p).suffix.lower()
    if suffix == ".npz" and not compressed:
        return "npz"
    if suffix in LAMMPS_SUFFIXES:
        return "lammps"
    if suffix in XYZ_SUFFIXES:
        return "xyz"
    if compressed:
        head = gunzipped(os.fspath(p))[:512]
    else:
        with open(p, "rb") as f:
            head = f.read(512)
    if head.startswith(b"PK\x03\x04") and not compressed:
        return "npz"
    if head.lstrip().startswith(b"ITEM:"):
        return "lammps"
    if head.split(b"\n", 1)[0].strip().isdigit() and b"\n" in head:
        return "xyz"
    raise FormatError(
        path, f"unknown scene format (suffix {suffix!r}, content not recognised); {_SUPPORTED}"
    )


def _natural_key(path: Path) -> list[int | str]:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


def _npz_folder(path: str | os.PathLike[str]) -> TimeSeries:
    files = sorted((f for f in Path(path).glob("*.npz") if f.is_file()), key=_natural_key)
    if not files:
        raise FormatError(path, "the folder holds no .npz files")
    return TimeSeries([partial(read_npz, f) for f in files], source=os.fspath(path))


def _select(ps: ParticleSet, attributes: Sequence[str] | None) -> ParticleSet:
    if attributes is None:
        return ps
    missing = [name for name in attributes if name not in ps.attribute_names]
    if missing:
        raise FormatError(
            ps.source, f"no attribute {missing[0]!r}; available: {list(ps.attribute_names)}"
        )
    columns = {name: ps.attribute(name) for name in attributes}
    labels = {k: v for k, v in ps.labels.items() if k in columns}
    return ps.replace(attributes=columns, labels=labels)


def _selected_step(series: TimeSeries, k: int, attributes: Sequence[str]) -> ParticleSet:
    return _select(series[k], attributes)


def load_scene(
    path: str | os.PathLike[str],
    step: int | None = None,
    *,
    attributes: Sequence[str] | None = None,
    default_radius: float = DEFAULT_RADIUS,
    reader: str | None = None,
) -> ParticleSet:
    """One scene: a file's step ``step`` (default the first; negative counts from the end).

    ``attributes`` chooses attribute columns; ``default_radius`` applies to
    text formats without a radius column. ``reader="ase"`` or ``"ovito"`` reads any
    file those packages read (cgt_drjit.interop; the ``interop`` extra).
    """
    if reader is not None:
        return _foreign(path, step, attributes, reader)
    kind = detect_format(path)
    if kind == "lammps":
        return read_lammps_dump(path, step, default_radius=default_radius, attributes=attributes)
    if kind == "xyz":
        return read_xyz(path, step, default_radius=default_radius, attributes=attributes)
    if kind == "folder":
        return _select(_npz_folder(path)[0 if step is None else step], attributes)
    if step not in (None, 0, -1):
        raise IndexError(f"{os.fspath(path)}: step {step} out of range; a .npz holds one step")
    return _select(read_npz(path), attributes)


def _foreign(path, step, attributes, reader: str) -> ParticleSet:
    from .. import interop

    if reader not in ("ase", "ovito"):
        raise ValueError(f"reader is {reader!r}; expected 'ase' or 'ovito'")
    if not Path(path).exists():
        raise FileNotFoundError(errno.ENOENT, "no such scene file", os.fspath(path))
    extra = [a for a in (attributes or ()) if a not in ("species_id", "type")]
    try:
        read = interop.read_with_ase if reader == "ase" else interop.read_with_ovito
        particles = read(path, step, attributes=extra)
    except ValueError as exc:  # no such array / property, a radius missing
        if isinstance(exc, FormatError):
            raise
        raise FormatError(path, str(exc)) from None
    return _select(particles, attributes) if attributes else particles


def load_series(
    path: str | os.PathLike[str],
    *,
    attributes: Sequence[str] | None = None,
    default_radius: float = DEFAULT_RADIUS,
) -> TimeSeries:
    """A lazy series: a folder of ``.npz`` files (natural order), a dump, or an XYZ file."""
    kind = detect_format(path)
    if kind == "lammps":
        return open_lammps_series(path, default_radius=default_radius, attributes=attributes)
    if kind == "xyz":
        return open_xyz_series(path, default_radius=default_radius, attributes=attributes)
    series = _npz_folder(path) if kind == "folder" else TimeSeries([partial(read_npz, path)])
    if attributes is None:
        return series
    loaders = [partial(_selected_step, series, k, attributes) for k in range(len(series))]
    return TimeSeries(loaders, series.times, source=series.source)


def scene_columns(path: str | os.PathLike[str]) -> list[tuple[str, str]]:
    """The columns of a scene's first step as (name, role), in file order.

    Roles: ``position``, ``radius``, ``id``, ``attribute`` (numeric: may be loaded to
    colour or cull by), ``text`` or ``vector`` (not loadable as an attribute). Reads the
    headers (and one atom line) only.
    """
    from .lammps import COORDINATE_COLUMNS, _find_step, _is_number
    from .xyz import SPECIES_ID, _find_frame, _radius_property

    kind = detect_format(path)
    name = os.fspath(path)
    if kind == "lammps":
        step = _find_step(name, 0)
        coords = next((t for t in COORDINATE_COLUMNS if set(t) <= set(step.columns)), ())
        radius = next((c for c in ("radius", "diameter") if c in step.columns), None)
        fields = step.first_row.split()
        out = []
        for i, c in enumerate(step.columns):
            if c in coords:
                role = "position"
            elif c == radius:
                role = "radius"
            elif c == "id":
                role = "id"
            elif i < len(fields) and not _is_number(fields[i]):
                role = "text"
            else:
                role = "attribute"
            out.append((c, role))
        return out
    if kind == "xyz":
        frame = _find_frame(name, 0)
        radius = _radius_property(frame)
        out = []
        for p in frame.properties:
            if p.name == "pos":
                out.append((p.name, "position"))
            elif p is radius:
                out.append((p.name, "radius"))
            elif p.width > 1:
                out.append((p.name, "vector"))
            elif p.kind == "S":
                out.append((p.name, "text"))
                if p.name == "species":
                    out.append((SPECIES_ID, "attribute"))
            else:
                out.append((p.name, "attribute"))
        return out
    ps = load_scene(path)
    radius = "radius" if ps.radius_scalar is not None else "radii"
    return [("positions", "position"), (radius, "radius")] + [
        (n, "attribute") for n in ps.attribute_names
    ]


def save_scene(
    path: str | os.PathLike[str], particles: ParticleSet | Sequence[ParticleSet]
) -> None:
    """Write by extension: ``.npz`` (one step), a LAMMPS dump or extended XYZ (one or more)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".npz":
        if not isinstance(particles, ParticleSet):
            raise ValueError(
                f"{os.fspath(path)}: a .npz holds one step; save a series as a "
                f"folder of .npz files or as a dump"
            )
        write_npz(path, particles)
    elif suffix in LAMMPS_SUFFIXES:
        write_lammps_dump(path, particles)
    elif suffix in XYZ_SUFFIXES:
        write_xyz(path, particles, extended=True)
    else:
        raise FormatError(path, f"unknown scene format (suffix {suffix!r}); {_SUPPORTED}")
