"""cgt-render on bad input: one line on stderr naming the problem and exit code 2, never a
traceback; a property test throws random mixes of the real options with random values at it.
"""

from __future__ import annotations

import contextlib
import io
import json
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cgt_drjit.camera import Camera
from cgt_drjit.cli import build_parser, main
from cgt_drjit.io import save_scene, write_lammps_dump
from cgt_drjit.particles import ParticleSet

pytestmark = pytest.mark.usefixtures("scratch_cwd")


def call(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    """A tiny scene (12 particles, two attributes), a two-step LAMMPS dump, cameras, lights,
    and broken variants of each."""
    root = tmp_path_factory.mktemp("cli")
    rng = np.random.default_rng(7)
    ps = ParticleSet(rng.random((12, 3)) * 4, 0.5,
                     {"temperature": rng.random(12) * 100, "speed": rng.random(12)})  # fmt: skip
    save_scene(root / "tiny.npz", ps)
    write_lammps_dump(root / "two.dump", [ps, ps])
    Camera(origin=(2.0, -12.0, 2.0), target=(2.0, 2.0, 2.0), up=(0, 0, 1), fov=40, width=8,
           height=6).save(root / "cam.json")  # fmt: skip
    Camera(origin=(2.0, -12.0, 2.0), target=(2.0, -30.0, 2.0), up=(0, 0, 1), fov=40, width=8,
           height=6).save(root / "away.json")  # fmt: skip
    (root / "huge.json").write_text(json.dumps({"origin": [2, -12, 2], "target": [2, 2, 2],
        "up": [0, 0, 1], "fov": 40, "width": 100000, "height": 4}))  # fmt: skip
    Camera(origin=(2.0, 2.0, 2.0), target=(2.0, 9.0, 2.0), up=(0, 0, 1), fov=40, width=8,
           height=6).save(root / "inside.json")  # fmt: skip
    (root / "broken.json").write_text('{"origin": [0, 0')
    (root / "fields.json").write_text('{"origin": "here", "fov": -3}')
    (root / "point.json").write_text(json.dumps({"type": "point", "position": [2, -3, 9],
                                                 "intensity": [50, 50, 50]}))  # fmt: skip
    (root / "rect.json").write_text(json.dumps({"type": "rectangle", "center": [2, 2, 9],
        "edge_u": [1, 0, 0], "edge_v": [0, 1, 0], "radiance": 5}))  # fmt: skip
    (root / "badlight.json").write_text('{"type": "spot", "position": [0, 0, 1]}')
    (root / "notzip.npz").write_bytes(b"PK\x03\x04 not a zip")
    (root / "empty.dump").write_text("")
    (root / "sub").mkdir()
    return {p.name: str(p) for p in root.iterdir()} | {"root": str(root)}


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["{tiny.npz}", "--step", "3"], "--step 3"),
        (["{two.dump}", "--step", "7"], "--step 7"),
        (["{two.dump}", "--step", "-9"], "--step -9"),
        (["{tiny.npz}", "--width", "0"], "--width"),
        (["{tiny.npz}", "--width", "abc"], "--width"),
        (["{tiny.npz}", "--height", "100000"], "--height"),
        (["{tiny.npz}", "--fov", "nan"], "--fov"),
        (["{tiny.npz}", "--fov", "180"], "--fov"),
        (["{tiny.npz}", "--view", "inf", "10"], "--view"),
        (["{tiny.npz}", "--view", "10", "90.5"], "--view"),
        (["{tiny.npz}", "--view", "sideways"], "--view"),
        (["{tiny.npz}", "--size", "12by4"], "--size"),
        (["{tiny.npz}", "--size", "8x6", "--width", "4"], "--size"),
        (["{tiny.npz}", "--radius", "0"], "--radius"),
        (["{tiny.npz}", "--radius-scale", "nan"], "--radius-scale"),
        (["{tiny.npz}", "--type-radius", "1=0.5"], "--type-radius"),
        (["{tiny.npz}", "--type-radius", "1:0.5"], "no type column"),
        (["{tiny.npz}", "--colormap", "rainbow"], "--colormap"),
        (["{tiny.npz}", "--attr", "nothere"], "nothere"),
        (["{tiny.npz}", "--timestep", "3"], "--timestep"),
        (["{two.dump}", "--timestep", "3"], "its timesteps: 0, 1"),
        (["{two.dump}", "--timestep", "1", "--step", "0"], "--step"),
        (["{tiny.npz}", "--ortho", "--packet", "4"], "orthographic"),
        (["{tiny.npz}", "--colorbar", "--out", "{root}/x.exr"], "--colorbar"),
        (["{tiny.npz}", "--save-camera", "{root}/no/such/cam.json"], "--save-camera"),
        (["{tiny.npz}", "--lambda", "nan"], "--lambda"),
        (["{tiny.npz}", "--lambda", "-1"], "--lambda"),
        (["{tiny.npz}", "--macrocell", "0"], "--macrocell"),
        (["{tiny.npz}", "--packet", "0"], "--packet"),
        (["{tiny.npz}", "--packet", "4", "--unroll", "3"], "--unroll"),
        (["{tiny.npz}", "--shadows", "-1"], "--shadows"),
        (["{tiny.npz}", "--shadows", "2"], "shadows need"),
        (["{tiny.npz}", "--shadows", "1000", "--light", "{point.json}"], "--shadows"),
        (["{tiny.npz}", "--ambient", "2"], "--ambient"),
        (["{tiny.npz}", "--background", "1", "nan", "1"], "--background"),
        (["{tiny.npz}", "--attr", "temperature", "--range", "0", "inf"], "--range"),
        (["{tiny.npz}", "--attr", "pressure"], "pressure"),
        (["{tiny.npz}", "--attr", "speed", "--colormap", "rainbowz"], "rainbowz"),
        (["{tiny.npz}", "--cull", "temperature"], "NAME:LO:HI"),
        (["{tiny.npz}", "--cull", "temperature:9:1"], "LO <= HI"),
        (["{tiny.npz}", "--cull", "temperature:nan:1"], "LO <= HI"),
        (["{tiny.npz}", "--cull", "pressure:0:1"], "pressure"),
        (["{tiny.npz}", "--cull", "speed:0:1", "--cull", "speed:0:2"], "twice"),
        (["{tiny.npz}", "--cull", "speed:0:1", "--method", "single"], "single"),
        (["{tiny.npz}", "--method", "fast"], "--method"),
        (["{tiny.npz}", "--repeat", "0"], "--repeat"),
        (["{tiny.npz}", "--camera", "{broken.json}"], "broken.json"),
        (["{tiny.npz}", "--camera", "{fields.json}"], "fields.json"),
        (["{tiny.npz}", "--camera", "{away.json}"], "behind"),
        (["{tiny.npz}", "--camera", "{huge.json}"], "huge.json"),
        (["{tiny.npz}", "--camera", "{root}/none.json"], "none.json"),
        (["{tiny.npz}", "--camera", "{sub}"], "sub"),
        (["{tiny.npz}", "--light", "{badlight.json}"], "badlight.json"),
        (["{tiny.npz}", "--light", "{root}/none.json"], "none.json"),
        (["{notzip.npz}"], "notzip.npz"),
        (["{empty.dump}"], "empty.dump"),
        (["{sub}"], "sub"),
        (["{tiny.npz}", "--out", "{root}/missing/x.png"], "does not exist"),
        (["{tiny.npz}", "--out", "{root}/x.bmp"], "extension"),
        (["{two.dump}", "--frames", "a:b"], "--frames"),
        (["{two.dump}", "--frames", "5:9"], "--frames"),
        (["{two.dump}", "--frames", "0:2", "--out", "{root}/f.png"], "pattern"),
        (["{two.dump}", "--frames", "0:2", "--out", "{root}/f%d%d.png"], "pattern"),
        (["{two.dump}", "--frames", "0:2", "--video", "{root}/v.avi"], "--video"),
        (["{two.dump}", "--frames", ":", "--method", "single"], "--method cgt"),
        (["{tiny.npz}", "--camera", "{root}/c\x00.json"], "--camera"),
        (["{tiny.npz}", "--light", "{root}/l\x00.json"], "--light"),
        (["{two.dump}", "--frames", "0:2", "--out", "{root}/f%c.png"], "NUL"),
        (["{two.dump}", "--frames", "0:2", "--video", "{root}/v\x00.gif"], "--video"),
        (["{tiny.npz}", "--no-such-option"], "--no-such-option"),
        ([], "scene"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(files, argv, needle):
    code, _, err = call([re.sub(r"\{([^}]+)\}", lambda m: files[m[1]], a) for a in argv])
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("cgt-render: error:"), err
    assert needle in lines[0], lines[0]


def test_good_input_still_renders(files):
    code, out, err = call([files["tiny.npz"], "--camera", files["cam.json"], "--light",
                           files["rect.json"], "--shadows", "3", "--attr", "speed",
                           "--cull", "temperature:10:90", "--timing-json"])  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["rays"] == 48


def test_a_note_before_an_error_is_not_printed(files):
    """The note that the camera is inside the data waits until the input is known good."""
    argv = [files["tiny.npz"], "--camera", files["inside.json"]]
    code, _, err = call([*argv, "--attr", "pressure"])
    assert code == 2 and len(err.strip().splitlines()) == 1 and "pressure" in err
    code, _, err = call(argv)
    assert code == 0 and "inside the data" in err


def test_internal_errors_keep_their_traceback(files, monkeypatch):
    """Only bad input becomes exit 2: an error inside the renderer is a bug and propagates."""
    import cgt_drjit.render

    def broken(*args, **kwargs):
        raise ValueError("internal")

    monkeypatch.setattr(cgt_drjit.render, "render", broken)
    with pytest.raises(ValueError, match="internal"):
        main([files["tiny.npz"], "--width", "4", "--height", "4"])


def test_help_exits_0(files):
    code, out, _ = call(["--help"])
    assert code == 0 and "usage: cgt-render" in out


# -- property test: random argument lists ---------------------------------------------------

GARBAGE = ["", "x", "-", "--", "nan", "inf", "-inf", "1e999", "-1", "0", "1.5", "3", "::", ":",
           "a:b:c", "{}", "[1, 2]", "%d", "é", "\x00"]  # fmt: skip


def _values(files: dict[str, str]) -> dict[str, st.SearchStrategy]:
    """For each option, the values it gets: mostly plausible ones (small and fast, valid or
    not), a sixth of the time garbage."""
    root = files["root"]
    junk = st.sampled_from(GARBAGE) | st.text(max_size=4)
    small = st.integers(-3, 6).map(str)
    real = st.sampled_from(["0", "0.5", "1", "-2", "1e30", "nan", "inf"])
    named = ("cam.json", "away.json", "huge.json", "broken.json", "fields.json", "point.json",
             "rect.json", "badlight.json", "notzip.npz", "sub")  # fmt: skip
    paths = st.sampled_from([files[k] for k in named] + [f"{root}/none.json", f"{root}/n\x00.j"])
    outs = ["o.png", "o.exr", "o.jpg", "nope/o.png", "f%03d.png", "f%d%d.png", "f%c.png",
            "\x00.png"]  # fmt: skip
    videos = ["v.gif", "v.avi", "no/v.gif", "v\x00.gif"]
    culls = ["temperature:10:90", "speed:0:0.5", "speed:1:0", "pressure:0:1", "speed",
             "speed:a:1", "::", "speed:nan:1"]  # fmt: skip
    plausible = {
        "--scale": real,
        "--seed": small,
        "--step": small,
        "--camera": paths,
        "--width": st.sampled_from(["1", "5", "8", "0", "-4", "100000"]),
        "--height": st.sampled_from(["1", "4", "6", "0", "100000"]),
        "--fov": st.sampled_from(["30", "0", "179.9", "180", "nan"]),
        "--out": st.sampled_from([f"{root}/{name}" for name in outs]),
        "--method": st.sampled_from(["cgt", "single", "standard", "CGT", "fast"]),
        "--packet": st.sampled_from(["1", "2", "4", "0", "3", "65"]),
        "--unroll": st.sampled_from(["1", "2", "4", "3", "0"]),
        "--attr": st.sampled_from(["temperature", "speed", "pressure", ""]),
        "--colormap": st.sampled_from(["viridis", "coolwarm", "rainbowz"]),
        "--range": st.tuples(real | small, real | small),
        "--light": paths | st.just("auto"),
        "--ambient": real,
        "--background": st.tuples(real, real, real),
        "--shadows": st.sampled_from(["0", "1", "2", "3", "-1", "65", "1000"]),
        "--ao": st.sampled_from(["0", "1", "2", "3", "-1", "65"]),
        "--ao-distance": real,
        "--cull": st.sampled_from(culls),
        "--lambda": st.sampled_from(["1", "0.5", "0", "-1", "1e9", "nan"]),
        "--macrocell": st.sampled_from(["1", "6", "0", "-2"]),
        "--repeat": st.sampled_from(["1", "2", "0"]),
        "--frames": st.sampled_from([":", "0:1", "1", "a:b", "5:9", "::0", "0:2:1"]),
        "--video": st.sampled_from([f"{root}/{name}" for name in videos]),
        "--timestep": small,
        "--reader": st.sampled_from(["ase", "ovito", "vmd"]),
        "--radius": real,
        "--type-radius": st.sampled_from(["1:0.5", "0:1,1:0.2", "x", "1:-1", "1:0.5,"]),
        "--element-radii": st.sampled_from(["covalent", "vdw", "ionic"]),
        "--radius-scale": real,
        "--size": st.sampled_from(["6x4", "0x4", "4", "axb", "100000x1"]),
        "--save-camera": st.sampled_from([f"{root}/saved.json", f"{root}/no/saved.json"]),
        "--view": st.tuples(real | small, real | small) | st.sampled_from(["top", "iso", "up"]),
        "--dask": st.sampled_from(["nonsense:::", "x", "", "tcp://"]),  # no scheduler: fast
        "--workers": st.sampled_from(["0", "-1", "257"]),  # no cluster started here
    }
    return {option: st.one_of(*[good] * 5, junk) for option, good in plausible.items()}


FLAGS = ["--flat-loop", "--no-culling", "--timing-json", "--stats", "--camera-per-frame",
         "--list-columns", "--ortho", "--transparent", "--colorbar"]  # fmt: skip


def test_every_option_is_in_the_property_test(files):
    """The property test's options are the parser's, so a new option joins it (or this fails)."""
    parser_options = {
        s for a in build_parser()._actions for s in a.option_strings if s.startswith("--")
    }
    assert parser_options == set(_values(files)) | set(FLAGS) | {"--help", "--debug"}


@st.composite
def argument_lists(draw, files: dict[str, str]) -> list[str]:
    values = _values(files)
    scene = draw(st.sampled_from([files["tiny.npz"]] * 4 + [files["two.dump"]] * 2
                                 + [files["notzip.npz"], files["sub"], "nowhere"]))  # fmt: skip
    argv = [scene, "--width", "6", "--height", "4"]
    for _ in range(draw(st.integers(0, 6))):
        if draw(st.integers(0, 5)) == 0:
            argv.append(draw(st.sampled_from(FLAGS)))
            continue
        option = draw(st.sampled_from(sorted(values)))
        value = draw(values[option])
        argv += [option, *value] if isinstance(value, tuple) else [option, value]
    return argv


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_arguments_never_give_a_traceback(files, data):
    argv = data.draw(argument_lists(files))
    code, _, err = call(argv)
    assert code in (0, 2), (code, err)
    assert "Traceback" not in err
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("cgt-render: error:"), err
