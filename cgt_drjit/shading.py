"""Lights (the light JSON contract) and Lambertian shading of hit points in Dr.Jit.

Light types, each one-to-one with a Mitsuba 3 emitter so that the same JSON drives the
reference render (``Light.to_mitsuba``):

==============  ===========================================  =================================
type            fields                                       Mitsuba 3
==============  ===========================================  =================================
headlight       (none; the default, a light at the eye)      none (not radiometric)
point           position, intensity RGB (W/sr)               ``point``
directional     direction (of travel), irradiance RGB        ``directional``
rectangle       center, edge_u, edge_v, radiance RGB         ``rectangle`` shape + ``area``;
                (one-sided, emits towards cross(u, v))       corners center +- u/2 +- v/2
==============  ===========================================  =================================

An RGB field may also be one number (grey); a light file may say ``{"type": "headlight"}``
(no file means the same). Shading (:func:`shade`) is Lambertian with
albedo ``base_color``:

* headlight: ``albedo (ambient + (1 - ambient) |n . d|)`` (the renderer's default look);
* other lights: ``albedo ambient + visibility albedo / pi E`` with E the irradiance from the
  light: ``I cos / dist^2`` (point), ``E cos`` (directional), ``L`` times the projected
  solid angle of the rectangle clipped to the horizon (rectangle, exact, unshadowed).
  This is Mitsuba's ``diffuse`` BSDF under the same emitter; ``ambient`` acts as a
  ``constant`` environment of that radiance seen without occlusion. The surface is
  two-sided: the normal is turned towards the viewer (Mitsuba shades the inside of a
  sphere black, which only matters for an eye inside a particle).

``visibility`` (shadow rays, in [0, 1]) scales the direct term. For a rectangle light it
should be the fraction of the light's unshadowed contribution that is visible (samples
weighted by ``cos_x cos_l / dist^2``), so that the product converges to Mitsuba's
``direct`` integrator. ``ambient_occlusion`` (AO rays, ``cgt_drjit.ambient_occlusion``, in
[0, 1]) scales the ambient term. Every light parameter, ``ambient`` and ``background`` enter the
kernel as opaque variables: a moved or re-coloured light compiles nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from functools import partial
from pathlib import Path
from typing import Any, ClassVar

import drjit as dr
import numpy as np
from drjit.llvm import Array3f, Bool, Float

from . import jsonfile
from .jsonfile import Vec3, read_json, write_json

LIGHT_TYPES = ("headlight", "point", "directional", "rectangle")
_PARALLEL_EPS = 1e-9  # |u x v| / (|u| |v|) below which a rectangle is degenerate


class LightError(ValueError):
    """Invalid light; the message names the source (file) and the field."""


# The shared JSON-field checks (cgt_drjit.jsonfile), raising LightError.
_vec3 = partial(jsonfile.vec3, error=LightError)
_rgb = partial(jsonfile.rgb, error=LightError)


def _nonzero(v: Vec3, source: str, name: str) -> None:
    if not any(v):
        raise LightError(f"{source}: field '{name}' is the zero vector")


@dataclass(frozen=True)
class Light:
    """Base of the light types; ``Light.from_dict`` / ``Light.load`` pick the type by name.

    A light's fields are 3-vectors, then its RGB colour (intensity, irradiance, radiance).
    """

    type: ClassVar[str] = ""
    source: str = field(default="<memory>", compare=False, repr=False, kw_only=True)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The JSON fields besides ``type``."""
        return tuple(f.name for f in fields(cls) if f.name != "source")

    def to_dict(self) -> dict[str, Any]:
        """The JSON object: ``type`` and every field (vectors as lists)."""
        out: dict[str, Any] = {"type": self.type}
        for name in self.field_names():
            out[name] = list(getattr(self, name))
        return out

    @classmethod
    def from_dict(cls, data: object, source: str = "<dict>") -> Light:
        """Build the light a JSON object describes (``type`` names the class).

        On a subclass (``PointLight.from_dict``) ``type`` may be left out and must match.
        """
        if not isinstance(data, dict):
            raise LightError(
                f"{source}: expected a JSON object with a 'type' field, got {type(data).__name__}"
            )
        kind = data.get("type", None if cls is Light else cls.type)
        classes = {c.type: c for c in (Headlight, PointLight, DirectionalLight, RectangleLight)}
        if kind not in classes:
            what = "missing" if "type" not in data else f"{kind!r}"
            raise LightError(f"{source}: field 'type' is {what}; expected one of {list(classes)}")
        light_cls = classes[kind]
        if cls is not Light and light_cls is not cls:
            raise LightError(f"{source}: field 'type' is {kind!r}; expected {cls.type!r}")
        names = light_cls.field_names()
        unknown = sorted(set(data) - {"type", *names})  # catches misspelt fields
        if unknown:
            raise LightError(
                f"{source}: unknown field(s) {unknown} for a {kind} light; "
                f"its fields are {['type', *names]}"
            )
        missing = [name for name in names if name not in data]
        if missing:
            raise LightError(f"{source}: missing field(s) {missing} for a {kind} light")
        return light_cls(**{name: data[name] for name in names}, source=source)

    @classmethod
    def load(cls, path: str | Path) -> Light:
        """Read a light JSON file; errors name the file and the field."""
        data = read_json(path, LightError, "light")
        return cls.from_dict(data, source=str(path))

    def save(self, path: str | Path) -> None:
        """Write the light as JSON (the schema of to_dict)."""
        write_json(path, self.to_dict())

    def __post_init__(self) -> None:
        """Validate and normalise the fields: 3-vectors, and the RGB colour (the last field),
        stored as float triples (subclasses add their own checks after this)."""
        names = self.field_names()
        for name in names:
            check = _rgb if name == names[-1] else _vec3
            object.__setattr__(self, name, check(getattr(self, name), self.source, name))

    def to_mitsuba(self) -> dict[str, Any]:
        """The matching Mitsuba 3 scene entry (an emitter, or an emitting shape); by default
        the emitter of this ``type`` with the light's fields (the colour as an RGB)."""
        entry: dict[str, Any] = {"type": self.type}
        names = self.field_names()
        for name in names:
            value = list(getattr(self, name))
            entry[name] = {"type": "rgb", "value": value} if name == names[-1] else value
        return entry


