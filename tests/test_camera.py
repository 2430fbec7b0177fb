"""Camera: rays equal Mitsuba 3's perspective sensor, tile layout, JSON, framing, compile-once."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cgt_drjit  # noqa: F401  (selects a working libLLVM before drjit loads)
from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera, CameraError
from cgt_drjit.mitsuba_scene import ensure_variant
from cgt_drjit.reference import trace_reference

import drjit as dr  # isort: skip

mi = ensure_variant()

CAMERAS = [
    Camera((1, 2, 3), (0, 0, 0), (0, 0, 1), 40, "x", 64, 48),
    Camera((1, 2, -3), (0.3, 0, 0), (0.2, 1, 0.1), 70, "y", 37, 53),
    Camera((-2, 0.5, 0.1), (1, -1, 0.4), (0.3, -0.2, 1), 25, "diagonal", 29, 17),
    Camera((0, -4, 0), (0, 0, 0), (1, 0, 1), 55, "smaller", 40, 19),
    Camera((0, -4, 0), (0, 0, 0), (0, 0, -1), 55, "larger", 19, 40),
    Camera((600, -200, 50), (0, 0, 0), (0, 0, 1), 3, "x", 31, 17),
    Camera((0, 0, 0), (0, 0, 1), (0, 1, 0), 120, "x", 1, 1),
]
IDS = [f"{c.width}x{c.height}-{c.fov_axis}-{i}" for i, c in enumerate(CAMERAS)]


def _np(array) -> np.ndarray:
    """Dr.Jit Array3f -> (M, 3) numpy, or a 1-D array -> numpy."""
    out = np.array(array)
    return out.T if out.ndim == 2 else out


def _mitsuba_rays(cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Mitsuba's sensor rays through every pixel centre, in scanline order."""
    sensor = mi.load_dict(cam.to_mitsuba())
    y, x = np.divmod(np.arange(cam.width * cam.height), cam.width)
    position = mi.Point2f(mi.Float((x + 0.5) / cam.width), mi.Float((y + 0.5) / cam.height))
    ray, _ = sensor.sample_ray(0.0, 0.5, position, mi.Point2f(0.5, 0.5))
    return _np(ray.o).astype(np.float64), _np(ray.d).astype(np.float64)


def _eval(rays):
    dr.eval(rays.o, rays.d, rays.pixel, rays.valid)
    return _np(rays.o), _np(rays.d), _np(rays.pixel), _np(rays.valid)


@pytest.mark.parametrize("cam", CAMERAS, ids=IDS)
def test_rays_equal_mitsuba_sensor(cam: Camera) -> None:
    """Directions within 1e-5; Mitsuba's origin is ours moved to its near plane (0.01)."""
    o_mi, d_mi = _mitsuba_rays(cam)
    _, _, forward = cam.basis()
    scale = max(1.0, float(np.abs(cam.origin).max()))
    for order, tile in (("scanline", 1), ("tile", 4), ("tile", 8)):
        o, d, pixel, valid = _eval(cam.generate_rays(order=order, tile=tile))
        o, d, pixel = o[valid], d[valid], pixel[valid]
        assert np.abs(d - d_mi[pixel]).max() < 1e-5
        near = o + d * (0.01 / (d @ forward))[:, None]
        assert np.abs(near - o_mi[pixel]).max() < 1e-6 * scale
        assert np.abs(o - np.asarray(cam.origin)).max() <= 1e-7 * scale


@pytest.mark.parametrize("cam", CAMERAS, ids=IDS)
def test_numpy_rays_equal_mitsuba_and_drjit(cam: Camera) -> None:
    _, d_mi = _mitsuba_rays(cam)
    o, d, pixel, valid = cam.generate_rays_numpy()
    assert valid.all() and (pixel == np.arange(cam.width * cam.height)).all()
    assert np.abs(d - d_mi).max() < 1e-5
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=1e-12)
    assert (o == np.asarray(cam.origin)).all()
    _, d_jit, pixel_jit, valid_jit = _eval(cam.generate_rays(order="tile", tile=4))
    o_np, d_np, pixel_np, valid_np = cam.generate_rays_numpy(order="tile", tile=4)
    assert (pixel_jit == pixel_np).all() and (valid_jit == valid_np).all()
    assert np.abs(d_jit - d_np).max() < 1e-6


