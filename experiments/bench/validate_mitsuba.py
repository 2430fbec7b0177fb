"""Measured agreement of every traversal with Mitsuba 3 on the same rays.

Three scene kinds x methods x packet sizes / mappings, the views of
tests/test_mitsuba_validation.py (which asserts more per pixel: every difference a float32
tie or graze, relative depth median <= 1e-6 and max <= 1e-4, normals within 5e-3).
Writes paper_tables/validation_mitsuba.{json,md}.
"""

from __future__ import annotations

from cgt_drjit.render import Settings
from cgt_drjit.validation import SCENE_KINDS, validate

from ..lib.common import TABLES, machine_info, machine_markdown, markdown_table, write_json

CONFIGS = [("cgt", p, 1) for p in (2, 4, 8, 16)] + [("cgt", 2, 2), ("cgt", 8, 2)]
CONFIGS += [("standard", 4, 1), ("standard", 8, 2), ("single", 4, 1)]


def main() -> None:
    rows, results = [], []
    for kind in SCENE_KINDS:
        for method, packet, unroll in CONFIGS:
            a = validate(kind, Settings(method=method, packet=packet, unroll=unroll))
            results.append({"scene": kind, "method": method, "packet": packet,
                            "unroll": unroll, **a})  # fmt: skip
            rows.append([kind, method, f"{packet}x{packet}", f"{unroll}x{unroll}", a["hits"],
                         f"{100 * a['hit_mask']:.3f} %", f"{100 * a['same_id']:.3f} %",
                         a["median_rel_depth"]])  # fmt: skip
    info = machine_info()
    write_json(TABLES / "validation_mitsuba.json", {"machine": info, "results": results})
    md = ["# Agreement with Mitsuba 3 on the same rays", "", machine_markdown(info), "",
          "96x80 rays per scene, Mitsuba 3 `sphere` shapes (llvm_ad_rgb) as ground truth. "
          "Asserted in tests/test_mitsuba_validation.py: every hit/id difference a float32 "
          "tie or graze, relative depth median <= 1e-6 and max <= 1e-4, normals within "
          "5e-3.", "",
          markdown_table(["scene", "method", "packet", "unroll", "hits", "hit mask",
                          "same id", "median rel. depth"], rows)]  # fmt: skip
    (TABLES / "validation_mitsuba.md").write_text("\n".join(md) + "\n")


if __name__ == "__main__":
    main()