@dataclass(frozen=True)
class Headlight(Light):
    """A light at the eye: ambient + (1 - ambient) |cos| (no physical counterpart)."""

    type: ClassVar[str] = "headlight"

    def to_mitsuba(self) -> dict[str, Any]:
        raise LightError(
            f"{self.source}: a headlight has no Mitsuba emitter; use a point light at the "
            "camera origin for a physically based comparison"
        )


@dataclass(frozen=True)
class PointLight(Light):
    """An isotropic point light of ``intensity`` (W/sr per channel) at ``position``."""

    type: ClassVar[str] = "point"
    position: Vec3
    intensity: Vec3


@dataclass(frozen=True)
class DirectionalLight(Light):
    """A distant light travelling along ``direction`` with ``irradiance`` (W/m^2)."""

    type: ClassVar[str] = "directional"
    direction: Vec3
    irradiance: Vec3

    def __post_init__(self) -> None:
        super().__post_init__()
        _nonzero(self.direction, self.source, "direction")

    def towards_light(self) -> np.ndarray:
        """Unit vector from a surface towards the light (minus the travel direction)."""
        d = np.asarray(self.direction, dtype=np.float64)
        return -d / np.linalg.norm(d)


@dataclass(frozen=True)
class RectangleLight(Light):
    """A one-sided parallelogram emitter: corners center +- edge_u/2 +- edge_v/2."""

    type: ClassVar[str] = "rectangle"
    center: Vec3
    edge_u: Vec3
    edge_v: Vec3
    radiance: Vec3

    def __post_init__(self) -> None:
        super().__post_init__()
        src, edge_u, edge_v = self.source, self.edge_u, self.edge_v
        _nonzero(edge_u, src, "edge_u")
        _nonzero(edge_v, src, "edge_v")
        sine = np.linalg.norm(np.cross(edge_u, edge_v)) / (
            np.linalg.norm(edge_u) * np.linalg.norm(edge_v)
        )
        if not sine > _PARALLEL_EPS:
            raise LightError(
                f"{src}: fields 'edge_u' {list(edge_u)} and 'edge_v' {list(edge_v)} are "
                "parallel: the rectangle has no area"
            )

    @property
    def normal(self) -> np.ndarray:
        """Unit emission direction, normalize(cross(edge_u, edge_v))."""
        n = np.cross(self.edge_u, self.edge_v)
        return n / np.linalg.norm(n)

    @property
    def area(self) -> float:
        """|edge_u x edge_v|."""
        return float(np.linalg.norm(np.cross(self.edge_u, self.edge_v)))

    def corners(self) -> np.ndarray:
        """(4, 3) float64 corners, counter-clockwise seen from the emitting side."""
        c, u, v = (np.asarray(a, dtype=np.float64) for a in (self.center, self.edge_u, self.edge_v))
        return np.stack(
            [c - u / 2 - v / 2, c + u / 2 - v / 2, c + u / 2 + v / 2, c - u / 2 + v / 2]
        )

    def to_world(self) -> np.ndarray:
        """4x4 map of Mitsuba's rectangle ([-1, 1]^2 at z = 0, normal +z) onto this one."""
        m = np.eye(4)
        m[:3, 0] = np.asarray(self.edge_u) / 2
        m[:3, 1] = np.asarray(self.edge_v) / 2
        m[:3, 2] = self.normal
        m[:3, 3] = self.center
        return m

    def to_mitsuba(self) -> dict[str, Any]:
        from .mitsuba_scene import ensure_variant

        mi = ensure_variant()
        return {
            "type": "rectangle",
            "to_world": mi.ScalarTransform4f(self.to_world().tolist()),
            "emitter": {"type": "area", "radiance": {"type": "rgb", "value": list(self.radiance)}},
        }


