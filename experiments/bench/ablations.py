"""Ablations the paper did not run: resolution factor lambda, macrocell size M, culling on/off x
packet size, and kernel mapping x packet size x image resolution.

On the JP8 analog (the paper's Table I-IX workhorse), all cores. Each section's
configurations are timed round-robin in one loop (median (min-max) of the frames after a
warm-up) and every section contains the default configuration, whose readings across the
sections show how much the machine drifted between them: compare within a section only.
Writes paper_tables/ablations.{md,json} and figures/ablations.png.
"""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from cgt_drjit.grid import SphereCenterGrid  # noqa: E402
from cgt_drjit.render import Settings  # noqa: E402

from ..lib.claims import Claim, Missing, load, median, span_of  # noqa: E402
from ..lib.common import (  # noqa: E402
    FIGURES,
    TABLES,
    Spread,
    machine_info,
    machine_markdown,
    markdown_table,
    ratio,
    timing_note,
    within_noise,
    write_json,
)
from ..lib.paper_values import LAMBDA_RANGE  # noqa: E402
from ..lib.paper_values import SETTINGS as PAPER  # noqa: E402
from ..lib.tables import camera_for, datasets, frames_ms, parse_mode  # noqa: E402

LAMBDAS = (0.25, 0.5, 1.0, 2.0, 4.0)
MACROCELLS = (2, 4, 6, 8, 12)
PACKETS = (1, 2, 4, 8, 16)


