"""XYZ and extended XYZ files, one frame or a lazy multi-frame series.

Each frame is a count line, a comment line, then one line per atom.

* Plain XYZ: atom lines are ``species x y z`` (further fields are ignored).
* Extended XYZ: the comment holds ``key=value`` pairs (values may be quoted,
  e.g. ``Lattice="..."``), among them ``Properties=name:type:count:...`` with
  types S (string), R (real), I (integer) and L (logical, T/F) describing the
  fields of an atom line in order.

How a frame becomes a ParticleSet:

* positions: the ``pos`` property (3 columns); required.
* radii: a ``radius`` (or ``radii``) property of one column, else ``default_radius`` (0.5).
* attributes: ``attributes=[...]`` names the properties to keep (at most 4);
  by default the first four one-column numeric properties (R, I, L) other than
  ``pos`` and the radius, in file order. Multi-column properties (``velo:R:3``)
  are not used. The ``species`` strings are available on request as
  ``"species_id"``: the index of each species in the sorted list of the
  frame's distinct species (so "C", "H", "O" give 0, 1, 2; consistent across
  frames that hold the same species); the ParticleSet's ``labels`` keep the names.
* times of a series: the frame indices 0, 1, 2, ...

Every malformed input raises FormatError naming the file, the line and the problem.
"""

from __future__ import annotations

import io
import mmap
import os
import re
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..particles import EmptyStepError, ParticleSet
from ._text import (
    LineCursor,
    ReadRequest,
    StepFile,
    TextTable,
    choose_attributes,
    locate_bad_row,
    parse_columns,
    read_span,
    shorten,
)
from .errors import FormatError

SPECIES_ID = "species_id"
_RADIUS_NAMES = ("radius", "radii")
_PAIR = re.compile(
    r"""([A-Za-z_][\w.\-]*)\s*=\s*("(?:[^"\\]|\\.)*"|\{[^}]*\}|\[[^\]]*\]|[^\s"]+)"""
)
_TRUE = {"T", "TRUE", "1"}
_FALSE = {"F", "FALSE", "0"}


@dataclass(frozen=True)
class Property:
    """One entry of ``Properties=``: name, type letter (S R I L), width and first field."""

    name: str
    kind: str
    width: int
    start: int


_PLAIN = (Property("species", "S", 1, 0), Property("pos", "R", 3, 1))


@dataclass(frozen=True, eq=False)
class XyzFrame:
    """Where one frame lies in the file, found without parsing its atom lines.

    ``line`` is the line of its atom count; the atom lines start at line
    ``atoms_line`` and fill the bytes ``atoms_start:atoms_end``.
    """

    index: int
    line: int
    natoms: int
    comment: str
    extended: bool
    properties: tuple[Property, ...]
    info: dict[str, str]
    atoms_line: int
    atoms_start: int
    atoms_end: int

    @property
    def columns(self) -> tuple[str, ...]:
        """A name for every field of an atom line, e.g. ('species', 'pos[0]', ...)."""
        names: list[str] = []
        for p in self.properties:
            names += [p.name] if p.width == 1 else [f"{p.name}[{j}]" for j in range(p.width)]
        return tuple(names)

    def property(self, name: str) -> Property | None:
        return next((p for p in self.properties if p.name == name), None)


def parse_comment(comment: str) -> dict[str, str]:
    """The ``key=value`` pairs of an extended XYZ comment line (quotes removed)."""
    info = {}
    for m in _PAIR.finditer(comment):
        value = m.group(2)
        if len(value) >= 2 and value[0] == value[-1] == '"':
            value = re.sub(r"\\(.)", r"\1", value[1:-1])
        info[m.group(1)] = value
    return info


