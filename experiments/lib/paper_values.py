"""The paper's Tables I-X (Gribble et al.), as the decimal-restored values of its text.

Source: the paper's tables, read with the decimal points the OCR dropped restored (the
reading and its checks against ratios the text states are documented with the seed
material of this project). Frame rates are frames per second on the paper's machine:
8 dual-core 2.4 GHz Opterons (16 cores), 1024x1024 unless a table says otherwise.

The numbers live once, in ``paper_values.json`` beside this file (per table: what it
holds, its column names, one row per dataset); ``TABLE_I`` ... ``TABLE_X`` map a dataset
to its row, and ``column`` / ``paper_range`` read one column, so a claim quotes the
paper's range as the min and max of the paper's own column instead of retyping it.
"""

from __future__ import annotations

import json
from pathlib import Path

DATASETS = ("Cylinder", "JP8", "Bullet", "Thunder", "Foam", "BulletTorso")
PAPER_MACHINE = "8 dual-core 2.4 GHz Opterons (16 cores), 64 GB, < 155 GFLOPS peak"

_TABLES: dict[str, dict] = json.loads(Path(__file__).with_name("paper_values.json").read_text())


def _rows(number: str) -> dict[str, tuple]:
    return {name: tuple(row) for name, row in _TABLES[number]["rows"].items()}


TABLE_I = _rows("I")  # particles, data size, fps (16 threads, 8x8 packets, Lambertian)
TABLE_II = _rows("II")  # fps, single thread, packets 2x2 4x4 8x8 16x16
TABLE_II_PACKETS = (2, 4, 8, 16)
TABLE_III = _rows("III")  # fps, single thread: 1024^2 4x4, 8x8; 2048^2 8x8, 16x16; ratio
TABLE_IV = _rows("IV")  # build ms, 8 threads: standard phases + total, sphere-center, speed-up
TABLE_V = _rows("V")  # fps, single thread: standard grid, sphere-center grid, speed-up
TABLE_VI = _rows("VI")  # one frame: potential packet/sphere tests, skipped, % culled
TABLE_VII = _rows("VII")  # fps, 16 threads: no culling, culling, speed-up
TABLE_VIII = _rows("VIII")  # % kept, fps: without macrocells, with macrocells, preprocessed
TABLE_IX = _rows("IX")  # fps: no shadows, 2x2, 4x4, 8x8 shadow rays
TABLE_X = _rows("X")  # fps: CGT, RTRT single-ray grid, GPU impostors (GeForce 7800 GT)

SETTINGS = {"lambda": 1.0, "macrocell": 6, "packet": 8}  # what the paper settled on
LAMBDA_RANGE = (0.2, 5.0)  # Section IV-A: the resolution factors the paper tried
TORSO_REFS_PER_PARTICLE = 16.19  # Section IV-C: standard-grid cells per BulletTorso particle


def column(number: str, name: str) -> dict[str, float]:
    """dataset -> the paper's value in one column of Table ``number`` ("IV", "speed-up")."""
    i = _TABLES[number]["columns"].index(name)
    return {dataset: row[i] for dataset, row in _TABLES[number]["rows"].items()}


def paper_range(values: dict[str, float] | str, name: str | None = None) -> tuple[float, float]:
    """(min, max) of a column (``paper_range("IV", "speed-up")``) or of derived values."""
    v = column(values, name) if isinstance(values, str) else values
    return min(v.values()), max(v.values())


def ratios(number: str, top: str, bottom: str) -> dict[str, float]:
    """dataset -> column ``top`` / column ``bottom`` of Table ``number`` (e.g. a slow-down)."""
    a, b = column(number, top), column(number, bottom)
    return {dataset: a[dataset] / b[dataset] for dataset in a}
