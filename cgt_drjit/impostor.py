"""Impostor splatting: every particle drawn as its screen rectangle, exact per pixel.

The GPU method of the paper's Table X (and of OVITO's interactive viewports), rebuilt
as Dr.Jit kernels. Per particle, in the order the paper's GPU pipeline runs it:

1. **Bounding rectangle.** The sphere's conservative projected bounds: for a pinhole
   camera the tangent planes through the eye that contain the image's up (left) axis
   bound its image x (y) range exactly (the silhouette is a conic; solving
   ``|a - u z| = r sqrt(1 + u^2)`` gives both tangents); for an orthographic camera
   ``a +- r``. A sphere wholly behind the image plane through the eye covers nothing; one
   that crosses that plane (or holds the eye) spans the whole image on both axes. The
   radius is enlarged by a relative 1e-5 and the pixel bounds by 0.01 pixel, so float32
   rounding never drops a pixel; a too-large rectangle only costs time.
2. **Fragments.** Every covered pixel whose centre lies in the rectangle is one
   fragment: the ray the camera generates for that pixel (the very same float32 ray,
   gathered from ``Camera.generate_rays("scanline")``) is tested against the sphere with
   the project's robust ray/sphere root (``traversal/intersect.py``).
3. **Nearest hit per pixel**, one of two ways (``mode``):

   * ``"atomic"`` (the default, measured faster: ``experiments/bench_impostor.py``):
     each hit fragment does an atomic minimum (``dr.scatter_reduce(ReduceOp.Min)``,
     which the LLVM backend supports on UInt64) of the packed key
     ``(t bits << 32) | record`` on a UInt64 per pixel. Positive float32 t compare like
     their bit patterns, so the minimum key is the nearest hit (an exact tie goes to the
     lower record). Fragments are expanded from an exclusive prefix sum of the particles'
     pixel counts: a 1 added at each particle's first fragment and an inclusive prefix
     sum of those marks names each fragment's particle.
   * ``"tiles"``: particles are binned into T x T pixel tiles (the same expansion over
     tiles instead of pixels, then a counting sort by tile), and every pixel loops over
     its tile's list keeping the nearest hit (``keep_nearest``, ties to the lower
     record): no atomics, and the lanes of one tile run the same trip count.

Memory: particles are processed in chunks (``chunk`` particles, their fragments at
most ``budget`` at a time: 8 bytes each, 128 MB at the default 2^24), so 1 M particles
at 1024^2 never materialise more than one budget of fragments.

Every kernel takes its array types from ``backend`` (``dr.JitBackend.LLVM`` or
``CUDA``); camera values and chunk offsets enter as opaque variables, so other cameras,
scenes and chunks compile nothing.

=================  =========  ==========  ==================================================
splat() argument   type       default     meaning
=================  =========  ==========  ==================================================
records            Float      --          8 floats per particle (x y z r v0..v3), any order
n                  int        --          particle count
projection         Projection --          the camera's frame (``Projection.from_camera``)
d, o               Array3f    --          the camera's rays per pixel, scanline order;
                                          ``o`` of width 1 for a pinhole camera
mode               str        "atomic"    "atomic" or "tiles" (see above)
tile               int        4           tile edge of the "tiles" mode
ranges             dict       {}          attribute slot -> (lo, hi): range culling
chunk              int        2^22        particles per chunk
budget             int        2^24        fragments expanded at a time (raised to W H)
=================  =========  ==========  ==================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any

import drjit as dr
import numpy as np

from .traversal.hits import NO_HIT
from .traversal.intersect import intersect_sphere, keep_nearest

MODES = ("atomic", "tiles")
DEFAULT_MODE = "atomic"
DEFAULT_TILE = 4
DEFAULT_CHUNK = 1 << 22
DEFAULT_BUDGET = 1 << 24
_R_SLACK = 1e-5  # relative enlargement of every radius for the bounds (float32 rounding)
_PIXEL_SLACK = 0.01  # pixels added to each side of a rectangle
_EMPTY_KEY = 0xFFFFFFFFFFFFFFFF


def array_module(backend: dr.JitBackend = dr.JitBackend.LLVM) -> ModuleType:
    """The Dr.Jit array namespace of a backend (``drjit.llvm`` or ``drjit.cuda``)."""
    if backend == dr.JitBackend.LLVM:
        return dr.llvm
    if backend == dr.JitBackend.CUDA:
        import drjit.cuda

        return drjit.cuda
    raise ValueError(f"impostor: backend {backend!r}; expected LLVM or CUDA")


@dataclass(frozen=True)
class Projection:
    """What the splatter needs of a camera: its frame and pixel mapping (host floats).

    The camera's ray of pixel (x, y) has the image-plane coordinates
    ``u = (W - 2x - 1) scale_x`` along ``left`` and ``v = (H - 2y - 1) scale_y`` along
    ``up`` (``Camera.generate_rays``): for a pinhole camera the direction's slopes
    (``scale = tan_half / size``), for an orthographic one the origin's offset
    (``scale = half_extent / size``).
    """

    eye: tuple[float, float, float]
    left: tuple[float, float, float]
    up: tuple[float, float, float]
    forward: tuple[float, float, float]
    scale_x: float
    scale_y: float
    width: int
    height: int
    orthographic: bool

    @classmethod
    def from_camera(cls, camera: Any) -> Projection:
        left, up, forward = camera.basis()
        half_x, half_y = camera.half_extent() if camera.orthographic else camera.tan_half_fov()
        return cls(tuple(map(float, camera.origin)), tuple(left.tolist()), tuple(up.tolist()),
                   tuple(forward.tolist()), half_x / camera.width, half_y / camera.height,
                   camera.width, camera.height, camera.orthographic)  # fmt: skip


@dataclass
class Splat:
    """Nearest hit per pixel (scanline order): ``t`` (+inf on a miss) and ``record``
    (index into the splatted records, NO_HIT on a miss); ``fragments``: pixels tested
    (mode "atomic") or (tile, particle) pairs listed (mode "tiles")."""

    t: Any
    record: Any
    fragments: int


def splat(
    records: Any,
    n: int,
    projection: Projection,
    d: Any,
    o: Any,
    mode: str = DEFAULT_MODE,
    tile: int = DEFAULT_TILE,
    ranges: dict[int, tuple[float, float]] | None = None,
    chunk: int = DEFAULT_CHUNK,
    budget: int = DEFAULT_BUDGET,
    backend: dr.JitBackend = dr.JitBackend.LLVM,
) -> Splat:
    """Splat ``n`` particles into the image of ``projection`` (module docstring)."""
    check_mode(mode, tile)
    m = array_module(backend)
    w, h = projection.width, projection.height
    if dr.width(d) != w * h:
        raise ValueError(f"impostor: {dr.width(d)} rays for a {w}x{h} image; expected "
                         "one per pixel in scanline order")  # fmt: skip
    budget = max(int(budget), w * h)
    view = _View.make(m, projection, tile if mode == "tiles" else 1)
    if mode == "atomic":
        keys = dr.full(m.UInt64, _EMPTY_KEY, w * h)
        state: Any = keys
    else:
        state = (dr.full(m.Float, dr.inf, w * h), dr.full(m.UInt32, NO_HIT, w * h))
        lanes = _TileLanes.make(m, view, tile)
    fragments = 0
    for p0 in range(0, n, chunk):
        p1 = min(n, p0 + chunk)
        rect = _rectangles(m, records, p0, p1 - p0, view, ranges or {})
        for part in _parts(m, rect, budget):
            fragments += part.total
            if mode == "atomic":
                _splat_atomic(m, records, rect, part, view, d, o, keys)
                dr.eval(keys)
            else:
                state = _splat_tiles(m, records, rect, part, view, lanes, d, o, state)
                dr.eval(state)
    if mode == "atomic":
        t = dr.reinterpret_array(m.Float, m.UInt32(keys >> 32))
        record = m.UInt32(keys & 0xFFFFFFFF)
        hit = record != NO_HIT
        return Splat(dr.select(hit, t, dr.inf), record, fragments)
    return Splat(state[0], state[1], fragments)


# -- camera values as opaque variables ------------------------------------------------------


@dataclass
class _View:
    eye: Any
    left: Any
    up: Any
    forward: Any
    inv_scale_x: Any
    inv_scale_y: Any
    width: Any  # UInt32
    height: Any
    ortho: bool
    cell: int  # pixels a bin's edge (1: pixels, T: tiles)
    cells_x: Any  # bins per row (UInt32)
    cells_y: Any
    n_cells: int

    @classmethod
    def make(cls, m: ModuleType, p: Projection, cell: int) -> _View:
        cells_x, cells_y = -(-p.width // cell), -(-p.height // cell)
        return cls(dr.opaque(m.Array3f, list(p.eye)), dr.opaque(m.Array3f, list(p.left)),
                   dr.opaque(m.Array3f, list(p.up)), dr.opaque(m.Array3f, list(p.forward)),
                   dr.opaque(m.Float, 1.0 / p.scale_x), dr.opaque(m.Float, 1.0 / p.scale_y),
                   dr.opaque(m.UInt32, p.width), dr.opaque(m.UInt32, p.height), p.orthographic,
                   cell, dr.opaque(m.UInt32, cells_x), dr.opaque(m.UInt32, cells_y),
                   cells_x * cells_y)  # fmt: skip


# -- 1. bounding rectangles -----------------------------------------------------------------


@dataclass
class _Rects:
    """Per particle of a chunk: first bin (x0, y0), bins across (nx) and bins covered."""

    p0: Any  # opaque UInt32: the chunk's first particle
    x0: Any
    y0: Any
    nx: Any
    count: Any
    n: int


def _axis_bounds(m: ModuleType, a: Any, z: Any, r: Any, ortho: bool) -> tuple[Any, Any]:
    """[lo, hi] of the image-plane coordinate (slope, or offset when orthographic) that
    rays meeting a sphere can have on one axis; +-inf where the sphere reaches the eye's
    plane (a pinhole camera then sees it towards every side)."""
    if ortho:
        return a - r, a + r
    den = dr.fma(z, z, -r * r)
    s = dr.sqrt(dr.maximum(dr.fma(a, a, den), 0.0))
    bounded = z > r
    lo = (a * z - r * s) / den
    hi = (a * z + r * s) / den
    return dr.select(bounded, lo, -dr.inf), dr.select(bounded, hi, dr.inf)


def _pixel_range(m: ModuleType, lo: Any, hi: Any, inv_scale: Any, size: Any,
                 cell: int) -> tuple[Any, Any]:  # fmt: skip
    """First and count of the bins whose pixel centres (u = (S - 2x - 1) scale) lie in
    [lo, hi]; u falls as x grows. Both UInt32, count 0 where none."""
    s = m.Float(size)
    x_lo = 0.5 * (s - 1.0 - hi * inv_scale) - _PIXEL_SLACK
    x_hi = 0.5 * (s - 1.0 - lo * inv_scale) + _PIXEL_SLACK
    first = dr.clip(dr.ceil(x_lo), 0.0, s)
    last = dr.clip(dr.floor(x_hi), -1.0, s - 1.0)
    first_i, last_i = m.Int32(first), m.Int32(last)
    if cell > 1:  # pixel range -> bin range
        k = dr.opaque(m.Int32, cell)
        empty = last_i < first_i
        first_i, last_i = first_i // k, dr.select(empty, first_i // k - 1, last_i // k)
    return m.UInt32(first_i), m.UInt32(dr.maximum(last_i - first_i + 1, 0))


def _rectangles(m: ModuleType, records: Any, p0: int, n: int, view: _View,
                ranges: dict[int, tuple[float, float]]) -> _Rects:  # fmt: skip
    """Step 1 for particles p0 .. p0 + n - 1, evaluated."""
    first = dr.opaque(m.UInt32, p0)
    index = dr.arange(m.UInt32, n) + first
    sphere = dr.gather(m.Array4f, records, index * 2)
    keep = m.Bool(True)
    for slot, (lo, hi) in sorted(ranges.items()):
        value = dr.gather(m.Float, records, index * 8 + 4 + slot)
        keep &= (value >= dr.opaque(m.Float, lo)) & (value <= dr.opaque(m.Float, hi))
    v = m.Array3f(sphere.x, sphere.y, sphere.z) - view.eye
    r = sphere.w * (1.0 + _R_SLACK) + 1e-7 * dr.norm(v)
    z = dr.dot(v, view.forward)
    u_lo, u_hi = _axis_bounds(m, dr.dot(v, view.left), z, r, view.ortho)
    v_lo, v_hi = _axis_bounds(m, dr.dot(v, view.up), z, r, view.ortho)
    x0, nx = _pixel_range(m, u_lo, u_hi, view.inv_scale_x, view.width, view.cell)
    y0, ny = _pixel_range(m, v_lo, v_hi, view.inv_scale_y, view.height, view.cell)
    count = dr.select(keep & (z + r > 0), nx * ny, 0)
    dr.eval(x0, y0, nx, count)
    return _Rects(first, x0, y0, nx, count, n)


# -- 2. fragments ---------------------------------------------------------------------------


@dataclass
class _Part:
    """Particles [a, b) of a chunk whose fragments are expanded together."""

    a: int
    b: int
    offset: Any  # exclusive prefix sum of the counts of [a, b)
    total: int


def _parts(m: ModuleType, rect: _Rects, budget: int) -> list[_Part]:
    """Split a chunk into runs of particles of at most ``budget`` fragments each."""
    total = int(dr.sum(m.UInt64(rect.count))[0])
    if total == 0:
        return []
    if total <= budget:
        return [_Part(0, rect.n, dr.prefix_sum(rect.count), total)]
    counts = rect.count.numpy().astype(np.int64)  # rare: plan the runs on the host
    ends = np.cumsum(counts)
    parts, a = [], 0
    while a < rect.n:
        base = ends[a - 1] if a else 0
        b = int(np.searchsorted(ends, base + budget, side="right"))
        b = max(b, a + 1)
        idx = dr.arange(m.UInt32, b - a) + dr.opaque(m.UInt32, a)
        part_counts = dr.gather(m.UInt32, rect.count, idx)
        parts.append(_Part(a, b, dr.prefix_sum(part_counts),
                           int(ends[b - 1] - base)))  # fmt: skip
        a = b
    return [p for p in parts if p.total]


def _owners(m: ModuleType, part: _Part) -> Any:
    """Chunk-local particle of every fragment of a part: the largest q with
    offset[q] <= f, as the inclusive prefix sum of a 1 added at each offset[q], q >= 1
    (particles without fragments share their successor's offset and are counted too)."""
    k = part.b - part.a
    marks = dr.zeros(m.UInt32, part.total)
    q = dr.arange(m.UInt32, k)
    dr.scatter_reduce(dr.ReduceOp.Add, marks, m.UInt32(1), part.offset, mode=dr.ReduceMode.Direct,
                      active=
                      (q > 0) & (part.offset < dr.opaque(m.UInt32, part.total)))  # fmt: skip
    return dr.cumsum(marks) + dr.opaque(m.UInt32, part.a)


def _fragment_cells(m: ModuleType, rect: _Rects, part: _Part) -> tuple[Any, Any, Any]:
    """(record, bin x, bin y) of every fragment of a part."""
    owner = _owners(m, part)
    local = dr.arange(m.UInt32, part.total) - dr.gather(
        m.UInt32, part.offset, owner - dr.opaque(m.UInt32, part.a)
    )
    nx = dr.gather(m.UInt32, rect.nx, owner)
    # local // nx through a float reciprocal, corrected by one row either way.
    row = m.Int32(m.Float(local) * dr.rcp(m.Float(nx)))
    col = m.Int32(local) - row * m.Int32(nx)
    row = dr.select(col < 0, row - 1, dr.select(col >= m.Int32(nx), row + 1, row))
    col = m.Int32(local) - row * m.Int32(nx)
    x = dr.gather(m.UInt32, rect.x0, owner) + m.UInt32(col)
    y = dr.gather(m.UInt32, rect.y0, owner) + m.UInt32(row)
    return owner + rect.p0, x, y


def _ray(m: ModuleType, d: Any, o: Any, pixel: Any) -> tuple[Any, Any]:
    direction = dr.gather(m.Array3f, d, pixel)
    origin = o if dr.width(o) == 1 else dr.gather(m.Array3f, o, pixel)
    return origin, direction


# -- 3a. nearest hit by atomic minimum -------------------------------------------------------


def _splat_atomic(m: ModuleType, records: Any, rect: _Rects, part: _Part, view: _View,
                  d: Any, o: Any, keys: Any) -> None:  # fmt: skip
    """Test every fragment's ray and keep the minimum (t, record) key per pixel."""
    record, x, y = _fragment_cells(m, rect, part)
    pixel = y * view.width + x
    sphere = dr.gather(m.Array4f, records, record * 2)
    origin, direction = _ray(m, d, o, pixel)
    hit, t = intersect_sphere(origin, direction, m.Array3f(sphere.x, sphere.y, sphere.z),
                              sphere.w)  # fmt: skip
    key = (m.UInt64(dr.reinterpret_array(m.UInt32, t)) << 32) | m.UInt64(record)
    dr.scatter_reduce(dr.ReduceOp.Min, keys, key, pixel, hit, mode=dr.ReduceMode.Direct)


# -- 3b. nearest hit by tile binning ---------------------------------------------------------


@dataclass
class _TileLanes:
    """One lane per pixel, the T x T pixels of a tile consecutive (row-major tiles)."""

    tile: Any  # UInt32 per lane
    pixel: Any
    valid: Any

    @classmethod
    def make(cls, m: ModuleType, view: _View, t: int) -> _TileLanes:
        lanes = view.n_cells * t * t
        lane = dr.arange(m.UInt32, lanes)
        per_tile = dr.opaque(m.UInt32, t * t)
        size = dr.opaque(m.UInt32, t)
        tile = lane // per_tile
        inside = lane - tile * per_tile
        ty = tile // view.cells_x
        iy = inside // size
        x = (tile - ty * view.cells_x) * size + (inside - iy * size)
        y = ty * size + iy
        valid = (x < view.width) & (y < view.height)
        pixel = dr.minimum(y, view.height - 1) * view.width + dr.minimum(x, view.width - 1)
        dr.eval(tile, pixel, valid)
        return cls(tile, pixel, valid)


def _splat_tiles(m: ModuleType, records: Any, rect: _Rects, part: _Part, view: _View,
                 lanes: _TileLanes, d: Any, o: Any, state: tuple) -> tuple:  # fmt: skip
    """Counting-sort the part's (tile, particle) pairs by tile, then let every pixel test
    its tile's particles; ``state`` is the per-pixel (t, record) so far."""
    record, tx, ty = _fragment_cells(m, rect, part)
    tile = ty * view.cells_x + tx
    counts = dr.zeros(m.UInt32, view.n_cells)
    slot = dr.scatter_inc(counts, tile)
    dr.eval(counts, slot, tile, record)  # the slots in the kernel of the counts
    start = dr.prefix_sum(counts)
    listed = dr.empty(m.UInt32, part.total)
    dr.scatter(listed, record, dr.gather(m.UInt32, start, tile) + slot)
    dr.eval(listed, start, counts)

    t_best, best = state
    origin, direction = _ray(m, d, o, lanes.pixel)
    t0 = dr.gather(m.Float, t_best, lanes.pixel)
    r0 = dr.gather(m.UInt32, best, lanes.pixel)
    first = dr.gather(m.UInt32, start, lanes.tile)
    end = first + dr.gather(m.UInt32, counts, lanes.tile)

    def body(i: Any, t: Any, rec: Any) -> tuple[Any, Any, Any]:
        k = dr.gather(m.UInt32, listed, i)
        sphere = dr.gather(m.Array4f, records, k * 2)
        t, rec = keep_nearest(origin, direction, m.Array3f(sphere.x, sphere.y, sphere.z),
                              sphere.w, k, t, rec, lower_on_tie=True)  # fmt: skip
        return i + 1, t, rec

    _, t, rec = dr.while_loop(state=(first, t0, r0), cond=lambda i, t, rec: i < end,
                              body=body, labels=("i", "t", "rec"))  # fmt: skip
    t_out, rec_out = dr.empty(m.Float, dr.width(t_best)), dr.empty(m.UInt32, dr.width(best))
    dr.scatter(t_out, t, lanes.pixel, lanes.valid)
    dr.scatter(rec_out, rec, lanes.pixel, lanes.valid)
    return t_out, rec_out


def check_mode(mode: str, tile: int) -> None:
    """ValueError naming the bad value (used by Settings)."""
    if mode not in MODES:
        raise ValueError(f"impostor mode is {mode!r}; expected one of {MODES}")
    if not isinstance(tile, int) or isinstance(tile, bool) or not 1 <= tile <= 64:
        raise ValueError(f"impostor tile is {tile!r}; expected an int in 1..64")


def fragment_bytes(budget: int = DEFAULT_BUDGET) -> int:
    """Peak bytes of one budget of expanded fragments (marks + owners, 4 B each)."""
    return 8 * budget