def _properties(path: str, spec: str, line: int) -> tuple[Property, ...]:
    parts = spec.split(":")
    if len(parts) % 3 or not spec:
        raise FormatError(
            path,
            f"malformed Properties={spec!r}: expected name:type:count triples",
            line,
        )
    props: list[Property] = []
    start = 0
    for i in range(0, len(parts), 3):
        name, kind, count = parts[i], parts[i + 1].upper(), parts[i + 2]
        if not name or kind not in ("S", "R", "I", "L"):
            raise FormatError(
                path,
                f"malformed Properties: property {name!r} has type {parts[i + 1]!r}, "
                f"expected S, R, I or L",
                line,
            )
        if not count.isdigit() or int(count) < 1:
            raise FormatError(
                path,
                f"malformed Properties: property {name!r} has count {count!r}, "
                f"expected a positive integer",
                line,
            )
        if any(p.name == name for p in props):
            raise FormatError(path, f"malformed Properties: {name!r} appears twice", line)
        props.append(Property(name, kind, int(count), start))
        start += int(count)
    pos = next((p for p in props if p.name == "pos"), None)
    if pos is None or pos.kind not in "RI" or pos.width != 3:
        raise FormatError(
            path, f"Properties={spec!r} has no 'pos' property of type R and count 3", line
        )
    for p in props:
        if p.name in _RADIUS_NAMES and (p.kind not in "RI" or p.width != 1):
            raise FormatError(
                path,
                f"Properties: {p.name!r} must be one real column, found {p.kind}:{p.width}",
                line,
            )
    return tuple(props)


def _frames(path: str, buf: bytes | mmap.mmap) -> Iterator[XyzFrame]:
    cur, index, prev = LineCursor(buf), 0, None
    while not (cur.at_eof or cur.skip_blank_tail()):
        text = cur.readline() or b""
        line = cur.line - 1
        try:
            natoms = int(text.strip())
        except ValueError:
            hint = ""
            if prev is not None:
                hint = (
                    f"; frame {prev.index} (line {prev.line}) declares {prev.natoms} atoms - "
                    f"does it have a different number of atom lines?"
                )
            raise FormatError(
                path,
                f"expected the atom count of frame {index} (an integer), found {shorten(text)}"
                + hint,
                line,
            ) from None
        if natoms < 0:
            raise FormatError(path, f"atom count {natoms} of frame {index} is negative", line)
        raw_comment = cur.readline()
        if raw_comment is None:
            raise FormatError(
                path,
                f"the file ends after the atom count of frame {index}; expected a comment",
                line,
            )
        comment = raw_comment.decode("utf-8", errors="replace")
        info = parse_comment(comment)
        spec = next((v for k, v in info.items() if k.lower() == "properties"), None)
        props = _PLAIN if spec is None else _properties(path, spec, cur.line - 1)
        atoms_line, atoms_start = cur.line, cur.pos
        first = LineCursor(buf, cur.pos).readline() if natoms else b""
        found = cur.skip_lines(natoms, bytes_per_line=len(first or b"") + 1)
        if found < natoms:
            raise FormatError(
                path,
                f"expected {natoms} atoms (count on line {line}), the file ends after {found}",
                cur.line - 1,
            )
        prev = XyzFrame(
            index,
            line,
            natoms,
            comment,
            spec is not None,
            props,
            info,
            atoms_line,
            atoms_start,
            cur.pos,
        )
        yield prev
        index += 1
    if index == 0:
        raise FormatError(path, "no frame: the file is empty")


# -- loading one frame --------------------------------------------------------------------------


def _choose(path: str, frame: XyzFrame, attributes: Sequence[str] | None) -> list[str]:
    radius = _radius_property(frame)
    scalars = [
        p.name
        for p in frame.properties
        if p.kind in "RIL" and p.width == 1 and p.name != "pos" and p is not radius
    ]
    available = list(scalars)
    species = frame.property("species")
    if SPECIES_ID not in available and species is not None and species.kind == "S":
        available.append(SPECIES_ID)
    return choose_attributes(path, frame.line + 1, scalars, available, attributes)


def _radius_property(frame: XyzFrame) -> Property | None:
    return next((p for name in _RADIUS_NAMES if (p := frame.property(name)) is not None), None)


def _strings(path: str, data: bytes, frame: XyzFrame, column: int) -> np.ndarray:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            values = np.loadtxt(
                io.BytesIO(data), dtype=str, usecols=[column], ndmin=1, comments=None
            )
    except ValueError:
        values = None
    if values is None or values.shape != (frame.natoms,):
        table = TextTable(path, data, frame.atoms_line, frame.natoms, frame.columns)
        raise locate_bad_row(table, [], frame.extended)
    return values


