"""Table I: each dataset's particles, data size, grid and frame rate at 1024^2.

All cores; our fastest traversal (2x2 packets unrolled in one lane) and the paper's 8x8
packets, Lambertian headlight. Data size counts the 32-byte particle records as the
paper does; bytes are everything the traversal reads (records, cell starts, id map,
macrocells).
"""

from __future__ import annotations

from paper_values import TABLE_I
from tables import camera_for, datasets, fps, frame_ms, parse_mode, write_table

from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.render import Settings


def main() -> None:
    mode = parse_mode(__doc__.splitlines()[0])
    rows = []
    for name, ps in datasets(mode):
        grid = SphereCenterGrid.build(ps)
        cam = camera_for(ps, mode.size)
        best_ms, _ = frame_ms(grid, cam, Settings(), mode.repeats)
        paper8_ms, _ = frame_ms(grid, cam, Settings(packet=8, unroll=2), mode.repeats)
        p_count, p_size, p_fps = TABLE_I[name]
        rows.append([name, ps.n, p_count, f"{32 * ps.n / 2**20:.2f} MB", p_size,
                     "x".join(map(str, grid.layout.dims)), grid.memory_bytes / ps.n,
                     fps(best_ms), fps(paper8_ms), p_fps])  # fmt: skip
        print(name, f"{fps(best_ms):.1f} fps", flush=True)
        del grid
    header = ["dataset", "particles", "paper particles", "data size", "paper data size",
              "grid", "bytes/particle", "fps (2x2 unrolled)", "fps (8x8)", "paper fps"]  # fmt: skip
    reading = (
        "Particle counts match the paper's by construction (procedural analogs of its MPM "
        "data; the geometry is ours). The paper's rates come from 16 Opteron cores; ours "
        "from 2 cores with 16-wide AVX-512, so absolute fps are not comparable; the "
        "ordering between datasets is what to compare: frame time grows with the visible "
        "depth complexity (Thunder, Foam) far more than with the particle count, as in the "
        "paper, where BulletTorso (34.9 M) renders faster than Foam (7.2 M)."
    )
    write_table(1, "datasets and frame rates", header, rows, mode,
                {"image": f"{mode.size}^2", "packets": "2x2 unrolled (ours) and 8x8",
                 "shading": "Lambertian headlight", "lambda": 1, "macrocell": 6}, reading,
                "all cores")  # fmt: skip


if __name__ == "__main__":
    main()
