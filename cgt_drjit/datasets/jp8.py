"""The JP8 analog: a fuel container in a fire breaking up, as an intact state and its motion."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..particles import ParticleSet
from .fields import _cols
from .lattice import (
    F32,
    RADIUS_PER_SPACING,
    _Geometry,
    _Lattice,
    _lattice_particles,
    _rng,
)


class _JP8(_Geometry):
    """Intact state of the JP8 container: closed steel cylinder (label 1), fuel fill (label 2).

    Radius 48, height 100, walls 3.6 thick, fuel filled to about z = 77 (the fill level
    takes up the lattice surplus). The motion is in ``_jp8_step``.
    """

    paper_count = 815_345
    R, WALL, CAP, HEIGHT, FILL = 48.0, 3.6, 3.6, 100.0, 77.7
    lo = (-R - 1.0, -R - 1.0, 0.0)
    hi = (R + 1.0, R + 1.0, HEIGHT)
    n_labels = 2
    absorb = 2  # the fuel's fill level takes up the surplus
    attribute_names = ("material", "temperature", "speed")

    def prepare(self, lat: _Lattice) -> None:
        super().prepare(lat)
        self.wall, self.cap = self.thick(self.WALL), self.thick(self.CAP)
        self.rho = lat.axial_distance()

    def label_slice(self, k: int) -> np.ndarray:
        z = float(self.lat.zs[k])
        solid = self.rho <= self.R
        if self.cap < z < self.HEIGHT - self.cap:
            lab = (solid & (self.rho >= self.R - self.wall)).astype(np.uint8)
            if z < self.FILL:
                lab[self.rho < self.R - self.wall] = 2
            return lab
        return solid.astype(np.uint8)


@dataclass(frozen=True, eq=False)
class _JP8State:
    """The intact JP8 container and everything its motion needs (grouped: floor, fragments, fuel).

    Particles are ordered floor, fragment 0, fragment 1, ..., fuel, so each
    fragment is a contiguous slice; the order is the same in every step.
    """

    radius: float
    pos0: np.ndarray  # (n, 3) at rest
    bounds: np.ndarray  # fragment f is [bounds[f], bounds[f + 1]); floor before, fuel after
    heat: np.ndarray  # (n_container,) relative heating of the container particles
    t_detach: np.ndarray  # (F,)
    centre: np.ndarray  # (F, 3) centroid at detachment
    velocity: np.ndarray  # (F, 3)
    spin: np.ndarray  # (F, 3) angular velocity vector
    detached0: np.ndarray  # (n_frag, 3) fragment particles at their detachment (bulged)
    fuel_start: np.ndarray  # (n_fuel,) release time
    fuel_velocity: np.ndarray  # (n_fuel, 3)
    fuel_ground: np.ndarray  # (n_fuel,) resting height on the ground
    fuel_burn: np.ndarray  # (n_fuel,) how strongly a released droplet burns
    fuel_rho2: np.ndarray  # (n_fuel,) squared distance from the axis, in wall radii
    fuel_t_land: np.ndarray  # (n_fuel,) flight time from release to the ground
    fuel_vh: np.ndarray  # (n_fuel,) horizontal speed


_JP8_T_RUPTURE = 0.2  # normalised time at which the first fragment detaches
_JP8_GRAVITY = 250.0  # world units per (normalised time)^2
_JP8_WALL_SEEDS = (6, 7)  # Voronoi seeds of the wall fragments: height bands x sectors
_JP8_LID_SEEDS = 7


def _jp8_bulge(p: np.ndarray, t: np.ndarray | float, t_f: np.ndarray | float) -> np.ndarray:
    """Radial pressure bulge of the intact wall (4% at detachment, largest at mid-height)."""
    u = np.minimum(t / t_f, 1.0) if isinstance(t_f, np.ndarray) else min(t / t_f, 1.0)
    f = 1.0 + 0.04 * (np.asarray(u, F32) ** 2) * np.sin(p[:, 2] * F32(math.pi / _JP8.HEIGHT))
    out = p.copy()
    out[:, 0] *= f
    out[:, 1] *= f
    return out


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = (float(c) for c in axis)
    c, s = math.cos(angle), math.sin(angle)
    C = 1.0 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


def _jp8_state(count: int, seed: int) -> _JP8State:
    geom = _JP8(seed)
    pos, labels, h = _lattice_particles(geom, count, seed)
    rng = _rng(seed, 2)
    R, H, cap = geom.R, geom.HEIGHT, geom.cap
    x, y, z = _cols(pos)
    theta = np.arctan2(y, x)
    container = labels == 1
    floor = container & (z <= F32(cap))
    lid = container & (z >= F32(H - cap))
    wall = container & ~floor & ~lid

    # Voronoi fragments: wall seeds stratified in (height band, sector), lid seeds in the disc.
    bands, sectors = _JP8_WALL_SEEDS
    jb, js = np.meshgrid(np.arange(bands), np.arange(sectors), indexing="ij")
    seed_z = (jb.ravel() + rng.uniform(0.15, 0.85, jb.size)) * (H / bands)
    seed_t = (js.ravel() + rng.uniform(0.0, 1.0, js.size)) * (2 * math.pi / sectors) - math.pi
    n_wall = seed_z.size
    lid_r = R * np.sqrt(rng.uniform(0.0, 1.0, _JP8_LID_SEEDS))
    lid_a = rng.uniform(-math.pi, math.pi, _JP8_LID_SEEDS)
    seed_xy = np.stack([lid_r * np.cos(lid_a), lid_r * np.sin(lid_a)], axis=1)
    n_frag = n_wall + _JP8_LID_SEEDS

    def wall_cell(th: np.ndarray, zz: np.ndarray) -> np.ndarray:
        best = np.zeros(th.size, np.int64)
        dmin = np.full(th.size, np.inf, F32)
        for i in range(n_wall):
            d = np.abs(th - F32(seed_t[i]))
            d = np.minimum(d, F32(2 * math.pi) - d) * F32(R)
            d = d * d + (zz - F32(seed_z[i])) ** 2
            closer = d < dmin
            best[closer] = i
            dmin[closer] = d[closer]
        return best

    frag = np.full(count, -1, np.int64)
    frag[wall] = wall_cell(theta[wall], z[wall])
    lid_d = (x[lid, None] - seed_xy[None, :, 0].astype(F32)) ** 2 + (
        y[lid, None] - seed_xy[None, :, 1].astype(F32)
    ) ** 2
    frag[lid] = n_wall + np.argmin(lid_d, axis=1)
    group = np.where(floor, -1, np.where(labels == 2, n_frag, frag))
    order = np.argsort(group, kind="stable")
    pos, labels, group, theta = pos[order], labels[order], group[order], theta[order]
    z = pos[:, 2]
    bounds = np.searchsorted(group, np.arange(n_frag + 1))
    n_cont = int(bounds[-1])

    # Fragment motion: cracks spread from a hot spot at (theta 0, 0.3 H); the lid goes early.
    hot = np.hypot(np.minimum(np.abs(seed_t), 2 * math.pi - np.abs(seed_t)) * R, seed_z - 0.3 * H)
    t_detach = np.empty(n_frag)
    t_detach[:n_wall] = _JP8_T_RUPTURE + 0.45 * hot / hot.max() + rng.uniform(0, 0.05, n_wall)
    t_detach[n_wall:] = _JP8_T_RUPTURE + 0.1 + rng.uniform(0.0, 0.25, _JP8_LID_SEEDS)
    velocity = np.empty((n_frag, 3))
    radial = rng.uniform(120.0, 220.0, n_wall)
    velocity[:n_wall, 0] = np.cos(seed_t) * radial
    velocity[:n_wall, 1] = np.sin(seed_t) * radial
    velocity[:n_wall, 2] = rng.uniform(100.0, 200.0, n_wall)
    out = rng.uniform(30.0, 80.0, _JP8_LID_SEEDS)
    velocity[n_wall:, 0] = np.cos(lid_a) * out
    velocity[n_wall:, 1] = np.sin(lid_a) * out
    velocity[n_wall:, 2] = rng.uniform(200.0, 300.0, _JP8_LID_SEEDS)
    axes = rng.normal(size=(n_frag, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    spin = axes * rng.uniform(2.0, 9.0, n_frag)[:, None]

    per_particle_t = np.repeat(t_detach, np.diff(bounds)).astype(F32)
    frag_pos = pos[bounds[0] : n_cont]
    detached0 = _jp8_bulge(frag_pos, per_particle_t, per_particle_t)
    centre = np.stack(
        [
            detached0[bounds[f] - bounds[0] : bounds[f + 1] - bounds[0]].mean(axis=0)
            if bounds[f + 1] > bounds[f]
            else np.zeros(3, F32)
            for f in range(n_frag)
        ]
    )
    cont_theta = theta[:n_cont]
    heat = (0.55 + 0.45 * np.exp(-z[:n_cont] / F32(35.0))) * (0.75 + 0.25 * np.cos(cont_theta))

    # Fuel leaves behind the wall fragment in its direction, slower the deeper it sits.
    fuel = pos[n_cont:]
    fth = theta[n_cont:]
    frho = np.sqrt(fuel[:, 0] ** 2 + fuel[:, 1] ** 2)
    rel = frho / F32(R - geom.wall)
    cell = wall_cell(fth, fuel[:, 2])
    n_fuel = fuel.shape[0]
    fuel_start = (t_detach[cell] + 0.03 + 0.08 * (1.0 - rel)).astype(F32)
    speed_out = (np.hypot(velocity[cell, 0], velocity[cell, 1]) * (0.35 + 0.5 * rel)).astype(F32)
    fuel_velocity = rng.normal(0.0, 12.0, (n_fuel, 3)).astype(F32)
    fuel_velocity[:, 0] += np.cos(fth) * speed_out
    fuel_velocity[:, 1] += np.sin(fth) * speed_out
    fuel_velocity[:, 2] += rng.uniform(10.0, 50.0, n_fuel).astype(F32)
    fuel_ground = (h * (0.5 + 2.0 * rng.random(n_fuel, dtype=F32))).astype(F32)
    fuel_burn = rng.uniform(0.3, 1.0, n_fuel).astype(F32)
    return _JP8State(
        radius=h * RADIUS_PER_SPACING,
        pos0=pos,
        bounds=bounds,
        heat=heat.astype(F32),
        t_detach=t_detach,
        centre=centre.astype(np.float64),
        velocity=velocity,
        spin=spin,
        detached0=detached0,
        fuel_start=fuel_start,
        fuel_velocity=fuel_velocity,
        fuel_ground=fuel_ground,
        fuel_burn=fuel_burn,
        **_fuel_constants(pos[n_cont:], fuel_velocity, fuel_ground),
    )


def _fuel_constants(p0: np.ndarray, v: np.ndarray, ground: np.ndarray) -> dict[str, np.ndarray]:
    """The fuel's time-independent terms, made once with the state rather than every step
    (a JP8 step: about a third of the fuel's numpy operations)."""
    rho2 = (p0[:, 0] ** 2 + p0[:, 1] ** 2) / F32((_JP8.R - _JP8.WALL) ** 2)
    gz = F32(_JP8_GRAVITY)
    drop = np.maximum(p0[:, 2] - ground, F32(0.0))
    t_land = (v[:, 2] + np.sqrt(v[:, 2] * v[:, 2] + F32(2.0) * gz * drop)) / gz
    vh = np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2)
    return {"fuel_rho2": rho2, "fuel_t_land": t_land, "fuel_vh": vh}


