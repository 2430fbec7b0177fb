"""Lights and shading: the JSON contract, Mitsuba emitters, and agreement with Mitsuba.

Mitsuba agreement (a unit sphere with a diffuse BSDF of reflectance 0.5, Mitsuba's
``direct`` integrator): on the same rays (our rays handed to ``integrator.sample``, hits
from the float64 oracle) point and directional lights are deterministic in Mitsuba and
agree to < 1e-5 relative (mean abs error over the mean); the rectangle light and the
constant environment (our ``ambient``) are Monte Carlo in Mitsuba, so we require the image
mean to agree to < 1 % and the mean squared z-score (error over Mitsuba's per-ray standard
error) to be < 1.5, i.e. the error matches the noise. A sensor render at 128 spp
(pixel-area sampling) agrees with our pixel-centre shading to < 2 % over all pixels.
"""

from __future__ import annotations

import json
import math

import drjit as dr
import numpy as np
import pytest
from drjit.llvm import Array3f, Bool, Float, UInt32
from jit_checks import compiled_kernels

from cgt_drjit.camera import Camera
from cgt_drjit.mitsuba_scene import ensure_variant
from cgt_drjit.reference import trace_reference
from cgt_drjit.shading import (
    Headlight,
    Light,
    LightError,
    PointLight,
    RectangleLight,
    light_irradiance,
    load_light,
    shade,
)
from cgt_drjit.traversal import NO_HIT, Hits

POINT = {"type": "point", "position": [2.0, -3.0, 3.0], "intensity": [20.0, 10.0, 5.0]}
DIRECTIONAL = {"type": "directional", "direction": [-1.0, 1.0, -1.0], "irradiance": [1, 2, 3]}
RECTANGLE = {
    "type": "rectangle",
    "center": [0.0, 0.0, 1.3],
    "edge_u": [4.0, 0.0, 0.0],
    "edge_v": [0.0, -4.0, 0.0],
    "radiance": [1.0, 0.8, 0.6],
}
ALBEDO = 0.5


_DROP = object()  # _with(..., key=_DROP) removes the key


def _with(base: dict, **changes: object) -> dict:
    out = dict(base)
    for key, value in changes.items():
        if value is _DROP:
            out.pop(key)
        else:
            out[key] = value
    return out


def _a3(x: np.ndarray) -> Array3f:
    return Array3f(*np.ascontiguousarray(np.asarray(x, dtype=np.float32).T))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _np3(c: Array3f) -> np.ndarray:
    return np.stack([c[i].numpy() for i in range(3)], axis=-1).astype(np.float64)


# -- the JSON contract ----------------------------------------------------------------------


@pytest.mark.parametrize("data", [POINT, DIRECTIONAL, RECTANGLE, {"type": "headlight"}])
def test_json_round_trip(data, tmp_path):
    light = Light.from_dict(data, "light.json")
    assert light.to_dict() == {k: (v if k == "type" else [float(x) for x in v])
                               for k, v in data.items()}  # fmt: skip
    assert Light.from_dict(light.to_dict()) == light
    path = tmp_path / "light.json"
    light.save(path)
    assert Light.load(path) == light == load_light(path)
    assert json.loads(path.read_text()) == light.to_dict()


def test_defaults_and_grey_shorthand():
    assert load_light(None) == Headlight()
    light = Light.from_dict({"type": "point", "position": [0, 0, 1], "intensity": 2})
    assert isinstance(light, PointLight) and light.intensity == (2.0, 2.0, 2.0)
    assert PointLight.from_dict(POINT) == Light.from_dict(POINT)
    assert PointLight.from_dict(_with(POINT, type=_DROP)) == Light.from_dict(POINT)


MALFORMED = [
    ([1, 2], "expected a JSON object"),
    ({"position": [0, 0, 0]}, "field 'type' is missing"),
    (_with(POINT, type="spot"), "field 'type' is 'spot'; expected one of"),
    (_with(POINT, postion=[0, 0, 0]), "unknown field(s) ['postion']"),
    (_with(POINT, intensity=_DROP), "missing field(s) ['intensity']"),
    (_with(POINT, position=[0, 0]), "field 'position' has 2 entries"),
    (_with(POINT, position="0 0 0"), "field 'position' is '0 0 0'"),
    (_with(POINT, position=[0, "1", 0]), "field 'position' holds '1'"),
    (_with(POINT, position=[0, True, 0]), "field 'position' holds True"),
    (_with(POINT, position=[0, float("nan"), 0]), "field 'position' holds nan"),
    (_with(POINT, intensity=[1, -1, 1]), "field 'intensity' is [1.0, -1.0, 1.0]"),
    (_with(POINT, intensity=[1, float("inf"), 1]), "field 'intensity' holds inf"),
    (_with(DIRECTIONAL, direction=[0, 0, 0]), "field 'direction' is the zero vector"),
    (_with(DIRECTIONAL, irradiance={"r": 1}), "field 'irradiance' is {'r': 1}"),
    (_with(RECTANGLE, edge_u=[0, 0, 0]), "field 'edge_u' is the zero vector"),
    (_with(RECTANGLE, edge_v=[2, 0, 0]), "'edge_u' [4.0, 0.0, 0.0] and 'edge_v' [2.0, 0.0, 0.0]"),
    (_with(RECTANGLE, radiance=[1, 1]), "field 'radiance' has 2 entries"),
    (_with(RECTANGLE, center=None), "field 'center' is None"),
    ({"type": "headlight", "intensity": 1}, "unknown field(s) ['intensity'] for a headlight"),
]


