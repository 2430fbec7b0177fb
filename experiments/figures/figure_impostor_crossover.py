"""figures/impostor_crossover.png: frame time of impostor splatting and CGT against the
particle count and against the image size, and where each wins.

Splatting does work per particle (its rectangle) and per covered pixel; ray tracing does
work per pixel (its traversal) and grows only slowly with the particles. Two sweeps of
uniform random spheres (r = 0.5 at the density of bench_build's scene, the box growing
with N), the tables' auto-framed camera, all cores: (a) N from 10^4 to 3 x 10^6 at a
fixed image, (b) the image from 128^2 to 2048^2 at 10^5 and at 10^6 particles. Each point times CGT
(Settings()) and impostors (Settings(method="impostor"), the default atomic minimum)
interleaved, frame by frame (render()'s render_ms: trace or splat + shading + image
scatter). The crossover is where the paired ratio impostor / CGT crosses 1, interpolated
log-log between the neighbouring points. Writes paper_tables/impostor_crossover.{json,md}.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cgt_drjit.grid import SphereCenterGrid  # noqa: E402
from cgt_drjit.render import Settings, render  # noqa: E402

from ..bench.bench_build import uniform_scene  # noqa: E402
from ..lib.common import (  # noqa: E402
    FIGURES,
    REPEATS,
    TABLES,
    interleave,
    load_average,
    load_note,
    machine_info,
    machine_markdown,
    markdown_table,
    ratio,
    revive,
    spread_range,
    write_json,
)
from ..lib.tables import camera_for  # noqa: E402

METHODS = {"cgt": Settings(), "impostor": Settings(method="impostor")}


def point(n: int, size: int, repeats: int) -> dict[str, object]:
    """CGT and impostor frame ms (interleaved) for n particles at size^2."""
    ps = uniform_scene(n)
    grid = SphereCenterGrid.build(ps)
    camera = camera_for(ps, size)
    runs = {k: (lambda s=s: render(grid, camera, s).render_ms) for k, s in METHODS.items()}
    times = interleave(runs, repeats)
    stats = render(grid, camera, Settings(method="impostor", stats=True)).stats
    hits = int(render(grid, camera, Settings()).hit.sum())
    return {"particles": n, "image": size, "cgt_ms": times["cgt"],
            "impostor_ms": times["impostor"], "impostor_over_cgt": ratio(times["impostor"],
            times["cgt"]), "fragments": stats["fragments"], "hit_pixels": hits}  # fmt: skip


def crossings(rows: list[dict[str, Any]], key: str) -> list[float]:
    """Where the median ratio impostor / CGT crosses 1 between neighbouring points
    (log-log interpolation)."""
    out = []
    for a, b in zip(rows, rows[1:], strict=False):
        ra, rb = float(a["impostor_over_cgt"]), float(b["impostor_over_cgt"])
        if (ra - 1.0) * (rb - 1.0) < 0:
            xa, xb = math.log(float(a[key])), math.log(float(b[key]))
            out.append(math.exp(xa + (xb - xa) * -math.log(ra) / (math.log(rb) - math.log(ra))))
    return out


def winner(row: dict[str, Any]) -> str:
    """'impostors' or 'CGT' when the paired ratio's whole range lies on one side of 1."""
    r = row["impostor_over_cgt"]
    lo, hi = spread_range(r)
    return "impostors" if hi < 1.0 else "CGT" if lo > 1.0 else "within noise"


def describe(rows: list[dict[str, Any]], key: str, unit: str) -> str:
    """Which method wins where (beyond the noise), and where the median ratio crosses 1."""
    sides: dict[str, list[str]] = {}
    for r in rows:
        sides.setdefault(winner(r), []).append(f"{r[key]:,}")
    parts = [f"{who} faster at {', '.join(xs)} {unit}" if who != "within noise" else
             f"within noise at {', '.join(xs)} {unit}" for who, xs in sides.items()]  # fmt: skip
    cross = crossings(rows, key)
    parts.append("the median ratio crosses 1 at ~" + ", ~".join(f"{x:,.0f}" for x in cross)
                 if cross else "the median ratio does not cross 1")  # fmt: skip
    return "; ".join(parts)


def measure(args: argparse.Namespace) -> dict[str, Any]:
    load_before = load_average()
    if args.quick:
        counts, sizes, fixed_size, fixed_ns = [10**3, 10**4, 10**5], [64, 128, 256], 128, [10**4]
    else:
        counts = [10**4, 3 * 10**4, 10**5, 3 * 10**5, 10**6, 3 * 10**6]
        sizes, fixed_size, fixed_ns = [128, 256, 512, 1024, 2048], args.size, args.particles
    by_count = []
    for n in counts:
        by_count.append(point(n, fixed_size, args.repeats))
        print(by_count[-1], flush=True)
    by_image = []
    for fixed_n in fixed_ns:
        rows = []
        for size in sizes:
            rows.append(point(fixed_n, size, args.repeats))
            print(rows[-1], flush=True)
        by_image.append({"particles": fixed_n, "rows": rows})
    return {"machine": machine_info(), "quick": args.quick, "repeats": args.repeats,
            "load_average_before_after": [load_before, load_average()],
            "by_particles": {"image": fixed_size, "rows": by_count},
            "by_image": by_image}  # fmt: skip


