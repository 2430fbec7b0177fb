"""Where a camera looks: framing a box automatically, and whether a box is in view.

``CameraFraming`` is the mixin of :class:`cgt_drjit.camera.Camera` holding these jobs, so
that the camera module keeps only the model and its rays: ``Camera.auto_frame`` builds a
camera that sees a box's bounding sphere from named or given angles (``VIEWS``), and
``inside`` / ``behind`` / ``sees`` / ``check_sees`` relate a camera to a box (the CLI's
"nothing would be visible" check). The view test is the conservative corner-versus-plane
test of the frustum (or, orthographic, of the view slab).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import ClassVar, Self

import numpy as np

from .jsonfile import positive_int, vec3

# Named views as (azimuth, elevation) in degrees, with up = +z (as OVITO's viewports):
# top looks down -z with x to the right and y up; front looks along +y (x right, z up);
# side looks along -x from +x (y right, z up); iso is the classic isometric direction.
VIEWS: dict[str, tuple[float, float]] = {
    "top": (-90.0, 90.0),
    "bottom": (90.0, -90.0),
    "front": (-90.0, 0.0),
    "back": (90.0, 0.0),
    "side": (0.0, 0.0),
    "iso": (45.0, math.degrees(math.atan(1 / math.sqrt(2)))),
}


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` scaled to length 1."""
    return v / np.linalg.norm(v)


def _corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    pick = np.array([[i >> k & 1 for k in range(3)] for i in range(8)], dtype=bool)
    return np.where(pick, hi, lo)


