"""LAMMPS text dumps (``dump atom`` / ``dump custom``): read one step, or index a lazy series.

A dump is a run of blocks, one per time step::

    ITEM: TIMESTEP                  (optionally preceded by ITEM: UNITS / ITEM: TIME)
    100
    ITEM: NUMBER OF ATOMS
    4000
    ITEM: BOX BOUNDS pp pp pp       (or "xy xz yz pp pp pp", or "abc origin pp pp pp")
    xlo xhi                         (x 3 lines)
    ITEM: ATOMS id type x y z ...
    <one line per atom>

How columns become a ParticleSet:

* positions: ``x y z``, else unwrapped ``xu yu zu``, else scaled ``xs ys zs``,
  else scaled unwrapped ``xsu ysu zsu`` (first complete triple in that order).
  Scaled coordinates are mapped through the box, which may be orthogonal,
  restricted triclinic (``xy xz yz``: the bounding-box lines are converted to
  the box edges as the LAMMPS manual describes) or general triclinic
  (``abc origin``: edge vectors a, b, c and the origin).
* radii: the ``radius`` column, else ``diameter / 2``, else ``default_radius``
  (0.5: touching spheres for an LJ fluid with sigma = 1).
* order: by the ``id`` column when there is one (dumps are unsorted unless
  ``dump_modify sort id``), else file order. Duplicate ids are an error.
* attributes: ``attributes=[...]`` names the columns to keep (at most 4, any
  column but ``id``); by default the first four numeric columns other than
  ``id``, coordinates, ``radius`` and ``diameter``, in file order
  (e.g. ``type vx vy vz``).

A ``.gz`` dump is read transparently (decompressed in memory). Not supported: binary
dumps, ``dump local``/``dump grid``.
Every malformed input raises FormatError naming the file, the line and the problem.
"""

from __future__ import annotations

import mmap
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..particles import EmptyStepError, ParticleSet
from ._text import (
    LineCursor,
    ReadRequest,
    StepFile,
    choose_attributes,
    is_number,
    parse_columns,
    read_span,
    shorten,
)
from .errors import FormatError

COORDINATE_COLUMNS = (
    ("x", "y", "z"),
    ("xu", "yu", "zu"),
    ("xs", "ys", "zs"),
    ("xsu", "ysu", "zsu"),
)
_SCALED = {"xs", "xsu"}
_NOT_ATTRIBUTES = {"id", "radius", "diameter"} | {
    c for triple in COORDINATE_COLUMNS for c in triple
}
_ITEMS = ("TIMESTEP", "NUMBER OF ATOMS", "BOX BOUNDS", "ATOMS", "UNITS", "TIME")
_BOUNDARY_FLAGS = set("pfsm")


@dataclass(frozen=True, eq=False)
class Box:
    """A simulation box: a point with scaled coordinates s lies at ``origin + matrix @ s``.

    ``kind`` is "orthogonal", "triclinic" (LAMMPS' restricted form) or
    "general"; ``boundary`` holds the flags of the header, e.g. ("pp", "pp", "fm").
    """

    origin: np.ndarray
    matrix: np.ndarray
    kind: str
    boundary: tuple[str, ...]

    def to_cartesian(self, scaled: np.ndarray) -> np.ndarray:
        """Map (N, 3) scaled coordinates to positions."""
        return self.origin + scaled @ self.matrix.T


@dataclass(frozen=True, eq=False)
class DumpStep:
    """Where one time step lies in a dump, found by scanning headers only.

    ``line`` is the line of its ``ITEM: TIMESTEP`` header, ``header_line`` that
    of ``ITEM: ATOMS``; the atom lines start at line ``atoms_line`` and fill
    the bytes ``atoms_start:atoms_end``.
    """

    index: int
    timestep: int
    line: int
    natoms: int
    box: Box
    columns: tuple[str, ...]
    header_line: int
    atoms_line: int
    atoms_start: int
    atoms_end: int
    first_row: bytes


