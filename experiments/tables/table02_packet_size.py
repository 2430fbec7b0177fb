"""Table II: frame rate against packet size (2x2 ... 16x16), single thread.

For each packet edge P our kernel mappings: ray lanes (unroll 1, one SIMD lane per ray,
a P x P packet spans P^2 lanes), unrolled (unroll 2, 2x2 rays in each lane) and unrolled-4
(unroll 4, 4x4 rays in each lane, for packets from 4x4), beside the paper's single-thread
rates. The paper's 4-wide SSE favoured 8x8 packets; our 8-wide (AVX2) or 16-wide
(AVX-512) vectors hold several small packets at once.
"""

from __future__ import annotations

from cgt_drjit.render import Settings

from ..lib.claims import Claim, load
from ..lib.common import machine_info, within_noise
from ..lib.describe import caption, describe, packets_of
from ..lib.paper_values import TABLE_II, TABLE_II_PACKETS
from ..lib.tables import fps, framed_datasets, frames_ms, parse_mode, threads, write_table

CAPTION = caption(__doc__)  # the table's heading and --help

MAPPINGS = {"lanes": 1, "unrolled": 2, "unrolled-4": 4}  # label -> unroll


def packets_for(unroll: int) -> list[int]:
    """The packet edges a mapping can trace (a lane's U x U rays tile the packet)."""
    return [p for p in TABLE_II_PACKETS if p % unroll == 0]


def label(p: int) -> str:
    return f"{p}x{p}"


def argmax(rates: dict[int, float]) -> int:
    return max(rates, key=rates.__getitem__)


def main() -> None:
    mode = parse_mode(CAPTION)
    # dataset -> "lanes" | "unrolled" | "paper" -> packet -> fps
    results: dict[str, dict[str, dict[int, float]]] = {}
    with threads(1):
        for name, ps, grid, cam in framed_datasets(mode):
            res = {"paper": dict(zip(TABLE_II_PACKETS, TABLE_II[name], strict=True))}
            configs = {
                (mapping, p): (grid, cam, Settings(packet=p, unroll=unroll))
                for mapping, unroll in MAPPINGS.items()
                for p in packets_for(unroll)
            }
            times, _ = frames_ms(configs, mode.repeats)  # all of a dataset interleaved
            for mapping, unroll in MAPPINGS.items():
                res[mapping] = {p: fps(times[mapping, p]) for p in packets_for(unroll)}
            results[name] = res
            print(name, {k: label(argmax(v)) for k, v in res.items()}, flush=True)
            del grid, ps
        header = ["dataset"]
        columns = (*MAPPINGS, "paper")
        for p in TABLE_II_PACKETS:
            header += [f"{label(p)} {k}" for k in columns]
        header += [f"best {k}" for k in columns]
        rows: list[list[object]] = []
        for name, res in results.items():
            row: list[object] = [name]
            for p in TABLE_II_PACKETS:
                row += [res[k].get(p, "-") for k in columns]
            row += [label(argmax(res[k])) for k in columns]
            rows.append(row)
        best = {d: {k: argmax(v) for k, v in res.items()} for d, res in results.items()}
        # packets whose fps range overlaps the best one's: not distinguishable from it
        ties = {
            d: {
                k: [p for p in v if within_noise(v[p], v[argmax(v)])]
                for k, v in res.items()
                if k in MAPPINGS
            }
            for d, res in results.items()
        }
        write_table(
            2,
            CAPTION,
            header,
            rows,
            mode,
            {
                "image": f"{mode.size}^2",
                **describe(
                    Settings(),
                    packets=", ".join(map(label, TABLE_II_PACKETS)),
                    mappings=", ".join(
                        f"{k} = {packets_of(Settings(packet=8, unroll=u)).split(' ', 1)[1]}"
                        for k, u in MAPPINGS.items()
                    ),
                ),
                "frames": "all configurations of a dataset interleaved",
            },
            reading(results, machine_info()["simd"]),
            "1 (single thread)",
            {
                "best_packet": best,
                "within_noise_of_best": ties,
                "fastest_unrolled": {d: fastest_unrolled(res) for d, res in results.items()},
                "default": {"packet": Settings().packet, "unroll": Settings().unroll},
            },
        )


def fastest_unrolled(res: dict[str, dict[int, float]]) -> dict[str, object]:
    """The fastest packet over both unrolled mappings (2x2 or 4x4 rays a lane), and
    whether 2x2 packets of the default mapping are within its noise."""
    rates = {(m, p): v for m in ("unrolled", "unrolled-4") for p, v in res[m].items()}
    mapping, packet = max(rates, key=rates.__getitem__)
    near = within_noise(rates[mapping, packet], res["unrolled"][2])
    return {"mapping": mapping, "packet": packet, "2x2_within_noise": near}


