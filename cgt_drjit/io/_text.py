"""Shared machinery of the text readers: line-exact scanning and fast column parsing.

Text dumps of a million atoms per step must be scanned without parsing every
atom (a series is indexed once, then loaded step by step) and parsed with a C
tokenizer rather than a Python loop: pandas' C ``read_csv``, with numpy's
``loadtxt`` as the second opinion whose errors decide what is wrong. Python loops run only on the
error path, to find the line to blame.

Files ending in ``.gz`` are read transparently: the whole file is decompressed
once into memory (the last one is kept, so a series' steps slice the same copy).
"""

from __future__ import annotations

import gzip
import io
import mmap
import os
import warnings
import zlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from typing import Any, NamedTuple

import numpy as np

from ..particles import DEFAULT_RADIUS, MAX_ATTRIBUTES, ParticleSet, TimeSeries
from .errors import FormatError

_CHUNK_MIN = 1 << 16
_CHUNK_MAX = 1 << 25


_gz_cache: dict[str, tuple[tuple[int, int], bytes]] = {}


def is_gzip(path: str | os.PathLike[str]) -> bool:
    """Whether a path names a gzip-compressed file (by its ``.gz`` suffix)."""
    return os.fspath(path).lower().endswith(".gz")


def gunzipped(path: str) -> bytes:
    """The decompressed bytes of a ``.gz`` file (the last file asked for stays cached)."""
    stamp = file_stamp(path)
    cached = _gz_cache.get(path)
    if cached is not None and cached[0] == stamp:
        return cached[1]
    try:
        with gzip.open(path, "rb") as f:
            data = f.read()
    except (OSError, EOFError, zlib.error) as exc:
        if isinstance(exc, FileNotFoundError | PermissionError):
            raise
        raise FormatError(path, f"cannot decompress: {exc}") from None
    _gz_cache.clear()
    _gz_cache[path] = (stamp, data)
    return data


@contextmanager
def mapped(path: str) -> Iterator[bytes | mmap.mmap]:
    """The file's bytes as a read-only memory map (an empty bytes object for an empty file);
    a ``.gz`` file's decompressed bytes."""
    if is_gzip(path):
        yield gunzipped(path)
        return
    with open(path, "rb") as f:
        if os.fstat(f.fileno()).st_size == 0:
            yield b""
            return
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            yield mm


class LineCursor:
    """Walks a buffer line by line, tracking the byte offset and the 1-based line number.

    ``pos`` is the offset of the next unread line and ``line`` its number.
    """

    def __init__(self, buf: bytes | mmap.mmap, pos: int = 0, line: int = 1) -> None:
        self.buf = buf
        self.size = len(buf)
        self.pos = pos
        self.line = line

    @property
    def at_eof(self) -> bool:
        return self.pos >= self.size

    def readline(self) -> bytes | None:
        """The next line without its line break, or None at the end of the file."""
        if self.pos >= self.size:
            return None
        end = self.buf.find(b"\n", self.pos)
        nxt = end + 1 if end >= 0 else self.size
        text = self.buf[self.pos : end if end >= 0 else self.size]
        self.pos = nxt
        self.line += 1
        return text.rstrip(b"\r")

    def skip_lines(self, n: int, bytes_per_line: int = 100) -> int:
        """Skip up to ``n`` lines without splitting them; return how many were skipped.

        Counts line breaks chunk by chunk (sized from ``bytes_per_line``), so a
        million-atom block costs a memory scan, not a million Python calls.
        An unterminated last line counts as a line.
        """
        remaining = n
        while remaining > 0 and self.pos < self.size:
            want = min(max(remaining * max(bytes_per_line, 1), _CHUNK_MIN), _CHUNK_MAX)
            end = min(self.pos + want, self.size)
            chunk = self.buf[self.pos : end]
            count = chunk.count(b"\n")
            if count >= remaining:
                breaks = np.flatnonzero(np.frombuffer(chunk, dtype=np.uint8) == 10)
                self.pos += int(breaks[remaining - 1]) + 1
                self.line += remaining
                remaining = 0
            elif end == self.size:
                tail = len(chunk) - (chunk.rfind(b"\n") + 1)
                lines = count + (1 if tail > 0 else 0)
                self.pos = self.size
                self.line += lines
                remaining -= lines
            else:
                self.pos = end
                self.line += count
                remaining -= count
        return n - max(remaining, 0)

    def skip_blank_tail(self) -> bool:
        """True (and at the end) if only blank lines remain; else False and nothing consumed."""
        pos, line = self.pos, self.line
        while (text := self.readline()) is not None:
            if text.strip():
                self.pos, self.line = pos, line
                return False
        return True


