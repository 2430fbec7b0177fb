"""Ablations the paper did not run: resolution factor lambda, macrocell size M, culling on/off x
packet size, and kernel mapping x packet size x image resolution.

On the JP8 analog (the paper's Table I-IX workhorse), all cores, median frames after a
warm-up. Writes paper_tables/ablations.{md,json} and figures/ablations.png.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from common import FIGURES, TABLES, machine_info, machine_markdown, markdown_table, write_json  # noqa: E402
from tables import camera_for, datasets, frame_ms, parse_mode  # noqa: E402

from cgt_drjit.grid import SphereCenterGrid  # noqa: E402
from cgt_drjit.render import Settings  # noqa: E402

LAMBDAS = (0.25, 0.5, 1.0, 2.0, 4.0)
MACROCELLS = (2, 4, 6, 8, 12)
PACKETS = (1, 2, 4, 8, 16)


def main() -> None:
    mode = parse_mode(__doc__.splitlines()[0])
    _, ps = next(datasets(mode, ("JP8",)))
    cam = camera_for(ps, mode.size)
    best = Settings()
    out: dict[str, list] = {"lambda": [], "macrocell": [], "culling": [], "mapping": []}

    for lam in LAMBDAS:
        grid = SphereCenterGrid.build(ps, lambda_=lam)
        ms, _ = frame_ms(grid, cam, best, mode.repeats)
        out["lambda"].append({"lambda": lam, "render_ms": ms, "build_ms": grid.build_ms,
                              "bytes_per_particle": grid.memory_bytes / ps.n,
                              "cells": grid.layout.ncells})  # fmt: skip
    for m in MACROCELLS:
        grid = SphereCenterGrid.build(ps, macrocell=m)
        ms, _ = frame_ms(grid, cam, best, mode.repeats)
        out["macrocell"].append({"macrocell": m, "render_ms": ms, "build_ms": grid.build_ms})
    grid = SphereCenterGrid.build(ps)
    for p in PACKETS:
        for unroll in (1, 2):
            if p % unroll:
                continue
            on, _ = frame_ms(grid, cam, Settings(packet=p, unroll=unroll), mode.repeats)
            off, _ = frame_ms(grid, cam, Settings(packet=p, unroll=unroll, culling=False),
                              mode.repeats)  # fmt: skip
            out["culling"].append({"packet": p, "unroll": unroll, "on_ms": on, "off_ms": off,
                                   "speedup": off / on})  # fmt: skip
    for size in (mode.size // 2, mode.size, 2 * mode.size):
        cam_s = camera_for(ps, size)
        for p in PACKETS:
            for unroll in (1, 2):
                for flat in (False, True):
                    if p % unroll or (flat and unroll == 1 and p > 4):
                        continue
                    s = Settings(packet=p, unroll=unroll, flat=flat)
                    ms, _ = frame_ms(grid, cam_s, s, mode.repeats)
                    out["mapping"].append({"size": size, "packet": p, "unroll": unroll,
                                           "flat": flat, "render_ms": ms})  # fmt: skip

    info = machine_info()
    write_json(TABLES / "ablations.json", {"machine": info, "quick": mode.quick,
                                           "particles": ps.n, **out})  # fmt: skip
    best_lam = min(out["lambda"], key=lambda r: r["render_ms"])
    best_m = min(out["macrocell"], key=lambda r: r["render_ms"])
    best_map = min((r for r in out["mapping"] if r["size"] == mode.size),
                   key=lambda r: r["render_ms"])  # fmt: skip
    md = ["# Ablations (JP8 analog)", "",
          "**Quick mode** (small scale)." if mode.quick else "", machine_markdown(info), "",
          f"{ps.n:,} particles, {mode.size}^2 unless stated, all cores, default traversal "
          "(2x2 packets unrolled in one lane) unless the row varies it.", "",
          "## Resolution factor lambda (cells per particle)", "",
          markdown_table(["lambda", "cells", "build ms", "render ms", "bytes/particle"],
                         [[r["lambda"], r["cells"], r["build_ms"], r["render_ms"],
                           r["bytes_per_particle"]] for r in out["lambda"]]), "",
          f"Fastest render at lambda = {best_lam['lambda']} (the paper settled on 1).", "",
          "## Macrocell size M", "",
          markdown_table(["M", "build ms", "render ms"],
                         [[r["macrocell"], r["build_ms"], r["render_ms"]]
                          for r in out["macrocell"]]), "",
          f"Fastest render at M = {best_m['macrocell']} (the paper: 6).", "",
          "## Culling on/off x packet size", "",
          markdown_table(["packet", "rays per lane", "culling on ms", "culling off ms",
                          "speed-up"],
                         [[f"{r['packet']}x{r['packet']}", r["unroll"] ** 2, r["on_ms"],
                           r["off_ms"], r["speedup"]] for r in out["culling"]]), "",
          "## Kernel mapping x packet size x resolution", "",
          markdown_table(["image", "packet", "rays per lane", "loops", "render ms"],
                         [[f"{r['size']}^2", f"{r['packet']}x{r['packet']}", r["unroll"] ** 2,
                           "flat" if r["flat"] else "nested", r["render_ms"]]
                          for r in out["mapping"]]), "",
          f"Fastest at {mode.size}^2: {best_map['packet']}x{best_map['packet']} packets, "
          f"{best_map['unroll'] ** 2} rays per lane, "
          f"{'flat' if best_map['flat'] else 'nested'} loops "
          f"({best_map['render_ms']:.1f} ms)."]  # fmt: skip
    (TABLES / "ablations.md").write_text("\n".join(md) + "\n")
    plot(out, mode.size)


def plot(out: dict, size: int) -> None:
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    ax = axes[0]
    ax.plot([r["lambda"] for r in out["lambda"]], [r["render_ms"] for r in out["lambda"]], "o-")
    ax.set_xscale("log", base=2)
    ax.set(xlabel="lambda (cells per particle)", ylabel="render ms", title="resolution factor")
    ax = axes[1]
    ax.plot([r["macrocell"] for r in out["macrocell"]],
            [r["render_ms"] for r in out["macrocell"]], "o-")  # fmt: skip
    ax.set(xlabel="macrocell M (cells)", ylabel="render ms", title="macrocell size")
    ax = axes[2]
    for unroll in (1, 2):
        rows = [r for r in out["culling"] if r["unroll"] == unroll]
        ax.plot([r["packet"] for r in rows], [r["speedup"] for r in rows], "o-",
                label=f"{unroll ** 2} rays per lane")  # fmt: skip
    ax.set_xscale("log", base=2)
    ax.set(xlabel="packet edge P", ylabel="off / on", title="culling speed-up")
    ax.legend(fontsize=8)
    ax = axes[3]
    for unroll in (1, 2):
        rows = [r for r in out["mapping"] if r["unroll"] == unroll and not r["flat"]]
        for s in sorted({r["size"] for r in rows}):
            sel = [r for r in rows if r["size"] == s]
            ax.plot([r["packet"] for r in sel], [r["render_ms"] for r in sel], "o-",
                    label=f"{unroll ** 2} rays/lane, {s}^2")  # fmt: skip
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set(xlabel="packet edge P", ylabel="render ms", title="mapping x packet x resolution")
    ax.legend(fontsize=7)
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    fig.savefig(FIGURES / "ablations.png", dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    main()
