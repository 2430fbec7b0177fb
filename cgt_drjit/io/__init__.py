"""Scene files in and out: one entry point per job, dispatching on the file.

* ``load_scene(path, index=None)``: one ParticleSet (step ``index`` of the file).
* ``load_series(path)``: a lazy TimeSeries (a folder of ``.npz`` files in
  natural name order, a multi-step LAMMPS dump, a multi-frame XYZ file).
* ``save_scene(path, particles)``: write by extension.
* ``scene_columns(path)``: what a file holds (its first step), as (name, role) pairs;
  every ``attribute`` may be loaded with ``load_scene(path, attributes=[...])``.

Formats (the table :data:`.formats.FORMATS`: name, extensions, magic bytes or first
line, reader, writer): ``.npz`` (the native format, see :mod:`.npz`); LAMMPS text dumps
(``.lammpstrj``, ``.dump``, ``.lammps``, or any file starting with ``ITEM:``,
see :mod:`.lammps`); XYZ and extended XYZ (``.xyz``, ``.extxyz``, see
:mod:`.xyz`), each also gzip-compressed (``.gz``, read transparently). Every reader
takes the step as ``index`` (negative counts from the end). Readers raise FormatError
(a ValueError) naming the file, the line and the problem.
"""

from __future__ import annotations

import errno
import os
import re
from collections.abc import Sequence
from functools import partial
from pathlib import Path

from ..particles import DEFAULT_RADIUS, ParticleSet, TimeSeries
from ._text import gunzipped, is_gzip, resolve_index
from .errors import FormatError
from .formats import FORMATS, SUPPORTED, Format, select_attributes
from .lammps import open_lammps_series, read_lammps_dump, scan_lammps_dump, write_lammps_dump
from .npz import read_npz, write_npz
from .xyz import open_xyz_series, read_xyz, scan_xyz, write_xyz

__all__ = [
    "FORMATS",
    "Format",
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


def detect_format(path: str | os.PathLike[str]) -> str:
    """A FORMATS name from the extension, else from the first bytes; or 'folder'."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(errno.ENOENT, "no such scene file or folder", os.fspath(path))
    if p.is_dir():
        return "folder"
    compressed = is_gzip(p)
    suffix = (p.with_suffix("") if compressed else p).suffix.lower()
    candidates = [f for f in FORMATS.values() if f.gzip or not compressed]
    for f in candidates:
        if suffix in f.extensions:
            return f.name
    if compressed:
        head = gunzipped(os.fspath(p))[:512]
    else:
        with open(p, "rb") as fh:
            head = fh.read(512)
    for f in candidates:
        if f.recognises(head):
            return f.name
    raise FormatError(
        path, f"unknown scene format (suffix {suffix!r}, content not recognised); {SUPPORTED}"
    )


def _natural_key(path: Path) -> list[int | str]:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


def _folder_files(path: str | os.PathLike[str]) -> list[Path]:
    files = sorted((f for f in Path(path).glob("*.npz") if f.is_file()), key=_natural_key)
    if not files:
        raise FormatError(path, "the folder holds no .npz files")
    return files


def _npz_folder(path: str | os.PathLike[str]) -> TimeSeries:
    files = _folder_files(path)
    return TimeSeries([partial(read_npz, f) for f in files], source=os.fspath(path))


def _selected_step(series: TimeSeries, k: int, attributes: Sequence[str]) -> ParticleSet:
    return select_attributes(series[k], attributes)


def load_scene(
    path: str | os.PathLike[str],
    index: int | None = None,
    *,
    attributes: Sequence[str] | None = None,
    default_radius: float = DEFAULT_RADIUS,
    reader: str | None = None,
    step: int | None = None,
) -> ParticleSet:
    """One scene: a file's step ``index`` (default the first; negative counts from the end).

    ``attributes`` chooses attribute columns; ``default_radius`` applies to
    text formats without a radius column. ``reader="ase"`` or ``"ovito"`` reads any
    file those packages read (cgt_drjit.interop; the ``interop`` extra). ``step=`` is
    the older name of ``index``.
    """
    if step is not None:
        index = resolve_index(index, step, "step", "load_scene")
    if reader is not None:
        return _foreign(path, index, attributes, reader)
    kind = detect_format(path)
    if kind == "folder":
        return select_attributes(_npz_folder(path)[0 if index is None else index], attributes)
    return FORMATS[kind].read(path, index, default_radius, attributes)


def _foreign(path, index, attributes, reader: str) -> ParticleSet:
    from .. import interop

    if reader not in ("ase", "ovito"):
        raise ValueError(f"reader is {reader!r}; expected 'ase' or 'ovito'")
    if not Path(path).exists():
        raise FileNotFoundError(errno.ENOENT, "no such scene file", os.fspath(path))
    extra = [a for a in (attributes or ()) if a not in ("species_id", "type")]
    try:
        read = interop.read_with_ase if reader == "ase" else interop.read_with_ovito
        particles = read(path, index, attributes=extra)
    except ValueError as exc:  # no such array / property, a radius missing
        if isinstance(exc, FormatError):
            raise
        raise FormatError(path, str(exc)) from None
    return select_attributes(particles, attributes) if attributes else particles


def load_series(
    path: str | os.PathLike[str],
    *,
    attributes: Sequence[str] | None = None,
    default_radius: float = DEFAULT_RADIUS,
) -> TimeSeries:
    """A lazy series: a folder of ``.npz`` files (natural order), a dump, or an XYZ file."""
    kind = detect_format(path)
    if kind != "folder":
        return FORMATS[kind].series(path, default_radius, attributes)
    series = _npz_folder(path)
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
    kind = detect_format(path)
    if kind == "folder":
        return FORMATS["npz"].columns(_folder_files(path)[0])
    return FORMATS[kind].columns(path)


def save_scene(
    path: str | os.PathLike[str], particles: ParticleSet | Sequence[ParticleSet]
) -> None:
    """Write by extension: ``.npz`` (one step), a LAMMPS dump or extended XYZ (one or more)."""
    suffix = Path(path).suffix.lower()
    for f in FORMATS.values():
        if suffix in f.extensions:
            f.write(path, particles)
            return
    raise FormatError(path, f"unknown scene format (suffix {suffix!r}); {SUPPORTED}")
