"""cgt-render end to end: images, AOVs, timing JSON, and one-line errors on bad input."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from cgt_drjit.camera import Camera
from cgt_drjit.cli import main
from cgt_drjit.image_io import ImageWriteError, read_exr, write_png
from cgt_drjit.io import save_scene
from cgt_drjit.particles import ParticleSet
from cgt_drjit.traversal import NO_HIT

pytestmark = pytest.mark.usefixtures("scratch_cwd")


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def small_scene(tmp_path) -> str:
    rng = np.random.default_rng(3)
    ps = ParticleSet(rng.random((400, 3)) * 10, 0.4, {"temperature": rng.random(400)})
    path = tmp_path / "scene.npz"
    save_scene(path, ps)
    return str(path)


def test_renders_a_builtin_dataset_to_png(tmp_path, capsys):
    out = tmp_path / "cyl.png"
    code, text, _ = run(capsys, "cylinder", "--scale", "0.01", "--width", "40", "--height",
                        "30", "--out", str(out))  # fmt: skip
    assert code == 0 and "particles" in text
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (40, 30)


def test_exr_has_the_aov_channels(tmp_path, capsys):
    scene = small_scene(tmp_path)
    out = tmp_path / "frame.exr"
    code, _, _ = run(capsys, scene, "--width", "32", "--height", "24", "--out", str(out))
    assert code == 0
    ch = read_exr(out)
    assert {"R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z", "id"} <= set(ch)
    ids, z = ch["id"], ch["Z"]
    assert ids.dtype == np.uint32 and ids.shape == (24, 32)
    hit = ids != NO_HIT
    assert hit.any() and (~hit).any()
    assert np.all(np.isinf(z[~hit])) and np.all(np.isfinite(z[hit]))
    assert np.all(ids[hit] < 400)
    n = np.stack([ch["N.X"], ch["N.Y"], ch["N.Z"]], -1)
    assert np.allclose(np.linalg.norm(n[hit], axis=-1), 1.0, atol=1e-4)
    assert np.array_equal(ch["A"] > 0, hit)


@pytest.mark.parametrize("method", ["cgt", "standard", "single"])
def test_timing_json_fields(tmp_path, capsys, method):
    scene = small_scene(tmp_path)
    code, text, _ = run(capsys, scene, "--width", "32", "--height", "32", "--method", method,
                        "--repeat", "2", "--timing-json")  # fmt: skip
    assert code == 0
    report = json.loads(text)
    for key in ("build_ms", "render_ms", "compile_ms", "rays", "particles", "grid",
                "memory_bytes", "stats"):  # fmt: skip
        assert key in report, key
    assert report["rays"] == 32 * 32 and report["particles"] == 400
    assert len(report["render_ms_all"]) == 2
    assert report["kernels_compiled_after_warmup"] == 0
    assert report["stats"].get("ray_sphere_tests", 0) > 0
    # The build from the particles: its host side (bounds, upload) and then its phases.
    phases = sum(report["build_phase_ms"].values())
    assert report["build_prepare_ms"] > 0
    assert report["build_ms"] == pytest.approx(report["build_prepare_ms"] + phases)


def camera_file(path, target, width: int, height: int):
    """A camera JSON at ``path``: the eye at (30, 5, 5) looking at ``target``, 30 degrees."""
    Camera(origin=(30.0, 5, 5), target=target, up=(0, 0, 1), fov=30, width=width,
           height=height).save(path)  # fmt: skip
    return path


def test_camera_json_is_used(tmp_path, capsys):
    scene = small_scene(tmp_path)
    path = camera_file(tmp_path / "cam.json", target=(5.0, 5, 5), width=20, height=10)
    code, text, _ = run(capsys, scene, "--camera", str(path), "--timing-json")
    assert code == 0 and json.loads(text)["rays"] == 200


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["no-such-scene"], "no-such-scene"),
        (["cylinder", "--scale", "0"], "--scale"),
        (["cylinder", "--scale", "0.01", "--out", "x.jpg"], "extension"),
        (["cylinder", "--scale", "0.01", "--repeat", "0"], "--repeat"),
        (["cylinder", "--scale", "0.01", "--packet", "3", "--unroll", "2"], "unroll"),
    ],
)
def test_bad_input_gives_one_line_and_exit_2(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cgt-render: error:") and needle in lines[0]


def test_bad_files_name_the_file(tmp_path, capsys):
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"PK\x03\x04 definitely not a zip")
    code, _, err = run(capsys, str(broken))
    assert code == 2 and "broken.npz" in err and "Traceback" not in err
    cam = tmp_path / "cam.json"
    cam.write_text('{"origin": [0, 0, 0], "target": [1, 0')
    code, _, err = run(capsys, small_scene(tmp_path), "--camera", str(cam))
    assert code == 2 and "cam.json" in err


def test_camera_looking_away_is_an_error(tmp_path, capsys):
    scene = small_scene(tmp_path)
    path = camera_file(tmp_path / "away.json", target=(60.0, 5, 5), width=8, height=8)
    code, _, err = run(capsys, scene, "--camera", str(path))
    assert code == 2 and "behind" in err


def test_unwritable_output_is_a_clear_error(tmp_path):
    with pytest.raises(ImageWriteError, match="does not exist"):
        write_png(tmp_path / "missing" / "x.png", np.zeros((2, 2, 3)))
    with pytest.raises(ImageWriteError, match="unknown image extension"):
        write_png(tmp_path / "x.bmp", np.zeros((2, 2, 3)))


def test_debug_shows_the_traceback(capsys):
    with pytest.raises(ValueError):
        main(["no-such-scene", "--debug"])


@pytest.mark.parametrize("name", ["viridis", "coolwarm", "magma", "gray", "turbo"])
def test_png_shows_the_colour_maps_colours(tmp_path, capsys, name):
    """With --ambient 1 the shading factor is exactly 1, so a particle's pixel in the PNG
    (8-bit sRGB) is its colour map entry: matplotlib's sRGB colour, within 1/255."""
    matplotlib = pytest.importorskip("matplotlib")
    image = pytest.importorskip("PIL.Image")
    ps = ParticleSet(np.array([[-1.5, 0.0, 0.0], [1.5, 0.0, 0.0]]), 1.2,
                     {"value": np.array([0.0, 1.0])})  # fmt: skip
    scene = tmp_path / "two.npz"
    save_scene(scene, ps)
    cam = tmp_path / "cam.json"
    Camera(origin=(0.0, -10.0, 0.0), target=(0.0, 0.0, 0.0), up=(0, 0, 1), fov=40, width=32,
           height=16).save(cam)  # fmt: skip
    out = tmp_path / "two.png"
    code, _, err = run(capsys, str(scene), "--camera", str(cam), "--attr", "value",
                       "--colormap", name, "--range", "0", "1", "--ambient", "1",
                       "--out", str(out))  # fmt: skip
    assert code == 0, err
    rgb = np.asarray(image.open(out).convert("RGB"), dtype=np.int64)
    expected = np.round(matplotlib.colormaps[name]([0.0, 1.0])[:, :3] * 255).astype(np.int64)
    # The sphere centres project to pixels (row 8, column 9) and (row 8, column 22).
    for pixel, colour in zip((rgb[8, 9], rgb[8, 22]), expected, strict=True):
        assert np.abs(pixel - colour).max() <= 1, (name, pixel.tolist(), colour.tolist())
