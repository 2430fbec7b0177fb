"""The scene file formats, one table row each (in the style of ase's ``io/formats.py``).

A row names the format and says how to recognise a file of it (its extensions, else the
first bytes: a magic prefix or the shape of the first line), whether it may be
gzip-compressed, and the functions that read one step (``index``), open a lazy series,
write, and list the columns. ``cgt_drjit.io`` dispatches through this table only.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

from ..particles import ParticleSet, TimeSeries
from .errors import FormatError
from .lammps import lammps_columns, open_lammps_series, read_lammps_dump, write_lammps_dump
from .npz import npz_columns, read_npz, write_npz
from .xyz import open_xyz_series, read_xyz, write_xyz, xyz_columns

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class Format:
    """One scene file format: how to recognise it and the functions that handle it."""

    name: str
    description: str
    extensions: tuple[str, ...]  # lower case, with the dot
    magic: bytes  # the file starts with these bytes (b"" if it has no magic number)
    first_line: re.Pattern[bytes] | None  # or its start matches this (None: not used)
    gzip: bool  # may also be gzip-compressed (``.gz``, read transparently)
    read: Callable[[PathLike, int | None, float, Sequence[str] | None], ParticleSet]
    series: Callable[[PathLike, float, Sequence[str] | None], TimeSeries]
    write: Callable[[PathLike, ParticleSet | Sequence[ParticleSet]], None]
    columns: Callable[[PathLike], list[tuple[str, str]]]

    def recognises(self, head: bytes) -> bool:
        """Whether the first bytes of a file look like this format."""
        if self.magic and head.startswith(self.magic):
            return True
        return self.first_line is not None and self.first_line.match(head) is not None


def select_attributes(ps: ParticleSet, attributes: Sequence[str] | None) -> ParticleSet:
    """``ps`` with only the attribute columns ``attributes`` (None: all of them)."""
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


def _read_npz_step(
    path: PathLike, index: int | None, default_radius: float, attributes: Sequence[str] | None
) -> ParticleSet:
    if index not in (None, 0, -1):
        raise IndexError(f"{os.fspath(path)}: step {index} out of range; a .npz holds one step")
    return select_attributes(read_npz(path), attributes)


def _npz_series(
    path: PathLike, default_radius: float, attributes: Sequence[str] | None
) -> TimeSeries:
    return TimeSeries([partial(_read_npz_step, path, None, default_radius, attributes)])


def _write_npz_one(path: PathLike, particles: ParticleSet | Sequence[ParticleSet]) -> None:
    if not isinstance(particles, ParticleSet):
        raise ValueError(
            f"{os.fspath(path)}: a .npz holds one step; save a series as a "
            f"folder of .npz files or as a dump"
        )
    write_npz(path, particles)


FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format("npz", "scene archive", (".npz",), b"PK\x03\x04", None, False,
               _read_npz_step, _npz_series, _write_npz_one, npz_columns),
        Format("lammps", "LAMMPS dumps", (".lammpstrj", ".dump", ".lammps"), b"",
               re.compile(rb"\s*ITEM:"), True, read_lammps_dump, open_lammps_series,
               write_lammps_dump, lammps_columns),
        Format("xyz", "XYZ", (".xyz", ".extxyz"), b"",
               re.compile(rb"[ \t\r\v\f]*[0-9]+[ \t\r\v\f]*\n"), True, read_xyz, open_xyz_series,
               partial(write_xyz, extended=True), xyz_columns),
    )
}  # fmt: skip

SUPPORTED = (
    "supported: "
    + ", ".join(f"{f.description} ({', '.join(f.extensions)})" for f in FORMATS.values())
    + ", the text formats also as .gz"
)