class CameraFraming:
    """Auto-framing and visibility of :class:`~cgt_drjit.camera.Camera` (a mixin: it reads
    the camera's ``origin``, ``basis()``, ``orthographic``, ``half_extent()``,
    ``tan_half_fov()`` and ``source``, and raises its ``error`` class on a bad field)."""

    error: ClassVar[type[ValueError]] = ValueError

    @classmethod
    def _box(
        cls, bounds_lo: Sequence[float], bounds_hi: Sequence[float]
    ) -> tuple[np.ndarray, np.ndarray]:
        lo = np.asarray(vec3(bounds_lo, "bounds", "lo", cls.error))
        hi = np.asarray(vec3(bounds_hi, "bounds", "hi", cls.error))
        if np.any(lo > hi):
            raise ValueError(f"bounds: lo {lo.tolist()} exceeds hi {hi.tolist()} on some axis")
        return lo, hi

    def inside(self, bounds_lo: Sequence[float], bounds_hi: Sequence[float]) -> bool:
        """Whether the eye lies inside the closed box [lo, hi] (allowed, but worth reporting)."""
        lo, hi = self._box(bounds_lo, bounds_hi)
        o = np.asarray(self.origin)
        return bool(np.all(lo <= o) and np.all(o <= hi))

    def behind(self, bounds_lo: Sequence[float], bounds_hi: Sequence[float]) -> bool:
        """Whether the whole box lies behind the eye (no point with dot(p - o, forward) > 0)."""
        lo, hi = self._box(bounds_lo, bounds_hi)
        _, _, forward = self.basis()
        return bool(np.all((_corners(lo, hi) - self.origin) @ forward <= 0))

    def sees(self, bounds_lo: Sequence[float], bounds_hi: Sequence[float]) -> bool:
        """False only when the box certainly lies outside the view frustum.

        Conservative (the classic corner-vs-plane test): a box outside the frustum only near
        one of its edges may still count as seen; a visible box never counts as unseen.
        """
        return self._unseen_reason(bounds_lo, bounds_hi) is None

    def check_sees(self, bounds_lo: Sequence[float], bounds_hi: Sequence[float]) -> None:
        """Raise ValueError if the box lies entirely behind the camera or outside its view."""
        reason = self._unseen_reason(bounds_lo, bounds_hi)
        if reason is not None:
            _, _, forward = self.basis()
            raise ValueError(
                f"{self.source}: the data bounds {np.asarray(bounds_lo).tolist()}.."
                f"{np.asarray(bounds_hi).tolist()} lie {reason} (camera at "
                f"{list(self.origin)} looking along {forward.round(6).tolist()}); "
                "nothing would be visible (check origin/target, or use Camera.auto_frame)"
            )

    def _unseen_reason(self, bounds_lo: Sequence[float], bounds_hi: Sequence[float]) -> str | None:
        lo, hi = self._box(bounds_lo, bounds_hi)
        if self.inside(lo, hi):
            return None
        left, up, forward = self.basis()
        v = _corners(lo, hi) - self.origin
        x, y, z = v @ left, v @ up, v @ forward
        if np.all(z <= 0):
            return "entirely behind the camera"
        if self.orthographic:
            hx, hy = self.half_extent()
            tests = (x > hx, -x > hx, y > hy, -y > hy)
        else:
            tan_x, tan_y = self.tan_half_fov()
            tests = (x > tan_x * z, -x > tan_x * z, y > tan_y * z, -y > tan_y * z)
        for outside in tests:
            if np.all(outside):
                return "entirely outside the field of view"
        return None

    # -- auto-framing ----------------------------------------------------------------
    @classmethod
    def auto_frame(
        cls,
        bounds_lo: Sequence[float],
        bounds_hi: Sequence[float],
        width: int,
        height: int,
        fov: float = 40.0,
        azimuth: float = 45.0,
        elevation: float = 30.0,
        up: Sequence[float] = (0.0, 0.0, 1.0),
        margin: float = 1.05,
        projection: str = "perspective",
    ) -> Self:
        """A camera looking at the box centre that sees the box's whole bounding sphere.

        ``fov`` spans the smaller image side (``fov_axis="smaller"``); the eye sits at distance
        ``margin * R / sin(fov / 2)`` from the centre (R = half the box diagonal), hence always
        outside the box. Angles in degrees: ``elevation`` above the plane normal to ``up``;
        ``azimuth`` turns counter-clockwise about ``up`` from the world x axis projected onto
        that plane (world y if up is parallel to x). With up = +z: azimuth 0 looks from +x,
        azimuth 90 from +y. ``elevation`` may be +-90 (straight down or up): the image's up
        is then the limit of what it is just below 90 degrees, the direction away from the
        azimuth (so azimuth -90, elevation 90 shows x to the right and y up); from 89
        degrees on that vector is given explicitly as ``up``, the same frame look_at makes.
        ``projection="orthographic"`` frames the bounding sphere with ``view_height``
        instead (the eye in front of the data at the same distance rule).
        """
        lo, hi = cls._box(bounds_lo, bounds_hi)
        if not (0.0 < float(fov) < 180.0):
            raise ValueError(f"auto_frame: fov is {fov!r}; expected degrees in (0, 180)")
        if not (-90.0 <= float(elevation) <= 90.0):
            raise ValueError(f"auto_frame: elevation is {elevation!r}; expected [-90, 90] degrees")
        if not (math.isfinite(float(azimuth)) and float(margin) >= 1.0):
            raise ValueError(f"auto_frame: azimuth {azimuth!r} must be finite, margin >= 1")
        e_up = np.asarray(vec3(up, "auto_frame", "up", cls.error))
        if np.linalg.norm(e_up) == 0:
            raise ValueError("auto_frame: up is the zero vector")
        e_up = unit(e_up)
        ref = np.array([1.0, 0.0, 0.0])
        if np.linalg.norm(np.cross(ref, e_up)) < 1e-3:
            ref = np.array([0.0, 1.0, 0.0])
        e1 = unit(ref - (ref @ e_up) * e_up)
        e2 = np.cross(e_up, e1)
        az, el = math.radians(azimuth), math.radians(elevation)
        across = math.cos(az) * e1 + math.sin(az) * e2
        towards_eye = math.cos(el) * across + math.sin(el) * e_up
        # The image's up: world up projected on the image plane; near the poles (where that
        # projection vanishes) the continuous limit, cos(el) up - sin(el) across.
        cam_up = (
            e_up if abs(float(elevation)) < 89.0 else math.cos(el) * e_up - math.sin(el) * across
        )
        centre = 0.5 * (lo + hi)
        radius = 0.5 * float(np.linalg.norm(hi - lo))
        radius = max(radius, 1e-6 * max(1.0, float(np.abs(centre).max())))
        distance = float(margin) * radius / math.sin(math.radians(fov) / 2)
        origin = centre + distance * towards_eye
        view_height = None
        if projection == "orthographic":
            w, h = (
                positive_int(width, "auto_frame", "width", cls.error),
                positive_int(height, "auto_frame", "height", cls.error),
            )
            view_height = 2.0 * float(margin) * radius * max(1.0, h / w)
        return cls(
            origin=tuple(origin.tolist()),
            target=tuple(centre.tolist()),
            up=tuple(np.asarray(cam_up, dtype=np.float64).tolist()),
            fov=float(fov),
            fov_axis="smaller",
            width=width,
            height=height,
            source="auto-framed camera",
            projection=projection,
            view_height=view_height,
        )

    @classmethod
    def view_angles(cls, view: str) -> tuple[float, float]:
        """(azimuth, elevation) of a named view: top, bottom, front, back, side, iso."""
        try:
            return VIEWS[view.lower()]
        except KeyError:
            raise ValueError(f"view {view!r}: expected one of {list(VIEWS)}") from None
