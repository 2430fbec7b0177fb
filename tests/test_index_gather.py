"""Index arrays read in pairs (``traversal/index_gather.py``): the same values as plain
gathers, and the same hits from every traversal that reads them, on grids whose index
arrays have odd lengths (padded) as well as even ones."""

from __future__ import annotations

import drjit as dr
import numpy as np
import pytest
from drjit.llvm import Bool, UInt32
from scenes import GRIDS, KINDS, framing, scene

from cgt_drjit.traversal import trace_cgt
from cgt_drjit.traversal.index_gather import gather_index, padded, resolve_pairs
from cgt_drjit.traversal.kernel_grid import kernel_grid
from cgt_drjit.traversal.single_ray import trace_single_ray


@pytest.mark.parametrize("n", [1, 2, 7, 1000, 1001])
def test_pair_reads_equal_plain_reads(n):
    rng = np.random.default_rng(n)
    values = rng.integers(0, 2**32, n, dtype=np.uint64).astype(np.uint32)
    source = padded(UInt32(values))
    assert dr.width(source) % 2 == 0 and dr.width(source) - n in (0, 1)
    index = UInt32(rng.integers(0, n, 5000).astype(np.uint32))
    active = Bool(rng.random(5000) < 0.7)
    plain = gather_index(source, index, active, pairs=False).numpy()
    pairs = gather_index(source, index, active, pairs=True).numpy()
    assert np.array_equal(plain, pairs)
    assert np.array_equal(pairs, np.where(active.numpy(), values[index.numpy()], 0))


def test_pair_view_index_arrays_are_even_and_start_with_the_grid_arrays():
    for grid_cls in GRIDS.values():
        grid = grid_cls.build(scene("uniform"))
        assert grid.kernel_copy_bytes == 0
        view = kernel_grid(grid, pairs=True)
        index_arrays = dr.width(grid.cell_start) + dr.width(grid.macrocells.count)
        index_arrays += dr.width(grid.refs) if view.refs is not None else 0
        assert index_arrays * 4 <= grid.kernel_copy_bytes <= (index_arrays + 3) * 4
        assert grid.summary()["kernel_copy_bytes"] == grid.kernel_copy_bytes
        assert kernel_grid(grid) is not view and kernel_grid(grid).cell_start is grid.cell_start
        with pytest.raises(ValueError, match="pairs"):
            kernel_grid(kernel_grid(grid), pairs=True)
        arrays = [(view.cell_start, grid.cell_start), (view.macro_count, grid.macrocells.count)]
        if view.refs is not None:
            arrays.append((view.refs, grid.refs))
        for seen, own in arrays:
            assert dr.width(seen) % 2 == 0
            assert np.array_equal(seen.numpy()[: dr.width(own)], own.numpy())


def test_machine_default_is_a_bool_and_none_resolves_to_it():
    assert resolve_pairs(None) in (True, False)
    assert resolve_pairs(True) is True and resolve_pairs(False) is False


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("grid_name", list(GRIDS))
def test_every_traversal_hits_the_same_with_pair_reads(kind, grid_name):
    ps = scene(kind)
    grid = GRIDS[grid_name].build(ps)
    rays = framing(ps).generate_rays("tile", 2, 2)
    for trace in (
        lambda p: trace_cgt(grid, rays.o, rays.d, rays.valid, rays_per_lane=4, pair_gathers=p),
        lambda p: trace_cgt(grid, rays.o, rays.d, rays.valid, packet_lanes=4, pair_gathers=p),
        lambda p: trace_single_ray(grid, rays.o, rays.d, rays.valid, pair_gathers=p),
    ):
        plain, pairs = trace(False), trace(True)
        assert np.array_equal(plain.ids.numpy(), pairs.ids.numpy())
        assert np.array_equal(plain.t.numpy(), pairs.t.numpy())
        assert int(dr.count(pairs.ids != 0xFFFFFFFF)[0]) > 0


@pytest.mark.parametrize("flat", [False, True])
@pytest.mark.parametrize("pairs", [False, True])
def test_no_traversal_reads_out_of_bounds(flat, pairs, capfd):
    """Dr.Jit's debug mode checks every gather's index. The flat loop used to look at the
    slab of the slice past a lane's last one (outside the grid): reads of macrocell
    count -1, harmless as single reads beside the array, a crash as pair reads."""
    ps = scene("uniform")
    rays = framing(ps).generate_rays("tile", 2, 2)
    dr.set_flag(dr.JitFlag.Debug, True)
    try:
        for grid_cls in GRIDS.values():
            grid = grid_cls.build(ps)
            for lanes, per_lane in ((1, 4), (4, 1), (1, 1)):
                hits = trace_cgt(grid, rays.o, rays.d, rays.valid, packet_lanes=lanes,
                                 rays_per_lane=per_lane, flat=flat, pair_gathers=pairs)  # fmt: skip
                dr.eval(hits.t, hits.ids)
            dr.eval(trace_single_ray(grid, rays.o, rays.d, rays.valid, pair_gathers=pairs).t)
        dr.sync_thread()
    finally:
        dr.set_flag(dr.JitFlag.Debug, False)
    err = capfd.readouterr().err
    assert "out-of-bounds" not in err, err[:2000]
