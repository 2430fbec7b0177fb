"""Run every paper table (and the ablations), then write paper_tables/README.md.

Each ``experiments/tables/tableNN_*.py`` runs in its own subprocess (so its memory goes back
to the system before the next starts), in sorted order, with ``--quick`` when asked; then
``experiments/bench/ablations.py``. ``--only 4 5 10`` (or ``table04 ablations``) runs
just those scripts, ``--repeats N`` passes the timed-frame count on. The README lists the
paper's claims, each with the verdict computed from the JSON of the table it comes from
(``claim_*`` functions below; a difference smaller than the measured spread reads "within
noise"), then consistency checks between tables; a missing table reads "not measured yet".
``--readme-only`` skips the runs and rebuilds the README from the JSON there.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
TABLES = ROOT / "paper_tables"
INTERACTIVE_FPS = 10.0  # the paper calls its slowest rates (14-18 fps) interactive
TIMESERIES_GOAL_FPS = 15.0  # the project's goal for JP8 playback at 1024^2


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
    path = TABLES / f"{name}.json"
    if not path.exists():
        raise Missing(f"{name}.json is absent")
    return Table(name, json.loads(path.read_text()))


def _median(v: Any) -> float:
    """A JSON number, or the median of a timed value's summary dict."""
    return float(v["median"]) if isinstance(v, dict) else float(v)


def _span_of(v: Any) -> tuple[float, float]:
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


# --- one function per claim: (verdict, our evidence) -------------------------------------


def claim_interactive() -> tuple[str, str]:
    t = load("table01")
    best = {k: max(v, t.values("fps (8x8)").get(k, 0.0))
            for k, v in t.values("fps (2x2").items()}  # fmt: skip
    n = t.values("particles")
    slowest = min(best, key=best.get)
    verdict = "holds" if best[slowest] >= INTERACTIVE_FPS else "does not hold"
    big = max(n, key=n.get)
    return verdict, (f"slowest {slowest} {best[slowest]:.1f} fps; largest {big} "
                     f"({int(n[big]):,} particles) {best[big]:.1f} fps; "
                     f"threshold {INTERACTIVE_FPS:g} fps")  # fmt: skip


def claim_depth_complexity() -> tuple[str, str]:
    t = load("table01")
    fps8 = t.values("fps (8x8)")
    if not {"Foam", "BulletTorso"} <= fps8.keys():
        raise Missing("table01 lacks Foam or BulletTorso")
    spans = t.ranges("fps (8x8)")
    verdict = "holds" if fps8["BulletTorso"] > fps8["Foam"] else "does not hold"
    noise = ""
    if {"Foam", "BulletTorso"} <= spans.keys():
        (a_lo, a_hi), (b_lo, b_hi) = spans["BulletTorso"], spans["Foam"]
        if a_lo <= b_hi and b_lo <= a_hi:
            verdict, noise = "within noise", " (their fps ranges overlap)"
    return verdict, (f"8x8: BulletTorso {fps8['BulletTorso']:.1f} fps, Foam "
                     f"{fps8['Foam']:.1f} fps{noise}")  # fmt: skip


def claim_packet_size() -> tuple[str, str]:
    """Judged on the paper's mapping (one lane per ray) and on the default one (Settings():
    2x2 rays unrolled per lane): do 4x4 or 8x8 packets give the best rate (or one within
    the noise of the best)?"""
    t = load("table02")
    ties = t.data.get("within_noise_of_best", {})
    default = t.data.get("default", {"packet": 2, "unroll": 2})
    parts, verdicts = [], []
    for mapping, label in (("lanes", "paper's mapping, a lane per ray"),
                           ("unrolled", f"default mapping, {default['unroll']}x"
                                        f"{default['unroll']} rays per lane")):  # fmt: skip
        best = {str(r[0]): str(r[t.col(f"best {mapping}")]) for r in t.rows()}
        near = {d: {f"{p}x{p}" for p in ties.get(d, {}).get(mapping, [])} for d in best}
        good = sum(b in ("4x4", "8x8") for b in best.values())
        tied = sum(b not in ("4x4", "8x8") and bool(near[d] & {"4x4", "8x8"})
                   for d, b in best.items())  # fmt: skip
        v = ("holds" if good == len(best) else "holds only within noise" if good + tied == len(best)
             else "partly holds" if good + tied else "does not hold")  # fmt: skip
        verdicts.append(f"{mapping}: {v}")
        parts.append(f"best ({label}): " + ", ".join(f"{k} {b}" for k, b in best.items())
                     + f" ({good} of {len(best)} at 4x4/8x8"
                     + (f", {tied} more within noise of one" if tied else "") + ")")  # fmt: skip
    return "; ".join(verdicts), "; ".join(parts)