def pick_indexed(path: str, items: Iterator, k: int, noun: str, holder: str):
    """Item ``k`` (negative: from the end) of a file's lazily scanned steps or frames.

    For k >= 0 the scan stops at the item; ``holder`` words the error, e.g. "the dump holds".
    """
    if k >= 0:
        count = 0
        for item in items:
            if item.index == k:
                return item
            count += 1
    else:
        every = list(items)
        count = len(every)
        if -k <= count:
            return every[k]
    raise IndexError(f"{path}: {noun} {k} out of range; {holder} {count} {noun}(s)")


def shorten(text: bytes | str, limit: int = 60) -> str:
    """A line or token for an error message: decoded, stripped and cut to ``limit`` characters."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", errors="replace")
    text = text.strip()
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


def parse_columns(
    path: str,
    data: bytes,
    first_line: int,
    nrows: int,
    columns: Sequence[str],
    usecols: Sequence[int],
    exact_fields: bool = True,
) -> np.ndarray:
    """Parse the columns ``usecols`` of a whitespace table of ``nrows`` rows as float64.

    ``columns`` names every field of a row (for messages); with ``exact_fields``
    a row must have exactly that many fields, else at least that many. Raises
    FormatError naming the line, the column and the token when a row is bad.
    """
    usecols = list(usecols)
    if nrows == 0:
        return np.zeros((0, len(usecols)), dtype=np.float64)
    table = _read_csv(data, usecols)
    if table is not None and table.shape == (nrows, len(usecols)):
        return table
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            table = np.loadtxt(
                io.BytesIO(data), dtype=np.float64, usecols=usecols, ndmin=2, comments=None
            )
    except ValueError:
        table = None
    if table is not None and table.shape == (nrows, len(usecols)):
        return table
    raise locate_bad_row(TextTable(path, data, first_line, nrows, columns), usecols, exact_fields)


def _read_csv(data: bytes, usecols: list[int]) -> np.ndarray | None:
    """The columns ``usecols`` through pandas' C tokenizer, or None to let numpy decide.

    Fields are split at any run of blanks (leading and trailing blanks, tabs and
    aligned columns all read alike). A missing field (NaN) or any parser complaint
    returns None: the caller then reparses with numpy, whose verdict (and the slow
    row-by-row search for the line to blame) decides the error message.
    """
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is a dependency
        return None

    def parse(chunk: bytes) -> np.ndarray | None:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                frame = pd.read_csv(
                    io.BytesIO(chunk), sep=r"\s+", header=None, usecols=usecols, engine="c",
                    na_filter=False, dtype=dict.fromkeys(usecols, np.float64), comment=None,
                    skip_blank_lines=False,
                )  # fmt: skip
        except (ValueError, IndexError, pd.errors.ParserError, pd.errors.EmptyDataError):
            return None
        table = frame.to_numpy(dtype=np.float64)
        return None if np.isnan(table).any() else table

    chunks = _split_lines(data, min(_PARSE_THREADS, os.cpu_count() or 1))
    if len(chunks) == 1:
        return parse(data)
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(len(chunks)) as pool:  # the tokenizer releases the GIL
        tables = list(pool.map(parse, chunks))
    if any(t is None for t in tables):
        return None
    return np.concatenate(tables)


_PARSE_THREADS = 4
_CHUNK_BYTES = 8 << 20  # below this a block is parsed in one piece


def _split_lines(data: bytes, parts: int) -> list[bytes]:
    """``data`` cut into about ``parts`` pieces of whole lines (one piece when small)."""
    if parts <= 1 or len(data) < 2 * _CHUNK_BYTES:
        return [data]
    parts = min(parts, len(data) // _CHUNK_BYTES)
    cuts, start = [], 0
    for k in range(1, parts):
        end = data.find(b"\n", k * len(data) // parts)
        if end < 0:
            break
        cuts.append(data[start : end + 1])
        start = end + 1
    cuts.append(data[start:])
    return [c for c in cuts if c]


class TextTable(NamedTuple):
    """``nrows`` whitespace-separated rows of a file, the first at line ``first_line``."""

    path: str
    data: bytes
    first_line: int
    nrows: int
    columns: Sequence[str]  # the name of every field of a row


def locate_bad_row(
    table: TextTable, usecols: Sequence[int], exact_fields: bool = True
) -> FormatError:
    """The FormatError for the first bad row of a table (the slow path, run only on failure)."""
    path, data, first_line, nrows, columns = table
    ncols = len(columns)
    rows = data.split(b"\n")
    for i in range(min(nrows, len(rows))):
        raw = rows[i].rstrip(b"\r")
        line = first_line + i
        fields = raw.split()
        if not fields:
            return FormatError(path, f"blank line inside a block of {nrows} rows", line)
        if len(fields) < ncols or (exact_fields and len(fields) != ncols):
            expect = f"{ncols}" if exact_fields else f"at least {ncols}"
            return FormatError(
                path,
                f"expected {expect} fields ({' '.join(columns)}), found {len(fields)}: "
                f"{shorten(raw)}",
                line,
            )
        for c in usecols:
            try:
                float(fields[c])
            except ValueError:
                return FormatError(
                    path, f"column '{columns[c]}' holds {shorten(fields[c])}, not a number", line
                )
    return FormatError(path, f"cannot parse the block of {nrows} rows", first_line)


def choose_attributes(
    path: str,
    line: int,
    candidates: Sequence[str],
    available: Sequence[str],
    requested: Sequence[str] | None,
) -> list[str]:
    """The attribute columns to keep: ``requested``, or the first candidates that fit.

    ``candidates`` are the default choice in file order; ``available`` is
    everything that may be asked for.
    """
    if requested is None:
        return list(candidates[:MAX_ATTRIBUTES])
    if isinstance(requested, str | bytes):
        raise TypeError(f"attributes must be a sequence of names, not the string {requested!r}")
    chosen = [str(name) for name in requested]
    if len(chosen) > MAX_ATTRIBUTES:
        raise ValueError(
            f"{len(chosen)} attributes requested {chosen}; at most {MAX_ATTRIBUTES} fit a particle"
        )
    for name in chosen:
        if name not in available:
            raise FormatError(
                path,
                f"no column {name!r} to use as an attribute; available: {list(available)}",
                line,
            )
    return chosen


def file_stamp(path: str) -> tuple[int, int]:
    """Size and modification time: a lazy loader checks the file is still the one it indexed."""
    st = os.stat(path)
    return st.st_size, st.st_mtime_ns


def read_span(path: str, start: int, end: int, stamp: tuple[int, int]) -> bytes:
    """The bytes ``start:end`` of a file indexed earlier; FormatError if it changed since."""
    if file_stamp(path) != stamp:
        raise FormatError(path, "the file changed after it was indexed; open it again")
    if is_gzip(path):
        return gunzipped(path)[start:end]
    with open(path, "rb") as f:
        f.seek(start)
        return f.read(end - start)


# -- what every multi-step text reader does -----------------------------------------------------
class ReadRequest(NamedTuple):
    """One read of a text scene file: the file, its (size, mtime) before the scan (a file
    changed since is refused when a step is read) and the caller's choices."""

    path: str
    stamp: tuple[int, int]
    default_radius: float
    attributes: Sequence[str] | None

    @classmethod
    def of(
        cls, path: str | os.PathLike[str], default_radius: float, attributes: Sequence[str] | None
    ) -> ReadRequest:
        path = os.fspath(path)
        return cls(path, file_stamp(path), default_radius, attributes)


