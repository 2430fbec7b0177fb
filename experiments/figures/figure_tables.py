"""Figures of the paper-table results (from paper_tables/tableNN.json): packet-size curves
(Table II), resolution scaling (Table III), shadow cost against rays per hit (Table IX) and
the comparison of Table X as bars, each ours beside the paper's. Writes figures/tables.png."""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..lib.common import FIGURES, TABLES  # noqa: E402


def load(n: int) -> dict | None:
    path = TABLES / f"table{n:02d}.json"
    return json.loads(path.read_text()) if path.exists() else None


def column(table: dict, name: str) -> list:
    i = table["header"].index(name)
    return [row[i] for row in table["rows"]]


def normalised(values: list[float]) -> np.ndarray:
    v = np.asarray(values, float)
    return v / v.max()


def main() -> None:
    fig, axes = plt.subplots(1, 4, figsize=(18, 3.8))
    t2, t3, t9, t10 = load(2), load(3), load(9), load(10)
    packets = (2, 4, 8, 16)
    if t2:
        ax = axes[0]
        for name in column(t2, "dataset"):
            i = column(t2, "dataset").index(name)
            ours = [column(t2, f"{p}x{p} unrolled")[i] for p in packets]
            paper = [column(t2, f"{p}x{p} paper")[i] for p in packets]
            (line,) = ax.plot(packets, normalised(ours), "o-", label=name)
            ax.plot(packets, normalised(paper), "x--", color=line.get_color(), alpha=0.6)
        ax.set_xscale("log", base=2)
        ax.set(xlabel="packet edge P", ylabel="fps / best fps",
               title="Table II: packet size (solid ours, dashed paper)")  # fmt: skip
        ax.legend(fontsize=7)
    if t3:
        ax = axes[1]
        names = column(t3, "dataset")
        x = np.arange(len(names))
        ax.bar(x - 0.2, column(t3, "ratio"), 0.4, label="ours")
        ax.bar(x + 0.2, column(t3, "paper ratio"), 0.4, label="paper")
        ax.axhline(0.25, color="k", lw=0.8, ls=":")
        ax.set_xticks(x, names, rotation=30, fontsize=8)
        ax.set(ylabel="fps(4x pixels) / fps", title="Table III: resolution (0.25 = linear)")
        ax.legend(fontsize=8)
    if t9:
        ax = axes[2]
        rays = [4, 16, 64]
        for name in column(t9, "dataset"):
            i = column(t9, "dataset").index(name)
            ours = [column(t9, f"cost {n}x{n}")[i] for n in (2, 4, 8)]
            paper = [column(t9, f"paper cost {n}x{n}")[i] for n in (2, 4, 8)]
            (line,) = ax.plot(rays, ours, "o-", label=name)
            ax.plot(rays, paper, "x--", color=line.get_color(), alpha=0.6)
        ax.plot(rays, rays, "k:", lw=0.8, label="linear")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set(xlabel="shadow rays per hit (N^2)", ylabel="frame time / unshadowed",
               title="Table IX: shadow cost (dashed paper)")  # fmt: skip
        ax.legend(fontsize=7)
    if t10:
        ax = axes[3]
        names = column(t10, "dataset")
        fps_cols = [h for h in t10["header"] if "fps" in h.lower() and "paper" not in h.lower()]
        x = np.arange(len(names))
        width = 0.8 / max(len(fps_cols), 1)
        for j, h in enumerate(fps_cols):
            values = [v if isinstance(v, (int, float)) else np.nan for v in column(t10, h)]
            ax.bar(x + (j - (len(fps_cols) - 1) / 2) * width, values, width, label=h)
        ax.set_yscale("log")
        ax.set_xticks(x, names, rotation=30, fontsize=8)
        ax.set(ylabel="fps", title="Table X: comparison (ours, one run)")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(FIGURES / "tables.png", dpi=85)
    plt.close(fig)
    print("wrote figures/tables.png")


if __name__ == "__main__":
    main()