# -- scanning -----------------------------------------------------------------------------------


def _item(text: bytes) -> tuple[str, str] | None:
    """(name, rest) of an ``ITEM:`` line; ("?", text) for an unknown item; None if no ITEM line."""
    stripped = text.strip()
    if not stripped.startswith(b"ITEM:"):
        return None
    body = stripped[5:].decode("utf-8", errors="replace").strip()
    for name in _ITEMS:
        if body == name or body.startswith(name + " "):
            return name, body[len(name) :].strip()
    return "?", body


class _Scanner:
    """Reads the headers of a dump block by block and skips over the atom lines."""

    def __init__(self, path: str, buf: bytes | mmap.mmap) -> None:
        self.path = path
        self.buf = buf
        self.cur = LineCursor(buf)

    def error(self, problem: str, line: int | None = None) -> FormatError:
        return FormatError(self.path, problem, self.cur.line - 1 if line is None else line)

    def next_line(self, what: str, block_line: int) -> bytes:
        text = self.cur.readline()
        if text is None:
            raise FormatError(
                self.path,
                f"the file ends inside the step that starts at line {block_line}; expected {what}",
                self.cur.line - 1,
            )
        return text

    def header(self, expected: str, block_line: int) -> str:
        text = self.next_line(f"'ITEM: {expected}'", block_line)
        item = _item(text)
        if item is None:
            raise self.error(f"expected the header 'ITEM: {expected}', found {shorten(text)}")
        name, rest = item
        if name == "?":
            raise self.error(
                f"unknown header 'ITEM: {rest}'; a dump step has ITEM: TIMESTEP, "
                f"NUMBER OF ATOMS, BOX BOUNDS and ATOMS"
            )
        if name != expected:
            raise self.error(f"expected 'ITEM: {expected}', found {shorten(text)}")
        return rest

    def integer(self, item: str, block_line: int, minimum: int | None = None) -> int:
        text = self.next_line(f"the value of ITEM: {item}", block_line)
        try:
            value = int(text.strip())
        except ValueError:
            raise self.error(
                f"ITEM: {item} must be followed by an integer, found {shorten(text)}"
            ) from None
        if minimum is not None and value < minimum:
            raise self.error(f"ITEM: {item} is {value}; it must be >= {minimum}")
        return value

    def box(self, flags: str, block_line: int) -> Box:
        box_line = self.cur.line - 1
        tokens = flags.split()
        if tokens[:3] == ["xy", "xz", "yz"]:
            kind, width, boundary = "triclinic", 3, tokens[3:]
        elif tokens[:2] == ["abc", "origin"]:
            kind, width, boundary = "general", 4, tokens[2:]
        else:
            kind, width, boundary = "orthogonal", 2, tokens
        if len(boundary) not in (0, 3) or any(
            not 1 <= len(b) <= 2 or not set(b) <= _BOUNDARY_FLAGS for b in boundary
        ):
            raise FormatError(
                self.path,
                f"unknown box format 'ITEM: BOX BOUNDS {flags}'; expected boundary flags "
                f"(e.g. 'pp pp pp'), optionally after 'xy xz yz' (triclinic) or 'abc origin'",
                box_line,
            )
        rows = []
        for axis in "xyz":
            text = self.next_line(f"the {axis} line of the box", block_line)
            try:
                values = [float(v) for v in text.split()]
            except ValueError:
                values = []
            if len(values) != width:
                raise self.error(f"a {kind} box line holds {width} numbers, found {shorten(text)}")
            rows.append(values)
        r = np.array(rows, dtype=np.float64)
        if kind == "orthogonal":
            origin, matrix = r[:, 0], np.diag(r[:, 1] - r[:, 0])
        elif kind == "triclinic":
            (xlo_b, xhi_b, xy), (ylo_b, yhi_b, xz), (zlo_b, zhi_b, yz) = r
            xlo = xlo_b - min(0.0, xy, xz, xy + xz)
            xhi = xhi_b - max(0.0, xy, xz, xy + xz)
            ylo, yhi = ylo_b - min(0.0, yz), yhi_b - max(0.0, yz)
            origin = np.array([xlo, ylo, zlo_b])
            matrix = np.array(
                [[xhi - xlo, xy, xz], [0.0, yhi - ylo, yz], [0.0, 0.0, zhi_b - zlo_b]]
            )
        else:
            origin, matrix = r[:, 3], r[:, :3].T.copy()
        return Box(origin, matrix, kind, tuple(boundary))

    def steps(self) -> Iterator[DumpStep]:
        cur, index = self.cur, 0
        while not (cur.at_eof or cur.skip_blank_tail()):
            block_line = cur.line
            text = self.next_line("'ITEM: TIMESTEP'", block_line)
            item = _item(text)
            while item is not None and item[0] in ("UNITS", "TIME"):
                self.next_line(f"the value of ITEM: {item[0]}", block_line)
                text = self.next_line("'ITEM: TIMESTEP'", block_line)
                item = _item(text)
            if item is None or item[0] != "TIMESTEP":
                what = "a new step" if index else "a LAMMPS dump"
                if item is not None and item[0] == "?":
                    problem = f"unknown header 'ITEM: {item[1]}'"
                else:
                    problem = f"found {shorten(text)}"
                raise self.error(f"{problem}; expected 'ITEM: TIMESTEP' to start {what}")
            line = cur.line - 1
            timestep = self.integer("TIMESTEP", block_line)
            self.header("NUMBER OF ATOMS", block_line)
            natoms = self.integer("NUMBER OF ATOMS", block_line, minimum=0)
            count_line = cur.line - 1
            box = self.box(self.header("BOX BOUNDS", block_line), block_line)
            columns = tuple(self.header("ATOMS", block_line).split())
            header_line = cur.line - 1
            if not columns:
                raise self.error("'ITEM: ATOMS' names no columns", header_line)
            for c in columns:
                if columns.count(c) > 1:
                    raise self.error(f"'ITEM: ATOMS' names the column {c!r} twice", header_line)
            atoms_line, atoms_start = cur.line, cur.pos
            first_row = LineCursor(self.buf, cur.pos).readline() if natoms else b""
            found = cur.skip_lines(natoms, bytes_per_line=len(first_row or b"") + 1)
            if found < natoms:
                raise FormatError(
                    self.path,
                    f"expected {natoms} atoms (ITEM: NUMBER OF ATOMS, line {count_line}), "
                    f"the file ends after {found}",
                    cur.line - 1,
                )
            hit = self.buf.find(b"ITEM:", atoms_start, cur.pos)
            if hit >= 0:
                found = self.buf[atoms_start:hit].count(b"\n")
                raise FormatError(
                    self.path,
                    f"expected {natoms} atoms (ITEM: NUMBER OF ATOMS, line {count_line}), "
                    f"found {found} before the next ITEM header",
                    atoms_line + found,
                )
            if not (cur.at_eof or cur.skip_blank_tail()):
                text = LineCursor(self.buf, cur.pos).readline() or b""
                if not text.strip():
                    raise FormatError(
                        self.path,
                        f"blank line after the {natoms} atoms of the step at line {line}; "
                        f"expected an ITEM header or the end of the file",
                        cur.line,
                    )
                if not text.strip().startswith(b"ITEM:"):
                    raise FormatError(
                        self.path,
                        f"expected {natoms} atoms (ITEM: NUMBER OF ATOMS, line {count_line}), "
                        f"found more: {shorten(text)} follows the last of them",
                        cur.line,
                    )
            yield DumpStep(index, timestep, line, natoms, box, columns, header_line, atoms_line,
                           atoms_start, cur.pos, first_row or b"")  # fmt: skip
            index += 1
        if index == 0:
            raise FormatError(self.path, "no 'ITEM: TIMESTEP' block: the file is empty")