def is_number(token: bytes | str) -> bool:
    """Whether a token parses as a float."""
    try:
        float(token)
    except ValueError:
        return False
    return True


def resolve_index(index: int | None, legacy: int | None, legacy_name: str, reader: str) -> int:
    """The step index a reader was given: ``index``, or the older keyword it replaces."""
    if legacy is not None:
        if index is not None:
            raise TypeError(f"{reader}: give index or {legacy_name}, not both")
        index = legacy
    return 0 if index is None else int(index)


@dataclass(frozen=True)
class StepFile:
    """A multi-step text format (LAMMPS dumps, XYZ): the readers built from its parts.

    ``steps(path, buf)`` yields the steps of a mapped file from their headers (atom lines
    counted, not parsed), each with an ``index``; ``check(path, steps, attributes)``
    validates a whole series' headers up front; ``load(request, step)`` parses one step;
    ``times(steps)`` gives a series its times (None: 0, 1, 2, ...).
    """

    reader: str  # the public name, for messages
    noun: str  # "step" / "frame": also the older keyword of ``index``
    holder: str  # "the dump holds" / "the file holds"
    steps: Callable[[str, bytes | mmap.mmap], Iterator[Any]]
    check: Callable[[str, list[Any], Sequence[str] | None], None]
    load: Callable[[ReadRequest, Any], ParticleSet]
    times: Callable[[list[Any]], Sequence[float]] | None = None

    def scan(self, path: str | os.PathLike[str]) -> list[Any]:
        """Every step of the file, from the headers."""
        path = os.fspath(path)
        with mapped(path) as buf:
            return list(self.steps(path, buf))

    def find(self, path: str, k: int) -> Any:
        """Step ``k`` (negative: from the end); for k >= 0 the scan stops there."""
        with mapped(path) as buf:
            return pick_indexed(path, self.steps(path, buf), k, self.noun, self.holder)

    def read(
        self,
        path: str | os.PathLike[str],
        index: int | None = None,
        default_radius: float = DEFAULT_RADIUS,
        attributes: Sequence[str] | None = None,
        **older: int | None,
    ) -> ParticleSet:
        """Step ``index`` (default 0; negative counts from the end) as a ParticleSet.

        A non-negative ``index`` scans headers only up to that step. ``step=`` (LAMMPS) or
        ``frame=`` (XYZ) is the older name of ``index``. ``default_radius`` applies without
        a radius column; ``attributes`` names the columns to keep (see the format's module).
        """
        unknown = sorted(set(older) - {self.noun})
        if unknown:
            raise TypeError(f"{self.reader}() got an unexpected keyword argument {unknown[0]!r}")
        k = resolve_index(index, older.get(self.noun), self.noun, self.reader)
        request = ReadRequest.of(path, default_radius, attributes)
        return self.load(request, self.find(request.path, k))

    def series(
        self,
        path: str | os.PathLike[str],
        default_radius: float = DEFAULT_RADIUS,
        attributes: Sequence[str] | None = None,
    ) -> TimeSeries:
        """Every step as a lazy TimeSeries: one scan for the offsets (all headers checked up
        front), each step parsed when indexed."""
        request = ReadRequest.of(path, default_radius, attributes)
        steps = self.scan(request.path)
        self.check(request.path, steps, attributes)
        loaders = [partial(self.load, request, s) for s in steps]
        times = None if self.times is None else self.times(steps)
        return TimeSeries(loaders, times=times, source=request.path)
