"""The one entry point: ``render(grid, camera, settings[, previous]) -> Frame``.

It ties a grid, a camera and a Settings together: primary rays in tile
order, the chosen traversal, shading, and the scatter of every lane into the
image. All per-frame values reach the kernels as opaque variables, so a new
camera or new settings compile nothing.

=================  ======  ========  ===================================================
Settings           type    default   meaning
=================  ======  ========  ===================================================
method             str     "cgt"     "cgt" (sphere-center grid), "standard" (CGT over the
                                     standard grid), "single" (per-ray 3D-DDA) or
                                     "impostor" (screen-space splatting of each sphere's
                                     projected rectangle, exact per pixel: impostor.py;
                                     its shadow and AO rays use the grid's CGT)
splat_mode         str     "atomic"  impostor nearest hit: "atomic" (minimum of a packed
                                     (t, record) key per pixel) or "tiles" (binning)
splat_tile         int     4         tile edge of splat_mode "tiles"
packet             int     2         packet edge P (P x P rays share a frustum)
unroll             int     2         kernel mapping: U x U rays unrolled in each lane (U
                                     divides P); 1 = one lane per ray. 2 x 2 packets, each
                                     unrolled in one lane, were fastest in the traversal
                                     benchmark (paper_tables/bench_traversal.md)
flat               bool    False     one flat traversal loop instead of nested loops
pair_gathers       bool    None      read cell starts, macrocell counts and references in
                                     pairs (traversal/index_gather.py); None: this
                                     machine's measured default (on for AMD AVX2 CPUs)
run_macrocells     bool    False     CGT: cut each row of a slice's cells at macrocell
                                     bounds and pass over empty macrocells (and those
                                     whose attributes miss the ``cull`` ranges); off, a
                                     row is one run and such space is passed over slab by
                                     slab, faster in bench_traversal and bench_features
frozen             bool    True      replay the traversal's recorded kernels instead of
                                     tracing its Python code every frame
                                     (traversal/frozen.py; statistics are never frozen,
                                     shadow and AO rays are traced: hit_rays.py)
lane_order         str     "tile"    "tile": packets in screen-tile order; "work": packets
                                     sorted by the work they took in the ``previous``
                                     frame, within patches of the image, so that the
                                     lanes of a SIMD vector finish together
                                     (traversal/work_order.py; a frame without a
                                     previous one of the same layout keeps tile order)
cull               tuple   ()        run-time parameter range culling: (name, lo, hi) per
                                     attribute (at most 4); particles outside are not shown
range_macrocells   bool    True      range culling also skips whole slabs of macrocells
                                     (and with ``run_macrocells`` single macrocells) by
                                     their attribute min/max (False: particle by particle
                                     only)
culling            bool    True      sphere/frustum cull mask
stats              bool    False     collect traversal statistics (a separate kernel)
base_color         RGB     0.8 grey  colour of every particle (without ``attribute``)
attribute          str     None      colour particles by this attribute ...
colormap           str     viridis   ... through this colour map (cgt_drjit.colormaps) ...
value_range        (lo,hi) None      ... over this range (default: the attribute's min/max)
palette            tuple   None      categorical colours (linear RGB) instead of the map:
                                     value v gets entry (v - lo) mod K (cgt_drjit.categories)
light              Light   None      headlight (None), or a point / directional / rectangle
                                     light (cgt_drjit.shading; JSON as in the contract)
shadows            int     0         0: none; n >= 1: shadow rays per hit, n x n stratified
                                     samples of a rectangle light (1: its centre), one ray
                                     for a point or directional light (cgt_drjit.shadows)
shadow_seed        int     0         jitter of the rectangle light's samples
shadow_lane_rays   int     8         shadow rays a Dr.Jit lane traces at most (1, 4 or 8;
                                     8 where the rays a hit are a multiple of 8, else 4:
                                     cgt_drjit.shadows); 8 was faster on 3 of 4
                                     datasets at 4x4 samples and on both tried at 8x8
ao                 int     0         0: no ambient occlusion; n >= 1: n x n cosine-weighted
                                     AO rays per hit and sample set, any hit within
                                     ao_distance (cgt_drjit.ambient_occlusion); the ambient
                                     term is scaled by the unoccluded fraction
ao_distance        float   None      reach D of the AO rays (None: 4 mean radii)
ao_sets            int     1         AO sample sets traced per frame (n x n rays each)
ao_set             int     0         index of the frame's first AO sample set (progressive
                                     frames use 0, 1, 2, ...: AOAccumulator)
ao_method          str     "auto"    how AO rays are traced: "lists" (each hit's nearby
                                     spheres listed once, then its rays against them;
                                     sphere-center grid), "cgt" (a CGT packet a ray) or
                                     "auto" (lists from 2x2 rays a hit up to D = 6 r_max,
                                     where they were faster); the same AO each way
ambient            float   0.15      ambient term
background         RGB     white     colour of pixels that hit nothing
=================  ======  ========  ===================================================

Example::

    grid = SphereCenterGrid.build(particles)
    frame = render(grid, Camera.auto_frame(*particles.bounds, 512, 512), Settings(packet=8))
    write_png("out.png", frame.rgb)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import drjit as dr
import numpy as np
from drjit.llvm import Array3f, Array4f, Float, Int32, UInt32

from .ambient_occlusion import (
    AO_METHOD,
    AO_METHODS,
    ambient_occlusion,
    check_ao,
    default_ao_distance,
)
from .camera import Camera
from .colormaps import apply_colormap, colormap, colormap_names, lut_to_drjit
from .grid import SphereCenterGrid, StandardGrid
from .hit_rays import LANE_RAYS
from .impostor import DEFAULT_MODE, DEFAULT_TILE, Projection, check_mode, splat
from .shading import Headlight, Light, shade
from .shadows import shadow_visibility
from .traversal import NO_HIT, Hits, trace_cgt, trace_single_ray
from .traversal.frozen import trace_cgt_frozen, trace_single_ray_frozen
from .traversal.hits import finish_hits
from .traversal.work_order import PacketWork, packet_order, packet_work

METHODS = ("cgt", "standard", "single", "impostor")
LANE_ORDERS = ("tile", "work")


@dataclass
class Settings:
    """Every per-frame choice of a render (see the module docstring for the table)."""

    method: str = "cgt"
    packet: int = 2
    unroll: int = 2
    flat: bool = False
    pair_gathers: bool | None = None
    run_macrocells: bool = False
    frozen: bool = True
    lane_order: str = "tile"
    cull: tuple[tuple[str, float, float], ...] = ()
    range_macrocells: bool = True
    culling: bool = True
    stats: bool = False
    base_color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    attribute: str | None = None
    colormap: str = "viridis"
    value_range: tuple[float, float] | None = None
    palette: tuple[tuple[float, float, float], ...] | None = None
    light: Light | None = None
    shadows: int = 0
    shadow_seed: int = 0
    shadow_lane_rays: int = 8
    ao: int = 0
    ao_distance: float | None = None
    ao_sets: int = 1
    ao_set: int = 0
    ao_method: str = AO_METHOD
    ambient: float = 0.15
    background: tuple[float, float, float] = (1.0, 1.0, 1.0)
    splat_mode: str = DEFAULT_MODE
    splat_tile: int = DEFAULT_TILE

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"settings: method is {self.method!r}; expected one of {METHODS}")
        try:
            check_mode(self.splat_mode, self.splat_tile)
        except ValueError as exc:
            raise ValueError(f"settings: {exc}") from None
        if not isinstance(self.packet, int) or not 1 <= self.packet <= 64:
            raise ValueError(f"settings: packet is {self.packet!r}; expected an int in 1..64")
        if self.unroll not in (1, 2, 4) or self.packet % self.unroll:
            raise ValueError(
                f"settings: unroll is {self.unroll!r}; expected 1, 2 or 4 dividing packet "
                f"{self.packet}"
            )
        if self.lane_order not in LANE_ORDERS:
            raise ValueError(
                f"settings: lane_order is {self.lane_order!r}; expected one of {LANE_ORDERS}"
            )
        if len(self.cull) > 4:
            raise ValueError(f"settings: {len(self.cull)} attribute ranges; at most 4")
        for entry in self.cull:
            if len(entry) != 3 or not entry[1] <= entry[2]:
                raise ValueError(f"settings: cull entry {entry!r}; expected (name, lo <= hi)")
        if self.colormap not in colormap_names():
            raise ValueError(
                f"settings: colormap {self.colormap!r}; expected one of {colormap_names()}"
            )
        if self.value_range is not None and len(self.value_range) != 2:
            raise ValueError(f"settings: value_range {self.value_range!r}; expected (lo, hi)")
        if not isinstance(self.shadows, int) or self.shadows < 0:
            raise ValueError(f"settings: shadows is {self.shadows!r}; expected an int >= 0")
        if self.shadows and (self.light is None or isinstance(self.light, Headlight)):
            raise ValueError("settings: shadows need a point, directional or rectangle light")
        if self.shadow_lane_rays not in LANE_RAYS:
            raise ValueError(
                f"settings: shadow_lane_rays is {self.shadow_lane_rays!r}; expected one of "
                f"{LANE_RAYS}"
            )
        if not 0.0 <= self.ambient <= 1.0:
            raise ValueError(f"settings: ambient is {self.ambient}; expected 0..1")
        try:
            check_ao(self.ao, self.ao_distance, self.ao_sets, self.ao_set)
        except ValueError as exc:
            raise ValueError(f"settings: {exc}") from None
        if self.ao_method not in AO_METHODS:
            raise ValueError(
                f"settings: ao_method is {self.ao_method!r}; expected one of {AO_METHODS}"
            )

    @property
    def ray_tile(self) -> int:
        """Edge of the screen tiles rays are ordered by (``Camera.generate_rays``).

        A packet's lanes must be consecutive, so the tile is the packet; but when a lane
        is a whole packet (packet == unroll), 8 x 8 tiles keep the 16 lanes of a SIMD
        vector on one compact patch of the image, which makes their traversals alike.
        """
        if self.packet == self.unroll and 8 % self.packet == 0:
            return 8
        return self.packet


@dataclass
class Frame:
    """A rendered image and its buffers, all (H, W[, 3]) numpy arrays (from ``render``:
    strided views of two packed (H, W, 4) buffers; copy one for contiguous memory)."""

    rgb: np.ndarray  # float32 linear RGB
    depth: np.ndarray  # float32 ray distance t, +inf where nothing is hit
    normal: np.ndarray  # float32 unit world-space normal, 0 where nothing is hit
    ids: np.ndarray  # uint32 particle index (input order), NO_HIT where nothing is hit
    render_ms: float  # traversal + shading + image scatter, evaluated and synced
    stats: dict[str, int] = field(default_factory=dict)
    packet_work: PacketWork | None = None  # with lane_order="work": for the next frame
    ao: np.ndarray | None = None  # float32 ambient occlusion (1 where nothing is hit), if on

    @property
    def hit(self) -> np.ndarray:
        return self.ids != NO_HIT


def grid_for_method(method: str) -> type[SphereCenterGrid] | type[StandardGrid]:
    """The grid a method traverses: CGT and single-ray use the sphere-center grid (so do
    impostors, which splat its records and trace their shadow and AO rays with its CGT)."""
    if method not in METHODS:
        raise ValueError(f"method is {method!r}; expected one of {METHODS}")
    return StandardGrid if method == "standard" else SphereCenterGrid


def trace(
    grid: SphereCenterGrid | StandardGrid,
    o: Array3f,
    d: Array3f,
    active,
    settings: Settings,
    lane_work: bool = False,
    parallel: bool = False,
    camera: Camera | None = None,
) -> Hits:
    """Nearest hits of rays ordered as ``camera.generate_rays("tile", tile, unroll)``, where
    ``tile`` is ``packet`` or (when a lane is a whole packet) any multiple of it, or of
    whole packets of them in any order. ``lane_work``: also each lane's loop iterations
    (CGT methods only). ``parallel``: parallel rays from their own origins (orthographic).
    ``method="impostor"`` needs ``camera`` and its rays in scanline order."""
    expected = grid_for_method(settings.method)
    if settings.method != "single" and not isinstance(grid, expected):
        raise TypeError(f"method {settings.method!r} needs a {expected.__name__}")
    ranges = attribute_ranges(grid, settings.cull)
    if settings.method == "impostor":
        if camera is None:
            raise ValueError("the impostor method splats into a camera's image: pass camera")
        return trace_impostor(grid, camera, o, d, settings, ranges)
    if settings.method == "single":
        if ranges:
            raise ValueError("range culling is not available with the single-ray method")
        single_ray = trace_single_ray_frozen if settings.frozen else trace_single_ray
        return single_ray(grid, o, d, active, stats=settings.stats,
                          pair_gathers=settings.pair_gathers)  # fmt: skip
    lanes = (settings.packet // settings.unroll) ** 2
    rays_per_lane = settings.unroll * settings.unroll
    cgt = trace_cgt_frozen if settings.frozen else trace_cgt
    return cgt(grid, o, d, active, packet_lanes=lanes, rays_per_lane=rays_per_lane,
                     culling=settings.culling, stats=settings.stats, flat=settings.flat,
                     ranges=ranges, range_macrocells=settings.range_macrocells,
                     lane_work=lane_work, parallel=parallel,
                     pair_gathers=settings.pair_gathers,
                     run_macrocells=settings.run_macrocells)  # fmt: skip


def trace_impostor(
    grid: SphereCenterGrid,
    camera: Camera,
    o: Array3f,
    d: Array3f,
    settings: Settings,
    ranges: dict[int, tuple[float, float]],
) -> Hits:
    """Hits of ``camera``'s scanline rays (o, d) by splatting the grid's records."""
    origin = dr.opaque(Array3f, list(camera.origin)) if not camera.orthographic else o
    s = splat(grid.records, grid.n, Projection.from_camera(camera), d, origin,
              mode=settings.splat_mode, tile=settings.splat_tile, ranges=ranges)  # fmt: skip
    t, ids, normal = finish_hits(o, d, s.t, s.record, grid.records, grid.ids)
    stats = {"fragments": s.fragments} if settings.stats else {}
    return Hits(t, ids, normal, stats, record=s.record)


def attribute_ranges(grid, cull) -> dict[int, tuple[float, float]]:
    """Settings.cull resolved to the grid's attribute slots."""
    ranges: dict[int, tuple[float, float]] = {}
    for name, lo, hi in cull:
        if name not in grid.attribute_names:
            raise ValueError(
                f"range culling: no attribute {name!r}; the data has {list(grid.attribute_names)}"
            )
        slot = grid.attribute_names.index(name)
        if slot in ranges:
            raise ValueError(f"range culling: attribute {name!r} given twice")
        ranges[slot] = (float(lo), float(hi))
    return ranges


