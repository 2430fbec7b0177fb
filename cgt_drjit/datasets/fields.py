"""Small float32 field helpers of the dataset analogs' attributes: Gaussians, noise, columns."""

from __future__ import annotations

import math

import numpy as np

from .lattice import F32


def _gauss(x: np.ndarray, w: float) -> np.ndarray:
    """exp(-(x/w)^2) in float32."""
    y = x * F32(1.0 / w)
    y *= y
    np.negative(y, out=y)
    return np.exp(y, out=y)


def _cols(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return pos[:, 0], pos[:, 1], pos[:, 2]


def _stack(*columns: np.ndarray) -> np.ndarray:
    return np.stack([np.asarray(c, F32) for c in columns], axis=1)


class _Noise:
    """A smooth random field: unit-variance sum of random-direction sinusoids (seeded)."""

    def __init__(self, rng: np.random.Generator, terms: int, wl_min: float, wl_max: float) -> None:
        d = rng.normal(size=(terms, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        wl = np.exp(rng.uniform(math.log(wl_min), math.log(wl_max), terms))
        amp = np.sqrt(wl / wl_max)
        self.k = [tuple(float(c) for c in row) for row in d * (2.0 * math.pi / wl)[:, None]]
        self.phase = [float(p) for p in rng.uniform(0.0, 2.0 * math.pi, terms)]
        norm = math.sqrt(0.5 * float((amp**2).sum()))
        self.amp = [float(a) / norm for a in amp]

    def __call__(self, x: np.ndarray, y: np.ndarray, z: np.ndarray | float) -> np.ndarray:
        out = None
        for (kx, ky, kz), ph, a in zip(self.k, self.phase, self.amp, strict=True):
            arg = x * F32(kx) + y * F32(ky) + (z * F32(kz) + F32(ph))
            term = np.sin(arg, out=arg) if isinstance(arg, np.ndarray) else np.sin(arg)
            term *= F32(a)
            out = term if out is None else out + term
        return out
