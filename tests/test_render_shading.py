"""render() with colour maps and lights: the image equals shading the same hits by hand,
and changing the colour map, its range or the light's position compiles nothing."""

from __future__ import annotations

import numpy as np
import pytest
from jit_checks import compiled_kernels

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.colormaps import apply_colormap_numpy, colormap
from cgt_drjit.grid import SphereCenterGrid
from cgt_drjit.render import Settings, render
from cgt_drjit.shading import PointLight
from cgt_drjit.traversal import NO_HIT


def scene():
    rng = np.random.default_rng(41)
    pos = rng.random((1500, 3)) * 15
    return ParticleSet(pos, 0.5, {"temperature": pos[:, 2] * 20 + 300, "speed": rng.random(1500)})


def test_colour_by_attribute_through_a_colormap():
    ps = scene()
    grid = SphereCenterGrid.build(ps)
    cam = Camera.auto_frame(*ps.bounds, 48, 40)
    frame = render(grid, cam, Settings(attribute="temperature", colormap="magma",
                                       value_range=(300.0, 600.0), ambient=0.2))  # fmt: skip
    hit = frame.ids != NO_HIT
    assert hit.sum() > 200
    value = ps.attribute("temperature")[frame.ids[hit]]
    albedo = apply_colormap_numpy(value, 300.0, 600.0, colormap("magma"))
    d = _ray_dirs(cam)[hit]
    cos = np.abs(np.einsum("ij,ij->i", frame.normal[hit], d))
    expected = albedo * (0.2 + 0.8 * cos)[:, None]
    np.testing.assert_allclose(frame.rgb[hit], expected, rtol=1e-4, atol=1e-5)
    assert np.all(frame.rgb[~hit] == 1.0)


def test_default_range_is_the_attribute_min_max():
    ps = scene()
    grid = SphereCenterGrid.build(ps)
    cam = Camera.auto_frame(*ps.bounds, 32, 24)
    v = ps.attribute("speed")
    a = render(grid, cam, Settings(attribute="speed"))
    b = render(grid, cam, Settings(attribute="speed", value_range=(float(v.min()), float(v.max()))))
    assert np.array_equal(a.rgb, b.rgb)


def test_unknown_attribute_and_colormap_are_clear_errors():
    ps = scene()
    grid = SphereCenterGrid.build(ps)
    cam = Camera.auto_frame(*ps.bounds, 8, 8)
    with pytest.raises(ValueError, match="no attribute 'pressure'"):
        render(grid, cam, Settings(attribute="pressure"))
    with pytest.raises(ValueError, match="colormap 'rainbowz'"):
        Settings(colormap="rainbowz")


def test_changing_colormap_range_and_light_compiles_nothing():
    ps = scene()
    grid = SphereCenterGrid.build(ps)
    cam = Camera.auto_frame(*ps.bounds, 32, 24)

    near = PointLight(position=(30, 30, 30), intensity=(900, 900, 900))
    far = PointLight(position=(-5, 40, 8), intensity=(50, 90, 20))

    def first():
        render(grid, cam, Settings(attribute="temperature", colormap="viridis", light=near))

    def later():
        render(grid, cam, Settings(attribute="speed", colormap="coolwarm",
                                   value_range=(0.2, 0.4), light=far))  # fmt: skip

    history, fresh = compiled_kernels(first, later)
    assert history and not fresh


def _ray_dirs(cam: Camera) -> np.ndarray:
    _, d, pixel, valid = cam.generate_rays_numpy("scanline")
    out = np.zeros((cam.height * cam.width, 3))
    out[pixel[valid]] = d[valid]
    return out.reshape(cam.height, cam.width, 3)


def test_auto_light_faces_the_data_with_the_stated_solid_angle():
    import drjit as dr
    from drjit.llvm import Array3f

    from cgt_drjit.shading import auto_rectangle_light, light_irradiance

    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([40.0, 20.0, 10.0])
    light = auto_rectangle_light(lo, hi, eye=(100.0, -80.0, 30.0))
    centre = 0.5 * (lo + hi)
    to_light = np.asarray(light.center) - centre
    assert to_light @ np.array([0, 0, 1.0]) > 0  # above the data
    assert to_light @ (np.array([100.0, -80.0, 30.0]) - centre) > 0  # on the eye's side
    normal = np.cross(light.edge_u, light.edge_v)
    assert normal @ to_light < 0  # emits towards the data
    radius = 0.5 * np.linalg.norm(hi - lo)
    area = np.linalg.norm(normal)
    dist2 = to_light @ to_light
    assert area / dist2 == pytest.approx(0.05 * np.pi * radius**2 / dist2, rel=1e-6)
    facing = Array3f(*(float(v) for v in to_light / np.sqrt(dist2)))
    irradiance = light_irradiance(Array3f(*(float(v) for v in centre)), facing, light)
    assert dr.all(dr.abs(irradiance.x - np.pi) < 0.02 * np.pi)


def test_changing_visual_settings_between_frames_compiles_nothing():
    """Every per-frame field (colours, maps, ranges, lights, shadow samples and seed, the
    cull mask) is a kernel input. Fields that choose a kernel (method, packet size, unroll,
    flat, stats, the light's type, range culling on/off, the shadow rays a lane) compile
    once per choice."""
    from cgt_drjit.shading import RectangleLight

    ps = scene()
    grid = SphereCenterGrid.build(ps)
    cam = Camera.auto_frame(*ps.bounds, 32, 24)
    rect = RectangleLight(center=(7, 7, 40), edge_u=(0, 5, 0), edge_v=(5, 0, 0), radiance=(9,) * 3)
    moved = RectangleLight(
        center=(-3, 2, 30), edge_u=(0, 2, 1), edge_v=(3, 0, 0), radiance=(2,) * 3
    )
    first = Settings(packet=4, unroll=2, attribute="temperature", light=rect, shadows=2,
                     cull=(("speed", 0.1, 0.9),))  # fmt: skip
    variations = [
        Settings(
            packet=4,
            unroll=2,
            attribute="speed",
            colormap="gray",
            value_range=(0, 2),
            light=moved,
            shadows=6,  # 36 rays a hit, 4 a lane like shadows=2's (16 would be 8 a lane)
            shadow_seed=3,
            cull=(("temperature", 300, 420),),
            ambient=0.5,
            background=(0, 0, 0),
            culling=False,
        )  # fmt: skip
    ]

    def warm():
        render(grid, cam, first)

    def later():
        for settings in variations:
            render(grid, cam, settings)

    history, fresh = compiled_kernels(warm, later)
    assert history and not fresh, [k["hash"] for k in fresh]