def test_image_orientation() -> None:
    """Pixel (0, 0) is top-left: its ray points up and to the left of the view."""
    cam = Camera((0, -5, 0), (0, 0, 0), (0, 0, 1), 60, "x", 8, 6)
    _, d, _, _ = cam.generate_rays_numpy()
    top_left, bottom_right = d[0], d[-1]
    assert top_left[0] < 0 and top_left[2] > 0  # world -x is left when looking along +y
    assert bottom_right[0] > 0 and bottom_right[2] < 0
    left, up, forward = cam.basis()
    np.testing.assert_allclose(left, [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(up, [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(forward, [0, 1, 0], atol=1e-15)


def test_fov_axis_conversions_match_mitsuba() -> None:
    for width, height in ((5, 3), (3, 5), (4, 4)):
        for axis in ("x", "y", "diagonal", "smaller", "larger"):
            cam = Camera((1, 2, 3), (0, 0, 0), (0, 0, 1), 40, axis, width, height)
            x_fov = mi.traverse(mi.load_dict(cam.to_mitsuba()))["x_fov"]
            assert cam.fov_x == pytest.approx(float(x_fov[0]), rel=1e-6)


def test_to_mitsuba_renders_the_same_rays() -> None:
    """Mitsuba's depth AOV with the exported sensor equals our rays' float64 hit distance."""
    rng = np.random.default_rng(5)
    ps = ParticleSet(rng.uniform(-1, 1, (200, 3)), rng.uniform(0.1, 0.2, 200))
    cam = Camera.auto_frame(*ps.bounds, width=40, height=30)
    scene = {"type": "scene", "sensor": cam.to_mitsuba()}
    scene["integrator"] = {"type": "aov", "aovs": "dd:depth"}
    for i in range(ps.n):
        scene[f"p{i}"] = {
            "type": "sphere",
            "center": ps.positions[i].tolist(),
            "radius": float(ps.radii[i]),
        }
    image = np.array(mi.render(mi.load_dict(scene), spp=1))
    depth = image[..., 0].reshape(-1)
    o, d, _, _ = cam.generate_rays_numpy()
    ref = trace_reference(o, d, ps)
    _, _, forward = cam.basis()
    hit = ref.hit
    assert 0.2 < hit.mean() < 0.9
    assert ((depth > 0) == hit).all()  # same silhouette, pixel for pixel
    near = 0.01 / (d @ forward)  # Mitsuba measures from its near plane
    assert np.abs(depth[hit] - (ref.t[hit] - near[hit])).max() < 1e-4


# -- tile layout ------------------------------------------------------------------------


@pytest.mark.parametrize("tile", [1, 2, 4, 8, 16])
@pytest.mark.parametrize("size", [(37, 23), (16, 16), (5, 3), (1, 1), (17, 33)])
def test_tile_layout(tile: int, size: tuple[int, int]) -> None:
    width, height = size
    cam = Camera((0, -3, 0.5), (0, 0, 0), (0, 0, 1), 45, "x", width, height)
    o, d, pixel, valid = cam.generate_rays_numpy(order="tile", tile=tile)
    tiles_x, tiles_y = math.ceil(width / tile), math.ceil(height / tile)
    n = tiles_x * tiles_y * tile * tile
    assert len(pixel) == n == cam.ray_count("tile", tile)
    # every pixel exactly once among the valid lanes
    assert sorted(pixel[valid].tolist()) == list(range(width * height))
    assert valid.sum() == width * height
    # lanes of one tile are consecutive and row-major inside the tile
    lane = np.arange(n)
    tile_index, in_tile = np.divmod(lane, tile * tile)
    y, x = np.divmod(pixel, width)
    ok = valid
    assert (x[ok] // tile + tiles_x * (y[ok] // tile) == tile_index[ok]).all()
    assert (y[ok] % tile * tile + x[ok] % tile == in_tile[ok]).all()
    # lanes outside the image carry a finite, clamped ray
    assert np.isfinite(d).all() and np.isfinite(o).all()
    assert ((0 <= pixel) & (pixel < width * height)).all()
    # the Dr.Jit version is the same layout
    _, d_jit, pixel_jit, valid_jit = _eval(cam.generate_rays(order="tile", tile=tile))
    assert (pixel_jit == pixel).all() and (valid_jit == valid).all()
    assert np.abs(d_jit - d).max() < 1e-6
    if tile == 1:
        scan = cam.generate_rays_numpy(order="scanline")
        for a, b in zip(scan, (o, d, pixel, valid), strict=True):
            assert (a == b).all()


def test_bad_order_and_tile() -> None:
    cam = CAMERAS[0]
    with pytest.raises(ValueError, match="order"):
        cam.generate_rays(order="zigzag")
    with pytest.raises(CameraError, match="tile"):
        cam.generate_rays_numpy(order="tile", tile=0)


@settings(max_examples=15, deadline=None)
@given(
    width=st.integers(1, 40),
    height=st.integers(1, 40),
    tile=st.integers(1, 9),
    fov=st.floats(1, 170),
    axis=st.sampled_from(["x", "y", "diagonal", "smaller", "larger"]),
    origin=st.tuples(*[st.floats(-50, 50)] * 3),
    target=st.tuples(*[st.floats(-50, 50)] * 3),
)
def test_property_rays_unit_and_consistent(width, height, tile, fov, axis, origin, target):
    if np.linalg.norm(np.subtract(target, origin)) < 1e-3:
        return
    up = (0.0, 0.0, 1.0)
    view = np.subtract(target, origin) / np.linalg.norm(np.subtract(target, origin))
    if abs(view[2]) > 0.999:
        up = (1.0, 0.0, 0.0)
    cam = Camera(origin, target, up, fov, axis, width, height)
    o, d, pixel, valid = _eval(cam.generate_rays(order="tile", tile=tile))
    _, d_np, pixel_np, valid_np = cam.generate_rays_numpy(order="tile", tile=tile)
    assert (pixel == pixel_np).all() and (valid == valid_np).all()
    assert np.abs(np.linalg.norm(d, axis=1) - 1).max() < 1e-6
    assert np.abs(d - d_np).max() < 1e-5
    assert sorted(pixel[valid].tolist()) == list(range(width * height))
    # the image centre looks along forward, symmetric pixels mirror about it
    _, _, forward = cam.basis()
    assert (d_np @ forward > 0).all()


# -- compile once -------------------------------------------------------------------------


@pytest.fixture
def kernel_history():
    """Record kernels launched inside the test (and restore the flag afterwards)."""
    previous = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()  # clear
    yield
    dr.kernel_history()
    dr.set_flag(dr.JitFlag.KernelHistory, previous)


def _jit_kernels() -> list[dict]:
    return [k for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT]


def test_second_camera_compiles_nothing(kernel_history) -> None:
    """Another origin, fov, fov_axis, resolution, tile size or order reuses the kernel."""
    first = Camera((1, 2, 3), (0, 0, 0), (0, 0, 1), 40, "x", 64, 48)
    rays = first.generate_rays(order="tile", tile=8)
    dr.eval(rays.o, rays.d, rays.pixel, rays.valid)
    (kernel,) = _jit_kernels()  # may compile, or come from Dr.Jit's on-disk cache
    first_hash = kernel["hash"]
    others = [
        (Camera((-7, 1, 2), (0.5, 0.1, 0), (0, 1, 1), 75, "y", 33, 91), "tile", 4),
        (Camera((600, -200, 50), (0, 0, 0), (0, 0, 1), 3, "diagonal", 17, 5), "tile", 16),
        (Camera((0, 0, 9), (0, 0, 0), (0, 1, 0), 10, "smaller", 128, 128), "scanline", 1),
    ]
    for cam, order, tile in others:
        rays = cam.generate_rays(order=order, tile=tile)
        dr.eval(rays.o, rays.d, rays.pixel, rays.valid)
        kernels = _jit_kernels()
        # numpy conversion (Dr.Jit's own ravel kernel bakes the size in) happens afterwards
        assert len(kernels) == 1, "one fused kernel makes o, d, pixel and valid"
        assert kernels[0]["output_count"] == 8  # o (3) + d (3) + pixel + valid
        kernel = kernels[0]
        assert kernel["hash"] == first_hash, f"camera values baked into the kernel: {cam}"
        assert kernel["cache_hit"] and not kernel["cache_disk"], kernel  # in-memory hit
        assert kernel["backend_time"] == 0.0  # no LLVM compilation
        assert rays.count == cam.ray_count(order, tile)


def test_literal_parameters_would_recompile(kernel_history) -> None:
    """The same check does notice recompilation (guards the test above against vacuity)."""
    from drjit.llvm import Float

    hashes = []
    for value in np.random.default_rng().uniform(1, 2, 2):  # fresh literals: not on disk
        dr.eval(dr.arange(Float, 7) * float(value) + 0.125)
        (kernel,) = _jit_kernels()
        hashes.append(kernel["hash"])
    assert hashes[0] != hashes[1] and not kernel["cache_hit"]


# -- JSON -----------------------------------------------------------------------------


def test_json_round_trip(tmp_path) -> None:
    for cam in CAMERAS:
        path = tmp_path / "cam.json"
        cam.save(path)
        data = json.loads(path.read_text())
        assert list(data) == ["origin", "target", "up", "fov", "fov_axis", "width", "height"]
        back = Camera.load(path)
        assert back == cam and back.to_dict() == cam.to_dict()
        assert back.source == str(path)


def test_from_dict_defaults_fov_axis() -> None:
    data = CAMERAS[0].to_dict()
    del data["fov_axis"]
    assert Camera.from_dict(data).fov_axis == "x"


GOOD = {
    "origin": [0, -5, 1],
    "target": [0, 0, 0],
    "up": [0, 0, 1],
    "fov": 40,
    "fov_axis": "x",
    "width": 64,
    "height": 48,
}


def _with(**changes) -> str:
    data = dict(GOOD)
    for key, value in changes.items():
        if value is ...:
            del data[key]
        else:
            data[key] = value
    return json.dumps(data)


MALFORMED = [
    ("{not json", "not valid JSON"),
    ("", "not valid JSON"),
    ("[1, 2, 3]", "JSON object"),
    (_with(origin=...), "origin"),
    (_with(type="orthographic"), "view_height"),
    (_with(type="orthographic", view_height=0), "'view_height'"),
    (_with(type="fisheye"), "'type'"),
    (_with(fov_axes="x"), "fov_axes"),
    (_with(origin=[0, 1]), "'origin'"),
    (_with(origin="0 0 0"), "'origin'"),
    (_with(target=[0, "a", 0]), "'target'"),
    (_with(up=[0, 0, True]), "'up'"),
    (_with(origin=[0, -5, float("nan")]), "'origin'"),  # json writes NaN, Python reads it
    (_with(up=[0, 0, 0]), "'up'"),
    (_with(up=[0, 5, -1]), "'up'"),  # parallel to the view direction
    (_with(target=[0, -5, 1]), "'target'"),  # coincides with origin
    (_with(fov=0), "'fov'"),
    (_with(fov=180), "'fov'"),
    (_with(fov=-3), "'fov'"),
    (_with(fov="40"), "'fov'"),
    (_with(fov=None), "'fov'"),
    (_with(fov_axis="z"), "'fov_axis'"),
    (_with(fov_axis=1), "'fov_axis'"),
    (_with(width=0), "'width'"),
    (_with(width=12.5), "'width'"),
    (_with(height=-4), "'height'"),
    (_with(height="48"), "'height'"),
    (_with(height=True), "'height'"),
]


@pytest.mark.parametrize(("text", "field"), MALFORMED)
def test_malformed_json_names_file_and_field(tmp_path, text: str, field: str) -> None:
    path = tmp_path / "broken_camera.json"
    path.write_text(text)
    with pytest.raises(CameraError) as info:
        Camera.load(path)
    message = str(info.value)
    assert str(path) in message and field in message, message


def test_missing_file_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(CameraError, match="cannot read"):
        Camera.load(tmp_path / "nope.json")


def test_constructor_validation() -> None:
    with pytest.raises(CameraError, match="'fov'"):
        Camera((0, 0, 0), (1, 0, 0), fov=float("nan"))
    with pytest.raises(CameraError, match="'origin'"):
        Camera((0, float("inf"), 0), (1, 0, 0))
    with pytest.raises(CameraError, match="parallel"):
        Camera((0, 0, 0), (0, 0, 3), up=(0, 0, 1))
    with pytest.raises(CameraError, match="zero length"):
        Camera((1, 1, 1), (1, 1, 1))


# -- framing and visibility -------------------------------------------------------------


def _project(cam: Camera, points: np.ndarray) -> np.ndarray:
    """Continuous image coordinates (x right, y down, in pixels) of world points."""
    left, up, forward = cam.basis()
    tan_x, tan_y = cam.tan_half_fov()
    v = points - np.asarray(cam.origin)
    z = v @ forward
    assert (z > 0).all()
    u = (1 - (v @ left) / (z * tan_x)) / 2 * cam.width
    w = (1 - (v @ up) / (z * tan_y)) / 2 * cam.height
    return np.stack([u, w], axis=1)


@settings(max_examples=25, deadline=None)
@given(
    lo=st.tuples(*[st.floats(-100, 100)] * 3),
    extent=st.tuples(*[st.floats(0, 50)] * 3),
    width=st.integers(1, 300),
    height=st.integers(1, 300),
    fov=st.floats(5, 120),
    azimuth=st.floats(-360, 360),
    elevation=st.floats(-85, 85),
    up=st.sampled_from([(0, 0, 1), (0, 1, 0), (1, 0, 0), (0.3, -0.5, 1)]),
)
def test_auto_frame_sees_whole_box(lo, extent, width, height, fov, azimuth, elevation, up):
    lo = np.asarray(lo)
    hi = lo + np.asarray(extent)
    cam = Camera.auto_frame(lo, hi, width, height, fov, azimuth, elevation, up)
    assert not cam.inside(lo, hi)
    cam.check_sees(lo, hi)
    corners = np.array([[(hi if i >> k & 1 else lo)[k] for k in range(3)] for i in range(8)])
    xy = _project(cam, corners)
    assert (xy >= 0).all() and (xy[:, 0] <= width).all() and (xy[:, 1] <= height).all()


def test_auto_frame_angle_convention() -> None:
    lo, hi = np.array([-1.0, -1, -1]), np.array([1.0, 1, 1])
    cam = Camera.auto_frame(lo, hi, 32, 32, azimuth=0, elevation=0)
    assert cam.origin[0] > 0 and abs(cam.origin[1]) < 1e-12 and abs(cam.origin[2]) < 1e-12
    cam = Camera.auto_frame(lo, hi, 32, 32, azimuth=90, elevation=0)
    assert cam.origin[1] > 0 and abs(cam.origin[0]) < 1e-9
    cam = Camera.auto_frame(lo, hi, 32, 32, azimuth=0, elevation=60)
    assert cam.origin[2] > cam.origin[0] > 0
    with pytest.raises(ValueError, match="elevation"):
        Camera.auto_frame(lo, hi, 32, 32, elevation=90.5)
    point = Camera.auto_frame([2, 2, 2], [2, 2, 2], 8, 8)  # a degenerate box still works
    assert not point.inside([2, 2, 2], [2, 2, 2])


def test_inside_behind_and_check_sees() -> None:
    lo, hi = np.array([-1.0, -1, -1]), np.array([1.0, 1, 1])
    inside = Camera((0.2, 0.1, 0), (5, 0, 0), (0, 0, 1), 40)
    assert inside.inside(lo, hi) and not inside.behind(lo, hi)
    inside.check_sees(lo, hi)  # allowed: the traversal starts inside the data

    away = Camera((0, -5, 0), (0, -10, 0), (0, 0, 1), 40)
    assert not away.inside(lo, hi) and away.behind(lo, hi) and not away.sees(lo, hi)
    with pytest.raises(ValueError, match="behind"):
        away.check_sees(lo, hi)

    aside = Camera((0, -5, 0), (10, -5, 0), (0, 0, 1), 40)  # box 90 degrees to the right
    assert not aside.behind(lo, hi) and not aside.sees(lo, hi)
    with pytest.raises(ValueError, match="outside the field of view"):
        aside.check_sees(lo, hi)

    corner = Camera((0, -5, 0), (0.9, 0, 0), (0, 0, 1), 40)  # looks at it off-centre
    corner.check_sees(lo, hi)
    with pytest.raises(ValueError, match="exceeds"):
        corner.check_sees(hi, lo)