def claim_resolution() -> tuple[str, str]:
    ratio = load("table03").values("ratio")
    t = load("table03")
    verdict = range_verdict(ratio, 0.35, 0.50, lambda v: v > 0.25)
    return verdict, (f"best-fps ratio at 4x the pixels {span(ratio)} (linear: 0.25)"
                     + noise_note(t, "ratio", 0.25))  # fmt: skip


def claim_build() -> tuple[str, str]:
    t = load("table04")
    speed = t.values("speed-up")
    verdict = noisy_verdict(range_verdict(speed, 1.58, 4.28, lambda v: v > 1.0), t, "speed-up",
                            len(speed))  # fmt: skip
    return verdict, f"sphere-center over standard build {span(speed)}x" + noise_note(t, "speed-up")


def claim_render_grid() -> tuple[str, str]:
    t = load("table05")
    s8 = t.values("speed-up 8x8")
    verdict = noisy_verdict(range_verdict(s8, 1.02, 1.27, lambda v: v >= 1.0), t,
                            "speed-up 8x8", len(s8))  # fmt: skip
    try:
        s2 = f"; 2x2 unrolled {span(t.values('speed-up 2x2'))}x" + noise_note(t, "speed-up 2x2")
    except Missing:
        s2 = ""
    return verdict, f"sphere-center over standard, 8x8: {span(s8)}x" + noise_note(
        t, "speed-up 8x8"
    ) + s2


def claim_memory() -> tuple[str, str]:
    refs = load("table05").values("refs/particle")
    name = "BulletTorso" if "BulletTorso" in refs else max(refs, key=refs.get)
    ratio = (32 + 4 * refs[name]) / 32  # standard grid: records + 4-byte references
    verdict = "holds" if ratio >= 2 else "does not hold"
    return verdict, (
        f"{name}: {refs[name]:.2f} cells per particle, standard grid "
        f"{ratio:.2f}x the sphere-center grid's bytes (paper: 16.19, 3.0x)"
    )


def claim_cull_stats() -> tuple[str, str]:
    culled = load("table06").values("% culled", exclude=("2x2",))
    verdict = range_verdict(culled, 38.4, 81.34, lambda v: v >= 20.0)
    return verdict, f"{span(culled, '{:.1f}')} % of packet/sphere tests skipped (8x8 packets)"


def claim_cull_speed() -> tuple[str, str]:
    t = load("table07")
    i = t.col("speed-up")
    speed = t.values(t.header[i])
    verdict = noisy_verdict(range_verdict(speed, 1.17, 1.68, lambda v: v > 1.0), t,
                            t.header[i], len(speed))  # fmt: skip
    others = [h for h in t.header if "speed-up" in h and "paper" not in h and h != t.header[i]]
    extra = "".join(f"; {h}: {span(t.values(h))}x{noise_note(t, h)}" for h in others)
    return verdict, f"{t.header[i]}: {span(speed)}x{noise_note(t, t.header[i])}{extra}"


def _range_columns(t: Table) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
    """(without macrocells, with macrocells, preprocessed) fps of Table VIII."""

    def either(exclude: tuple[str, ...]) -> dict[str, float]:
        try:
            return t.values("mcell", exclude=exclude)
        except Missing:
            return t.values("macrocell", exclude=exclude)

    without = either(("w/ ", "with "))
    with_m = either(("w/o", "without", "no "))
    return without, with_m, t.values("preprocessed")