def main() -> None:
    mode = parse_mode(__doc__.splitlines()[0])
    _, ps = next(datasets(mode, ("JP8",)))
    cam = camera_for(ps, mode.size)
    best = Settings()
    out: dict[str, list] = {"lambda": [], "macrocell": [], "culling": [], "mapping": []}

    default_ms: dict[str, Spread] = {}  # section -> the default configuration's frame ms

    grids = {lam: SphereCenterGrid.build(ps, lambda_=lam) for lam in LAMBDAS}
    times, _ = frames_ms({lam: (g, cam, best) for lam, g in grids.items()}, mode.repeats)
    for lam, g in grids.items():
        out["lambda"].append({"lambda": lam, "render_ms": times[lam], "build_ms": g.build_ms,
                              "bytes_per_particle": g.memory_bytes / ps.n,
                              "cells": g.layout.ncells})  # fmt: skip
    default_ms["lambda"] = times[1.0]
    grids = {m: SphereCenterGrid.build(ps, macrocell=m) for m in MACROCELLS}
    times, _ = frames_ms({m: (g, cam, best) for m, g in grids.items()}, mode.repeats)
    for m, g in grids.items():
        out["macrocell"].append({"macrocell": m, "render_ms": times[m], "build_ms": g.build_ms})
    default_ms["macrocell"] = times[6]
    del grids
    grid = SphereCenterGrid.build(ps)
    configs = {(p, unroll, culling): (grid, cam, Settings(packet=p, unroll=unroll,
                                                          culling=culling))
               for p in PACKETS for unroll in (1, 2) if p % unroll == 0
               for culling in (True, False)}  # fmt: skip
    times, _ = frames_ms(configs, mode.repeats)
    for p, unroll, culling in configs:
        if culling:
            on, off = times[p, unroll, True], times[p, unroll, False]
            out["culling"].append({"packet": p, "unroll": unroll, "on_ms": on, "off_ms": off,
                                   "speedup": ratio(off, on)})  # fmt: skip
    default_ms["culling"] = times[best.packet, best.unroll, True]
    for size in (mode.size // 2, mode.size, 2 * mode.size):
        cam_s = camera_for(ps, size)
        configs = {(p, unroll, flat): (grid, cam_s, Settings(packet=p, unroll=unroll, flat=flat))
                   for p in PACKETS for unroll in (1, 2) for flat in (False, True)
                   if not (p % unroll or (flat and unroll == 1 and p > 4))}  # fmt: skip
        times, _ = frames_ms(configs, mode.repeats)
        for (p, unroll, flat), ms in times.items():
            out["mapping"].append({"size": size, "packet": p, "unroll": unroll,
                                   "flat": flat, "render_ms": ms})  # fmt: skip
        if size == mode.size:
            default_ms["mapping"] = times[best.packet, best.unroll, best.flat]
    out["default_ms"] = default_ms

    info = machine_info()
    write_json(TABLES / "ablations.json", {"machine": info, "quick": mode.quick,
                                           "repeats": mode.repeats, "particles": ps.n,
                                           **out})  # fmt: skip
    lo = min(v.lo for v in default_ms.values())
    hi = max(v.hi for v in default_ms.values())
    drift = ("; the section medians " + ", ".join(f"{k} {float(v):.1f}"
                                                  for k, v in default_ms.items())
             + " ms")  # fmt: skip
    best_lam = min(out["lambda"], key=lambda r: r["render_ms"])
    best_m = min(out["macrocell"], key=lambda r: r["render_ms"])
    best_map = min((r for r in out["mapping"] if r["size"] == mode.size),
                   key=lambda r: r["render_ms"])  # fmt: skip
    md = ["# Ablations (JP8 analog)", "",
          "**Quick mode** (small scale)." if mode.quick else "", machine_markdown(info), "",
          f"{ps.n:,} particles, {mode.size}^2 unless stated, all cores, default traversal "
          "(2x2 packets unrolled in one lane) unless the row varies it.", "",
          timing_note(mode.repeats), "",
          f"The default configuration is timed in every section: {lo:.1f}-{hi:.1f} ms over "
          f"all its frames{drift}. The sections ran one after another, so compare rows "
          "within a section, not across.", "",
          "## Resolution factor lambda (cells per particle)", "",
          markdown_table(["lambda", "cells", "build ms", "render ms", "bytes/particle"],
                         [[r["lambda"], r["cells"], r["build_ms"], r["render_ms"],
                           r["bytes_per_particle"]] for r in out["lambda"]]), "",
          f"Fastest render at lambda = {best_lam['lambda']} (the paper settled on 1)"
          + noise_note(out["lambda"], best_lam, "lambda", 1.0) + ".", "",
          "## Macrocell size M", "",
          markdown_table(["M", "build ms", "render ms"],
                         [[r["macrocell"], r["build_ms"], r["render_ms"]]
                          for r in out["macrocell"]]), "",
          f"Fastest render at M = {best_m['macrocell']} (the paper: 6)"
          + noise_note(out["macrocell"], best_m, "macrocell", 6) + ".", "",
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


def noise_note(rows: list[dict], best: dict, key: str, paper: object) -> str:
    """', within noise of the paper's choice' when their frame-time ranges overlap."""
    chosen = next(r for r in rows if r[key] == paper)
    if chosen is best:
        return ""
    same = within_noise(chosen["render_ms"], best["render_ms"])
    return f"; {key} = {paper} is " + ("within noise of it" if same else "slower beyond the noise")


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


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_lambda() -> tuple[str, str]:
    t = load("ablations")
    lam_p, mc_p = float(PAPER["lambda"]), int(PAPER["macrocell"])
    raw_l = {float(r["lambda"]): r["render_ms"] for r in t.data.get("lambda", [])}
    raw_m = {int(r["macrocell"]): r["render_ms"] for r in t.data.get("macrocell", [])}
    if lam_p not in raw_l or mc_p not in raw_m:
        raise Missing(f"ablations.json lacks lambda = {lam_p:g} or macrocell = {mc_p}")
    lam = {k: median(v) for k, v in raw_l.items()}
    mc = {k: median(v) for k, v in raw_m.items()}
    best_l, best_m = min(lam, key=lam.get), min(mc, key=mc.get)
    l_off, m_off = lam[lam_p] / lam[best_l] - 1, mc[mc_p] / mc[best_m] - 1

    def overlap(a: Any, b: Any) -> bool:
        (a_lo, a_hi), (b_lo, b_hi) = span_of(a), span_of(b)
        return a_lo <= b_hi and b_lo <= a_hi

    l_noise = best_l != lam_p and overlap(raw_l[lam_p], raw_l[best_l])
    m_noise = best_m != mc_p and overlap(raw_m[mc_p], raw_m[best_m])
    verdict = ("holds" if best_l == lam_p else "holds within noise" if l_noise
               else "holds nearly" if l_off < 0.1 else "does not hold")  # fmt: skip
    return verdict, (f"best lambda {best_l:g} (lambda {lam_p:g} {100 * l_off:.0f} % slower"
                     + (", within noise" if l_noise else "") + f"), best macrocell {best_m} "
                     f"({mc_p}: {100 * m_off:.0f} % slower" + (", within noise" if m_noise else "")
                     + "), JP8")  # fmt: skip


CLAIMS = [Claim(f"lambda = {PAPER['lambda']:g} is best in [{LAMBDA_RANGE[0]:g}, "
                f"{LAMBDA_RANGE[1]:g}]; {PAPER['macrocell']}^3 macrocells perform reasonably",
                "Section IV-A", "ablations", claim_lambda)]  # fmt: skip

if __name__ == "__main__":
    main()
