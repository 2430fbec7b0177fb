"""cgt-render as a simulation user runs it: render once, types and radii, cameras, outputs."""

from __future__ import annotations

import json
import os
import struct
import zlib

import numpy as np
import pytest

from cgt_drjit.cli import build_parser, main
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.io import write_lammps_dump
from cgt_drjit.particles import ParticleSet


@pytest.fixture(autouse=True)
def _scratch(tmp_path):
    here = os.getcwd()
    os.chdir(tmp_path)
    yield
    os.chdir(here)


def read_png(path) -> np.ndarray:
    """(H, W, C) uint8 of the project's own PNGs (no filters, one IDAT)."""
    data = open(path, "rb").read()
    w, h, _, kind = struct.unpack(">IIBB", data[16:26])
    start = data.index(b"IDAT") + 4
    length = struct.unpack(">I", data[start - 8 : start - 4])[0]
    c = 4 if kind == 6 else 3
    raw = np.frombuffer(zlib.decompress(data[start : start + length]), np.uint8)
    return raw.reshape(h, w * c + 1)[:, 1:].reshape(h, w, c)


@pytest.fixture
def dump(tmp_path):
    rng = np.random.default_rng(2)
    steps = []
    for _ in range(2):
        steps.append(ParticleSet(rng.uniform(0, 6, (80, 3)), 0.5,
                                 {"type": rng.integers(1, 3, 80), "c_a": rng.random(80),
                                  "c_b": rng.random(80), "c_c": rng.random(80),
                                  }))  # fmt: skip
    path = tmp_path / "melt.lammpstrj"
    write_lammps_dump(path, steps, timesteps=[0, 500])
    return path


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_renders_once_and_writes_the_default_name(dump, capsys, monkeypatch):
    builds = []
    original = SphereCenterGrid.build.__func__

    def counting(cls, *a, **k):
        builds.append(1)
        return original(cls, *a, **k)

    monkeypatch.setattr(SphereCenterGrid, "build", classmethod(counting))
    code, out, err = run(capsys, dump, "--size", "40x30")
    assert code == 0, err
    assert len(builds) == 1 and "-> melt.png" in out and "JIT compile" in out
    assert read_png("melt.png").shape == (30, 40, 3)
    builds.clear()
    code, out, _ = run(capsys, dump, "--size", "40x30", "--timing-json")
    report = json.loads(out)
    assert len(builds) == 2 and report["timed"] and report["out"] is None  # measured: no file


def test_any_column_types_and_radii(dump, capsys):
    code, _, err = run(capsys, dump, "--attr", "c_c", "--cull", "c_b:0.1:0.9", "--size", "32x32",
                       "--out", "c.png")  # fmt: skip
    assert code == 0, err  # c_c and c_b are beyond the default first four (type c_a c_b c_c)
    code, out, _ = run(capsys, dump, "--list-columns")
    assert code == 0 and "c_c" in out and "--attr / --cull" in out
    code, out, err = run(capsys, dump, "--attr", "type", "--type-radius", "1:0.2,2:0.9",
                         "--colorbar", "--size", "64x48", "--out", "t.png", "--timestep",
                         "500", "--timing-json")  # fmt: skip
    assert code == 0, err
    image = read_png("t.png")
    assert image.shape[0] == 48 and image.shape[1] > 64  # the legend sits beside the image
    code, _, err = run(capsys, dump, "--timestep", "7")
    assert code == 2 and "its timesteps: 0, 500" in err


def test_radius_for_files_without_one(tmp_path, capsys):
    path = tmp_path / "fcc.xyz"
    a = 3.61
    cells = np.array([[i, j, k] for i in range(3) for j in range(3) for k in range(3)], float)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    pos = (cells[:, None] + basis[None]).reshape(-1, 3) * a
    path.write_text(f"{len(pos)}\nfcc copper\n" + "".join(f"Cu {x} {y} {z}\n" for x, y, z in pos))
    hits = {}
    for radius in ("0.5", "1.28"):
        code, out, err = run(capsys, path, "--radius", radius, "--size", "48x48",
                             "--timing-json", "--view", "front")  # fmt: skip
        assert code == 0, err
        hits[radius] = json.loads(out)["hit_pixels"]
    assert hits["1.28"] > 1.5 * hits["0.5"]  # touching spheres, not sparse dots


