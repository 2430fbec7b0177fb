"""figures/build_scaling.png: grid build time against particle count (log-log, fitted slope)
for the sphere-center and the standard grid, uniform random spheres, all cores.

A slope of 1 is linear scaling (a sort by cell); below 1 at small N means fixed costs
(kernel launches) dominate. Writes paper_tables/build_scaling.{json,md} too.
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cgt_drjit.grid import SphereCenterGrid, StandardGrid  # noqa: E402

from ..bench.bench_build import uniform_scene  # noqa: E402
from ..lib import common
from ..lib.tables import time_builds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeats", type=int, default=common.REPEATS)
    args = parser.parse_args()
    counts = [10**4, 3 * 10**4, 10**5, 3 * 10**5] if args.quick else [
        10**4, 3 * 10**4, 10**5, 3 * 10**5, 10**6, 3 * 10**6, 10**7]  # fmt: skip
    rows = []
    for n in counts:
        ps = uniform_scene(n)
        timing = time_builds({"sc": SphereCenterGrid, "std": StandardGrid}, ps, args.repeats)
        rows.append({"particles": n, "sphere_center_ms": timing["sc"]["total"],
                     "standard_ms": timing["std"]["total"]})  # fmt: skip
        print(n, rows[-1], flush=True)
    x = np.log10([r["particles"] for r in rows])
    fits = {}
    for key in ("sphere_center_ms", "standard_ms"):
        y = np.log10([r[key] for r in rows])
        big = x >= x[len(x) // 2]  # the upper half: past the fixed costs
        fits[key] = float(np.polyfit(x[big], y[big], 1)[0])
    info = common.machine_info()
    common.write_json(
        common.TABLES / "build_scaling.json", {"machine": info, "rows": rows, "slopes": fits}
    )
    md = ["# Grid build time against particle count", "", common.machine_markdown(info), "",
          "Uniform random spheres (r = 0.5, density of scene (a)), all cores, median "
          f"(min-max) of {args.repeats} builds after a warm-up, the two grids alternating.",
          "",
          common.markdown_table(["particles", "sphere-center ms", "standard ms"],
                         [[r["particles"], r["sphere_center_ms"], r["standard_ms"]]
                          for r in rows]), "",
          f"Fitted log-log slopes over the larger half of the counts: sphere-center "
          f"{fits['sphere_center_ms']:.2f}, standard {fits['standard_ms']:.2f} "
          "(1 = linear)."]  # fmt: skip
    (common.TABLES / "build_scaling.md").write_text("\n".join(md) + "\n")
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for key, label in (("sphere_center_ms", "sphere-center"), ("standard_ms", "standard")):
        ax.loglog([r["particles"] for r in rows], [r[key] for r in rows], "o-",
                  label=f"{label} (slope {fits[key]:.2f})")  # fmt: skip
    ax.set(xlabel="particles", ylabel="build ms", title="grid build, all cores")
    ax.legend()
    fig.tight_layout()
    fig.savefig(common.FIGURES / "build_scaling.png", dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    main()