def auto_rectangle_light(
    bounds_lo: Sequence[float],
    bounds_hi: Sequence[float],
    eye: Sequence[float],
    up: Sequence[float] = (0.0, 0.0, 1.0),
    fraction: float = 0.05,
) -> RectangleLight:
    """A square area light above the data, on the eye's side, facing the data's centre.

    It sits two bounding-sphere diameters from the centre, 60 degrees above the plane
    normal to ``up`` in the eye's direction, and its solid angle seen from the centre is
    ``fraction`` of the solid angle the data's bounding sphere subtends from the light
    (the paper's Table IX uses 5 %). Its radiance gives an irradiance of about pi at the
    centre, so a lit surface shows about its albedo.
    """
    lo, hi = np.asarray(bounds_lo, float), np.asarray(bounds_hi, float)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
    up_v = np.asarray(up, float) / np.linalg.norm(up)
    view = np.asarray(eye, float) - centre
    flat = view - up_v * (view @ up_v)
    if np.linalg.norm(flat) < 1e-9 * radius:
        flat = np.cross(up_v, [1.0, 0.0, 0.0] if abs(up_v[0]) < 0.9 else [0.0, 1.0, 0.0])
    flat /= np.linalg.norm(flat)
    elevation = math.radians(60.0)
    direction = math.cos(elevation) * flat + math.sin(elevation) * up_v
    distance = 4.0 * radius
    position = centre + distance * direction
    side = math.sqrt(fraction * math.pi) * radius  # a^2 / D^2 = fraction * pi R^2 / D^2
    edge_u = np.cross(direction, up_v if abs(direction @ up_v) < 0.99 else flat)
    edge_u *= side / np.linalg.norm(edge_u)
    edge_v = np.cross(edge_u, direction)
    edge_v *= side / np.linalg.norm(edge_v)
    if np.cross(edge_u, edge_v) @ direction > 0:  # emit towards the data (-direction)
        edge_u, edge_v = edge_v, edge_u
    solid_angle = side * side / (distance * distance)
    radiance = math.pi / solid_angle
    return RectangleLight(center=tuple(position), edge_u=tuple(edge_u), edge_v=tuple(edge_v),
                          radiance=(radiance,) * 3, source="auto")  # fmt: skip


def load_light(path: str | Path | None) -> Light:
    """The light of a JSON file; no file means the headlight."""
    return Headlight() if path is None else Light.load(path)


# -- shading ------------------------------------------------------------------------------


