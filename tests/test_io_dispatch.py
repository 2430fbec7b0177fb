"""load_scene / load_series / save_scene: dispatch on extension and content, clear refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgt_drjit.io import FormatError, detect_format, load_scene, load_series, save_scene
from cgt_drjit.particles import ParticleSet


def _ps(x: float = 0.0, n: int = 5) -> ParticleSet:
    pos = np.zeros((n, 3), np.float32)
    pos[:, 0] = x + np.arange(n)
    return ParticleSet(pos, 0.5, {"t": np.arange(n, dtype=np.float32)})


@pytest.mark.parametrize(
    "name", ["s.npz", "s.lammpstrj", "s.dump", "s.lammps", "s.xyz", "s.extxyz"]
)
def test_save_and_load_by_extension(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    save_scene(path, _ps(3.0))
    ps = load_scene(path)
    assert ps.positions[:, 0].tolist() == [3, 4, 5, 6, 7]
    assert ps.attribute_names == ("t",)


@pytest.mark.parametrize(
    ("written", "renamed", "kind"),
    [("a.lammpstrj", "a.txt", "lammps"), ("a.xyz", "a.dat", "xyz"), ("a.npz", "a.bin", "npz")],
)
def test_content_sniffing(tmp_path: Path, written: str, renamed: str, kind: str) -> None:
    save_scene(tmp_path / written, _ps())
    (tmp_path / written).rename(tmp_path / renamed)
    assert detect_format(tmp_path / renamed) == kind
    assert load_scene(tmp_path / renamed).n == 5


def test_multi_step_files(tmp_path: Path) -> None:
    for name in ("m.lammpstrj", "m.xyz"):
        save_scene(tmp_path / name, [_ps(0.0), _ps(10.0), _ps(20.0)])
        assert load_scene(tmp_path / name, step=2).positions[0, 0] == 20
        assert load_scene(tmp_path / name, step=-2).positions[0, 0] == 10
        series = load_series(tmp_path / name)
        assert len(series) == 3 and series[1].positions[0, 0] == 10


def test_npz_folder_in_natural_order(tmp_path: Path) -> None:
    for k in (10, 2, 1):
        save_scene(tmp_path / f"step{k}.npz", _ps(float(k)))
    (tmp_path / "notes.txt").write_text("ignored")
    series = load_series(tmp_path)
    assert len(series) == 3
    assert [s.positions[0, 0] for s in series] == [1, 2, 10]
    assert load_scene(tmp_path, step=-1).positions[0, 0] == 10


def test_single_npz_as_series(tmp_path: Path) -> None:
    save_scene(tmp_path / "one.npz", _ps())
    assert len(load_series(tmp_path / "one.npz")) == 1
    with pytest.raises(IndexError, match=r"one\.npz: step 3 out of range; a \.npz holds one step"):
        load_scene(tmp_path / "one.npz", step=3)


def test_attribute_selection_everywhere(tmp_path: Path) -> None:
    ps = ParticleSet(np.eye(3), 0.5, {"a": np.ones(3), "b": np.arange(3.0)})
    for name in ("s.npz", "s.lammpstrj", "s.xyz"):
        save_scene(tmp_path / name, ps)
        assert load_scene(tmp_path / name, attributes=["b"]).attribute_names == ("b",)
        assert load_series(tmp_path / name, attributes=["b"])[0].attribute_names == ("b",)


def test_empty_folder(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=rf"^{tmp_path}: the folder holds no \.npz files"):
        load_series(tmp_path)


def test_missing_path(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"no such scene file.*gone\.npz"):
        load_scene(tmp_path / "gone.npz")
    with pytest.raises(FileNotFoundError, match="gone_folder"):
        load_series(tmp_path / "gone_folder")


def test_unknown_format(tmp_path: Path) -> None:
    path = tmp_path / "picture.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n")
    with pytest.raises(FormatError, match=r"picture\.png: unknown scene format \(suffix '\.png'"):
        load_scene(path)


def test_save_unknown_extension(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=r"scene\.csv: unknown scene format"):
        save_scene(tmp_path / "scene.csv", _ps())


def test_save_series_as_npz_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"a \.npz holds one step"):
        save_scene(tmp_path / "s.npz", [_ps(), _ps()])