# -- loading one step ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Plan:
    usecols: tuple[int, ...]
    coordinates: tuple[str, str, str]
    radius: str | None
    attributes: tuple[str, ...]
    has_id: bool


def _plan(path: str, step: DumpStep, attributes: Sequence[str] | None) -> _Plan:
    """Which columns give the coordinates, the radii and the attributes of a step."""
    columns = step.columns
    coordinates = next((t for t in COORDINATE_COLUMNS if set(t) <= set(columns)), None)
    if coordinates is None:
        raise FormatError(
            path,
            f"'ITEM: ATOMS' has no coordinate columns (x y z, xu yu zu, xs ys zs or "
            f"xsu ysu zsu); columns: {' '.join(columns)}",
            step.header_line,
        )
    radius = next((c for c in ("radius", "diameter") if c in columns), None)
    fields = step.first_row.split()
    candidates = [
        c
        for i, c in enumerate(columns)
        if c not in _NOT_ATTRIBUTES and i < len(fields) and is_number(fields[i])
    ]
    available = [c for c in columns if c != "id"]
    chosen = choose_attributes(path, step.header_line, candidates, available, attributes)
    needed = [*coordinates, *([radius] if radius else []), *chosen]
    if "id" in columns:
        needed.append("id")
    usecols = tuple(sorted({columns.index(c) for c in needed}))
    return _Plan(usecols, coordinates, radius, tuple(chosen), "id" in columns)