def attribute_range(grid: SphereCenterGrid | StandardGrid, slot: int) -> tuple[float, float]:
    """Min and max of one attribute over all particles (from the macrocells' bounds)."""
    mc = grid.macrocells
    lo, hi = mc.vmin[slot].numpy(), mc.vmax[slot].numpy()
    filled = mc.count.numpy() > 0
    return float(lo[filled].min()), float(hi[filled].max())


_luts: dict[object, Float] = {}


def base_colors(grid: SphereCenterGrid | StandardGrid, hits: Hits, settings: Settings) -> Array3f:
    """Albedo of every hit: one colour, or an attribute through a colour map."""
    if settings.attribute is None:
        return dr.opaque(Array3f, settings.base_color)
    if settings.attribute not in grid.attribute_names:
        raise ValueError(
            f"colour by: no attribute {settings.attribute!r}; the data has "
            f"{list(grid.attribute_names)}"
        )
    slot = grid.attribute_names.index(settings.attribute)
    lo, hi = settings.value_range or attribute_range(grid, slot)
    offset = dr.opaque(UInt32, 4 + slot)
    if settings.palette is not None:  # one colour per type: entry (v - lo) mod K
        key = ("palette", settings.palette)
        if key not in _luts:
            _luts[key] = lut_to_drjit(np.asarray(settings.palette, np.float32).reshape(-1, 3))
        value = dr.gather(Float, grid.records, hits.record * 8 + offset, hits.hit)
        k = dr.opaque(Int32, len(settings.palette))
        index = Int32(dr.round(value)) - dr.opaque(Int32, int(round(lo)))
        index = index - (index // k) * k
        index = dr.select(index < 0, index + k, index)
        return dr.gather(Array3f, _luts[key], UInt32(index))
    if settings.colormap not in _luts:
        _luts[settings.colormap] = lut_to_drjit(colormap(settings.colormap))
    value = dr.gather(Float, grid.records, hits.record * 8 + offset, hits.hit)
    return apply_colormap(value, lo, hi, _luts[settings.colormap])


def hit_ambient_occlusion(
    grid: SphereCenterGrid | StandardGrid,
    hits: Hits,
    o: Array3f,
    d: Array3f,
    settings: Settings,
    pixel: UInt32 | None = None,
) -> Float | None:
    """AO of every ray under the settings (None when AO is off); ``pixel`` (the rays'
    image index) keys the sample jitter, so that any ray order gives the same image."""
    if not settings.ao:
        return None
    distance = settings.ao_distance or default_ao_distance(grid)
    return ambient_occlusion(grid, hits, o, d, settings.ao, distance, sets=settings.ao_sets,
                             first_set=settings.ao_set, culling=settings.culling,
                             ranges=attribute_ranges(grid, settings.cull),
                             range_macrocells=settings.range_macrocells, key=pixel,
                             method=settings.ao_method)  # fmt: skip


def shade_hits(
    grid: SphereCenterGrid | StandardGrid,
    hits: Hits,
    o: Array3f,
    d: Array3f,
    settings: Settings,
    ao: Float | None = None,
) -> Array3f:
    """Linear RGB of every ray: Lambertian under the settings' light, shadowed if asked;
    ``ao`` (from :func:`hit_ambient_occlusion`) scales the ambient term."""
    point = dr.fma(d, dr.select(hits.hit, hits.t, 0.0), o)
    visibility = None
    if settings.shadows:
        visibility = shadow_visibility(grid, hits, o, d, settings.light, settings.shadows,
                                       settings.shadow_seed, settings.culling,
                                       attribute_ranges(grid, settings.cull),
                                       settings.range_macrocells,
                                       settings.shadow_lane_rays)  # fmt: skip
    return shade(point, hits.normal, d, base_colors(grid, hits, settings), settings.light,
                 settings.ambient, settings.background, hits.hit, visibility, ao)  # fmt: skip


def render(
    grid: SphereCenterGrid | StandardGrid,
    camera: Camera,
    settings: Settings,
    previous: Frame | None = None,
) -> Frame:
    """Trace, shade and assemble one frame (timed after eval + sync).

    ``previous``: the frame before (same image size and layout), whose packets' work
    orders this frame's packets when ``settings.lane_order == "work"``.

    An orthographic camera's rays share no origin: CGT traces them with a lane a packet
    (packet == unroll), its frustum bounded by lines through each ray's own origin, or
    ``method="single"`` (ValueError for packets of several lanes).
    """
    check_projection(camera, settings)
    w, h = camera.width, camera.height
    by_work = settings.lane_order == "work" and settings.method not in ("single", "impostor")
    layout = (w, h, settings.method, settings.ray_tile, settings.packet, settings.unroll)
    order, sort_ms = None, 0.0
    if by_work and previous is not None and previous.packet_work is not None:
        if previous.packet_work.key == layout:  # the sort is timed as part of the frame
            dr.sync_thread()
            sort_start = time.perf_counter()
            order = packet_order(previous.packet_work.work)
            dr.eval(order)
            dr.sync_thread()
            sort_ms = (time.perf_counter() - sort_start) * 1e3
    # The rays are made in the packets' order (generation is not timed, in either order).
    if settings.method == "impostor":  # one ray per pixel, lane = pixel (splat's order)
        rays = camera.generate_rays("scanline")
    else:
        rays = camera.generate_rays("tile", settings.ray_tile, settings.unroll,
                                    packet_order=order, packet_rays=settings.packet**2)  # fmt: skip
    dr.eval(rays.o, rays.d, rays.valid, rays.pixel)
    dr.sync_thread()
    start = time.perf_counter()
    hits = trace(grid, rays.o, rays.d, rays.valid, settings, lane_work=by_work,
                 parallel=camera.orthographic, camera=camera)  # fmt: skip
    ao = hit_ambient_occlusion(grid, hits, rays.o, rays.d, settings, rays.pixel)
    rgb = shade_hits(grid, hits, rays.o, rays.d, settings, ao)
    image = _scatter_image(rays.pixel, rays.valid, w * h, rgb, hits)
    ao_img = None
    if ao is not None:
        ao_img = dr.full(Float, 1.0, w * h)
        dr.scatter(ao_img, ao, rays.pixel, rays.valid)
    work = None
    if by_work:
        lanes = (settings.packet // settings.unroll) ** 2
        work = PacketWork(key=layout, work=packet_work(hits.lane_work, lanes, order))
    dr.eval(image, work, ao_img)
    dr.sync_thread()
    render_ms = (time.perf_counter() - start) * 1e3 + sort_ms
    return Frame(
        **_host_images(image, h, w),
        render_ms=render_ms,
        stats=dict(hits.stats),
        packet_work=work,
        ao=None if ao_img is None else ao_img.numpy().reshape(h, w),
    )


def empty_frame(camera: Camera, settings: Settings) -> Frame:
    """The frame of a scene without particles: background everywhere, nothing hit."""
    h, w = camera.height, camera.width
    return Frame(
        rgb=np.broadcast_to(np.asarray(settings.background, np.float32), (h, w, 3)).copy(),
        depth=np.full((h, w), np.inf, np.float32),
        normal=np.zeros((h, w, 3), np.float32),
        ids=np.full((h, w), NO_HIT, np.uint32),
        render_ms=0.0,
    )


def check_projection(camera: Camera, settings: Settings) -> None:
    """Refuse CGT packets of several lanes for an orthographic camera (see ``render``)."""
    packet_lanes = (settings.packet // settings.unroll) ** 2
    if camera.orthographic and settings.method in ("cgt", "standard") and packet_lanes > 1:
        raise ValueError(
            f"settings: an orthographic camera's rays share no origin, so CGT packets of "
            f"{settings.packet}x{settings.packet} rays over {packet_lanes} lanes have no "
            f"frustum; use packet == unroll (a lane a packet: 2 and 2, the default, or 1 "
            "and 1) or the single-ray method"
        )


def _scatter_image(pixel: UInt32, valid, n_pixels: int, rgb: Array3f, hits: Hits) -> tuple:
    """Write every valid lane's values to its pixel (tile padding lanes write nothing).

    The valid lanes hold every pixel exactly once (whole tiles, or scanline order, in
    any packet order), so the images start uninitialised. Two buffers of four floats a
    pixel, (R, G, B, id bits) and (N.x, N.y, N.z, t), each written by one 16-byte packet
    store a pixel: 1024^2 pixels, 2-core Zen 3 EPYC, 2.7 ms against 9.7 for the eight
    scalar scatters of separate RGB, depth, normal and id images (``_host_images`` splits
    them into views)."""
    color_id = dr.empty(Float, 4 * n_pixels)
    normal_depth = dr.empty(Float, 4 * n_pixels)
    id_bits = dr.reinterpret_array(Float, hits.ids)
    dr.scatter(color_id, Array4f(rgb.x, rgb.y, rgb.z, id_bits), pixel, valid)
    dr.scatter(normal_depth, Array4f(hits.normal.x, hits.normal.y, hits.normal.z, hits.t),
               pixel, valid)  # fmt: skip
    return color_id, normal_depth


def _host_images(image: tuple, h: int, w: int) -> dict[str, np.ndarray]:
    """The frame's rgb, depth, normal and ids: views of the two packed host buffers."""
    color_id = image[0].numpy().reshape(h, w, 4)
    normal_depth = image[1].numpy().reshape(h, w, 4)
    return {"rgb": color_id[..., :3], "ids": color_id[..., 3].view(np.uint32),
            "normal": normal_depth[..., :3], "depth": normal_depth[..., 3]}  # fmt: skip
