"""Property campaign: thousands of random scenes, every traversal, against the float64 oracle.

Each example is one seed of ``campaign_scenes.draw_case``: a scene (N up to 5,000; uniform,
clustered, one plane or a touching lattice; radii in [1e-3, 10] varying up to 1000x; an
offset up to 1e6), a camera (outside, far, inside, grazing, axis-aligned with exact-zero
ray components; 7..33 x 5..29 pixels) and a configuration: CGT over the sphere-center or
the standard grid with every packet size (1, 2, 4, 8, 16), mapping (1 or 2 x 2 rays a
lane, flat or nested loops) and culling on/off, or the single-ray 3D-DDA over either grid.

Tolerance: ``hit_checks.compare_with_reference`` classifies float32 ties and grazes; every
other difference from the oracle on the same float32 rays is an error, and a scene passes
with 0 errors. Depth accuracy is recorded (scenes whose largest relative t error exceeds
1e-3 are counted) but not asserted here; test_cgt / test_single_ray assert it on their scenes.

* Default run: seeds 0..499 (``SLICE``), under a minute on two cores once compiled.
* ``-m slow``: seeds ``CGT_CAMPAIGN_FIRST_SEED`` (default 100000) onwards,
  ``CGT_CAMPAIGN_SCENES`` of them (default 10000). It prints per-method totals and writes
  them to ``CGT_CAMPAIGN_TABLE`` (default ``paper_tables/property_campaign.md``, with a
  JSON twin).

A failure prints the seed and the configuration; ``python tests/campaign_scenes.py SEED``
replays it. Kernels compile once per configuration (74 in all): scene sizes, grid
dimensions and cameras are opaque to Dr.Jit (``test_00`` checks it).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import time
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path

import drjit as dr
import numpy as np
import pytest
from campaign_scenes import METHODS, Case, Outcome, all_configs, draw_case, run_case
from jit_checks import compiled_kernels

SLICE = range(0, 500)
FIRST_SEED = int(os.environ.get("CGT_CAMPAIGN_FIRST_SEED", "100000"))
SCENES = int(os.environ.get("CGT_CAMPAIGN_SCENES", "10000"))
SLOW = range(FIRST_SEED, FIRST_SEED + SCENES)
TABLE = Path(os.environ.get("CGT_CAMPAIGN_TABLE", "paper_tables/property_campaign.md"))
DEPTH_REL = 1e-3


@dataclass
class Totals:
    scenes: int = 0
    rays: int = 0
    hits: int = 0
    ties: int = 0
    grazes: int = 0
    occluder_grazes: int = 0
    errors: int = 0
    failed_scenes: int = 0
    depth_over: int = 0  # scenes whose max relative t error exceeds DEPTH_REL
    seconds: float = 0.0
    failed_seeds: list[int] = field(default_factory=list)

    def add(self, out: Outcome) -> None:
        a = out.agreement
        self.scenes += 1
        self.rays += a.rays
        self.hits += a.hits
        self.ties += a.ties
        self.grazes += a.grazes
        self.occluder_grazes += out.occluder_grazes
        self.errors += out.errors
        self.failed_scenes += out.errors > 0
        self.depth_over += a.max_rel_t > DEPTH_REL
        self.seconds += out.seconds
        if out.errors:
            self.failed_seeds.append(out.case.seed)


# suite -> method -> totals; suite -> (method, camera, layout) -> failing seeds
_TOTALS: dict[str, dict[str, Totals]] = defaultdict(lambda: defaultdict(Totals))
_FAILURES: dict[str, list[dict]] = defaultdict(list)
_STARTED: dict[str, float] = {}


def _record(suite: str, out: Outcome) -> None:
    _STARTED.setdefault(suite, time.perf_counter())
    _TOTALS[suite][out.case.config.method].add(out)
    if out.errors:
        c = out.case
        _FAILURES[suite].append(
            {"seed": c.seed, "config": c.config.label, "layout": c.layout, "camera": c.camera_kind,
             "offset": max(abs(v) for v in c.offset), "r_min": c.r_lo, "n": c.n,
             "errors": out.errors, "rays": out.agreement.rays}
        )  # fmt: skip


def _rows(per_method: dict[str, Totals]) -> list[tuple[str, Totals]]:
    rows = [(m, per_method[m]) for m in METHODS if m in per_method]
    total = Totals()
    for _, t in rows:
        for name in ("scenes", "rays", "hits", "ties", "grazes", "occluder_grazes", "errors",
                     "failed_scenes", "depth_over"):  # fmt: skip
            setattr(total, name, getattr(total, name) + getattr(t, name))
        total.seconds += t.seconds
        total.failed_seeds += t.failed_seeds
    return [*rows, ("all", total)]


def _summary_lines(suite: str) -> list[str]:
    depth = f"depth>{DEPTH_REL:g}"
    head = (f"{'method':<22}{'scenes':>8}{'rays':>10}{'hits':>9}{'ties':>7}{'grazes':>8}"
            f"{'occl.gr':>8}{'errors':>8}{'failed':>8}{depth:>12}{'s':>8}")  # fmt: skip
    lines = [f"property campaign ({suite}):", head]
    for name, t in _rows(_TOTALS[suite]):
        lines.append(
            f"{name:<22}{t.scenes:>8}{t.rays:>10}{t.hits:>9}{t.ties:>7}{t.grazes:>8}"
            f"{t.occluder_grazes:>8}{t.errors:>8}{t.failed_scenes:>8}{t.depth_over:>12}"
            f"{t.seconds:>8.1f}"
        )
    for f in _FAILURES[suite][:50]:
        lines.append(f"  failed: {f}")
    return lines


def _machine() -> str:
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, "
            f"Dr.Jit {dr.__version__} LLVM, {dr.thread_count()} threads")  # fmt: skip


def _code_version() -> str:
    """HEAD, and the library files that differ from it (the code this run imported)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()  # fmt: skip
        status = ["git", "status", "--porcelain", "--", "cgt_drjit"]
        dirty = subprocess.run(status, capture_output=True, text=True, check=True).stdout
        dirty = dirty.split("\n")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (no git)"
    changed = [line[3:] for line in dirty if line.strip()]
    return f"commit {head}" + (
        f", with uncommitted changes to {', '.join(changed)}" if changed else ""
    )