def _step_source(path: str, step: DumpStep) -> str:
    return f"{path} (step {step.index}, timestep {step.timestep})"


def _load_step(request: ReadRequest, step: DumpStep) -> ParticleSet:
    path, stamp, default_radius, attributes = request
    plan = _plan(path, step, attributes)
    if step.natoms == 0:
        raise EmptyStepError(f"{_step_source(path, step)}: the step holds no atoms")
    data = read_span(path, step.atoms_start, step.atoms_end, stamp)
    table = parse_columns(path, data, step.atoms_line, step.natoms, step.columns, plan.usecols)
    where = {step.columns[c]: k for k, c in enumerate(plan.usecols)}
    if plan.has_id and step.natoms > 1:
        order = _id_order(path, step, table[:, where["id"]])
        if order is not None:
            table = table[order]  # one gather of whole rows (cache-friendlier than per column)

    def column(name: str) -> np.ndarray:
        return table[:, where[name]]

    positions = np.column_stack([column(c) for c in plan.coordinates])
    if plan.coordinates[0] in _SCALED:
        positions = step.box.to_cartesian(positions)
    if plan.radius == "radius":
        radii: np.ndarray | float = column("radius")
    elif plan.radius == "diameter":
        radii = 0.5 * column("diameter")
    else:
        radii = default_radius
    values = {name: column(name) for name in plan.attributes}
    return ParticleSet(positions, radii, values, source=_step_source(path, step))


def _id_order(path: str, step: DumpStep, ids: np.ndarray) -> np.ndarray | None:
    """The permutation that sorts atoms by id (None if sorted already); duplicates are an error."""
    steps = np.diff(ids)
    if np.all(steps > 0):
        return None
    order = _permutation_order(ids)
    if order is not None:
        return order
    order = np.argsort(ids, kind="stable")
    same = np.flatnonzero(ids[order][1:] == ids[order][:-1])
    if same.size:
        a, b = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise FormatError(
            path,
            f"duplicate atom id {ids[b]:.17g} (also on line {step.atoms_line + a})",
            step.atoms_line + b,
        )
    return order


def _permutation_order(ids: np.ndarray) -> np.ndarray | None:
    """The sorting permutation in O(N) when the ids are a shuffled run of consecutive
    integers (what LAMMPS writes without ``dump_modify sort``); else None (argsort)."""
    lo, hi = ids.min(), ids.max()
    if hi - lo != ids.size - 1 or not np.array_equal(ids, np.floor(ids)):
        return None
    order = np.full(ids.size, -1, dtype=np.int64)
    order[(ids - lo).astype(np.int64)] = np.arange(ids.size)
    return order if (order >= 0).all() else None  # every slot filled: no duplicate ids


