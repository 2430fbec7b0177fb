"""The viewer without a browser: checks of page values, the page camera, the render thread
(progressive stages, stale requests dropped, accumulated shadow and AO passes) and cgt-view.

The viewer's frames come from ``render()``; here they are compared bit for bit with
``render()`` on the same camera and settings, and the page camera's hits with the float64
oracle on the same rays (no difference but float32 ties and grazes, see hit_checks).
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from dataclasses import replace

import numpy as np
import pytest
from hit_checks import compare_with_reference

from cgt_drjit.ambient_occlusion import AOAccumulator
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.io import load_series, write_npz
from cgt_drjit.particles import ParticleSet
from cgt_drjit.render import Settings, render
from cgt_drjit.shading import auto_rectangle_light
from cgt_drjit.viewer.camera_sync import camera_from_pose, image_size, quaternion_matrix, resized
from cgt_drjit.viewer.frames import RenderLoop, Stage
from cgt_drjit.viewer.scene import SceneSource
from cgt_drjit.viewer.state import Limits, ViewError, ViewSettings


def particles(n: int = 3000, seed: int = 0, shift: float = 0.0) -> ParticleSet:
    rng = np.random.default_rng(seed)
    pos = rng.random((n, 3)) * 10 + [shift, 0, 0]
    return ParticleSet(pos, 0.3, {"temperature": pos[:, 0] * 100, "speed": rng.random(n)})


LIMITS = Limits({"temperature": (0.0, 1000.0), "speed": (0.0, 1.0)}, steps=3)


# -- 1. values from the page --------------------------------------------------------------
@pytest.mark.parametrize(
    "name, value",
    [("shadows", 9), ("shadows", -1), ("shadows", 2.5), ("shadows", True), ("shadows", "2"),
     ("shadows", math.nan), ("passes", 0), ("size", 700), ("size", 10**9), ("reduce", 5),
     ("step", 3), ("step", -1), ("light", 1), ("progressive", "yes"), ("colormap", "jet"),
     ("colormap", "../../etc/passwd"), ("attribute", "__class__"), ("attribute", "mass"),
     ("value_range", (1.0, 0.0)), ("value_range", (0.0, math.inf)), ("value_range", "ab"),
     ("value_range", (math.nan, 1.0)), ("cmd", "rm -rf /"), ("ao", 9), ("ao", -1),
     ("ao", 1.5), ("ao", True), ("ao", "2"), ("ao_distance", 0.0), ("ao_distance", -1.0),
     ("ao_distance", 0.2), ("ao_distance", 33.0), ("ao_distance", math.inf),
     ("ao_distance", math.nan), ("ao_distance", "1"), ("ao_distance", None),
     ("ao_distance", False)],
)  # fmt: skip
def test_01_refused_values(name, value):
    """Every out-of-range or mistyped value is refused with a message naming the field."""
    with pytest.raises(ViewError, match=name.split("_")[0] if name != "value_range" else "range"):
        ViewSettings().with_value(name, value, LIMITS)


def test_02_accepted_values_and_culling():
    s = ViewSettings()
    s = s.with_value("shadows", 8, LIMITS).with_value("step", 2, LIMITS)
    s = s.with_value("attribute", "(none)", LIMITS).with_value("size", 1024, LIMITS)
    assert (s.shadows, s.step, s.attribute, s.size) == (8, 2, None, 1024)
    s = s.with_cull("temperature", (100.0, 500.0), LIMITS)
    assert s.cull == {"temperature": (100.0, 500.0)}
    assert s.with_cull("temperature", (0.0, 1000.0), LIMITS).cull == {}  # full range: off
    for bad in [(5.0, 1.0), (math.nan, 1.0), "x"]:
        with pytest.raises(ViewError, match="range culling"):
            s.with_cull("temperature", bad, LIMITS)
    with pytest.raises(ViewError, match="no attribute"):
        s.with_cull("mass", (0.0, 1.0), LIMITS)


def test_02b_ao_values_follow_the_mean_radius():
    """AO N is 0..MAX_AO; the AO distance is a finite number within 0.25..32 mean radii of
    the data (a slider's end rounded by the page is taken as the end)."""
    limits = Limits({"speed": (0.0, 1.0)}, mean_radius=0.3)
    assert limits.ao_distance_range == pytest.approx((0.075, 9.6))
    assert limits.default_ao_distance == pytest.approx(1.2)  # the renderer's default
    s = ViewSettings().with_value("ao", 8, limits).with_value("ao", 0, limits)
    assert s.ao == 0
    for value in (0.075, 1.2, 9.6):
        assert s.with_value("ao_distance", value, limits).ao_distance == value
    assert s.with_value("ao_distance", 9.6 * (1 + 1e-9), limits).ao_distance == 9.6
    for bad in (0.07, 9.7, 20.0):  # fine for a data set ten times larger, not for this one
        with pytest.raises(ViewError, match="ao_distance: .* out of range 0.075..9.6"):
            s.with_value("ao_distance", bad, limits)
    scene = SceneSource.single(particles(10), "t")
    assert scene.limits.mean_radius == pytest.approx(0.3)
    scene.close()


# -- 2. the page camera -------------------------------------------------------------------
def look_at_quaternion(origin, target, up) -> np.ndarray:
    """wxyz of an OpenCV camera (+z forward, +y down) at origin looking at target."""
    f = np.subtract(target, origin) / np.linalg.norm(np.subtract(target, origin))
    right = np.cross(f, up)
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    m = np.stack([right, down, f], axis=1)
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    q = np.array([w, x, y, z])
    assert np.allclose(quaternion_matrix(q), m, atol=1e-9)
    return q


def test_03_page_camera_is_the_look_at_camera():
    """A viser pose maps to the Camera with the same eye, view direction, up and vertical
    field of view: the same rays (within float rounding of the pose's quaternion)."""
    origin, target, up = (25.0, -18.0, 12.0), (5.0, 5.0, 5.0), (0.0, 0.0, 1.0)
    q = look_at_quaternion(origin, target, up)
    cam = camera_from_pose(q, origin, target, math.radians(35.0), 4 / 3, 64)
    ref = Camera(origin=origin, target=target, up=up, fov=35.0, fov_axis="y", width=64,
                 height=48)  # fmt: skip
    assert (cam.width, cam.height) == (64, 48)
    _, d, _, _ = cam.generate_rays_numpy()
    _, d_ref, _, _ = ref.generate_rays_numpy()
    assert np.abs(d - d_ref).max() < 1e-9
    assert image_size(768, 0.5) == (384, 768) and image_size(768, 1.0) == (768, 768)
    for bad in [(0, 0, 0, 0), (math.nan, 0, 0, 1)]:
        with pytest.raises(ViewError, match="quaternion"):
            camera_from_pose(bad, origin, target, 0.6, 1.0, 64)
    with pytest.raises(ViewError):
        camera_from_pose(q, (math.inf, 0, 0), target, 0.6, 1.0, 64)
    with pytest.raises(ViewError):
        camera_from_pose(q, origin, target, math.nan, 1.0, 64)


def test_04_page_camera_hits_match_the_oracle():
    """The page camera's frame, rendered as the viewer renders it, against the float64
    oracle on the same rays: no difference but float32 ties and grazes."""
    ps = particles(1500)
    origin, target = (26.0, -14.0, 16.0), (5.0, 5.0, 5.0)
    cam = camera_from_pose(look_at_quaternion(origin, target, (0, 0, 1)), origin, target,
                           math.radians(40.0), 1.25, 40)  # fmt: skip
    frame = render(SphereCenterGrid.build(ps), cam, Settings())
    o, d, pixel, _ = cam.generate_rays_numpy()
    ids = frame.ids.ravel()[pixel]
    t = frame.depth.ravel()[pixel]
    agreement = compare_with_reference(ids, t, o, d, ps.positions.astype(np.float64), ps.radii)
    assert agreement.hits > 200 and agreement.errors == 0, agreement


# -- 3. the render thread -----------------------------------------------------------------
class Collector:
    def __init__(self):
        self.frames = []
        self.event = threading.Event()

    def __call__(self, page_id, result):
        self.frames.append(result)
        self.event.set()

    def wait_final(self, timeout=120.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.frames and self.frames[-1].final:
                return self.frames[-1]
            self.event.wait(0.05)
            self.event.clear()
        raise AssertionError(f"no final frame; got {[f.stage_name for f in self.frames]}")


@pytest.fixture(scope="module")
def source():
    ps = particles()
    return SceneSource.single(ps, "test")


def make_loop(source, collector, rest_s=0.05):
    lo, hi = source.bounds
    home = Camera.auto_frame(lo, hi, 48, 48)
    light = auto_rectangle_light(lo, hi, home.origin)
    loop = RenderLoop(source, Settings(), light, collector, rest_s=rest_s)
    loop.start()
    return loop, home


def three_passes(loop: RenderLoop, got: Collector, camera: Camera, **fields):
    """(view, final frame) of a 48^2 page at rest with three passes and ``fields``, after
    checking its stages: the reduced (24^2) frame, the full one, then the three passes."""
    view = ViewSettings(passes=3, size=48, reduce=2, **fields)
    loop.add_page(1, view)
    loop.update(1, camera=camera)
    final = got.wait_final()
    assert [f.stage for f in got.frames] == [Stage.REDUCED, Stage.FULL, Stage.PASS,
                                             Stage.PASS + 1, Stage.PASS + 2]  # fmt: skip
    return view, final


def test_05_progressive_stages_and_render_equality(source):
    """Moving: a reduced frame, then full size, then the shadow passes, each the frame
    render() gives for the same camera and settings (passes: the running mean of the
    jittered shadow frames)."""
    got = Collector()
    loop, home = make_loop(source, got)
    try:
        view, final = three_passes(loop, got, home, attribute="temperature", light=True,
                                   shadows=2)  # fmt: skip
        assert got.frames[0].rgb.shape == (24, 24, 3) and final.rgb.shape == (48, 48, 3)
        grid = source.grid(0).grid
        full = render(grid, home, loop.settings(view))
        assert np.array_equal(got.frames[1].rgb, full.rgb)
        assert got.frames[1].hit_pixels == int(full.hit.sum())
        passes = [render(grid, home, loop.settings(view, 2, seed)).rgb for seed in range(3)]
        assert np.allclose(final.rgb, np.mean(passes, axis=0), atol=1e-6)
        assert not np.array_equal(passes[0], passes[1])  # the jitter changes the samples
        assert final.final and final.passes == 3
    finally:
        loop.stop()


def test_05b_ao_passes_equal_render_and_the_accumulator(source):
    """AO at rest: a reduced and a full frame without AO (as without shadows), then the AO
    passes, whose running mean equals render() of AO sample sets 0..K-1 averaged, K frames
    of AOAccumulator and one frame of K sets, within 1e-6 (float rounding of the means).
    With the headlight and ambient 1 the image is base colour x AO, so every AO sample
    shows. Then AO with the area light and its shadows: one pass traces both."""
    got = Collector()
    lo, hi = source.bounds
    home = Camera.auto_frame(lo, hi, 48, 48)
    light = auto_rectangle_light(lo, hi, home.origin)
    loop = RenderLoop(source, Settings(ambient=1.0), light, got, rest_s=0.05)
    loop.start()
    try:
        view, final = three_passes(loop, got, home, attribute="temperature", ao=2,
                                   ao_distance=1.5)  # fmt: skip
        grid = source.grid(0).grid
        plain = Settings(ambient=1.0, attribute="temperature")
        assert np.array_equal(got.frames[0].rgb, render(grid, resized(home, 24, 24), plain).rgb)
        assert np.array_equal(got.frames[1].rgb, render(grid, home, plain).rgb)
        ao = replace(plain, ao=2, ao_distance=1.5)
        sets = [render(grid, home, replace(ao, ao_set=k)) for k in range(3)]
        assert np.allclose(final.rgb, np.mean([f.rgb for f in sets], axis=0), atol=1e-6)
        acc = AOAccumulator()
        for _ in range(3):
            accumulated = acc.add(grid, home, ao)
        assert np.allclose(final.rgb, accumulated.rgb, atol=1e-6)
        one = render(grid, home, replace(ao, ao_sets=3))
        assert np.allclose(final.rgb, one.rgb, atol=1e-6)
        assert not np.array_equal(sets[0].rgb, sets[1].rgb)  # each pass has new samples
        assert np.abs(final.rgb - got.frames[1].rgb).max() > 0.2  # AO darkens the crevices
        assert final.final and final.passes == 3

        lit = replace(view, light=True, shadows=2, passes=2)
        got.frames.clear()
        loop.update(1, settings=lit)
        final = got.wait_final()
        assert [f.stage for f in got.frames] == [Stage.REDUCED, Stage.FULL, Stage.PASS,
                                                 Stage.PASS + 1]  # fmt: skip
        both = [render(grid, home, replace(ao, light=light, shadows=2, shadow_seed=k, ao_set=k))
                for k in range(2)]  # fmt: skip
        assert np.allclose(final.rgb, np.mean([f.rgb for f in both], axis=0), atol=1e-6)
        assert final.passes == 2
    finally:
        loop.stop()


def test_06_stale_requests_are_dropped(source):
    """Sixty camera changes while the thread renders the first frame: that frame is still
    shown (the newest view there is), then one frame of the last camera; the fifty-eight
    in between are never rendered (nothing is queued, nothing is lost at the end)."""
    got = Collector()
    loop, home = make_loop(source, got, rest_s=0.3)
    rendering, release = threading.Event(), threading.Event()
    render_frame = loop._render

    def slow_first_frame(*args):
        if not rendering.is_set():
            rendering.set()
            release.wait(30)
        return render_frame(*args)

    loop._render = slow_first_frame
    try:
        loop.add_page(1, ViewSettings(size=256, progressive=False))
        cams = [Camera.auto_frame(*source.bounds, 48, 48, azimuth=6.0 * k) for k in range(60)]
        loop.update(1, camera=cams[0])
        assert rendering.wait(30)
        for cam in cams[1:]:
            loop.update(1, camera=cam)
        release.set()
        final = got.wait_final()
        assert [f.camera.origin for f in got.frames] == [
            pytest.approx(cams[0].origin), pytest.approx(cams[-1].origin)]  # fmt: skip
        assert not got.frames[0].final and final.stage == Stage.FULL
        assert final.rgb.shape == (256, 256, 3)
        loop.update(1, camera=cams[-1])  # the same pose again (a click): no new frame
        time.sleep(0.5)
        assert len(got.frames) == 2
    finally:
        loop.stop()


def series_source(folder, n: int, shift: float, steps: int = 3) -> SceneSource:
    """A viewer source over a folder series of ``steps`` steps, step k shifted by k * shift."""
    for k in range(steps):
        write_npz(folder / f"step{k}.npz", particles(n, seed=k, shift=shift * k))
    return SceneSource(load_series(folder), "series")


def test_07_range_culling_and_time_steps(tmp_path):
    """A cull range shows fewer hit pixels; a new step builds that step's grid once."""
    source = series_source(tmp_path, 2000, 4.0)
    got = Collector()
    loop, home = make_loop(source, got)
    try:
        view = ViewSettings(size=64, progressive=False)
        loop.add_page(1, view)
        loop.update(1, camera=home)
        all_hits = got.wait_final().hit_pixels
        culled = view.with_cull("temperature", (0.0, 500.0), source.limits)
        loop.update(1, settings=culled)
        got.frames.clear()
        assert 0 < got.wait_final().hit_pixels < 0.8 * all_hits
        loop.update(1, settings=culled.with_value("step", 2, source.limits), moving=False)
        got.frames.clear()
        step2 = got.wait_final()
        assert step2.step == 2 and step2.build_ms > 0
        loop.update(1, camera=Camera.auto_frame(*source.bounds, 64, 64, azimuth=30.0))
        got.frames.clear()
        assert got.wait_final().build_ms == 0.0  # the camera moved: no rebuild
    finally:
        loop.stop()
        source.close()


def test_08_playing_advances_the_steps(tmp_path):
    source = series_source(tmp_path, 500, 2.0)
    got = Collector()
    steps = []
    loop, home = make_loop(source, got)
    loop.step_changed = lambda page, step: steps.append(step)
    try:
        loop.add_page(1, ViewSettings(size=32, playing=True))
        loop.update(1, camera=home, moving=False)
        deadline = time.monotonic() + 60
        while len({f.step for f in got.frames}) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert {f.step for f in got.frames} == {0, 1, 2}
        time.sleep(0.2)
        assert 1 in steps and 2 in steps
    finally:
        loop.stop()
        source.close()


# -- 4. cgt-view ----------------------------------------------------------------------------
def run_view(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cgt_drjit.viewer.cli", *args],
                          capture_output=True, text=True, timeout=120)  # fmt: skip


@pytest.mark.parametrize(
    "args, message",
    [(["no-such-file.npz"], "no such file"), (["cylinder", "--shadows", "99"], "shadows"),
     (["cylinder", "--attr", "mass", "--scale", "0.001"], "attribute"),
     (["cylinder", "--port", "70000"], "--port"), (["cylinder", "--size", "700"], "--size"),
     (["cylinder", "--ao", "9"], "ao: 9 is out of range"),
     (["cylinder", "--ao-distance", "-1"], "ao_distance")],
)  # fmt: skip
def test_09_cli_bad_input_is_one_line(args, message):
    out = run_view(*args)
    assert out.returncode == 2, out
    assert out.stderr.count("\n") == 1 and message in out.stderr, out.stderr


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_10_cli_serves_the_page_on_loopback(tmp_path):
    """cgt-view prints its address (127.0.0.1 unless --host) and serves viser's page."""
    write_npz(tmp_path / "scene.npz", particles(300))
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "cgt_drjit.viewer.cli",
                             str(tmp_path / "scene.npz"), "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        line = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}" in line and "300 particles" in line, line
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=30).read()
        assert b"<html" in page[:200].lower()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
