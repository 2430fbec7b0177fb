"""Table VIII: run-time parameter range culling on the Thunder and BulletTorso analogs, fps.

Each dataset keeps the paper's fraction of its particles through one attribute range that
is also a region in space: Thunder's hottest 43.00 % by temperature (the fire around the
container), BulletTorso's fastest-moving 34.17 % by speed (the tissue around the wound
channel, whose speed falls off with the distance from the bullet's path). Three frames:
(1) range culling particle by particle only (``range_macrocells=False``: macrocells are
skipped only when empty), (2) range culling with the macrocells' attribute min/max in the
paper's form, each row of a slice's cells cut at macrocell bounds and every macrocell
tested (``run_macrocells=True``; with whole rows, this library's default, macrocells are
passed over a slab at a time, which was 4-13 % slower with these 8x8 packets and within
3 % with the default 2x2 ones: one interleaved run of 7 frames on a 2-core AMD EPYC), both
on the full grid with no rebuild, and (3)
preprocessed: a grid of only the kept particles. All three show the same particles
(checked: identical hits).
"""

from __future__ import annotations

import drjit as dr
import numpy as np

from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.particles import ParticleSet
from cgt_drjit.render import NO_HIT, Settings, render

from ..lib.claims import Claim, Missing, Table, load, range_verdict, span
from ..lib.describe import caption, describe, paper_settings
from ..lib.paper_values import TABLE_VIII, paper_range, ratios
from ..lib.tables import camera_for, datasets, fps, frames_ms, parse_mode, threads, write_table

CAPTION = caption(__doc__)  # the table's heading and --help

# the paper's preprocessed / with-macrocells fps, and with / without macrocells
PAPER_PRE = paper_range(ratios("VIII", "preprocessed", "with macrocells"))
PAPER_GAIN = paper_range(ratios("VIII", "with macrocells", "without macrocells"))
RANGES = {  # attribute, what the kept particles are
    "Thunder": ("temperature", "the hottest"),
    "BulletTorso": ("speed", "the fastest-moving"),
}


def top_fraction(values: np.ndarray, fraction: float) -> tuple[float, float, np.ndarray]:
    """[lo, max] keeping the ``fraction`` largest values (float32, as the renderer tests)."""
    v = values.astype(np.float32)
    k = max(1, round(fraction * v.size))
    lo = np.partition(v, v.size - k)[v.size - k]
    keep = v >= lo
    return float(lo), float(v.max()), keep


def macrocells_outside(grid: SphereCenterGrid, slot: int, lo: float,
                       hi: float) -> dict[str, float]:  # fmt: skip
    """How much a macrocell-level range test can skip: the occupied macrocells whose
    attribute [min, max] misses [lo, hi], and the share of the culled particles they hold."""
    mc = grid.macrocells
    vmin, vmax = mc.vmin[slot].numpy(), mc.vmax[slot].numpy()
    count = mc.count.numpy().astype(np.int64)
    filled = count > 0
    out = filled & ((vmax < np.float32(lo)) | (vmin > np.float32(hi)))
    return {"macrocells_outside_pct": 100.0 * out.sum() / max(filled.sum(), 1),
            "particles_in_outside": int(count[out].sum())}  # fmt: skip


def stats_of(grid: SphereCenterGrid, cam, settings: Settings) -> dict[str, int]:
    return render(grid, cam, Settings(**{**vars(settings), "stats": True})).stats


def measure(name: str, ps: ParticleSet, mode, base: Settings) -> dict[str, object]:
    """fps and statistics of the three ways of showing only the kept particles."""
    attr, _ = RANGES[name]
    fraction = TABLE_VIII[name][0] / 100.0
    lo, hi, keep = top_fraction(ps.attribute(attr), fraction)
    cam = camera_for(ps, mode.size)  # the full data's view for all three
    cull = ((attr, lo, hi),)
    out: dict[str, object] = {"attribute": attr, "lo": lo, "hi": hi, "particles": ps.n,
                              "kept_pct": 100.0 * keep.mean(),
                              "culled": int(ps.n - keep.sum())}  # fmt: skip
    grid = SphereCenterGrid.build(ps)
    out.update(macrocells_outside(grid, grid.attribute_names.index(attr), lo, hi))
    sub = SphereCenterGrid.build(ps.subset(keep))
    configs = {key: (grid, cam, Settings(**{**vars(base), "cull": cull, "range_macrocells": m,
                                            "run_macrocells": m}))
               for key, m in (("without", False), ("with", True))}  # fmt: skip
    configs["pre"] = (sub, cam, base)
    times, frames = frames_ms(configs, mode.repeats)  # the three frames interleaved
    ids = {key: frames[key].ids for key in ("without", "with")}
    frame = frames["pre"]
    for key, (g, _, s) in configs.items():
        out[f"{key}_ms"], out[f"{key}_stats"] = times[key], stats_of(g, cam, s)
    del grid, sub, configs
    kept = np.flatnonzero(keep)
    pre_ids = np.where(frame.ids == NO_HIT, NO_HIT, kept[np.minimum(frame.ids, len(kept) - 1)])
    out["identical_hits"] = bool(np.array_equal(ids["without"], ids["with"])
                                 and np.array_equal(ids["with"], pre_ids))  # fmt: skip
    return out