def claim_range_culling() -> tuple[str, str]:
    _, with_m, pre = _range_columns(load("table08"))
    ratio = {k: pre[k] / with_m[k] for k in with_m if k in pre}
    verdict = range_verdict(ratio, 1.38, 2.28, lambda v: v <= 2.28)
    return verdict, f"preprocessed / range culling with macrocells {span(ratio)}x"


def claim_macrocell_culling() -> tuple[str, str]:
    without, with_m, _ = _range_columns(load("table08"))
    gain = {k: with_m[k] / without[k] for k in with_m if k in without}
    verdict = range_verdict(gain, 3.03, 3.53, lambda v: v > 1.0)
    return verdict, f"with / without macrocell range culling {span(gain)}x"


def claim_shadows() -> tuple[str, str]:
    t = load("table09")
    none = t.values("no shadow")
    cost = {n: {k: none[k] / v for k, v in t.values(n).items() if k in none and v > 0}
            for n in ("2x2", "4x4", "8x8")}  # fmt: skip
    if not cost["8x8"]:
        raise Missing("table09 has no 8x8 shadow rates")
    verdict = range_verdict(cost["8x8"], 1.0, 19.35, lambda v: v < 64.0)
    return verdict, ("slow-down 2x2 (4 rays) " + span(cost["2x2"]) + "x, 4x4 (16) "
                     + span(cost["4x4"]) + "x, 8x8 (64) " + span(cost["8x8"]) + "x")  # fmt: skip


def claim_single_ray() -> tuple[str, str]:
    t = load("table10")
    speed = t.values("CGT / best single-ray")
    lo, hi = 1.35, 14.48
    inside = [k for k, v in speed.items() if lo <= v <= hi]
    verdict = noisy_verdict(range_verdict(speed, lo, hi, lambda v: v > 1.0), t,
                            "CGT / best single-ray", len(speed))  # fmt: skip
    machine = t.data.get("machine", {}).get("simd", "SIMD")
    return verdict, (
        f"CGT over the fastest of our single-ray frames (two grids, scanline and tile order) "
        f"{span(speed)}x; {len(inside)} of {len(speed)} datasets in the paper's "
        f"{lo}-{hi}x"
        + (f" ({', '.join(inside)})" if inside else "")
        + noise_note(t, "CGT / best single-ray")
        + f". Our single-ray DDA is SIMD ({machine}, one ray per lane), the paper's RTRT "
        "was scalar (its CGT gain includes SIMD itself; ours does not)"
    )


def claim_gpu() -> tuple[str, str]:
    """The 2006 GPU cannot be rerun; the verdict counts the datasets where CGT beats modern
    peers (beyond the noise) on the same frames."""
    t = load("table10")
    parts, wins, total = [], 0, 0
    for label, needle in (("Mitsuba traversal (best ray order)", "CGT / Mitsuba traversal"),
                          ("Mitsuba render", "CGT / Mitsuba render"),
                          ("OVITO Tachyon, its per-call scene preparation included, our "
                           "build excluded", "CGT / OVITO Tachyon"),
                          ("OVITO OSPRay, the same", "CGT / OVITO OSPRay"),
                          ("faster OVITO, our build + frame against its call",
                           "CGT build + frame / faster OVITO")):  # fmt: skip
        try:
            ratio = t.values(needle)
        except Missing:
            continue
        if not ratio:
            continue
        try:
            spans = t.ranges(needle)
        except Missing:
            spans = {}
        above = [k for k in ratio if spans.get(k, (ratio[k], ratio[k]))[0] > 1.0]
        wins, total = wins + len(above), total + len(ratio)
        parts.append(f"CGT / {label} {span(ratio)}x (faster beyond the noise on {len(above)} "
                     f"of {len(ratio)})")  # fmt: skip
    ovito = t.data.get("ovito", {})
    if not ovito.get("available", True):
        parts.append(f"OVITO absent: {ovito.get('note', '')}")
    if not total:
        raise Missing("table10 has no peer ratios")
    verdict = (f"not reproducible (2006 GPU); against modern peers CGT is faster in {wins} of "
               f"{total} dataset/peer pairs")  # fmt: skip
    return verdict, "; ".join(parts)


