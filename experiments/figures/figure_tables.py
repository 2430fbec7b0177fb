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


def ours_beside_paper(ax, table: dict, xs: list, ours: list[str], paper: list[str],
                      scale=np.asarray) -> None:  # fmt: skip
    """One curve per dataset over ``xs``: our columns solid, the paper's dashed, same colour."""
    for i, name in enumerate(column(table, "dataset")):
        (line,) = ax.plot(xs, scale([column(table, c)[i] for c in ours]), "o-", label=name)
        ax.plot(
            xs,
            scale([column(table, c)[i] for c in paper]),
            "x--",
            color=line.get_color(),
            alpha=0.6,
        )


def log2_panel(ax, xlabel: str, ylabel: str, title: str) -> None:
    """Label a panel of curves over powers of two (log2 x axis) and add its legend."""
    ax.set_xscale("log", base=2)
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.legend(fontsize=7)


def main() -> None:
    fig, axes = plt.subplots(1, 4, figsize=(18, 3.8))
    t2, t3, t9, t10 = load(2), load(3), load(9), load(10)
    packets = (2, 4, 8, 16)
    if t2:
        ax = axes[0]
        ours_beside_paper(ax, t2, packets, [f"{p}x{p} unrolled" for p in packets],
                          [f"{p}x{p} paper" for p in packets], normalised)  # fmt: skip
        log2_panel(ax, "packet edge P", "fps / best fps",
                   "Table II: packet size (solid ours, dashed paper)")  # fmt: skip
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
        ours_beside_paper(ax, t9, rays, [f"cost {n}x{n}" for n in (2, 4, 8)],
                          [f"paper cost {n}x{n}" for n in (2, 4, 8)])  # fmt: skip
        ax.plot(rays, rays, "k:", lw=0.8, label="linear")
        ax.set_yscale("log")
        log2_panel(ax, "shadow rays per hit (N^2)", "frame time / unshadowed",
                   "Table IX: shadow cost (dashed paper)")  # fmt: skip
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
