"""Packets ordered by work: a permutation that sorts each block, and frames unchanged by it."""

from __future__ import annotations

import drjit as dr
import numpy as np
import pytest
from drjit.llvm import UInt32
from jit_checks import compiled_kernels

from cgt_drjit import ParticleSet
from cgt_drjit.camera import Camera
from cgt_drjit.grid import SphereCenterGrid, StandardGrid
from cgt_drjit.render import Settings, render
from cgt_drjit.traversal.work_order import packet_order, packet_work


@pytest.mark.parametrize("n, block", [(1, 4), (1000, 256), (1037, 256), (4096, 16)])
def test_packet_order_sorts_each_block_and_is_a_permutation(n: int, block: int) -> None:
    rng = np.random.default_rng(n)
    work = rng.integers(0, 400, n).astype(np.uint32)  # some above the 256 levels sorted
    order = packet_order(UInt32(work), block).numpy()
    assert sorted(order.tolist()) == list(range(n))
    positions = np.arange(n)
    assert np.array_equal(order // block, positions // block), "a packet left its block"
    levels = np.minimum(work[order], 255)
    for b in range(0, n, block):
        assert np.all(np.diff(levels[b : b + block].astype(np.int64)) >= 0)


def test_packet_work_returns_to_tile_order() -> None:
    lane_work = UInt32([3, 9, 1, 2, 7, 7, 0, 5])  # 4 packets of 2 lanes
    order = UInt32([2, 0, 3, 1])  # position k traced packet order[k]
    assert packet_work(lane_work, 2, None).numpy().tolist() == [9, 2, 7, 5]
    # position 0 traced packet 2 (work 9), position 1 packet 0 (work 2), ...
    assert packet_work(lane_work, 2, order).numpy().tolist() == [2, 5, 9, 7]


def _scene() -> tuple[ParticleSet, Camera]:
    rng = np.random.default_rng(7)
    n = 4000
    pos = rng.random((n, 3)).astype(np.float32) * 30
    radii = rng.uniform(0.2, 0.9, n).astype(np.float32)
    ps = ParticleSet(pos, radii, attributes={"v": rng.random(n).astype(np.float32)})
    return ps, Camera.auto_frame(*ps.bounds, 90, 70)  # not whole tiles: padding lanes


def _turned(ps: ParticleSet, azimuth: float) -> Camera:
    return Camera.auto_frame(*ps.bounds, 90, 70, azimuth=azimuth, elevation=25.0)


@pytest.mark.parametrize(
    "grid_class, method, packet, unroll",
    [
        (SphereCenterGrid, "cgt", 2, 2),  # a lane is a packet
        (SphereCenterGrid, "cgt", 4, 2),  # 4 lanes share a frustum
        (SphereCenterGrid, "cgt", 4, 1),
        (StandardGrid, "standard", 2, 2),
    ],
)
def test_frames_ordered_by_work_equal_tile_order(grid_class, method, packet, unroll) -> None:
    """Each packet is traced alone, so its place in the vector changes no bit of the frame;
    the first frame (no previous) keeps tile order, the second uses the first's work."""
    ps, cam = _scene()
    grid = grid_class.build(ps)
    base = dict(method=method, packet=packet, unroll=unroll, attribute="v")
    tile = render(grid, cam, Settings(**base))
    first = render(grid, cam, Settings(**base, lane_order="work"))
    assert first.packet_work is not None and tile.packet_work is None
    work = first.packet_work.work.numpy()
    tile_edge = Settings(**base).ray_tile
    assert work.size == dr.width(cam.generate_rays("tile", tile_edge, unroll).d) // packet**2
    assert work.max() > work.min()  # packets differ in work: the order is not the identity
    second = render(grid, _turned(ps, 50.0), Settings(**base, lane_order="work"), first)
    moved = render(grid, _turned(ps, 50.0), Settings(**base))
    for a, b in ((first, tile), (second, moved)):
        for name in ("rgb", "depth", "normal", "ids"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_work_from_another_layout_is_not_used() -> None:
    ps, cam = _scene()
    grid = SphereCenterGrid.build(ps)
    first = render(grid, cam, Settings(lane_order="work"))
    other = Camera.auto_frame(*ps.bounds, 64, 64)
    frame = render(grid, other, Settings(lane_order="work"), first)  # other size: tile order
    assert np.array_equal(frame.ids, render(grid, other, Settings()).ids)
    assert frame.packet_work.key != first.packet_work.key


def test_second_frame_ordered_by_work_compiles_nothing() -> None:
    ps, cam = _scene()
    grid = SphereCenterGrid.build(ps)
    settings = Settings(lane_order="work")
    frames = [render(grid, cam, settings)]

    def warmup() -> None:  # the first ordered frame, and the first replay of its traversal
        for _ in range(2):
            frames.append(render(grid, cam, settings, frames[-1]))

    def again() -> None:
        frames.append(render(grid, _turned(ps, 60.0), settings, frames[-1]))

    history, compiled = compiled_kernels(warmup, again)
    assert history
    assert not compiled, f"{len(compiled)} kernels compiled for a second ordered frame"


def test_rays_made_in_packet_order_are_the_tile_rays_moved() -> None:
    ps, cam = _scene()
    tile = cam.generate_rays("tile", 8, 2)
    n_packets = dr.width(tile.d) // 4
    order = np.random.default_rng(3).permutation(n_packets).astype(np.uint32)
    moved = cam.generate_rays("tile", 8, 2, packet_order=UInt32(order), packet_rays=4)
    source = (order[:, None] * 4 + np.arange(4)).ravel()
    for name in ("pixel", "valid"):
        assert np.array_equal(getattr(moved, name).numpy(), getattr(tile, name).numpy()[source])
    for i in range(3):
        assert np.array_equal(moved.d[i].numpy(), tile.d[i].numpy()[source])
