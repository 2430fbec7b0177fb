"""Orthographic camera and view presets: rays equal Mitsuba 3's ``orthographic`` sensor, and
frames of every method that takes parallel rays match Mitsuba's hits on the same rays.

Metric and tolerance: ray origins within 1e-6 of the scene scale (float32 rounding of
origin + offsets) after moving ours to Mitsuba's near plane, directions within 1e-6; per
pixel, hit/miss and particle id equal to Mitsuba's except for float32 ties and grazes
(tests/hit_checks.py; measured: none), as in test_mitsuba_validation.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hit_checks import classify

from cgt_drjit.camera import Camera, CameraError
from cgt_drjit.framing import VIEWS
from cgt_drjit.mitsuba_scene import build_scene, ensure_variant, trace_mitsuba
from cgt_drjit.render import Settings, grid_for_method, render
from cgt_drjit.validation import _prepared

mi = ensure_variant()

ORTHO = [
    Camera(
        (1, 2, 3),
        (0, 0, 0),
        (0, 0, 1),
        width=37,
        height=23,
        projection="orthographic",
        view_height=2.5,
    ),  # fmt: skip
    Camera(
        (-2, 0.5, 0.1),
        (1, -1, 0.4),
        (0.3, -0.2, 1),
        width=16,
        height=31,
        projection="orthographic",
        view_height=0.7,
    ),  # fmt: skip
]


def _mitsuba_rays(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    sensor = mi.load_dict(cam.to_mitsuba())
    y, x = np.divmod(np.arange(cam.width * cam.height), cam.width)
    position = mi.Point2f(mi.Float((x + 0.5) / cam.width), mi.Float((y + 0.5) / cam.height))
    ray, _ = sensor.sample_ray(0.0, 0.5, position, mi.Point2f(0.5, 0.5))
    return np.array(ray.o).T.astype(np.float64), np.array(ray.d).T.astype(np.float64)


@pytest.mark.parametrize("cam", ORTHO)
def test_orthographic_rays_equal_mitsuba_sensor(cam: Camera) -> None:
    o_mi, d_mi = _mitsuba_rays(cam)
    _, _, forward = cam.basis()
    o, d, pixel, valid = cam.generate_rays_numpy()
    assert valid.all() and np.abs(d - d_mi).max() < 1e-6
    assert np.abs(o + 0.01 * forward - o_mi).max() < 1e-6 * 4
    rays = cam.generate_rays("tile", 8)
    o32 = np.array(rays.o).T
    ok = np.array(rays.valid)
    assert np.abs(o32[ok] - o[np.array(rays.pixel)[ok]]).max() < 1e-6 * 4
    # all rays parallel, origins spanning view_height x view_height * W / H
    hx, hy = cam.half_extent()
    left, up, _ = cam.basis()
    rel = o - np.asarray(cam.origin)
    assert np.abs(rel @ left).max() == pytest.approx(hx * (1 - 1 / cam.width))
    assert np.abs(rel @ up).max() == pytest.approx(hy * (1 - 1 / cam.height))


@pytest.mark.parametrize(
    "method, packet, flat",
    [("cgt", 1, False), ("cgt", 2, False), ("cgt", 2, True), ("cgt", 4, False),
     ("standard", 2, False), ("single", 1, False)],
)  # fmt: skip
def test_orthographic_frames_match_mitsuba(method: str, packet: int, flat: bool) -> None:
    """Parallel rays from their own origins: a CGT lane of packet x packet rays bounds them
    by lines through each origin (exact, since the rays are parallel)."""
    ps, _, _ = _prepared("polydisperse", 96, 80)
    wide = Camera.auto_frame(*ps.bounds, 96, 80, azimuth=30, elevation=20,
                             projection="orthographic")  # fmt: skip
    cam = Camera(wide.origin, wide.target, wide.up, width=96, height=80,
                 projection="orthographic", view_height=0.6 * wide.view_height)  # fmt: skip
    rays = cam.generate_rays("scanline")
    o = np.array(rays.o).T.astype(np.float64)
    d = np.array(rays.d).T.astype(np.float64)
    mit = trace_mitsuba(build_scene(ps, "sphere"), o, d, normals=True)
    frame = render(grid_for_method(method).build(ps), cam,
                   Settings(method=method, packet=packet, unroll=packet, flat=flat))  # fmt: skip
    a = classify(frame.ids.reshape(-1), frame.depth.reshape(-1), mit.ids, mit.t, o, d,
                 ps.positions, ps.radii)  # fmt: skip
    assert a.hits > 0.3 * a.rays and a.errors == 0, a


def test_cgt_packets_refuse_parallel_rays() -> None:
    ps, _, _ = _prepared("uniform", 16, 16)
    cam = Camera.auto_frame(*ps.bounds, 16, 16, projection="orthographic")
    with pytest.raises(ValueError, match="share no origin"):
        render(grid_for_method("cgt").build(ps), cam, Settings(packet=4, unroll=2))


def test_orthographic_json_and_auto_frame(tmp_path) -> None:
    lo, hi = np.array([0.0, 0, 0]), np.array([4.0, 2, 1])
    cam = Camera.auto_frame(lo, hi, 30, 60, projection="orthographic")
    cam.check_sees(lo, hi)
    hx, hy = cam.half_extent()
    assert min(hx, hy) >= 0.5 * np.linalg.norm(hi - lo)  # the bounding sphere fits
    path = tmp_path / "ortho.json"
    cam.save(path)
    data = json.loads(path.read_text())
    assert data["type"] == "orthographic" and data["view_height"] == cam.view_height
    assert Camera.load(path) == cam
    del data["width"], data["height"], data["fov"]  # all optional now
    path.write_text(json.dumps(data))
    assert (Camera.load(path).width, Camera.load(path).height) == (1024, 1024)
    assert Camera.load(path, width=64).width == 64
    aside = Camera((0, -5, 0), (10, -5, 0), (0, 0, 1), width=8, height=8,
                   projection="orthographic", view_height=1.0)  # fmt: skip
    with pytest.raises(ValueError, match="outside the field of view"):
        aside.check_sees([-1, -1, -1], [1, 1, 1])
    with pytest.raises(CameraError, match="view_height"):
        Camera((0, -5, 0), (0, 0, 0), projection="orthographic")


def test_views_and_poles() -> None:
    """Named views give the expected image axes; elevation +-90 is allowed and continuous."""
    lo, hi = np.array([-1.0, -1, -1]), np.array([1.0, 1, 1])
    expect = {  # (image right, image up, forward)
        "top": ((1, 0, 0), (0, 1, 0), (0, 0, -1)),
        "front": ((1, 0, 0), (0, 0, 1), (0, 1, 0)),
        "side": ((0, 1, 0), (0, 0, 1), (-1, 0, 0)),
    }
    for name, (right, up, forward) in expect.items():
        cam = Camera.auto_frame(lo, hi, 16, 16, azimuth=VIEWS[name][0], elevation=VIEWS[name][1])
        left, cam_up, fwd = cam.basis()
        np.testing.assert_allclose(-left, right, atol=1e-12)
        np.testing.assert_allclose(cam_up, up, atol=1e-12)
        np.testing.assert_allclose(fwd, forward, atol=1e-12)
    for az in (0.0, 30.0, 200.0):
        near = Camera.auto_frame(lo, hi, 16, 16, azimuth=az, elevation=88.9).basis()
        pole = Camera.auto_frame(lo, hi, 16, 16, azimuth=az, elevation=90.0).basis()
        below = Camera.auto_frame(lo, hi, 16, 16, azimuth=az, elevation=-90.0).basis()
        assert np.abs(near[1] - pole[1]).max() < 0.05  # the image up turns smoothly
        np.testing.assert_allclose(pole[2], [0, 0, -1], atol=1e-12)
        np.testing.assert_allclose(below[2], [0, 0, 1], atol=1e-12)