def _load_frame(request: ReadRequest, frame: XyzFrame) -> ParticleSet:
    path, stamp, default_radius, attributes = request
    chosen = _choose(path, frame, attributes)
    if frame.natoms == 0:
        raise EmptyStepError(f"{path} (frame {frame.index}): the frame holds no atoms")
    radius = _radius_property(frame)
    pos = frame.property("pos")
    assert pos is not None  # guaranteed by the scan
    numeric = [p for n in chosen if (p := frame.property(n)) is not None and p.kind in "RI"]
    wanted = [pos.start, pos.start + 1, pos.start + 2]
    wanted += [radius.start] if radius is not None else []
    wanted += [p.start for p in numeric]
    usecols = sorted(set(wanted))
    data = read_span(path, frame.atoms_start, frame.atoms_end, stamp)
    table = parse_columns(
        path, data, frame.atoms_line, frame.natoms, frame.columns, usecols, frame.extended
    )
    where = {c: k for k, c in enumerate(usecols)}
    positions = table[:, [where[pos.start + j] for j in range(3)]]
    radii: np.ndarray | float = default_radius if radius is None else table[:, where[radius.start]]
    values: dict[str, np.ndarray] = {}
    labels: dict[str, tuple[str, ...]] = {}
    for name in chosen:
        p = frame.property(name)
        if p is not None and p.kind in "RI":
            values[name] = table[:, where[p.start]]
        elif p is not None:  # logical
            values[name] = _logical(path, frame, _strings(path, data, frame, p.start), name)
        else:  # species_id
            species = frame.property("species")
            assert species is not None
            names = _strings(path, data, frame, species.start)
            kinds, index = np.unique(names, return_inverse=True)
            values[name] = index.reshape(-1)
            labels[name] = tuple(str(k) for k in kinds)
    return ParticleSet(
        positions, radii, values, source=f"{path} (frame {frame.index})", labels=labels
    )


def _logical(path: str, frame: XyzFrame, tokens: np.ndarray, name: str) -> np.ndarray:
    upper = np.char.upper(tokens)
    true, false = np.isin(upper, list(_TRUE)), np.isin(upper, list(_FALSE))
    bad = ~(true | false)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FormatError(
            path,
            f"column '{name}' holds {shorten(str(tokens[i]))}, not a logical (T or F)",
            frame.atoms_line + i,
        )
    return true.astype(np.float32)


def _check_series(path: str, frames: list[XyzFrame], attributes: Sequence[str] | None) -> None:
    """Every frame's properties must serve ``attributes``."""
    for f in frames:
        _choose(path, f, attributes)


FRAMES = StepFile("read_xyz", "frame", "the file holds", _frames, _check_series, _load_frame)
# The readers (StepFile's methods): one frame (``index``, or the older ``frame=``), a lazy
# series, and the header scan.
read_xyz = FRAMES.read
open_xyz_series = FRAMES.series
scan_xyz = FRAMES.scan


def xyz_columns(path: str | os.PathLike[str]) -> list[tuple[str, str]]:
    """The properties of a file's first frame as (name, role) (see io.scene_columns)."""
    frame = FRAMES.find(os.fspath(path), 0)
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


# -- writing ------------------------------------------------------------------------------------


def write_xyz(
    path: str | os.PathLike[str],
    particles: ParticleSet | Sequence[ParticleSet],
    extended: bool = True,
) -> None:
    """Write one or several frames.

    Extended (default): ``Properties=species:S:1:pos:R:3:radius:R:1:<attrs>:R:1``
    with species ``X``, so radii and attributes round-trip. Plain: ``X x y z``
    only (radii and attributes are lost).
    """
    frames = [particles] if isinstance(particles, ParticleSet) else list(particles)
    if not frames:
        raise ValueError(f"{os.fspath(path)}: nothing to write (no ParticleSet given)")
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        for k, ps in enumerate(frames):
            names = list(ps.attribute_names) if extended else []
            for name in names:
                if (
                    not name
                    or any(ch.isspace() or ch in ':"=' for ch in name)
                    or name in ("species", "pos", *_RADIUS_NAMES)
                ):
                    raise ValueError(f"attribute {name!r} cannot be an extended XYZ property name")
            if extended:
                props = "species:S:1:pos:R:3:radius:R:1" + "".join(f":{n}:R:1" for n in names)
                comment = f'Properties={props} frame={k} pbc="F F F"'
                table = np.column_stack([ps.positions, ps.radii, ps.attributes])
            else:
                comment = f"frame {k}"
                table = ps.positions
            f.write(f"{ps.n}\n{comment}\n")
            np.savetxt(f, table.astype(np.float64), fmt="X " + " ".join(["%.9g"] * table.shape[1]))