def claim_lambda() -> tuple[str, str]:
    t = load("ablations")
    raw_l = {float(r["lambda"]): r["render_ms"] for r in t.data.get("lambda", [])}
    raw_m = {int(r["macrocell"]): r["render_ms"] for r in t.data.get("macrocell", [])}
    if 1.0 not in raw_l or 6 not in raw_m:
        raise Missing("ablations.json lacks lambda = 1 or macrocell = 6")
    lam = {k: _median(v) for k, v in raw_l.items()}
    mc = {k: _median(v) for k, v in raw_m.items()}
    best_l, best_m = min(lam, key=lam.get), min(mc, key=mc.get)
    l_off, m_off = lam[1.0] / lam[best_l] - 1, mc[6] / mc[best_m] - 1

    def overlap(a: Any, b: Any) -> bool:
        (a_lo, a_hi), (b_lo, b_hi) = _span_of(a), _span_of(b)
        return a_lo <= b_hi and b_lo <= a_hi

    l_noise = best_l != 1.0 and overlap(raw_l[1.0], raw_l[best_l])
    m_noise = best_m != 6 and overlap(raw_m[6], raw_m[best_m])
    verdict = ("holds" if best_l == 1.0 else "holds within noise" if l_noise
               else "holds nearly" if l_off < 0.1 else "does not hold")  # fmt: skip
    return verdict, (f"best lambda {best_l:g} (lambda 1 {100 * l_off:.0f} % slower"
                     + (", within noise" if l_noise else "") + f"), best macrocell {best_m} "
                     f"(6: {100 * m_off:.0f} % slower" + (", within noise" if m_noise else "")
                     + "), JP8")  # fmt: skip


def claim_timeseries() -> tuple[str, str]:
    t = load("bench_timeseries")
    results = t.data.get("results", [])
    if not results:
        raise Missing("bench_timeseries.json has no results")
    r = max(results, key=lambda r: r["size"])
    frame_fps, wall_fps = _median(r["frames_per_s"]), _median(r["wall_frames_per_s"])
    goal = float(r.get("goal_frames_per_s", TIMESERIES_GOAL_FPS))
    verdict = (("holds" if frame_fps >= INTERACTIVE_FPS else "partly holds")
               + f"; {goal:g} fps goal " + ("met" if wall_fps >= goal else "missed")
               + " at the wall rate")  # fmt: skip
    return verdict, (
        f"{r['size']}^2, {r['particles']:,} particles a step: build "
        f"{_median(r['build_ms']):.1f} ms + render {_median(r['render_ms']):.1f} ms = "
        f"{frame_fps:.1f} fps (build + render); wall rate {wall_fps:.1f} fps (with waiting "
        f"for the next step's data) against the {goal:g} fps goal; interactive threshold "
        f"{INTERACTIVE_FPS:g} fps (paper build: {r['paper_build_ms']} ms)"
    )