@pytest.mark.parametrize(("data", "message"), MALFORMED)
def test_malformed_light_names_source_and_field(data, message, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(LightError) as info:
        Light.load(path)
    assert str(info.value).startswith(f"{path}: ")
    assert message in str(info.value)


def test_file_errors(tmp_path):
    with pytest.raises(LightError, match="cannot read light file"):
        Light.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"type": "point",\n "position": [0, 0, 0],,}')
    with pytest.raises(LightError, match=r"bad.json: not valid JSON .* line 2, column"):
        Light.load(bad)
    bad.write_bytes(b"\xff\xfe{}")
    with pytest.raises(LightError, match="not UTF-8"):
        Light.load(bad)
    with pytest.raises(LightError, match="field 'type' is 'point'; expected 'rectangle'"):
        RectangleLight.from_dict(POINT, "x.json")


# -- Mitsuba emitters ---------------------------------------------------------------------


@pytest.mark.parametrize("data", [POINT, DIRECTIONAL, RECTANGLE])
def test_to_mitsuba_loads(data):
    mi = ensure_variant()
    light = Light.from_dict(data)
    scene = mi.load_dict({"type": "scene", "s": {"type": "sphere"}, "light": light.to_mitsuba()})
    assert len(scene.emitters()) == 1
    with pytest.raises(LightError, match="headlight has no Mitsuba emitter"):
        Headlight().to_mitsuba()


def test_rectangle_geometry_matches_mitsuba():
    """Mitsuba's sampled positions, normal and area are those of our (sheared) rectangle."""
    mi = ensure_variant()
    light = RectangleLight(
        center=(1.0, 2.0, 3.0), edge_u=(2.0, 0.5, 0.0), edge_v=(0.0, 1.0, 1.0), radiance=1.0
    )
    shape = mi.load_dict(light.to_mitsuba())
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5], [0.25, 0.75]])
    ps = shape.sample_position(0.0, mi.Point2f(mi.Float(uv[:, 0]), mi.Float(uv[:, 1])))
    p = np.array(ps.p, dtype=np.float64).T
    c, u, v = (np.asarray(a) for a in (light.center, light.edge_u, light.edge_v))
    expected = c + (uv[:, :1] - 0.5) * u + (uv[:, 1:] - 0.5) * v
    np.testing.assert_allclose(p[:4], light.corners(), atol=1e-5)
    np.testing.assert_allclose(p, expected, atol=1e-5)
    normals = np.broadcast_to(np.array(ps.n, dtype=np.float64).T, (6, 3))
    np.testing.assert_allclose(normals, np.broadcast_to(light.normal, (6, 3)), atol=1e-6)
    assert light.normal @ np.cross(u, v) > 0
    assert shape.surface_area()[0] == pytest.approx(light.area, rel=1e-6)


# -- shading ------------------------------------------------------------------------------


