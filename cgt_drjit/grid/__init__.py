"""Acceleration grids over particles: the paper's sphere-center grid and the standard grid."""

from .layout import DEFAULT_LAMBDA, DEFAULT_MACROCELL, GridLayout, resolution
from .macrocells import Macrocells
from .sphere_center import SphereCenterGrid
from .standard import StandardGrid

__all__ = [
    "DEFAULT_LAMBDA",
    "DEFAULT_MACROCELL",
    "GridLayout",
    "Macrocells",
    "SphereCenterGrid",
    "StandardGrid",
    "resolution",
]
