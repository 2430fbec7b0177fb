"""The .npz scene format: round trips, defaults, and errors that name the file and the field."""

from __future__ import annotations

import os
import pickle
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cgt_drjit.io import FormatError, read_npz, write_npz
from cgt_drjit.particles import ParticleDataError, ParticleSet


def _scene(n: int = 50, scalar: bool = False, k: int = 2) -> ParticleSet:
    rng = np.random.default_rng(1)
    radii = 0.25 if scalar else rng.uniform(0.1, 0.5, n)
    attrs = {f"a{i}": rng.normal(size=n) for i in range(k)} if k else None
    return ParticleSet(rng.normal(size=(n, 3)) * 10, radii, attrs)


def _same(a: ParticleSet, b: ParticleSet) -> None:
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.radii, b.radii)
    assert a.attribute_names == b.attribute_names
    assert np.array_equal(a.attributes, b.attributes)


@pytest.mark.parametrize("scalar", [False, True])
@pytest.mark.parametrize("k", [0, 1, 4])
def test_round_trip(tmp_path: Path, scalar: bool, k: int) -> None:
    ps = _scene(scalar=scalar, k=k)
    path = tmp_path / "scene.npz"
    write_npz(path, ps)
    back = read_npz(path)
    _same(ps, back)
    assert back.radius_scalar == ps.radius_scalar
    assert back.source == str(path)
    with np.load(path, allow_pickle=False) as f:
        assert f["positions"].dtype == np.float32
        assert f["radii"].shape == (() if scalar else (ps.n,))


def test_writes_exactly_the_given_path(tmp_path: Path) -> None:
    path = tmp_path / "scene.bin"
    write_npz(path, _scene())
    assert path.exists() and not (tmp_path / "scene.bin.npz").exists()


def test_float64_input_is_converted(tmp_path: Path) -> None:
    path = tmp_path / "f64.npz"
    np.savez(path, positions=np.zeros((3, 3)), radii=np.float64(0.5))
    ps = read_npz(path)
    assert ps.positions.dtype == np.float32 and ps.radius_scalar == 0.5


def test_attributes_without_names_get_default_names(tmp_path: Path) -> None:
    path = tmp_path / "noname.npz"
    np.savez(path, positions=np.zeros((4, 3)), radii=np.ones(4), attributes=np.ones((4, 3)))
    assert read_npz(path).attribute_names == ("attr0", "attr1", "attr2")


def test_one_dimensional_attributes_are_one_column(tmp_path: Path) -> None:
    path = tmp_path / "one.npz"
    names = np.array("speed")
    np.savez(
        path, positions=np.zeros((4, 3)), radii=1, attributes=np.arange(4.0), attribute_names=names
    )
    ps = read_npz(path)
    assert ps.attribute_names == ("speed",)
    assert np.array_equal(ps.attribute("speed"), np.arange(4.0))


def test_names_count_mismatch(tmp_path: Path) -> None:
    path = tmp_path / "mismatch.npz"
    np.savez(
        path,
        positions=np.zeros((4, 3)),
        radii=np.ones(4),
        attributes=np.ones((4, 3)),
        attribute_names=np.array(["a", "b"]),
    )
    with pytest.raises(FormatError, match=r"mismatch\.npz: field 'attribute_names' has 2 names.*3"):
        read_npz(path)


def test_names_without_attributes(tmp_path: Path) -> None:
    path = tmp_path / "names_only.npz"
    np.savez(path, positions=np.zeros((4, 3)), radii=1.0, attribute_names=np.array(["a"]))
    with pytest.raises(
        FormatError, match=r"names_only\.npz: field 'attribute_names' given without"
    ):
        read_npz(path)


def test_numeric_attribute_names_rejected(tmp_path: Path) -> None:
    path = tmp_path / "numnames.npz"
    np.savez(
        path, positions=np.zeros((2, 3)), radii=1.0, attributes=np.ones((2, 1)), attribute_names=[7]
    )
    with pytest.raises(FormatError, match=r"numnames\.npz: field 'attribute_names' has dtype int"):
        read_npz(path)


@pytest.mark.parametrize("missing", ["positions", "radii"])
def test_missing_field(tmp_path: Path, missing: str) -> None:
    fields = {"positions": np.zeros((2, 3), np.float32), "radii": np.float32(1)}
    del fields[missing]
    path = tmp_path / "partial.npz"
    np.savez(path, **fields)
    with pytest.raises(FormatError, match=rf"partial\.npz: missing field '{missing}'"):
        read_npz(path)


def test_truncated_archive(tmp_path: Path) -> None:
    path = tmp_path / "cut.npz"
    write_npz(path, _scene(n=2000))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match=r"cut\.npz: not a readable \.npz archive"):
        read_npz(path)


def test_corrupt_member(tmp_path: Path) -> None:
    path = tmp_path / "crc.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as z:
        z.writestr("radii.npy", _npy_bytes(np.float32(1)))
        z.writestr("positions.npy", _npy_bytes(np.zeros((100, 3), np.float32)))
    data = bytearray(path.read_bytes())
    at = data.find(b"positions.npy") + 200  # inside the member's payload: breaks its CRC
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(FormatError, match=r"crc\.npz: field 'positions' cannot be read"):
        read_npz(path)


def _npy_bytes(array: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("garbage.npz", b"this is not a zip archive at all", r"not a readable \.npz archive"),
        ("single.npz", _npy_bytes(np.zeros((3, 3))), r"holds a single \.npy array"),
    ],
    ids=["garbage_file", "npy_instead_of_npz"],
)
def test_unreadable_file_is_named(tmp_path: Path, name: str, content: bytes, message: str) -> None:
    """A file that is not an .npz archive fails with a FormatError naming it."""
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(FormatError, match=re.escape(name) + ": " + message):
        read_npz(path)


class _Payload:
    """Unpickling this creates a directory: proof that something was unpickled."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.mkdir, (str(self.marker),))


@pytest.mark.parametrize("field", ["positions", "radii", "attribute_names"])
def test_object_array_rejected_without_unpickling(tmp_path: Path, field: str) -> None:
    live = tmp_path / "control"
    pickle.loads(pickle.dumps(_Payload(live)))
    assert live.is_dir(), "the payload must be live for this test to mean anything"

    marker = tmp_path / "unpickled"
    evil = np.empty(1, dtype=object)
    evil[0] = _Payload(marker)
    fields = {
        "positions": np.zeros((1, 3), np.float32),
        "radii": np.float32(1),
        "attributes": np.zeros((1, 1), np.float32),
        "attribute_names": np.array(["a"]),
        field: evil,
    }
    path = tmp_path / "evil.npz"
    np.savez(path, **fields)  # numpy pickles object arrays when writing
    with pytest.raises(FormatError, match=rf"evil\.npz: field '{field}' is an object array"):
        read_npz(path)
    assert not marker.exists()


def test_validation_error_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "negative.npz"
    np.savez(path, positions=np.zeros((3, 3)), radii=np.array([1.0, -1.0, 1.0]))
    with pytest.raises(ParticleDataError, match=rf"^{path}: field 'radii' is -1"):
        read_npz(path)


def test_wrong_shape_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "shape.npz"
    np.savez(path, positions=np.zeros((3, 2)), radii=1.0)
    with pytest.raises(ParticleDataError, match=rf"^{path}: field 'positions' has shape"):
        read_npz(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nothere.npz"):
        read_npz(tmp_path / "nothere.npz")