def reading(results: dict[str, dict[str, object]]) -> str:
    """The table's reading, from the measured values."""
    parts = []
    for name, r in results.items():
        p = TABLE_VIII[name]
        mc = r["without_ms"] / r["with_ms"]
        pre = r["with_ms"] / r["pre_ms"]
        visits = r["without_stats"]["sphere_visits"] / max(r["with_stats"]["sphere_visits"], 1)
        share = 100.0 * r["particles_in_outside"] / max(r["culled"], 1)
        parts.append(
            f"{name} (kept {r['kept_pct']:.2f} %): {r['macrocells_outside_pct']:.0f} % of "
            f"the occupied macrocells lie wholly outside the range, holding {share:.0f} % of "
            f"the culled particles; skipping them makes the traversal visit {visits:.2f}x "
            f"fewer spheres, and range culling runs {mc:.2f}x as fast as without the test "
            f"(paper: {p[2] / p[1]:.2f}x); the preprocessed grid runs {pre:.2f}x as fast as "
            f"range culling with macrocells (paper: {p[3] / p[2]:.2f}x)."
        )
    ordered = all(r["without_ms"] > r["with_ms"] > r["pre_ms"] for r in results.values())
    verdict = (
        "The paper's ordering (without < with macrocells < preprocessed) "
        + ("reproduces" if ordered else "does not fully reproduce")
        + "; the macrocells' gain follows how many culled particles sit in macrocells wholly "
        "outside the range, while the preprocessed grid also drops the culled particles "
        "that share macrocells with kept ones (and its early exit is not delayed by them)."
    )
    ok = all(r["identical_hits"] for r in results.values())
    return (
        " ".join(parts)
        + " "
        + verdict
        + " "
        + ("All three frames show identical hits." if ok else "The hits differ: a bug.")
    )


def main() -> None:
    mode = parse_mode(CAPTION)
    base = paper_settings()
    rows: list[list[object]] = []
    results: dict[str, dict[str, object]] = {}
    with threads(None):
        n_threads = dr.thread_count()
        for name, ps in datasets(mode, tuple(RANGES)):
            r = measure(name, ps, mode, base)
            del ps
            results[name] = r
            p = TABLE_VIII[name]
            rows.append([name, f"{r['attribute']} >= {r['lo']:.4g}", r["kept_pct"], p[0],
                         fps(r["without_ms"]), p[1], fps(r["with_ms"]), p[2],
                         fps(r["pre_ms"]), p[3],
                         "yes" if r["identical_hits"] else "NO"])  # fmt: skip
            print(f"{name}: {r['kept_pct']:.2f} % kept, without {fps(r['without_ms']):.1f}, "
                  f"with {fps(r['with_ms']):.1f}, preprocessed {fps(r['pre_ms']):.1f} fps",
                  flush=True)  # fmt: skip
    header = ["dataset", "range", "% kept", "paper % kept", "fps without macrocells",
              "paper", "fps with macrocells", "paper", "fps preprocessed", "paper",
              "identical hits"]  # fmt: skip
    write_table(8, CAPTION, header, rows, mode,
                {"image": f"{mode.size}^2", **describe(base),
                 "ranges": "; ".join(f"{n}: {a[1]} by {a[0]}"
                                                     for n, a in RANGES.items()),
                 "camera": "the full data's auto-framed view for all three",
                 "without macrocells": "Settings(range_macrocells=False)",
                 "with macrocells": "Settings(run_macrocells=True): rows cut at macrocells"},
                reading(results), f"all cores ({n_threads})", {"results": results})  # fmt: skip


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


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
    verdict = range_verdict(ratio, *PAPER_PRE, lambda v: v <= PAPER_PRE[1])
    return verdict, f"preprocessed / range culling with macrocells {span(ratio)}x"


def claim_macrocell_culling() -> tuple[str, str]:
    without, with_m, _ = _range_columns(load("table08"))
    gain = {k: with_m[k] / without[k] for k in with_m if k in without}
    verdict = range_verdict(gain, *PAPER_GAIN, lambda v: v > 1.0)
    return verdict, f"with / without macrocell range culling {span(gain)}x"


CLAIMS = [
    Claim(f"Range culling with macrocells is within {PAPER_PRE[0]:.2f}-{PAPER_PRE[1]:.2f}x of "
          "preprocessed data", "Table VIII", "table08", claim_range_culling),
    Claim(f"Macrocell range culling is ~{PAPER_GAIN[0]:.1f}-{PAPER_GAIN[1]:.1f}x faster than "
          "per-particle range culling alone", "Table VIII", "table08", claim_macrocell_culling),
]  # fmt: skip


if __name__ == "__main__":
    main()