def _check_series(path: str, steps: list[DumpStep], attributes: Sequence[str] | None) -> None:
    """A series needs increasing timesteps, and every step's columns must serve ``attributes``."""
    for prev, s in zip(steps, steps[1:], strict=False):
        if s.timestep <= prev.timestep:
            raise FormatError(
                path,
                f"timestep {s.timestep} does not follow {prev.timestep} (line {prev.line}); "
                f"a series needs increasing timesteps",
                s.line,
            )
    for s in steps:
        _plan(path, s, attributes)


DUMPS = StepFile("read_lammps_dump", "step", "the dump holds",
                 lambda path, buf: _Scanner(path, buf).steps(), _check_series, _load_step,
                 lambda steps: [s.timestep for s in steps])  # fmt: skip
# The readers (StepFile's methods; see the module docstring for how columns become a
# ParticleSet): one step (``index``, or the older ``step=``), a lazy series whose times
# are the TIMESTEP values, and the header scan.
read_lammps_dump = DUMPS.read
open_lammps_series = DUMPS.series
scan_lammps_dump = DUMPS.scan


def lammps_columns(path: str | os.PathLike[str]) -> list[tuple[str, str]]:
    """The columns of a dump's first step as (name, role) (see io.scene_columns)."""
    step = DUMPS.find(os.fspath(path), 0)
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
        elif i < len(fields) and not is_number(fields[i]):
            role = "text"
        else:
            role = "attribute"
        out.append((c, role))
    return out


# -- writing ------------------------------------------------------------------------------------


def _check_column_names(names: Sequence[str]) -> None:
    for name in names:
        if not name or any(ch.isspace() for ch in name) or name in _NOT_ATTRIBUTES:
            raise ValueError(
                f"attribute {name!r} cannot be a dump column: names must be single words "
                f"other than {sorted(_NOT_ATTRIBUTES)}"
            )


def write_lammps_dump(
    path: str | os.PathLike[str],
    particles: ParticleSet | Sequence[ParticleSet],
    timesteps: Sequence[int] | None = None,
) -> None:
    """Write one or several ParticleSets as a ``dump custom`` with ``id x y z radius <attrs>``.

    Ids are 1-based input order; the box is the particles' bounding box with
    ``ff ff ff`` boundaries; ``timesteps`` defaults to 0, 1, 2, ...
    """
    frames = [particles] if isinstance(particles, ParticleSet) else list(particles)
    if not frames:
        raise ValueError(f"{os.fspath(path)}: nothing to write (no ParticleSet given)")
    steps = list(range(len(frames))) if timesteps is None else [int(t) for t in timesteps]
    if len(steps) != len(frames):
        raise ValueError(f"{len(steps)} timesteps for {len(frames)} ParticleSets")
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        for ps, t in zip(frames, steps, strict=True):
            names = list(ps.attribute_names)
            _check_column_names(names)
            lo, hi = (np.asarray(b, dtype=np.float64) for b in ps.bounds)
            f.write(f"ITEM: TIMESTEP\n{t}\nITEM: NUMBER OF ATOMS\n{ps.n}\n")
            f.write("ITEM: BOX BOUNDS ff ff ff\n")
            f.writelines(f"{a:.16e} {b:.16e}\n" for a, b in zip(lo, hi, strict=True))
            f.write(f"ITEM: ATOMS id x y z radius{''.join(' ' + n for n in names)}\n")
            table = np.column_stack(
                [np.arange(1, ps.n + 1), ps.positions, ps.radii, ps.attributes]
            ).astype(np.float64)
            np.savetxt(f, table, fmt=" ".join(["%d"] + ["%.9g"] * (table.shape[1] - 1)))