def shade(
    hit_point: Array3f,
    normal: Array3f,
    view_dir: Array3f,
    base_color: Array3f | Sequence[float],
    light: Light | None = None,
    ambient: float = 0.15,
    background: Sequence[float] = (1.0, 1.0, 1.0),
    hit_mask: Bool | bool = True,
    visibility: Float | None = None,
    ambient_occlusion: Float | None = None,
) -> Array3f:
    """Linear RGB of every ray: Lambertian under ``light`` (None = headlight), see module.

    ``view_dir`` is the unit ray direction (eye towards the hit), ``normal`` the unit
    outward normal, ``base_color`` the albedo per ray (or one RGB). Rays outside
    ``hit_mask`` get ``background``. ``ambient_occlusion`` (in [0, 1]) scales the ambient
    term: colour x (ambient x AO + direct x visibility).
    """
    light = Headlight() if light is None else light
    if not isinstance(light, Light):
        raise TypeError(f"shade: light is {type(light).__name__}; expected a Light")
    if not 0.0 <= float(ambient) <= 1.0:
        raise ValueError(f"shade: ambient is {ambient}; expected 0..1")
    base = base_color if isinstance(base_color, Array3f) else dr.opaque(Array3f, base_color)
    amb = dr.opaque(Float, float(ambient))
    amb_term = amb if ambient_occlusion is None else amb * ambient_occlusion
    back = dr.opaque(Array3f, [float(c) for c in background])
    if isinstance(light, Headlight):
        cos = dr.abs(dr.dot(normal, view_dir))
        if visibility is not None:
            cos = cos * visibility
        lit = base * dr.fma(1.0 - amb, cos, amb_term)
        return dr.select(hit_mask, lit, back)
    facing = dr.select(dr.dot(normal, view_dir) > 0, -normal, normal)
    irradiance = light_irradiance(hit_point, facing, light)
    if visibility is not None:
        irradiance = irradiance * visibility
    lit = base * dr.fma(irradiance, 1.0 / math.pi, amb_term)
    return dr.select(hit_mask, lit, back)


def light_irradiance(point: Array3f, normal: Array3f, light: Light) -> Array3f:
    """Unshadowed irradiance (RGB) that ``light`` casts on a surface with unit ``normal``."""
    if isinstance(light, PointLight):
        to_light = dr.opaque(Array3f, list(light.position)) - point
        dist2 = dr.squared_norm(to_light)
        cos_over_d3 = dr.dot(normal, to_light) / (dist2 * dr.sqrt(dist2))
        factor = dr.select((cos_over_d3 > 0) & (dist2 > 0), cos_over_d3, 0.0)
        return dr.opaque(Array3f, list(light.intensity)) * factor
    if isinstance(light, DirectionalLight):
        cos = dr.dot(normal, dr.opaque(Array3f, light.towards_light().tolist()))
        return dr.opaque(Array3f, list(light.irradiance)) * dr.select(cos > 0, cos, 0.0)
    if isinstance(light, RectangleLight):
        corners = [dr.opaque(Array3f, c.tolist()) for c in light.corners()]
        emit_normal = dr.opaque(Array3f, light.normal.tolist())
        front = dr.dot(point - corners[0], emit_normal) > 0  # one-sided emitter
        solid = projected_solid_angle(point, normal, corners)
        return dr.opaque(Array3f, list(light.radiance)) * dr.select(front, solid, 0.0)
    raise TypeError(f"light_irradiance: no irradiance for a {type(light).__name__}")


def projected_solid_angle(point: Array3f, normal: Array3f, corners: Sequence[Array3f]) -> Float:
    """Integral of max(cos, 0) over the solid angle a convex polygon subtends at ``point``.

    Lambert's polygon formula, 1/2 sum_i angle_i (n . unit(v_{i+1} x v_i)), on the
    polygon clipped to the hemisphere above ``normal`` (Sutherland-Hodgman in unrolled
    form: every edge keeps its part above the horizon, and the horizon edge from the exit
    to the entry point closes it). ``corners`` go counter-clockwise seen from ``point``.
    """
    rel = [c - point for c in corners]
    height = [dr.dot(normal, r) for r in rel]
    total = Float(0.0)
    exit_point = Array3f(0.0)
    entry_point = Array3f(0.0)
    clipped = Bool(False)
    count = len(rel)
    for k in range(count):
        a, b = rel[k], rel[(k + 1) % count]
        ha, hb = height[k], height[(k + 1) % count]
        a_up, b_up = ha >= 0, hb >= 0
        crossing = dr.fma(b - a, ha / (ha - hb), a)  # used only where the signs differ
        start = dr.select(a_up, a, crossing)
        end = dr.select(b_up, b, crossing)
        total += dr.select(a_up | b_up, _edge_term(start, end, normal), 0.0)
        leaves = a_up & ~b_up
        exit_point = dr.select(leaves, crossing, exit_point)
        entry_point = dr.select(~a_up & b_up, crossing, entry_point)
        clipped |= leaves
    total += dr.select(clipped, _edge_term(exit_point, entry_point, normal), 0.0)
    return 0.5 * total


def _edge_term(a: Array3f, b: Array3f, normal: Array3f) -> Float:
    """angle(a, b) (n . unit(b x a)), robust for short edges (0 for a degenerate one)."""
    c = dr.cross(b, a)
    sine = dr.norm(c)
    angle = dr.atan2(sine, dr.dot(a, b))
    return dr.select(sine > 0, angle / sine, 0.0) * dr.dot(normal, c)
