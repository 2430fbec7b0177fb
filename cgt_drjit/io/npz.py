"""The native scene file: a ``.npz`` archive of plain arrays.

Fields: ``positions`` float32 (N, 3); ``radii`` float32 (N,) or a scalar;
optional ``attributes`` float32 (N, k <= 4) with ``attribute_names`` (a string
array of k names; without it the names default to attr0, attr1, ...). Other
fields are ignored. Archives are always opened with ``allow_pickle=False``: a
scene file is data, and an object array in it is refused, not unpickled.
"""

from __future__ import annotations

import os
import zipfile
import zlib

import numpy as np

from ..particles import ParticleSet
from .errors import FormatError

_READ_ERRORS = (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, KeyError)


def _field(path: str, archive: np.lib.npyio.NpzFile, name: str) -> np.ndarray:
    try:
        return archive[name]
    except ValueError as e:
        if "allow_pickle" in str(e) or "Object arrays" in str(e):
            raise FormatError(
                path,
                f"field '{name}' is an object array; scene files hold plain numeric arrays "
                f"and are never unpickled",
            ) from None
        raise FormatError(path, f"field '{name}' cannot be read: {e}") from None
    except _READ_ERRORS as e:
        raise FormatError(
            path, f"field '{name}' cannot be read (truncated or corrupt?): {e}"
        ) from None


def read_npz(path: str | os.PathLike[str]) -> ParticleSet:
    """Load one scene from a ``.npz`` file; errors name the file and the field."""
    path = os.fspath(path)
    try:
        archive = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise
    except _READ_ERRORS as e:
        raise FormatError(
            path, f"not a readable .npz archive (truncated or corrupt?): {e}"
        ) from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise FormatError(path, "holds a single .npy array, not a .npz archive of named fields")
    with archive:
        present = list(archive.files)
        for required in ("positions", "radii"):
            if required not in present:
                raise FormatError(path, f"missing field '{required}' (fields present: {present})")
        positions = _field(path, archive, "positions")
        radii = _field(path, archive, "radii")
        attributes = names = None
        if "attributes" in present:
            attributes = _field(path, archive, "attributes")
            if attributes.ndim == 1:
                attributes = attributes[:, None]
            k = attributes.shape[1] if attributes.ndim == 2 else None
            if "attribute_names" in present:
                raw = _field(path, archive, "attribute_names")
                if raw.dtype.kind not in "US":
                    raise FormatError(
                        path,
                        f"field 'attribute_names' has dtype {raw.dtype}; expected strings",
                    )
                names = [s.decode() if isinstance(s, bytes) else str(s) for s in raw.reshape(-1)]
                if k is not None and len(names) != k:
                    raise FormatError(
                        path,
                        f"field 'attribute_names' has {len(names)} names for the {k} columns "
                        f"of field 'attributes'",
                    )
        elif "attribute_names" in present:
            raise FormatError(path, "field 'attribute_names' given without field 'attributes'")
    return ParticleSet(positions, radii, attributes, names, source=path)


def npz_columns(path: str | os.PathLike[str]) -> list[tuple[str, str]]:
    """The arrays of a scene file as (name, role) (see io.scene_columns)."""
    ps = read_npz(path)
    radius = "radius" if ps.radius_scalar is not None else "radii"
    return [("positions", "position"), (radius, "radius")] + [
        (n, "attribute") for n in ps.attribute_names
    ]


def write_npz(path: str | os.PathLike[str], particles: ParticleSet) -> None:
    """Write one scene as ``.npz`` (to exactly ``path``; numpy would append ``.npz``)."""
    fields: dict[str, np.ndarray] = {"positions": particles.positions}
    scalar = particles.radius_scalar
    fields["radii"] = np.float32(scalar) if scalar is not None else particles.radii
    if particles.attribute_names:
        fields["attributes"] = particles.attributes
        fields["attribute_names"] = np.array(particles.attribute_names, dtype=np.str_)
    with open(path, "wb") as f:
        np.savez(f, **fields)
