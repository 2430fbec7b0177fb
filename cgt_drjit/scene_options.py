"""What cgt-render's data and output options do to a scene, apart from the parser.

* which columns to load: the ones ``--attr`` and ``--cull`` name (any numeric column
  of the file, at most 4: the grid's particle record holds 4 attributes), plus the type
  column when radii go by type; with none named, the reader's default choice;
* radii: ``--radius`` (files without a radius column), ``--type-radius``,
  ``--element-radii``, ``--radius-scale``;
* ``--list-columns``: the table of a file's columns;
* why a frame shows nothing, for the warning printed when 0 pixels are hit;
* the default output name and the key (colour bar or type legend) beside the image.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .categories import (
    categories,
    is_categorical,
    parse_type_radius,
    scaled_radii,
    type_attribute,
    with_element_radii,
    with_type_radii,
)
from .particles import MAX_ATTRIBUTES, ParticleSet

SCENE_SUFFIXES = (".gz", ".npz", ".lammpstrj", ".dump", ".lammps", ".xyz", ".extxyz")


def file_attributes(path: str | os.PathLike[str]) -> list[str]:
    """The columns of a scene file that can be loaded as attributes."""
    from .io import scene_columns

    return [name for name, role in scene_columns(path) if role == "attribute"]


def requested_attributes(
    attr: str | None, cull_names: list[str], type_column: str | None
) -> list[str] | None:
    """The attribute columns a command needs, in order and once each (None: the default)."""
    wanted: list[str] = []
    for name in [attr, *cull_names, type_column]:
        if name is not None and name not in wanted:
            wanted.append(name)
    if len(wanted) > MAX_ATTRIBUTES:
        raise ValueError(
            f"--attr/--cull/--type-radius need {len(wanted)} columns {wanted}; at most "
            f"{MAX_ATTRIBUTES} fit a particle's record"
        )
    return wanted or None


def apply_radii(
    particles: ParticleSet,
    type_radius: str | None,
    element_radii: str | None,
    radius_scale: float,
) -> ParticleSet:
    """Per-type radii, element radii, then the scale (each only when asked for)."""
    if type_radius or element_radii:
        name = type_attribute(particles.attribute_names)
        if name is None:
            option = "--type-radius" if type_radius else "--element-radii"
            raise ValueError(
                f"{option}: {particles.source} has no type column (type, or XYZ species); "
                f"its attributes are {list(particles.attribute_names)}"
            )
        if element_radii:
            particles = with_element_radii(particles, name, element_radii)
        if type_radius:
            particles = with_type_radii(particles, name, parse_type_radius(type_radius))
    return scaled_radii(particles, radius_scale)


def columns_table(path: str | os.PathLike[str]) -> str:
    """``--list-columns``: one line a column, with its role."""
    from .io import scene_columns

    rows = scene_columns(path)
    width = max(len(name) for name, _ in rows)
    notes = {
        "attribute": "--attr / --cull",
        "position": "coordinates",
        "radius": "radius",
        "id": "atom id (order)",
        "text": "text, not loadable",
        "vector": "several columns, not loadable",
    }
    lines = [f"{os.fspath(path)}: {len(rows)} columns (first step)"]
    lines += [f"  {name:<{width}}  {notes.get(role, role)}" for name, role in rows]
    return "\n".join(lines)


def default_output(scene: str) -> Path:
    """``SCENE.png`` in the current folder: the file's name without its scene suffixes."""
    name = Path(scene).name or "render"
    while Path(name).suffix.lower() in SCENE_SUFFIXES:
        name = Path(name).stem
    return Path(f"{name or 'render'}.png")


def nothing_hit_reason(particles: ParticleSet, camera, cull) -> str:
    """Why a frame hit no particle, as far as the inputs tell (for a one-line warning)."""
    n = particles.n
    keep = np.ones(n, dtype=bool)
    for name, lo, hi in cull:
        values = particles.attribute(name)
        keep &= (values >= lo) & (values <= hi)
    if cull and not keep.any():
        return f"--cull keeps none of the {n:,} particles"
    r_max = particles.r_max
    lo, hi = particles.center_bounds
    extent = float(np.max(hi - lo))
    eye = np.asarray(camera.origin, dtype=np.float64)
    inside = np.linalg.norm(particles.positions - eye, axis=1) < particles.radii
    if inside.any():
        return (
            f"the camera at {eye.tolist()} lies inside {int(inside.sum()):,} particle(s), "
            "and rays that start inside a sphere do not see it"
        )
    if r_max > 1e6 * max(extent, 1e-30) or r_max > 1e15:
        return (
            f"radii up to {r_max:g} dwarf the data's extent ({extent:g}); float32 cannot "
            "resolve such a scene (check --radius / the radius column's units)"
        )
    if not camera.sees(*particles.bounds):
        return "the data lie outside the camera's view"
    return (
        "the data's bounding box is in view but no ray meets a sphere (check the camera's "
        "origin, target and fov, or try --view)"
    )


def key_strip(particles: ParticleSet, attr: str | None, colormap: str, value_range, height: int):
    """The colour bar or type legend for ``--colorbar`` (RGBA uint8), or None without --attr."""
    from .legend import colorbar_strip, legend_strip

    if attr is None:
        return None
    if is_categorical(particles, attr):
        return legend_strip(height, categories(particles, attr))
    values = particles.attribute(attr)
    lo, hi = value_range if value_range else (float(values.min()), float(values.max()))
    return colorbar_strip(height, colormap, lo, hi, attr)