# (claim as the paper states it, where, JSON name, verdict function)
CLAIMS: list[tuple[str, str, str, Callable[[], tuple[str, str]]]] = [
    ("Interactive rates for every dataset, up to 34.9 M particles (BulletTorso 18.31 fps, "
     "16 cores)", "Table I", "table01", claim_interactive),
    ("Frame rate follows visible depth complexity more than particle count: BulletTorso "
     "(34.9 M) renders faster than Foam (7.2 M)", "Table I", "table01", claim_depth_complexity),
    ("lambda = 1 is best in [0.2, 5]; 6^3 macrocells perform reasonably", "Section IV-A",
     "ablations", claim_lambda),
    ("4x4 and 8x8 packets give the best single-thread rates", "Table II", "table02",
     claim_packet_size),
    ("Frame rate scales sublinearly with image resolution (4x pixels: 0.35-0.50 of the fps)",
     "Table III", "table03", claim_resolution),
    ("The sphere-center grid builds 1.58-4.28x faster than the standard grid", "Table IV",
     "table04", claim_build),
    ("Grids build on the fly per time step during rendering (JP8, 173 steps)", "Fig. 8",
     "bench_timeseries", claim_timeseries),
    ("The sphere-center grid renders 1.02-1.27x faster than the standard grid", "Table V",
     "table05", claim_render_grid),
    ("The sphere-center grid needs less than half a standard grid's memory", "Section IV-C",
     "table05", claim_memory),
    ("SIMD sphere/frustum culling skips 38-81 % of packet/sphere tests", "Table VI",
     "table06", claim_cull_stats),
    ("Frustum culling speeds frames up 1.17-1.68x", "Table VII", "table07", claim_cull_speed),
    ("Range culling with macrocells is within 1.38-2.28x of preprocessed data", "Table VIII",
     "table08", claim_range_culling),
    ("Macrocell range culling is ~3.0-3.5x faster than per-particle range culling alone",
     "Table VIII", "table08", claim_macrocell_culling),
    ("Soft shadows cost sublinearly in the shadow rays: 2.42x (4 rays) to at most 19.35x "
     "(64 rays)", "Table IX", "table09", claim_shadows),
    ("CGT is 1.35-14.48x faster than optimized single-ray grid traversal", "Table X",
     "table10", claim_single_ray),
    ("CGT outperforms GPU impostor rendering by about 5 to almost 50x", "Table X", "table10",
     claim_gpu),
]  # fmt: skip


def check_same_configuration() -> tuple[str, str]:
    """Table I's 'fps (2x2 unrolled)' and Table X's 'CGT fps' are one configuration (Settings(),
    all cores, the tables' camera): do their ranges overlap per dataset?"""
    t1, t10 = load("table01"), load("table10")
    a, b = t1.values("fps (2x2"), t10.values("CGT fps")
    ra, rb = t1.ranges("fps (2x2"), t10.ranges("CGT fps")
    common = [k for k in a if k in b]
    if not common:
        raise Missing("no dataset in both tables")
    apart = [k for k in common if k in ra and k in rb
             and not (ra[k][0] <= rb[k][1] and rb[k][0] <= ra[k][1])]  # fmt: skip
    unknown = [k for k in common if k not in ra or k not in rb]
    verdict = ("no ranges recorded" if len(unknown) == len(common) else
               "consistent (ranges overlap)" if not apart else
               f"differ beyond the noise on {len(apart)} of {len(common)} (machine drift "
               "between the runs)")  # fmt: skip
    return verdict, "; ".join(f"{k} {a[k]:.1f} vs {b[k]:.1f} fps" for k in common)


CHECKS: list[tuple[str, str, Callable[[], tuple[str, str]]]] = [
    ("The same configuration (Settings(), all cores) in Table I and Table X", "table01, table10",
     check_same_configuration),
]  # fmt: skip


def verdict_rows() -> list[tuple[str, str, str, str, str]]:
    """(claim, where, verdict, evidence, source) for every claim."""
    out = []
    for text, where, name, fn in CLAIMS:
        path = TABLES / f"{name}.json"
        source = f"[{name}]({name}.md)" if path.exists() else f"{name} (absent)"
        try:
            verdict, evidence = fn()
            if load(name).quick:
                verdict += " [quick run]"
        except Missing as exc:
            verdict, evidence = "not measured yet", str(exc)
        except (KeyError, ValueError, TypeError, ZeroDivisionError) as exc:
            verdict, evidence = "unreadable", f"{type(exc).__name__}: {exc}"
        out.append((text, where, verdict, evidence, source))
    return out