def report(data: dict[str, Any]) -> None:
    """paper_tables/impostor_crossover.{json,md} and figures/impostor_crossover.png."""
    by_count, fixed_size = data["by_particles"]["rows"], data["by_particles"]["image"]
    data.pop("summary", None)  # written by an earlier version of this script
    for sweep in (data["by_particles"], *data["by_image"]):
        sweep.pop("crossover", None)
    data["by_particles"]["summary"] = describe(by_count, "particles", "particles")
    for sweep in data["by_image"]:
        sweep["summary"] = describe(sweep["rows"], "image", "pixels a side")
    write_json(TABLES / "impostor_crossover.json", data)
    header = ["particles", "image", "CGT ms", "impostor ms", "impostor / CGT", "faster",
              "fragments", "hit pixels"]  # fmt: skip

    def table(rows: list[dict[str, Any]]) -> str:
        keys = ("particles", "image", "cgt_ms", "impostor_ms", "impostor_over_cgt")
        return markdown_table(header, [[*(r[k] for k in keys), winner(r), r["fragments"],
                                        r["hit_pixels"]] for r in rows])  # fmt: skip

    md = ["# Impostor splatting against CGT: the crossover", "",
          ("**Quick mode** (small sweeps, a smoke test). " if data["quick"] else "")
          + machine_markdown(data["machine"]), "",
          "Uniform random spheres (r = 0.5, bench_build's density), auto-framed camera, all "
          f"cores. Frame ms: median (min-max) of {data['repeats']} frames after 2 warm-ups, "
          "CGT (Settings()) and impostors (atomic minimum) interleaved frame by frame; the "
          "ratio is per round, and a method counts as faster only where the ratio's whole "
          "range lies on its side of 1. "
          + load_note(data.get("load_average_before_after"), data["machine"].get("cores"))
          + " Absolute times wander between runs: the same configuration measured twice "
          "(10^5 particles at 512^2 is in both sweeps) can differ.", "",
          f"## (a) particle count, {fixed_size}^2", "", table(by_count), "",
          f"Reading: {data['by_particles']['summary']}.", "",
          *(line for sweep in data["by_image"] for line in (
              f"## (b) image size, {sweep['particles']:,} particles", "", table(sweep["rows"]),
              "", f"Reading: {sweep['summary']}.", ""))]  # fmt: skip
    (TABLES / "impostor_crossover.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    panels = [(axes[0], [("", by_count)], "particles", f"particles ({fixed_size}$^2$ image)"),
              (axes[1], [(f", {s['particles']:,} particles", s["rows"])
                         for s in data["by_image"]], "image", "image edge, pixels")]  # fmt: skip
    for ax, curves, key, label in panels:
        for k, (suffix, rows) in enumerate(curves):
            x = [r[key] for r in rows]
            for method, style in (("cgt", "o-"), ("impostor", "s--")):
                y = [r[f"{method}_ms"] for r in rows]
                lo_hi = [spread_range(v) for v in y]
                err = [[float(v) - lo for v, (lo, _) in zip(y, lo_hi, strict=True)],
                       [hi - float(v) for v, (_, hi) in zip(y, lo_hi, strict=True)]]  # fmt: skip
                name = "CGT" if method == "cgt" else "impostors"
                ax.errorbar(x, [float(v) for v in y], yerr=err, fmt=style, capsize=2,
                            color=f"C{2 * k + (method == 'impostor')}",
                            label=name + suffix)  # fmt: skip
            for c in crossings(rows, key):
                ax.axvline(c, color=f"C{2 * k}", ls=":", lw=1)
        ax.set(xscale="log", yscale="log", xlabel=label, ylabel="frame ms")
        if key == "image":  # the sizes themselves as ticks (log minor labels overlap)
            ticks = [r["image"] for r in curves[0][1]]
            ax.set_xticks(ticks, [str(t) for t in ticks])
            ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.legend(fontsize=7)
    fig.suptitle("impostors vs CGT, all cores (median, min-max; dotted: median ratio "
                 "crosses 1)", fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(FIGURES / "impostor_crossover.png", dpi=90)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sweeps, seconds")
    parser.add_argument("--repeats", type=int, default=REPEATS)
    parser.add_argument("--size", type=int, default=512, help="image edge of sweep (a)")
    parser.add_argument("--particles", type=int, nargs="+", default=[100_000, 1_000_000],
                        help="N of sweep (b), one curve each")  # fmt: skip
    parser.add_argument("--replot", action="store_true",
                        help="rebuild the Markdown and figure from the stored JSON")  # fmt: skip
    args = parser.parse_args()
    if args.replot:
        report(revive(json.loads((TABLES / "impostor_crossover.json").read_text())))
    else:
        report(measure(args))


if __name__ == "__main__":
    main()
