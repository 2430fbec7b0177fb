"""Sample matplotlib's colour maps into the lookup tables that cgt_drjit ships.

The renderer must not depend on matplotlib at run time, and typed-in tables drift from
their source, so this script samples each map at 256 evenly spaced points (entry i is the
map at i / 255, which for matplotlib's 256-entry maps is exactly its own table) and writes
``cgt_drjit/data/colormaps.npz``: one float32 (256, 3) RGB array per map name, plus
``_matplotlib_version``. The qualitative palettes (tab10, tab20: one colour per particle
type) are written as their listed colours, unsampled, to ``cgt_drjit/data/palettes.npz``.
The archives are written byte-for-byte reproducibly (fixed zip timestamps, sorted names),
so rerunning the script with the same matplotlib changes nothing.

Usage: python -m experiments.figures.export_colormaps [--out PATH] [--palettes-out PATH]
"""

from __future__ import annotations

import argparse
import io
import zipfile
from pathlib import Path

import numpy as np

NAMES = ("viridis", "plasma", "inferno", "magma", "cividis", "turbo", "coolwarm", "gray")
ENTRIES = 256
PALETTES = ("tab10", "tab20")
DEFAULT_OUT = Path(__file__).resolve().parents[2] / "cgt_drjit" / "data" / "colormaps.npz"
DEFAULT_PALETTES_OUT = DEFAULT_OUT.with_name("palettes.npz")


def sample(name: str, entries: int = ENTRIES) -> np.ndarray:
    """Matplotlib's map ``name`` at ``entries`` evenly spaced points in [0, 1], RGB float32."""
    import matplotlib

    rgba = matplotlib.colormaps[name](np.linspace(0.0, 1.0, entries))
    return np.ascontiguousarray(rgba[:, :3], dtype=np.float32)


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """An ``.npz`` (stored, not compressed) with fixed timestamps, loadable without pickle."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as archive:
        for name in sorted(arrays):
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            archive.writestr(info, buffer.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="archive to write")
    parser.add_argument("--palettes-out", type=Path, default=DEFAULT_PALETTES_OUT,
                        help="archive of the qualitative palettes")  # fmt: skip
    args = parser.parse_args(argv)
    import matplotlib

    arrays: dict[str, np.ndarray] = {name: sample(name) for name in NAMES}
    arrays["_matplotlib_version"] = np.array(matplotlib.__version__)
    write_npz(args.out, arrays)
    print(f"wrote {len(NAMES)} colour maps ({ENTRIES} entries) to {args.out}")
    palettes: dict[str, np.ndarray] = {
        name: np.asarray(matplotlib.colormaps[name].colors, dtype=np.float32)[:, :3]
        for name in PALETTES
    }
    palettes["_matplotlib_version"] = np.array(matplotlib.__version__)
    write_npz(args.palettes_out, palettes)
    print(f"wrote {len(PALETTES)} palettes to {args.palettes_out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
