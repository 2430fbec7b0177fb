"""The browser's camera as a :class:`~cgt_drjit.camera.Camera`, and back.

viser reports the page's camera as a pose in OpenCV convention (``wxyz`` rotation of
camera to world, +z forward, +y down), an orbit centre ``look_at``, a vertical field of
view in radians and the canvas aspect. Our camera follows Mitsuba's ``perspective``
sensor: ``up`` is the image's up (-y of the pose), ``fov_axis="y"``, and the image size is
chosen by the server (the longest side is the view's ``size``), never by the page.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..camera import Camera, CameraError
from .state import ViewError

MAX_ASPECT = 8.0  # a canvas wider or taller than 8:1 is clamped


def quaternion_matrix(wxyz: Sequence[float]) -> np.ndarray:
    """The rotation matrix of a (w, x, y, z) quaternion (normalised first)."""
    q = np.asarray(wxyz, dtype=float)
    norm = float(np.linalg.norm(q))
    if q.shape != (4,) or not math.isfinite(norm) or norm < 1e-12:
        raise ViewError(f"camera: rotation {list(q.ravel())!r} is not a unit quaternion")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def image_size(size: int, aspect: float) -> tuple[int, int]:
    """(width, height) whose longer side is ``size`` pixels at the canvas aspect."""
    if not math.isfinite(aspect) or aspect <= 0:
        raise ViewError(f"camera: aspect {aspect!r} is not a positive number")
    aspect = min(max(aspect, 1 / MAX_ASPECT), MAX_ASPECT)
    if aspect >= 1:
        return size, max(1, round(size / aspect))
    return max(1, round(size * aspect)), size


def camera_from_pose(
    wxyz: Sequence[float],
    position: Sequence[float],
    look_at: Sequence[float],
    fov_y: float,
    aspect: float,
    size: int,
) -> Camera:
    """Our camera for a viser pose (``fov_y`` in radians); ViewError if it is not valid."""
    rot = quaternion_matrix(wxyz)
    forward, up = rot[:, 2], -rot[:, 1]
    origin = np.asarray(position, dtype=float)
    distance = float(np.dot(np.asarray(look_at, dtype=float) - origin, forward))
    if not math.isfinite(distance) or distance <= 0:
        distance = 1.0
    width, height = image_size(size, aspect)
    fov = math.degrees(float(fov_y))
    try:
        return Camera(origin=tuple(origin), target=tuple(origin + distance * forward),
                      up=tuple(up), fov=fov, fov_axis="y", width=width, height=height,
                      source="page camera")  # fmt: skip
    except (CameraError, TypeError, ValueError) as exc:
        raise ViewError(str(exc)) from None


def resized(camera: Camera, width: int, height: int) -> Camera:
    """The same view at another image size (the vertical field of view is kept)."""
    return Camera(origin=camera.origin, target=camera.target, up=camera.up,
                  fov=vertical_fov(camera), fov_axis="y", width=width, height=height,
                  source=camera.source)  # fmt: skip


def vertical_fov(camera: Camera) -> float:
    """The camera's vertical field of view in degrees."""
    return math.degrees(2 * math.atan(camera.tan_half_fov()[1]))
