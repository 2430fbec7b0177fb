"""The project's small JSON files (cameras, lights): reading them, and checking their fields.

Every check takes the error class to raise (``CameraError``, ``LightError``), the source
(file) and the field name, so that a bad value is one line naming all three.
"""

from __future__ import annotations

import json
import math
import operator
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

Vec3 = tuple[float, float, float]


def read_json(path: str | Path, error: type[Exception], what: str) -> Any:
    """The parsed content of a ``what`` file; ``error`` names the path and the problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read {what} file: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise error(f"{path}: {what} file is not UTF-8 text") from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(
            f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})"
        ) from exc


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as indented JSON."""
    Path(path).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def number(value: object, source: str, name: str, error: type[Exception]) -> float:
    """A finite real number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise error(f"{source}: field '{name}' holds {value!r}; expected numbers")
    result = float(value)
    if not math.isfinite(result):
        raise error(f"{source}: field '{name}' holds {value!r}; expected finite numbers")
    return result


def vec3(value: object, source: str, name: str, error: type[Exception]) -> Vec3:
    """A list (or array) of three finite numbers."""
    if isinstance(value, str | bytes | dict) or not isinstance(value, Sequence | np.ndarray):
        raise error(f"{source}: field '{name}' is {value!r}; expected a list of 3 numbers")
    items = list(value)
    if len(items) != 3:
        raise error(
            f"{source}: field '{name}' has {len(items)} entries ({items!r}); expected 3 numbers"
        )
    x, y, z = (number(item, source, name, error) for item in items)
    return x, y, z


def rgb(value: object, source: str, name: str, error: type[Exception]) -> Vec3:
    """Three non-negative numbers; one number means grey."""
    if isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool):
        value = [value] * 3
    colour = vec3(value, source, name, error)
    if min(colour) < 0:
        raise error(f"{source}: field '{name}' is {list(colour)}; expected values >= 0")
    return colour


def positive_int(value: object, source: str, name: str, error: type[Exception]) -> int:
    """An integer > 0 (not a bool, not a float even if whole)."""
    expected = f"{source}: field '{name}' is {value!r}; expected a positive integer"
    if isinstance(value, bool) or isinstance(value, float | np.floating):
        raise error(expected)
    try:
        result = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise error(expected) from None
    if result <= 0:
        raise error(expected)
    return result