def _jp8_step(st: _JP8State, t: float, source: str) -> ParticleSet:
    """The JP8 configuration at normalised time t in [0, 1] (closed-form kinematics)."""
    n = st.pos0.shape[0]
    b = st.bounds
    n_cont = int(b[-1])
    pos = st.pos0.copy()
    temperature = np.empty(n, F32)
    speed = np.zeros(n, F32)
    material = np.zeros(n, F32)
    material[n_cont:] = 1.0
    g = np.array([0.0, 0.0, -_JP8_GRAVITY])

    # Container: heats up in the fire; a fragment bulges, detaches, flies and cools.
    temperature[:n_cont] = 300.0 + 550.0 * t * st.heat
    for f in range(b.size - 1):
        a, e = int(b[f]), int(b[f + 1])
        if a == e:
            continue
        t_f = float(st.t_detach[f])
        p0 = st.pos0[a:e]
        if t <= t_f:
            pos[a:e] = _jp8_bulge(p0, t, t_f)
            rate = 0.08 * t / (t_f * t_f) * np.sqrt(p0[:, 0] ** 2 + p0[:, 1] ** 2)
            speed[a:e] = rate * np.sin(p0[:, 2] * F32(math.pi / _JP8.HEIGHT))
            continue
        tau = t - t_f
        rot = _rotation(st.spin[f] / np.linalg.norm(st.spin[f]), np.linalg.norm(st.spin[f]) * tau)
        c = st.centre[f] + st.velocity[f] * tau + 0.5 * g * tau * tau
        rel = (st.detached0[a - b[0] : e - b[0]] - st.centre[f].astype(F32)) @ rot.T.astype(F32)
        pos[a:e] = rel + c.astype(F32)
        v = np.cross(st.spin[f].astype(F32), rel) + (st.velocity[f] + g * tau).astype(F32)
        speed[a:e] = np.sqrt((v * v).sum(axis=1))
        t_hot = 300.0 + 550.0 * t_f * st.heat[a:e]
        temperature[a:e] = 300.0 + (t_hot - 300.0) * F32(math.exp(-2.5 * tau))

    # Fuel: at rest and warming until released, then ballistic; it burns and pools on the ground.
    fuel = pos[n_cont:]
    p0 = st.pos0[n_cont:]
    tau = np.maximum(F32(t) - st.fuel_start, F32(0.0))
    t_release = 290.0 + 200.0 * np.minimum(F32(t), st.fuel_start) * st.fuel_rho2
    v = st.fuel_velocity
    gz = F32(_JP8_GRAVITY)
    z_free = p0[:, 2] + v[:, 2] * tau - F32(0.5) * gz * tau * tau
    ground = st.fuel_ground
    t_land = st.fuel_t_land
    landed = tau > t_land
    t_fly = np.minimum(tau, t_land)
    slide = np.where(landed, F32(0.25) * (tau - t_land), F32(0.0))
    fuel[:, 0] = p0[:, 0] + v[:, 0] * (t_fly + slide)
    fuel[:, 1] = p0[:, 1] + v[:, 1] * (t_fly + slide)
    fuel[:, 2] = np.where(landed, ground, z_free)
    vh = st.fuel_vh
    vz = v[:, 2] - gz * tau
    speed[n_cont:] = np.where(
        landed, F32(0.25) * vh, np.where(tau > 0, np.sqrt(vh * vh + vz * vz), F32(0.0))
    )
    flame = (1.0 - np.exp(F32(-5.0) * tau)) * np.exp(F32(-1.2) * tau) * st.fuel_burn
    temperature[n_cont:] = t_release + F32(1500.0) * flame
    np.maximum(pos[:, 2], F32(0.0), out=pos[:, 2])
    attrs = np.stack([material, temperature, speed], axis=1)
    return ParticleSet(pos, F32(st.radius), attrs, _JP8.attribute_names, source)
