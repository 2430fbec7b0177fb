"""Image output: 8-bit sRGB PNG, and float EXR with the AOV channels other tools compare against.

EXR channels (DESIGN.md): ``R G B A`` (float), ``Z`` (ray distance t, +inf on a
miss), ``N.X N.Y N.Z`` (unit world-space normal) and ``id`` (UINT: particle
index in input order, 4294967295 on a miss; float32 cannot hold indices past 2^24), and
with ambient occlusion on a float ``AO`` channel (the unoccluded fraction of the AO rays,
1 where nothing is hit).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

IMAGE_FORMATS = (".png", ".exr")


class ImageWriteError(ValueError):
    """An image could not be written; the message names the path and the reason."""


def linear_to_srgb8(rgb: np.ndarray) -> np.ndarray:
    """Linear float RGB to 8-bit sRGB (clamped to [0, 1] first)."""
    c = np.clip(np.nan_to_num(rgb, nan=0.0), 0.0, 1.0)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return np.round(s * 255.0).astype(np.uint8)


def _png_bytes(rgb8: np.ndarray) -> bytes:
    """A minimal, valid PNG (8-bit RGB or RGBA, no interlace) from (H, W, 3 | 4) uint8."""
    h, w, c = rgb8.shape
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rgb8.reshape(h, w * c)], axis=1)

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", w, h, 8, 6 if c == 4 else 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6))
        + chunk(b"IEND", b"")
    )


def encode_png(rgb: np.ndarray) -> bytes:
    """Linear float RGB (H, W, 3) as the bytes of an 8-bit sRGB PNG file."""
    return _png_bytes(linear_to_srgb8(np.asarray(rgb, np.float32)))


def _check_target(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in IMAGE_FORMATS:
        raise ImageWriteError(
            f"{path}: unknown image extension {path.suffix!r}; use one of {list(IMAGE_FORMATS)}"
        )
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ImageWriteError(f"{path}: cannot write, folder {parent} does not exist")
    return suffix


def srgb8_pixels(rgb: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray:
    """Linear float RGB (H, W, 3) as 8-bit sRGB, RGBA when ``alpha`` (H, W; 0..1) is given."""
    rgb8 = linear_to_srgb8(np.asarray(rgb, np.float32))
    if alpha is None:
        return rgb8
    a = np.round(np.clip(np.asarray(alpha, np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
    return np.concatenate([rgb8, a[..., None]], axis=-1)


def write_png(path: str | Path, rgb: np.ndarray, alpha: np.ndarray | None = None) -> None:
    """Write linear float RGB (H, W, 3) as an 8-bit sRGB PNG; with ``alpha`` (H, W) an RGBA
    PNG (e.g. alpha 0 where no particle is hit, for compositing)."""
    write_png8(path, srgb8_pixels(rgb, alpha))


def write_png8(path: str | Path, pixels: np.ndarray) -> None:
    """Write (H, W, 3 | 4) uint8 pixels (already sRGB-encoded) as a PNG."""
    path = Path(path)
    _check_target(path)
    try:
        path.write_bytes(_png_bytes(np.ascontiguousarray(pixels, np.uint8)))
    except OSError as exc:
        raise ImageWriteError(f"{path}: cannot write: {exc.strerror or exc}") from exc


def write_exr(
    path: str | Path,
    rgb: np.ndarray,
    alpha: np.ndarray,
    depth: np.ndarray,
    normal: np.ndarray,
    ids: np.ndarray,
    ao: np.ndarray | None = None,
) -> None:
    """Write float RGBA, Z, N.X/N.Y/N.Z, a UINT ``id`` and (if given) a float ``AO`` channel."""
    import OpenEXR

    path = Path(path)
    _check_target(path)
    f32 = np.float32
    channels = {
        "R": np.ascontiguousarray(rgb[..., 0], f32),
        "G": np.ascontiguousarray(rgb[..., 1], f32),
        "B": np.ascontiguousarray(rgb[..., 2], f32),
        "A": np.ascontiguousarray(alpha, f32),
        "Z": np.ascontiguousarray(depth, f32),
        "N.X": np.ascontiguousarray(normal[..., 0], f32),
        "N.Y": np.ascontiguousarray(normal[..., 1], f32),
        "N.Z": np.ascontiguousarray(normal[..., 2], f32),
        "id": np.ascontiguousarray(ids, np.uint32),
    }
    if ao is not None:
        channels["AO"] = np.ascontiguousarray(ao, f32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    try:
        with OpenEXR.File(header, channels) as exr:
            exr.write(str(path))
    except (OSError, RuntimeError) as exc:
        raise ImageWriteError(f"{path}: cannot write EXR: {exc}") from exc


def read_exr(path: str | Path) -> dict[str, np.ndarray]:
    """All channels of an EXR file by name (for tests and comparisons)."""
    import OpenEXR

    with OpenEXR.File(str(path), separate_channels=True) as exr:
        return {name: np.array(ch.pixels) for name, ch in exr.channels().items()}