def reading(results: dict[str, dict[str, dict[int, float]]], simd: str) -> str:
    """Three to five sentences computed from the measured rates (``simd``: this machine's
    vector width, as ``machine_info`` names it)."""
    n = len(results)
    ours = {d: argmax(r["unrolled"]) for d, r in results.items()}
    paper = {d: argmax(r["paper"]) for d, r in results.items()}
    agree = [d for d in results if ours[d] == paper[d]]
    lanes_agree = sum(argmax(r["lanes"]) == paper[d] for d, r in results.items())
    smaller = sum(ours[d] < paper[d] for d in results)
    larger = sum(ours[d] > paper[d] for d in results)
    ratios = {p: [r["unrolled"][p] / r["lanes"][p] for r in results.values()]
              for p in TABLE_II_PACKETS}  # fmt: skip
    lo, hi = min(map(min, ratios.values())), max(map(max, ratios.values()))
    faster_at = [label(p) for p, v in ratios.items() if min(v) > 1.0]
    big = TABLE_II_PACKETS[-1]
    drop = sum(r["unrolled"][big] < max(r["unrolled"].values()) for r in results.values())
    paper_drop = sum(r["paper"][big] < max(r["paper"].values()) for r in results.values())
    text = (
        "Best packet, ours (unrolled) vs the paper's: "
        + ", ".join(f"{d} {label(ours[d])} vs {label(paper[d])}" for d in results)
        + f"; the optimum matches for {len(agree)} of {n} datasets, ours is smaller for "
        f"{smaller} and larger for {larger} (with the ray-lanes mapping it matches for "
        f"{lanes_agree} of {n}). "
        f"The unrolled mapping runs at {lo:.2f}-{hi:.2f}x the ray-lanes mapping over all "
        "packets and datasets"
        + (f" (faster for every dataset at {', '.join(faster_at)})" if faster_at else "")
        + ". "
        f"{label(big)} packets are slower than the best packet for {drop} of {n} datasets "
        f"with us and {paper_drop} of {n} in the paper (wide frusta visit more cells and "
        "cull less). "
    )
    four = {d: r["unrolled-4"][4] / r["unrolled"][2] for d, r in results.items()}
    text += (
        "4x4 packets unrolled in one lane (16 rays a lane) run at "
        f"{min(four.values()):.2f}-{max(four.values()):.2f}x the rate of 2x2 ones in one lane"
        f" ({sum(v > 1.0 for v in four.values())} of {n} datasets faster). "
    )
    if smaller > n // 2:
        text += (
            f"The shift to smaller packets is what {simd} predicts against the paper's "
            "4-wide SSE: small packets, one a lane, already fill the vector."
        )
    else:
        text += (
            f"The paper's 8x8 optimum came from 4-wide SSE; with {simd} the optimum did "
            "not move to smaller packets for most datasets here."
        )
    return text


# --- the paper's claims judged on this table's JSON (run_all gathers CLAIMS) ---


def claim_packet_size() -> tuple[str, str]:
    """Judged on the paper's mapping (one lane per ray) and on the default one (Settings():
    2x2 rays unrolled per lane): do 4x4 or 8x8 packets give the best rate (or one within
    the noise of the best)?"""
    t = load("table02")
    ties = t.data.get("within_noise_of_best", {})
    default = t.data.get("default", {"packet": 2, "unroll": 2})
    parts, verdicts = [], []
    for mapping, name in (("lanes", "paper's mapping, a lane per ray"),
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
        parts.append(f"best ({name}): " + ", ".join(f"{k} {b}" for k, b in best.items())
                     + f" ({good} of {len(best)} at 4x4/8x8"
                     + (f", {tied} more within noise of one" if tied else "") + ")")  # fmt: skip
    # Packets in either unrolled mapping (2x2 or 4x4 rays a lane): which packet is fastest?
    fastest = t.data.get("fastest_unrolled")
    if fastest:
        good = sum(f["packet"] in (4, 8) for f in fastest.values())
        tied = [d for d, f in fastest.items() if f["packet"] != 2 and f["2x2_within_noise"]]
        v = "holds" if good == len(fastest) else "partly holds" if good else "does not hold"
        verdicts.append(f"either unrolled mapping: {v}")
        parts.append("fastest packet over both unrolled mappings: " + ", ".join(
            f"{d} {label(f['packet'])} ({f['mapping']})" for d, f in fastest.items())
            + f" ({good} of {len(fastest)} at 4x4/8x8"
            + (f"; {', '.join(tied)} within noise of 2x2" if tied else "") + ")")  # fmt: skip
    return "; ".join(verdicts), "; ".join(parts)


CLAIMS = [Claim("4x4 and 8x8 packets give the best single-thread rates", "Table II", "table02",
                claim_packet_size)]  # fmt: skip


if __name__ == "__main__":
    main()
