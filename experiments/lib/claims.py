"""Reading the tables' JSON for the paper's claims: what each ``claim_*`` function shares.

Each table script (``experiments/tables/tableNN_*.py``, and ``bench/ablations.py``,
``bench/bench_timeseries.py``) holds the ``claim_*`` functions that judge the paper's claims
on its own JSON and lists them in ``CLAIMS``; ``run_all`` gathers them into
``paper_tables/README.md``. A verdict returns (verdict, our evidence); a difference smaller
than the measured spread reads "within noise"; a missing table or column raises ``Missing``
("not measured yet").
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from .common import TABLES

INTERACTIVE_FPS = 10.0  # the paper calls its slowest rates (14-18 fps) interactive


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: as the paper states it, where, the JSON it is judged on."""

    text: str
    where: str
    table: str
    verdict: Callable[[], tuple[str, str]]


class Missing(Exception):
    """A table, or a column a verdict needs, is not there."""


@dataclass
class Table:
    """One paper_tables JSON: header, rows and whether it was a quick run."""

    name: str
    data: dict[str, Any]

    @property
    def quick(self) -> bool:
        return bool(self.data.get("quick"))

    @property
    def header(self) -> list[str]:
        return [str(h) for h in self.data.get("header", [])]

    def rows(self) -> list[list[Any]]:
        """Our rows (tables with a 'source' column also hold the paper's)."""
        rows = self.data.get("rows", [])
        if "source" in self.header:
            i = self.header.index("source")
            rows = [r for r in rows if r[i] == "ours"]
        return rows

    def col(self, *needles: str, exclude: Sequence[str] = ()) -> int:
        """Index of our first column whose name holds every needle (never a paper column)."""
        for i, h in enumerate(self.header):
            low = h.lower()
            if "paper" in low or any(x in low for x in exclude):
                continue
            if all(n.lower() in low for n in needles):
                return i
        raise Missing(f"{self.name} has no column {' '.join(needles)!r}")

    def values(self, *needles: str, exclude: Sequence[str] = ()) -> dict[str, float]:
        """dataset -> our numeric value (the median, for a timed cell) in that column."""
        i = self.col(*needles, exclude=exclude)
        return {str(r[0]): float(r[i]) for r in self.rows() if _is_number(r[i])}

    def ranges(self, *needles: str, exclude: Sequence[str] = ()) -> dict[str, tuple[float, float]]:
        """dataset -> (min, max) of that column's timed cells (tables written with ranges)."""
        i = self.col(*needles, exclude=exclude)
        rows, spans = self.data.get("rows", []), self.data.get("ranges") or []
        out = {}
        for row, span_row in zip(rows, spans, strict=False):
            if "source" in self.header and row[self.header.index("source")] != "ours":
                continue
            if span_row and i < len(span_row) and span_row[i] is not None:
                out[str(row[0])] = (float(span_row[i][0]), float(span_row[i][1]))
        return out


def _is_number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and v == v


def load(name: str) -> Table:
    """paper_tables/NAME.json (``Missing`` if absent)."""
    path = TABLES / f"{name}.json"
    if not path.exists():
        raise Missing(f"{name}.json is absent")
    return Table(name, json.loads(path.read_text()))


def median(v: Any) -> float:
    """A JSON number, or the median of a timed value's summary dict."""
    return float(v["median"]) if isinstance(v, dict) else float(v)


def span_of(v: Any) -> tuple[float, float]:
    """(min, max) of a timed value's summary dict; (v, v) for a plain number."""
    return (float(v["min"]), float(v["max"])) if isinstance(v, dict) else (float(v), float(v))


def straddles(ranges: dict[str, tuple[float, float]], pivot: float = 1.0) -> list[str]:
    """The datasets whose measured range contains ``pivot`` (no effect beyond the noise)."""
    return [k for k, (lo, hi) in ranges.items() if lo <= pivot <= hi]


def noise_note(t: Table, needle: str, pivot: float = 1.0) -> str:
    """'; within noise (range spans 1): A, B' for the column's ratios, '' if none or unknown."""
    try:
        noisy = straddles(t.ranges(needle), pivot)
    except Missing:
        return ""
    return f"; within noise (the range spans {pivot:g}): {', '.join(noisy)}" if noisy else ""


def noisy_verdict(verdict: str, t: Table, needle: str, n: int, pivot: float = 1.0) -> str:
    """The verdict, or 'within noise' when every dataset's range spans the pivot."""
    try:
        noisy = straddles(t.ranges(needle), pivot)
    except Missing:
        return verdict
    return "within noise" if n and len(noisy) == n else verdict


def span(values: dict[str, float], fmt: str = "{:.2f}") -> str:
    lo, hi = min(values.values()), max(values.values())
    return f"{fmt.format(lo)}-{fmt.format(hi)}"


def range_verdict(values: dict[str, float], lo: float, hi: float,
                  qualitative: Callable[[float], bool]) -> str:  # fmt: skip
    """'holds' in the paper's range, 'holds qualitatively' on the right side, else partly/not."""
    if not values:
        raise Missing("no rows")
    vs = list(values.values())
    if all(lo <= v <= hi for v in vs):
        return "holds"
    good = sum(qualitative(v) for v in vs)
    if good == len(vs):
        return "holds qualitatively (range differs)"
    return "partly holds" if good else "does not hold"


def speedup_verdict(table: str, column: str, paper: tuple[float, float],
                    qualitative: Callable[[float], bool]
                    ) -> tuple[str, Table, dict[str, float]]:  # fmt: skip
    """(verdict, the table, dataset -> value) for a column of ratios against the paper's
    (lo, hi): ``range_verdict``, or "within noise" when every dataset's range spans 1.
    ``column``: its name, or the needles of ``Table.col`` (the first match)."""
    t = load(table)
    name = t.header[t.col(column)]
    values = t.values(name)
    return (
        noisy_verdict(range_verdict(values, *paper, qualitative), t, name, len(values)),
        t,
        values,
    )
