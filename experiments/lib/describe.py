"""A table's settings and its words about itself, never retyped: the paper's configuration
as a ``Settings``, the caption from the script's docstring, the settings line read off the
``Settings`` its frames used and the grid's defaults."""

from __future__ import annotations

from statistics import geometric_mean

from cgt_drjit.grid import DEFAULT_LAMBDA, DEFAULT_MACROCELL
from cgt_drjit.render import Settings

from .common import spread_range
from .paper_values import SETTINGS as PAPER


def caption(doc: str) -> str:
    """A table's caption: the first paragraph of its script's docstring ("Table I: ..."),
    without the "Table N: " that ``write_table`` puts before it. One text for ``--help``
    and the table's heading."""
    first = " ".join(doc.strip().split("\n\n", 1)[0].split())
    return first.split(": ", 1)[1].rstrip(".") if first.startswith("Table ") else first


def packets_of(settings: Settings) -> str:
    """A Settings' packets and kernel mapping in words ("8x8, unroll 2 (2x2 rays a lane)")."""
    p, u = settings.packet, settings.unroll
    lanes = "one ray a lane" if u == 1 else f"{u}x{u} rays a lane"
    return f"{p}x{p}, unroll {u} ({lanes})"


def describe(settings: Settings, **extra: object) -> dict[str, object]:
    """A table's settings, read off the Settings its frames used and the grid's defaults
    (never retyped), then ``extra``: what the table varies, in its own words (an ``extra``
    key replaces the one read off ``settings``)."""
    if settings.light is None:
        shading = "Lambertian headlight"
    else:
        shading = f"Lambertian, {type(settings.light).__name__}"
    out: dict[str, object] = {
        "method": settings.method,
        "packets": packets_of(settings),
        "culling": "on" if settings.culling else "off",
        "shading": shading,
        "lambda": DEFAULT_LAMBDA,
        "macrocell": DEFAULT_MACROCELL,
    }
    out.update(extra)
    return out


def paper_settings(**changes: object) -> Settings:
    """The paper's configuration (8x8 packets, Lambertian headlight), with changes."""
    base = {"packet": PAPER["packet"], "unroll": 2}
    base.update(changes)
    return Settings(**base)


def speedups_in_words(xs: list[float], faster: str) -> str:
    """ "1.02-1.27x (geometric mean 1.14x, <faster> beyond the noise for 5 of 6, within noise
    for 1)": the range of a column of speed-ups, how many exceed 1 beyond their measured
    spread and how many straddle it (a plain number has no spread)."""
    lows_highs = [spread_range(x) for x in xs]
    wins = sum(lo > 1.0 for lo, _ in lows_highs)
    noise = sum(lo <= 1.0 <= hi for lo, hi in lows_highs)
    return (f"{min(xs):.2f}-{max(xs):.2f}x (geometric mean {geometric_mean(xs):.2f}x, {faster} "
            f"beyond the noise for {wins} of {len(xs)}"
            + (f", within noise for {noise}" if noise else "") + ")")  # fmt: skip
