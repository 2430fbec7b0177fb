"""Random scenes, cameras and traversal configurations for the property campaign.

Every case is a pure function of its integer seed (``draw_case(seed)``), so a failure is
replayed from its seed alone::

    python tests/campaign_scenes.py 1234 [5678 ...]

prints each case's configuration and its agreement with the float64 oracle.

What a seed chooses
===================
* the method, cycling over the four (``seed % 4``): CGT over the sphere-center grid, CGT
  over the standard grid, the single-ray 3D-DDA over either grid; for CGT the kernel
  mapping cycles over every (packet 1/2/4/8/16) x (unroll 1 or 2x2) x (flat or nested
  loops) x (culling on or off) combination (``(seed // 4) % 36``);
* N log-uniform in 1..5000, in one of four layouts: ``uniform`` (a box), ``clustered``
  (dense Gaussian clumps), ``layer`` (all centres on one plane: a one-cell-thick grid) and
  ``lattice`` (touching equal spheres: exact ties at the contacts);
* radii log-uniform within one scene over up to 1000x, anywhere in [1e-3, 10]
  (monodisperse in 30 % of the scenes); positions scaled to a packing fraction of 0.5-30 %
  (clumps up to ~50 %), so spheres overlap but not absurdly;
* an offset of the whole scene up to 1e6 (none in 25 % of the scenes). The offset is
  capped at ``r_min / (2 eps32)``: beyond that float32 cannot place a sphere to within its
  own radius, and the scene would be a different, collapsed one;
* a camera ``outside`` (auto-framed, random view), ``far`` (pulled back 10-1000x with the
  field of view narrowed to match), ``inside`` (in the box, sometimes inside a sphere),
  ``grazing`` (a narrow view of one sphere's silhouette, or skimming a face of the box)
  or ``axis`` (axis-aligned view and up, odd image: rays with exact-zero components);
* an image of 7..33 x 5..29 pixels (odd sizes included).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

import cgt_drjit  # noqa: F401  (chooses the LLVM before drjit is imported)
from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera

METHODS = ("cgt-sphere-center", "cgt-standard", "single-sphere-center", "single-standard")
LAYOUTS = ("uniform", "clustered", "layer", "lattice")
CAMERAS = ("outside", "far", "inside", "grazing", "axis")
N_MAX = 5000
R_MIN, R_MAX = 1e-3, 10.0
OFFSET_MAX = 1e6
EPS32 = float(np.finfo(np.float32).eps)


@dataclass(frozen=True)
class Config:
    """One compiled traversal: method and, for CGT, the kernel mapping."""

    method: str
    packet: int = 1
    unroll: int = 1
    flat: bool = True
    culling: bool = True

    @property
    def grid(self) -> str:
        return "standard" if self.method.endswith("standard") else "sphere-center"

    @property
    def cgt(self) -> bool:
        return self.method.startswith("cgt")

    @property
    def label(self) -> str:
        if not self.cgt:
            return self.method
        loops = "flat" if self.flat else "nested"
        cull = "cull" if self.culling else "nocull"
        return f"{self.method}-p{self.packet}-u{self.unroll}-{loops}-{cull}"


MAPPINGS = tuple(
    (packet, unroll, flat, culling)
    for packet in (1, 2, 4, 8, 16)
    for unroll in (1, 2)
    if unroll <= packet
    for flat in (True, False)
    for culling in (True, False)
)
assert len(MAPPINGS) == 36


def config_for(seed: int) -> Config:
    """The configuration of a seed: methods cycle fastest, then CGT mappings."""
    method = METHODS[seed % len(METHODS)]
    if not method.startswith("cgt"):
        return Config(method)
    packet, unroll, flat, culling = MAPPINGS[(seed // len(METHODS)) % len(MAPPINGS)]
    return Config(method, packet, unroll, flat, culling)


def all_configs() -> list[Config]:
    """Every configuration the campaign compiles (74)."""
    seen: dict[str, Config] = {}
    for seed in range(len(METHODS) * len(MAPPINGS)):
        c = config_for(seed)
        seen.setdefault(c.label, c)
    return list(seen.values())


@dataclass
class Case:
    """One example: a scene, a camera and a configuration, all from ``seed``."""

    seed: int
    config: Config
    layout: str
    n: int
    r_lo: float
    r_hi: float
    offset: tuple[float, float, float]
    camera_kind: str
    particles: ParticleSet
    camera: Camera

    def describe(self) -> str:
        cam = self.camera
        return (
            f"seed={self.seed} config={self.config.label} layout={self.layout} n={self.n} "
            f"radii=[{self.r_lo:.3g}, {self.r_hi:.3g}] offset=({self.offset[0]:.4g}, "
            f"{self.offset[1]:.4g}, {self.offset[2]:.4g}) camera={self.camera_kind} "
            f"{cam.width}x{cam.height} origin={tuple(round(v, 6) for v in cam.origin)} "
            f"target={tuple(round(v, 6) for v in cam.target)} fov={cam.fov:.4g}"
        )


def _log_uniform(rng: np.random.Generator, lo: float, hi: float, size=None):
    return np.exp(rng.uniform(math.log(lo), math.log(hi), size))


def _radii_range(rng: np.random.Generator) -> tuple[float, float]:
    """[r_lo, r_hi] inside [R_MIN, R_MAX], r_hi / r_lo up to 1000 (1 in 30 % of scenes)."""
    a = rng.uniform(math.log10(R_MIN), math.log10(R_MAX))
    span = 0.0 if rng.random() < 0.3 else rng.uniform(0.0, 3.0)
    b = a + span
    if b > math.log10(R_MAX):
        a, b = a - (b - math.log10(R_MAX)), math.log10(R_MAX)
    return 10.0**a, 10.0**b


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _positions(rng, layout: str, n: int, radii: np.ndarray) -> np.ndarray:
    """Centres (float64, near the origin) at a moderate packing fraction."""
    ball = 4.0 / 3.0 * math.pi * float(np.mean(radii**3))
    if layout == "uniform":
        phi = _log_uniform(rng, 0.005, 0.3)
        edge = (n * ball / phi) ** (1 / 3)
        return rng.random((n, 3)) * edge
    if layout == "clustered":
        k = int(rng.integers(1, 9))
        phi = _log_uniform(rng, 0.005, 0.1)  # of the whole box
        edge = (n * ball / phi) ** (1 / 3)
        centres = rng.random((k, 3)) * edge
        member = rng.integers(0, k, n)
        # A clump of m particles within ~2 sigma at a packing fraction of 5-50 %.
        phi_c = rng.uniform(0.05, 0.5)
        m = np.bincount(member, minlength=k)[member]
        sigma = 0.5 * (m * ball / phi_c) ** (1 / 3) / 2.0
        return centres[member] + rng.normal(size=(n, 3)) * sigma[:, None]
    if layout == "layer":
        disc = math.pi * float(np.mean(radii**2))
        phi = rng.uniform(0.05, 0.6)
        edge = (n * disc / phi) ** 0.5
        pos = rng.random((n, 3)) * edge
        pos[:, int(rng.integers(0, 3))] = 0.0  # one exact plane
        return pos
    raise KeyError(layout)


def _scene(rng: np.random.Generator) -> tuple[str, ParticleSet, float, float, np.ndarray]:
    layout = LAYOUTS[int(rng.integers(0, len(LAYOUTS)))]
    n = int(np.floor(_log_uniform(rng, 1.0, N_MAX + 1.0)))
    r_lo, r_hi = _radii_range(rng)
    if layout == "lattice":  # touching equal spheres, spacing 2r
        side = max(1, int(round(n ** (1 / 3))))
        dims = np.maximum(1, np.round(side * rng.uniform(0.5, 1.5, 3))).astype(int)
        while dims.prod() > N_MAX:
            dims[int(np.argmax(dims))] -= 1
        r_hi = r_lo
        g = [np.arange(k) * 2.0 * r_lo for k in dims]
        pos = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3)
        n = len(pos)
        radii = np.full(n, r_lo)
    else:
        radii = _log_uniform(rng, r_lo, r_hi, n) if r_hi > r_lo else np.full(n, r_lo)
        pos = _positions(rng, layout, n, radii)
    offset = np.zeros(3)
    if rng.random() >= 0.25:
        # float32 must still place a sphere to within its radius: |x| eps32 <= r_lo / 2.
        cap = min(OFFSET_MAX, 0.5 * r_lo / EPS32)
        magnitude = _log_uniform(rng, 1.0, OFFSET_MAX)
        magnitude = min(magnitude, cap)
        if rng.random() < 0.3:  # along one axis
            direction = np.zeros(3)
            direction[int(rng.integers(0, 3))] = rng.choice([-1.0, 1.0])
        else:
            direction = _unit(rng)
        offset = magnitude * direction
    ps = ParticleSet(pos + offset, radii if r_hi > r_lo else float(r_lo))
    return layout, ps, r_lo, r_hi, offset


def _up_for(view: np.ndarray) -> tuple[float, float, float]:
    view = view / np.linalg.norm(view)
    return (0.0, 1.0, 0.0) if abs(view[2]) > 0.9 else (0.0, 0.0, 1.0)


def _camera(rng, kind: str, ps: ParticleSet, w: int, h: int) -> Camera:
    lo, hi = (np.asarray(b, np.float64) for b in ps.bounds)
    centre = 0.5 * (lo + hi)
    size = max(float(np.linalg.norm(hi - lo)), 1e-6)
    if kind in ("outside", "far"):
        fov = float(rng.uniform(15.0, 90.0))
        cam = Camera.auto_frame(lo, hi, w, h, fov=fov, azimuth=float(rng.uniform(0, 360)),
                                elevation=float(rng.uniform(-85, 85)))  # fmt: skip
        if kind == "outside":
            return cam
        factor = float(_log_uniform(rng, 10.0, 1000.0))
        eye, target = np.asarray(cam.origin), np.asarray(cam.target)
        far_eye = target + factor * (eye - target)
        half = math.atan(math.tan(math.radians(cam.fov) / 2) / factor)
        fov = math.degrees(2 * half)
        return Camera(origin=tuple(far_eye), target=tuple(target), up=cam.up, fov=fov,
                      fov_axis=cam.fov_axis, width=w, height=h)  # fmt: skip
    if kind == "inside":
        if rng.random() < 0.3:  # inside (or on) one sphere
            i = int(rng.integers(0, ps.n))
            eye = ps.positions[i].astype(np.float64) + 0.5 * ps.radii[i] * _unit(rng)
        else:
            eye = lo + (hi - lo) * rng.random(3)
        view = _unit(rng)
        return Camera(origin=tuple(eye), target=tuple(eye + size * view), up=_up_for(view),
                      fov=float(rng.uniform(60.0, 150.0)), width=w, height=h)  # fmt: skip
    if kind == "grazing":
        if rng.random() < 0.5:  # a narrow view of one sphere's silhouette
            i = int(rng.integers(0, ps.n))
            c, r = ps.positions[i].astype(np.float64), float(ps.radii[i])
            u = _unit(rng)
            v = np.cross(u, _unit(rng))
            v /= np.linalg.norm(v)
            dist = r * float(_log_uniform(rng, 3.0, 3000.0))
            eye, target = c + dist * u, c + r * v
            span = r * float(_log_uniform(rng, 0.01, 1.0))
            fov = math.degrees(2 * math.atan(span / dist))
        else:  # skimming a face of the box, looking along it
            axis = int(rng.integers(0, 3))
            along = (axis + int(rng.integers(1, 3))) % 3
            eye = centre.copy()
            eye[axis] = hi[axis] if rng.random() < 0.5 else lo[axis]
            eye[along] = lo[along] - size * float(rng.uniform(0.5, 3.0))
            target = eye.copy()
            target[along] = centre[along]
            target[axis] += 1e-3 * size * float(rng.uniform(-1, 1))
            fov = float(rng.uniform(5.0, 40.0))
        view = target - eye
        return Camera(origin=tuple(eye), target=tuple(target), up=_up_for(view),
                      fov=min(fov, 170.0), width=w, height=h)  # fmt: skip
    if kind == "axis":
        axis = int(rng.integers(0, 3))
        sign = float(rng.choice([-1.0, 1.0]))
        eye = centre.copy()
        if rng.random() < 0.8:
            eye[axis] += sign * size * float(rng.uniform(0.8, 4.0))
        up = np.zeros(3)
        up[(axis + int(rng.integers(1, 3))) % 3] = float(rng.choice([-1.0, 1.0]))
        target = eye.copy()
        target[axis] -= sign * size
        return Camera(origin=tuple(eye), target=tuple(target), up=tuple(up),
                      fov=float(rng.uniform(10.0, 90.0)), width=w, height=h)  # fmt: skip
    raise KeyError(kind)


def draw_case(seed: int) -> Case:
    """The case of one seed (deterministic: numpy's PCG64 seeded with (seed, campaign key))."""
    rng = np.random.default_rng([seed, 0xC67])
    layout, ps, r_lo, r_hi, offset = _scene(rng)
    kind = CAMERAS[int(rng.integers(0, len(CAMERAS)))]
    w, h = int(rng.integers(7, 34)), int(rng.integers(5, 30))
    if kind == "axis":  # odd sizes: the central row and column have exact-zero components
        w, h = w | 1, h | 1
    camera = _camera(rng, kind, ps, w, h)
    return Case(seed, config_for(seed), layout, ps.n, r_lo, r_hi, tuple(offset.tolist()), kind,
                ps, camera)  # fmt: skip


# -- running a case --------------------------------------------------------------------------


@dataclass
class Outcome:
    """A case's agreement with the oracle (see hit_checks.Agreement: ties, grazes and
    occluder grazes are classified there; everything else is an error)."""

    case: Case
    agreement: object  # hit_checks.Agreement
    seconds: float

    @property
    def occluder_grazes(self) -> int:
        return self.agreement.occluder_grazes

    @property
    def errors(self) -> int:
        return self.agreement.errors


_GRIDS: dict[str, type] = {}


def _grid_class(name: str) -> type:
    if not _GRIDS:
        from cgt_drjit.grid import SphereCenterGrid, StandardGrid

        _GRIDS.update({"sphere-center": SphereCenterGrid, "standard": StandardGrid})
    return _GRIDS[name]


def trace_case(case: Case) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ids, t, o, d) of the case's valid rays, traced by its configuration."""
    from cgt_drjit.traversal import trace_cgt, trace_single_ray

    cfg = case.config
    grid = _grid_class(cfg.grid).build(case.particles)
    if cfg.cgt:
        rays = case.camera.generate_rays("tile", cfg.packet, cfg.unroll)
        lanes = (cfg.packet // cfg.unroll) ** 2
        hits = trace_cgt(grid, rays.o, rays.d, rays.valid, packet_lanes=lanes,
                         rays_per_lane=cfg.unroll * cfg.unroll, culling=cfg.culling,
                         flat=cfg.flat)  # fmt: skip
    else:
        rays = case.camera.generate_rays()
        hits = trace_single_ray(grid, rays.o, rays.d, rays.valid)
    h = hits.numpy()
    valid = rays.valid.numpy()
    o = np.stack([rays.o[i].numpy() for i in range(3)], 1)[valid]
    d = np.stack([rays.d[i].numpy() for i in range(3)], 1)[valid]
    return h["ids"][valid], h["t"][valid], o, d


def run_case(case: Case) -> Outcome:
    """Trace the case and classify every difference from the float64 oracle."""
    import time

    from hit_checks import compare_with_reference

    start = time.perf_counter()
    ids, t, o, d = trace_case(case)
    ps = case.particles
    pos = ps.positions.astype(np.float64)
    agreement = compare_with_reference(ids, t, o, d, pos, ps.radii)
    return Outcome(case, agreement, time.perf_counter() - start)


def main(argv: list[str]) -> int:
    bad = 0
    for arg in argv:
        case = draw_case(int(arg))
        out = run_case(case)
        print(case.describe())
        print(f"  {out.agreement}")
        print(f"  occluder grazes={out.occluder_grazes} errors={out.errors} ({out.seconds:.2f} s)")
        bad += out.errors > 0
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