def test_transparent_camera_round_trip_and_ortho(dump, capsys):
    code, _, err = run(capsys, dump, "--transparent", "--size", "40x30", "--out", "a.png",
                       "--save-camera", "cam.json", "--view", "0", "90")  # fmt: skip
    assert code == 0, err
    rgba = read_png("a.png")
    assert rgba.shape == (30, 40, 4)
    alpha = rgba[..., 3]
    assert (alpha == 0).any() and (alpha == 255).any() and set(np.unique(alpha)) <= {0, 255}
    saved = json.loads(open("cam.json").read())
    assert saved["width"] == 40 and saved["height"] == 30
    code, _, err = run(capsys, dump, "--camera", "cam.json", "--transparent", "--out", "b.png")
    assert code == 0, err
    assert np.array_equal(read_png("b.png"), rgba)  # the saved camera renders the same image
    code, _, err = run(capsys, dump, "--camera", "cam.json", "--width", "20", "--out", "c.png")
    assert code == 0 and read_png("c.png").shape == (30, 20, 3)
    code, out, err = run(capsys, dump, "--ortho", "--view", "top", "--size", "32x32",
                         "--timing-json", "--save-camera", "o.json")  # fmt: skip
    assert code == 0, err
    report = json.loads(out)
    assert report["projection"] == "orthographic" and report["packet"] == 2
    assert json.loads(open("o.json").read())["type"] == "orthographic"


def test_nothing_hit_is_explained(dump, capsys):
    code, _, err = run(capsys, dump, "--cull", "c_a:5:6", "--size", "16x16", "--out", "x.png")
    assert code == 0 and "0 of 256 pixels hit" in err and "--cull keeps none" in err


def test_help_shows_defaults_and_groups(capsys):
    text = " ".join(build_parser().format_help().split())
    for needle in ("default 1024", "default: 40.0", "default 45 30", "default: viridis",
                   "default: 0.15", "expert (traversal and grid)", "coolwarm",
                   "any letter case"):  # fmt: skip
        assert needle in text, needle
    expert = text[text.index("expert (traversal") :]
    for option in ("--lambda", "--unroll", "--macrocell", "--flat-loop"):
        assert option in expert


def test_series_with_an_empty_first_step(tmp_path, capsys):
    """A pour starts with no atoms: that step renders as background with a note."""
    rng = np.random.default_rng(5)
    head = "ITEM: TIMESTEP\n{t}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp ff\n"
    head += "0 4\n0 4\n0 4\nITEM: ATOMS id type x y z diameter\n"
    text = head.format(t=0, n=0)
    for t in (100, 200):
        pos = rng.uniform(0, 4, (20, 3))
        text += head.format(t=t, n=20) + "".join(
            f"{i + 1} 1 {x:.4f} {y:.4f} {z:.4f} 0.6\n" for i, (x, y, z) in enumerate(pos)
        )
    (tmp_path / "pour.lammpstrj").write_text(text)
    code, out, err = run(capsys, tmp_path / "pour.lammpstrj", "--frames", ":", "--size",
                         "24x16", "--out", "f/%03d.png")  # fmt: skip
    assert code == 0, err
    assert "step 0, timestep 0): the step holds no atoms; rendered as background" in err
    assert (read_png("f/000.png") == 255).all()  # white background only
    assert (read_png("f/001.png") != 255).any() and "frames/s" in out


def test_view_before_the_scene(dump, capsys):
    """--view takes a preset or two angles and never swallows the scene after it."""
    for view in (["top"], ["-45", "30"], ["10,-90"]):
        code, _, err = run(capsys, "--view", *view, dump, "--size", "16x16", "--out", "v.png")
        assert code == 0, (view, err)
    code, _, err = run(capsys, dump, "--view", "45")
    assert code == 2 and "--view 45: expected AZIMUTH ELEVATION" in err
