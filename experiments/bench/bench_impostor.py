"""Impostor splatting: atomic (t, record) minimum against tile binning, beside CGT.

JP8 analog at 1024^2 (``--quick``: 2 % of it at 256^2), all cores, the tables' camera.
Interleaved frames of CGT (Settings()), impostors with the atomic UInt64 minimum (the
default) and with tile binning at tile edges 2, 4, 8 and 16; each frame is ``render``'s
render_ms (splat or trace + shading + image scatter). Writes
paper_tables/bench_impostor.{json,md}; the faster impostor mode is the default.
"""

from __future__ import annotations

import argparse

from cgt_drjit.datasets import make_dataset
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.render import Settings, render

from ..lib.common import (
    REPEATS,
    TABLES,
    interleave,
    load_average,
    load_note,
    machine_info,
    machine_markdown,
    markdown_table,
    ratio,
    with_kernel_history,
    write_json,
)
from ..lib.tables import camera_for

TILES = (2, 4, 8, 16)


def configurations() -> dict[str, Settings]:
    configs = {"cgt": Settings(), "impostor atomic": Settings(method="impostor")}
    for t in TILES:
        configs[f"impostor tiles {t}x{t}"] = Settings(method="impostor", splat_mode="tiles",
                                                      splat_tile=t)  # fmt: skip
    return configs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeats", type=int, default=REPEATS)
    args = parser.parse_args()
    scale, size = (0.02, 256) if args.quick else (1.0, 1024)
    load_before = load_average()
    ps = make_dataset("jp8", scale=scale)
    grid = SphereCenterGrid.build(ps)
    camera = camera_for(ps, size)
    configs = configurations()
    frames, compile_ms = {}, {}
    for k, s in configs.items():  # the first frames compile: JIT time read off the history
        frames[k], compile_ms[k], _ = with_kernel_history(lambda s=s: render(grid, camera, s))
    stats = render(grid, camera, Settings(method="impostor", stats=True)).stats
    times = interleave({k: (lambda s=s: render(grid, camera, s).render_ms)
                        for k, s in configs.items()}, args.repeats)  # fmt: skip
    same = {k: int((f.ids != frames["cgt"].ids).sum()) for k, f in frames.items()}
    rows = [[k, times[k], ratio(times[k], times["cgt"]), ratio(times[k], times["impostor atomic"]),
             same[k]] for k in configs]  # fmt: skip
    fastest = min((k for k in configs if k != "cgt"), key=times.__getitem__)
    info = machine_info()
    loads = [load_before, load_average()]
    write_json(TABLES / "bench_impostor.json", {
        "machine": info, "load_average_before_after": loads, "quick": args.quick,
        "particles": ps.n, "image": size,
        "fragments": stats.get("fragments"), "hit_pixels": int(frames["cgt"].hit.sum()),
        "times_ms": times, "compile_ms": compile_ms, "fastest_impostor": fastest,
        "pixels_differing_from_cgt": same,
    })  # fmt: skip
    md = ["# Impostor splatting: atomic minimum against tile binning", "",
          ("**Quick mode.** " if args.quick else "") + machine_markdown(info), "",
          f"JP8 analog ({ps.n:,} particles), {size}^2, all cores; {stats.get('fragments'):,} "
          f"fragments (pixels whose centre lies in a particle's rectangle) for "
          f"{int(frames['cgt'].hit.sum()):,} hit pixels. Frame ms: median (min-max) of "
          f"{args.repeats} interleaved frames after 2 warm-ups; ratios per round. "
          + load_note(loads, info["cores"]), "",
          markdown_table(["configuration", "frame ms", "/ CGT", "/ impostor atomic",
                          "pixels whose id differs from CGT"], rows), "",
          "JIT compile of the first warm-up frame (not in the times): " + ", ".join(
              f"{k} {compile_ms[k]:.0f} ms" for k in configs) + "; the warm-up frames after "
              f"them compiled at most {max(t.compile_ms or 0.0 for t in times.values()):.1f} ms.",
          "",
          f"Fastest impostor mode: **{fastest}** (the default is the atomic minimum)."]  # fmt: skip
    (TABLES / "bench_impostor.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