def test_headlight_default_is_ambient_plus_cosine():
    rng = np.random.default_rng(0)
    m = 999
    n, d = _unit(rng.normal(size=(m, 3))), _unit(rng.normal(size=(m, 3)))
    ids = np.where(rng.random(m) < 0.7, np.arange(m), NO_HIT).astype(np.uint32)
    hits = Hits(t=Float(rng.random(m)), ids=UInt32(ids), normal=_a3(n))
    base, ambient, background = (0.9, 0.5, 0.2), 0.3, (0.1, 0.2, 0.3)
    ours = _np3(shade(_a3(np.zeros((m, 3))), hits.normal, _a3(d), base, None, ambient,
                      background, hits.hit))  # fmt: skip
    cos = np.abs(np.einsum("ij,ij->i", n, d))
    expected = np.asarray(base)[None] * (ambient + (1 - ambient) * cos)[:, None]
    expected = np.where((ids != NO_HIT)[:, None], expected, np.asarray(background)[None])
    np.testing.assert_allclose(ours, expected, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("data", [POINT, DIRECTIONAL, RECTANGLE, {"type": "headlight"}])
def test_visibility_scales_the_direct_term_and_shading_is_two_sided(data):
    light = Light.from_dict(data)
    points = np.array([[0.3, -0.2, 0.9], [0.0, -0.9, 0.1]])  # on the sphere's upper side
    p, n = _a3(points), _a3(_unit(points))
    d = _a3(_unit(np.array([[0.0, 1.0, -0.2], [0.0, 1.0, 0.0]])))
    color = _a3([[0.5, 0.6, 0.7], [0.2, 0.3, 0.4]])
    args = (light, 0.2, (0, 0, 0), True)
    full = _np3(shade(p, n, d, color, *args))
    dark = _np3(shade(p, n, d, color, *args, visibility=Float(0.0)))
    half = _np3(shade(p, n, d, color, *args, visibility=Float(0.5)))
    np.testing.assert_allclose(dark, 0.2 * _np3(color), rtol=1e-6)
    np.testing.assert_allclose(half, 0.5 * (full + dark), rtol=1e-6)
    assert np.all(full > dark)
    np.testing.assert_allclose(_np3(shade(p, -n, d, color, *args)), full, rtol=1e-6)


def test_shade_rejects_bad_arguments():
    p = _a3([[0.0, 0.0, 0.0]])
    with pytest.raises(TypeError, match="expected a Light"):
        shade(p, p, p, (1, 1, 1), POINT)
    with pytest.raises(ValueError, match="ambient is 1.5"):
        shade(p, p, p, (1, 1, 1), None, 1.5)


def test_rectangle_irradiance_against_quadrature():
    """Exact clipped polygon formula vs a midpoint rule over the rectangle (random normals)."""
    rng = np.random.default_rng(1)
    light = RectangleLight(
        center=(0.3, 0.2, -1.0), edge_u=(2.0, 0.3, 0.0), edge_v=(0.2, 1.5, 0.4), radiance=1.0
    )
    points = rng.normal(size=(64, 3)) * [1.0, 1.0, 0.3] + [0.0, 0.0, 0.5]
    normals = _unit(rng.normal(size=(64, 3)))
    ours = light_irradiance(_a3(points), _a3(normals), light)[0].numpy()
    k = 200
    s = (np.arange(k) + 0.5) / k - 0.5
    a, b = (g.reshape(-1, 1) for g in np.meshgrid(s, s))
    y = np.asarray(light.center) + a * light.edge_u + b * light.edge_v
    ref = np.empty(len(points))
    for i, (p, n) in enumerate(zip(points, normals, strict=True)):
        w = y - p
        d2 = np.einsum("ij,ij->i", w, w)
        w /= np.sqrt(d2)[:, None]
        cos_x = np.maximum(w @ n, 0.0)
        cos_l = np.maximum(-(w @ light.normal), 0.0)
        ref[i] = light.area * np.mean(cos_x * cos_l / d2)
    assert (ref > 0).sum() > 20 and (ref == 0).sum() > 5  # lit, clipped and unlit points
    assert np.abs(ours - ref).max() < 2e-3 * ref.max()


@pytest.mark.parametrize("data", [POINT, DIRECTIONAL, RECTANGLE, {"type": "headlight"}])
def test_moved_light_compiles_nothing(data):
    m = 512
    rng = np.random.default_rng(2)
    p, n, d = (_a3(rng.normal(size=(m, 3))) for _ in range(3))
    color = _a3(rng.random((m, 3)))
    hit = Bool(rng.random(m) < 0.5)
    vis = Float(rng.random(m))
    dr.eval(p, n, d, color, hit, vis)
    light = Light.from_dict(data)
    moved = {k: (v if k == "type" else [float(x) * 1.5 + 0.25 for x in v]) for k, v in data.items()}
    other = Light.from_dict(moved)

    def run(light: Light, ambient: float, background: tuple, base) -> None:
        dr.eval(shade(p, n, d, base, light, ambient, background, hit, vis))

    history, fresh = compiled_kernels(
        lambda: (run(light, 0.1, (1, 1, 1), color), run(light, 0.1, (1, 1, 1), (0.8, 0.8, 0.8))),
        lambda: (run(other, 0.3, (0, 0.5, 1), color), run(other, 0.2, (0, 0, 0), (0.1, 0.2, 0.3))),
    )
    assert len(history) == 2 and fresh == []


# -- agreement with Mitsuba's direct integrator ------------------------------------------

CAMERA = Camera(origin=(0.5, -4.0, 1.5), target=(0, 0, 0), up=(0, 0, 1), fov=35, width=32,
                height=32)  # fmt: skip


def _sphere_scene(emitters: dict, sensor: dict | None = None):
    mi = ensure_variant()
    scene = {
        "type": "scene",
        "integrator": {"type": "direct"},
        "ball": {
            "type": "sphere",
            "center": [0.0, 0.0, 0.0],
            "radius": 1.0,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": ALBEDO}},
        },
        **emitters,
    }
    if sensor is not None:
        scene["sensor"] = sensor
    return mi.load_dict(scene)


def _mitsuba_samples(emitters: dict, o: np.ndarray, d: np.ndarray, spp: int) -> np.ndarray:
    """(M, spp, 3) radiance samples of Mitsuba's direct integrator on our rays."""
    mi = ensure_variant()
    scene = _sphere_scene(emitters)
    m = o.shape[0]
    o32 = np.ascontiguousarray(np.repeat(o, spp, axis=0).T, dtype=np.float32)
    d32 = np.ascontiguousarray(np.repeat(d, spp, axis=0).T, dtype=np.float32)
    ray = mi.Ray3f(mi.Point3f(*map(mi.Float, o32)), mi.Vector3f(*map(mi.Float, d32)))
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(7, m * spp)
    radiance, _, _ = scene.integrator().sample(scene, sampler, ray)
    return np.array(radiance, dtype=np.float64).T.reshape(m, spp, 3)


@pytest.fixture(scope="module")
def sphere_hits() -> dict:
    o, d, _, _ = CAMERA.generate_rays_numpy()
    ref = trace_reference(o, d, (np.zeros((1, 3)), 1.0))
    point = o + np.where(ref.hit, ref.t, 0.0)[:, None] * d
    return {"o": o, "d": d, "hit": ref.hit, "point": point, "normal": ref.normals}


def _ours(h: dict, light: Light, ambient: float = 0.0, background: float = 0.0) -> np.ndarray:
    c = shade(_a3(h["point"]), _a3(h["normal"]), _a3(h["d"]), (ALBEDO,) * 3, light, ambient,
              (background,) * 3, Bool(h["hit"]))  # fmt: skip
    return _np3(c)


@pytest.mark.parametrize("data", [POINT, DIRECTIONAL])
def test_delta_lights_match_mitsuba_on_the_same_rays(data, sphere_hits):
    light = Light.from_dict(data)
    theirs = _mitsuba_samples({"light": light.to_mitsuba()}, sphere_hits["o"], sphere_hits["d"], 1)
    ours = _ours(sphere_hits, light)
    assert sphere_hits["hit"].mean() > 0.3 and ours.mean() > 0.01
    assert np.abs(theirs[:, 0] - ours).mean() / ours.mean() < 1e-5


_RECT_AWAY = _with(RECTANGLE, edge_v=[0.0, 4.0, 0.0])  # faces +z, away from the sphere
_SMALL_RECT = {"type": "rectangle", "center": [1, -2, 2], "edge_u": [0.5, 0, 0],
               "edge_v": [0, 0.3, -0.3], "radiance": [3, 2, 1]}  # fmt: skip


@pytest.mark.parametrize(
    ("data", "environment"),
    [(RECTANGLE, 0.0), (_SMALL_RECT, 0.0), (_RECT_AWAY, 0.0), (POINT, 0.2)],
    ids=["large-rectangle", "small-rectangle", "rectangle-facing-away", "point+ambient"],
)
def test_sampled_lights_match_mitsuba_within_noise(data, environment, sphere_hits):
    """Our exact value vs Mitsuba's estimate: image mean < 1 %, mean z^2 < 1.5."""
    light = Light.from_dict(data)
    emitters = {"light": light.to_mitsuba()}
    if environment:  # our ambient = a constant environment seen without occlusion
        emitters["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": environment}}
    samples = _mitsuba_samples(emitters, sphere_hits["o"], sphere_hits["d"], 256)
    hit = sphere_hits["hit"]
    theirs = samples.mean(axis=1)[hit]
    ours = _ours(sphere_hits, light, environment, environment)[hit]
    if data is _RECT_AWAY:
        assert np.abs(theirs).max() == 0.0 and np.abs(ours).max() == 0.0
        return
    assert abs(theirs.mean() - ours.mean()) < 0.01 * ours.mean()
    std_err = samples.std(axis=1, ddof=1)[hit] / math.sqrt(samples.shape[1])
    noisy = std_err > 0
    assert np.all(np.abs(theirs - ours)[~noisy] < 1e-5)  # unlit rays
    assert np.mean(((theirs - ours)[noisy] / std_err[noisy]) ** 2) < 1.5


def test_point_light_image_matches_a_mitsuba_render(sphere_hits):
    """Sensor render (box filter, 128 spp) vs our pixel-centre shading of the same camera."""
    mi = ensure_variant()
    light = Light.from_dict(POINT)
    scene = _sphere_scene({"light": light.to_mitsuba()}, CAMERA.to_mitsuba(sample_count=128))
    theirs = np.array(mi.render(scene), dtype=np.float64).reshape(-1, 3)
    ours = _ours(sphere_hits, light)
    assert np.abs(theirs - ours).mean() / ours.mean() < 0.02