def write_readme() -> None:
    """paper_tables/README.md: one line per claim, verdicts computed from the JSON."""
    lines = ["# The paper's claims and our verdicts", "",
             "Generated by `python -m experiments.run_all` from the JSON beside this file; do not "
             "edit. Each verdict is computed by a `claim_*` function there. 'holds': our "
             "numbers fall in the paper's range; 'holds qualitatively': the effect has the "
             "paper's sign but another size; 'within noise': the measured range (min-max of "
             "the timed frames, or of the per-round ratios of an interleaved loop) spans the "
             "difference the claim rests on; '[quick run]': measured on the scaled quick "
             "datasets, not the paper's.", "",
             "| claim | paper | verdict | ours | table |", "|---|---|---|---|---|"]  # fmt: skip
    for text, where, verdict, evidence, source in verdict_rows():
        cells = (text, where, f"**{verdict}**", evidence, source)
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    lines += ["", "## Consistency between tables", "", "| check | tables | result | numbers |",
              "|---|---|---|---|"]  # fmt: skip
    for text, names, fn in CHECKS:
        try:
            verdict, evidence = fn()
        except Missing as exc:
            verdict, evidence = "not measured yet", str(exc)
        except (KeyError, ValueError, TypeError, ZeroDivisionError) as exc:
            verdict, evidence = "unreadable", f"{type(exc).__name__}: {exc}"
        cells = (text, names, f"**{verdict}**", evidence)
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    lines += machine_section()
    (TABLES / "README.md").write_text("\n".join(lines) + "\n")
    print("wrote paper_tables/README.md")


def machine_section() -> list[str]:
    """Where and when each table was measured: machines differ between sessions, and only
    ratios measured in one run compare, so a page mixing machines says so."""
    rows = []
    for path in sorted(TABLES.glob("*.json")):
        machine = json.loads(path.read_text()).get("machine")
        if isinstance(machine, dict):
            where = f"{machine.get('cpu', '?')}, {machine.get('simd', '?')}"
            rows.append((path.stem, where, str(machine.get("date", "?"))))
    if not rows:
        return []
    kinds = sorted({where for _, where, _ in rows})
    note = (
        "All tables were measured on one kind of machine."
        if len(kinds) == 1
        else f"The tables come from {len(kinds)} kinds of machine (below): a verdict that "
        "combines two tables compares numbers from different machines only through ratios "
        "each table measured in one run."
    )
    out = ["", "## Where each table was measured", "", note, "",
           "| table | machine | measured |", "|---|---|---|"]  # fmt: skip
    out += [f"| {name} | {where} | {date} |" for name, where, date in rows]
    return out


def scripts(only: Sequence[str] = ()) -> list[Path]:
    """The table scripts in order, then ablations.py; ``only`` picks some by table number
    ("4", "04", "table04") or stem prefix ("ablations")."""
    found = sorted((HERE / "tables").glob("table[0-9][0-9]_*.py"))
    ablations = HERE / "bench" / "ablations.py"
    every = found + ([ablations] if ablations.exists() else [])
    if not only:
        return every
    wanted = []
    for key in only:
        stem = f"table{int(key):02d}" if key.isdigit() else key
        match = [p for p in every if p.stem.startswith(stem)]
        if not match:
            raise SystemExit(f"--only {key}: no such script (have {[p.stem for p in every]})")
        wanted += [p for p in match if p not in wanted]
    return wanted


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small scales (a smoke test)")
    parser.add_argument("--readme-only", action="store_true", help="only rewrite README.md")
    parser.add_argument("--only", nargs="+", default=(), metavar="TABLE",
                        help="run only these scripts: table numbers (4 5 10) or stems")  # fmt: skip
    parser.add_argument("--repeats", type=int, default=None, help="timed frames per figure")
    args = parser.parse_args()
    failed = []
    if not args.readme_only:
        for script in scripts(args.only):
            module = ".".join(script.relative_to(ROOT).with_suffix("").parts)
            command = [sys.executable, "-m", module] + (["--quick"] if args.quick else [])
            command += ["--repeats", str(args.repeats)] if args.repeats else []
            print(f"== {script.name}", flush=True)
            start = time.perf_counter()
            rc = subprocess.run(command, cwd=ROOT).returncode
            print(f"== {script.name}: rc {rc}, {time.perf_counter() - start:.0f} s", flush=True)
            if rc:
                failed.append(script.name)
    write_readme()
    if failed:
        print("failed: " + ", ".join(failed), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