_CODE = _code_version()  # at import, when the library under test was imported


def _write_table(suite: str, seeds: range, wall: float) -> None:
    rows = _rows(_TOTALS[suite])
    md = [
        "# Property campaign: random scenes against the float64 oracle",
        "",
        f"Seeds {seeds.start}..{seeds.stop - 1} ({len(seeds)} scenes) of "
        "`tests/campaign_scenes.py`, run by `pytest tests/test_property_campaign.py -m slow` "
        f"(CGT_CAMPAIGN_FIRST_SEED={seeds.start}, CGT_CAMPAIGN_SCENES={len(seeds)}); "
        f"{wall:.0f} s wall. Machine: {_machine()}. Code: {_CODE}.",
        "",
        "Each scene: one configuration (CGT over the sphere-center or the standard grid with "
        "packets 1/2/4/8/16, 1 or 2x2 rays a lane, flat or nested loops, culling on/off; or "
        "the single-ray 3D-DDA over either grid), N up to 5,000, radii in [1e-3, 10] varying up "
        "to 1000x, offsets up to 1e6, cameras outside / far / inside / grazing / axis-aligned. "
        "Ties (both hit, float64 t within 1e-4) and grazes (hit/miss where the sphere passes "
        "within 1e-5 |o - c| of its radius) are float32-unavoidable differences, classified by "
        "`tests/hit_checks.py`; every other difference is an error.",
        "",
        f"| method | scenes | rays | hits | ties | grazes | occluder grazes | errors | "
        f"failed scenes | depth > {DEPTH_REL:g} |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, t in rows:
        md.append(f"| {name} | {t.scenes} | {t.rays} | {t.hits} | {t.ties} | {t.grazes} | "
                  f"{t.occluder_grazes} | {t.errors} | {t.failed_scenes} | "
                  f"{t.depth_over} |")  # fmt: skip
    md += ["", "'occluder grazes': rays whose ids differ (not a tie) because one of the two "
           "spheres only grazes the ray (the graze test above), e.g. the nearest sphere grazed "
           "and missed, the ray going on to the sphere behind it (classified by hit_checks).",
           "", "'depth > 1e-3': scenes whose largest relative t error (rays that hit the same "
           "sphere as the oracle) exceeds 1e-3; recorded, not asserted.", ""]  # fmt: skip
    fails = _FAILURES[suite]
    if fails:
        md += ["## Failing scenes (replay: `python tests/campaign_scenes.py SEED`)", "",
               "| seed | config | layout | camera | max offset | r_min | N | errors / rays |",
               "|---:|---|---|---|---:|---:|---:|---:|"]  # fmt: skip
        for f in fails[:200]:
            md.append(f"| {f['seed']} | {f['config']} | {f['layout']} | {f['camera']} | "
                      f"{f['offset']:.3g} | {f['r_min']:.3g} | {f['n']} | "
                      f"{f['errors']} / {f['rays']} |")  # fmt: skip
        if len(fails) > 200:
            md.append(f"| ... | {len(fails) - 200} more | | | | | | |")
        md.append("")
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    TABLE.write_text("\n".join(md))
    data = {
        "seeds": [seeds.start, seeds.stop],
        "wall_s": wall,
        "machine": _machine(),
        "code": _CODE,
        "totals": {
            name: {k: v for k, v in vars(t).items() if k != "failed_seeds"} for name, t in rows
        },  # fmt: skip
        "failures": fails,
    }
    TABLE.with_suffix(".json").write_text(json.dumps(data, indent=1) + "\n")


@pytest.fixture(scope="module", autouse=True)
def campaign_summary(request):
    yield
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    for suite in list(_TOTALS):
        text = "\n" + "\n".join(_summary_lines(suite))
        if capture is not None:
            with capture.global_and_fixture_disabled():
                print(text, flush=True)
        else:  # pragma: no cover
            print(text)
        if suite == "slow":
            _write_table(suite, SLOW, time.perf_counter() - _STARTED[suite])


def _check(case: Case, suite: str) -> None:
    out = run_case(case)
    _record(suite, out)
    a = out.agreement
    assert out.errors == 0, (
        f"{case.describe()}\n{a}\noccluder grazes: {out.occluder_grazes}\n"
        f"replay: python tests/campaign_scenes.py {case.seed}"
    )


def test_00_one_compile_per_configuration():
    # Other scenes (N, radii, offset, grid dims, camera, image size) per configuration
    # compile nothing. Dr.Jit compiles a width-1 array's kernels apart from wider ones, so
    # the warm-up holds a one-macrocell scene (seed 1234, N = 4) next to a large one.
    warm = [draw_case(7), draw_case(1234)]
    other = [draw_case(9), draw_case(12)]
    configs = all_configs()
    assert len(configs) == 74
    picked = [c for c in configs if c.packet in (1, 8) and c.culling] + [
        c for c in configs if not c.cgt
    ]

    def run(cases):
        return lambda: [run_case(replace(case, config=c)) for case in cases for c in picked]

    history, fresh = compiled_kernels(run(warm), run(other))
    assert history
    assert not fresh, f"{len(fresh)} kernels compiled for another scene and camera"


def test_00b_generator_is_deterministic_and_covers_the_corners():
    a, b = draw_case(4321), draw_case(4321)
    assert a.describe() == b.describe()
    assert np.array_equal(a.particles.positions, b.particles.positions)
    cases = [draw_case(s) for s in SLICE]
    assert {c.config.label for c in cases} == {c.label for c in all_configs()}
    assert {c.layout for c in cases} == {"uniform", "clustered", "layer", "lattice"}
    assert {c.camera_kind for c in cases} == {"outside", "far", "inside", "grazing", "axis"}
    assert max(c.n for c in cases) > 2500 and min(c.n for c in cases) == 1
    assert max(max(abs(v) for v in c.offset) for c in cases) > 1e5
    assert max(c.r_hi / c.r_lo for c in cases) > 500
    assert min(c.r_lo for c in cases) < 2e-3 and max(c.r_hi for c in cases) > 9
    sizes = {(c.camera.width, c.camera.height) for c in cases}
    assert any(w % 2 and h % 2 for w, h in sizes)


@pytest.mark.parametrize("seed", SLICE, ids=lambda s: f"s{s}")
def test_01_default_slice(seed):
    _check(draw_case(seed), "slice")


@pytest.mark.slow
@pytest.mark.parametrize("seed", SLOW, ids=lambda s: f"s{s}")
def test_02_campaign(seed):
    _check(draw_case(seed), "slow")
