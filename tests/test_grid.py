"""Grid invariants against host (numpy) references: the sphere-center grid and the standard grid."""

from __future__ import annotations

import subprocess
import sys

import drjit as dr
import numpy as np
import pytest
from drjit.llvm import UInt32
from jit_checks import compiled_kernels

from cgt_drjit import ParticleSet
from cgt_drjit.grid import SphereCenterGrid, StandardGrid, counting_sort, resolution, sphere_center
from cgt_drjit.grid.cell_sort import cell_starts, sort_by_cell
from cgt_drjit.grid.counting_sort import cell_slots
from cgt_drjit.grid.layout import cell_coords_numpy, linear_cell_numpy
from cgt_drjit.grid.particle_data import records_numpy, upload_records


def random_scene(n: int, seed: int = 0, polydisperse: bool = False, k: int = 2) -> ParticleSet:
    rng = np.random.default_rng(seed)
    pos = rng.random((n, 3)) * np.array([40.0, 25.0, 10.0]) - 7.0
    radii = rng.uniform(0.1, 1.0, n) if polydisperse else 0.5
    attrs = {f"a{i}": rng.normal(i, 1.0 + i, n) for i in range(k)}
    return ParticleSet(pos, radii, attrs)


SCENES = {
    "uniform": lambda: random_scene(5000),
    "polydisperse": lambda: random_scene(3000, seed=1, polydisperse=True, k=4),
    "no-attributes": lambda: random_scene(2000, seed=2, k=0),
    "single": lambda: ParticleSet(np.array([[1.0, 2.0, 3.0]]), 0.25, {"t": [7.0]}),
    "one-point": lambda: ParticleSet(np.ones((50, 3)), 0.3, {"t": np.arange(50.0)}),
    "flat": lambda: ParticleSet(
        np.c_[np.random.default_rng(3).random((800, 2)) * 30, np.full(800, 4.0)], 0.4
    ),
    "line": lambda: ParticleSet(np.c_[np.linspace(0, 10, 300), np.zeros((300, 2))], 0.1),
}


def sorted_cells(grid) -> np.ndarray:
    """Cell of each stored entry, read off the CSR starts."""
    counts = grid.cell_counts_numpy()
    return np.repeat(np.arange(len(counts)), counts)


# -- 1. resolution rule -------------------------------------------------------


def test_01_resolution_rule_matches_paper():
    lo, hi = np.zeros(3), np.array([102.0, 50.0, 25.0])
    layout = resolution(lo, hi, 1020, lambda_=1.0)
    h = (102 * 50 * 25 / 1020) ** (1 / 3)  # = 5: cubic cells holding lambda particles each
    assert layout.h == pytest.approx(h)
    assert layout.dims == (21, 10, 5)  # ceil(d / h)
    denser = resolution(lo, hi, 1020, lambda_=8.0)
    assert denser.h == pytest.approx(h / 2)
    assert denser.dims == (41, 20, 10)


def test_02_resolution_rejects_bad_lambda():
    with pytest.raises(ValueError, match="lambda_"):
        resolution(np.zeros(3), np.ones(3), 10, lambda_=0.0)


# -- 2. sphere-center grid ----------------------------------------------------


def check_cells_of_centres(ps: ParticleSet, grid) -> int:
    """Each particle stored in its centre's cell; returns how many cells float32 moved."""
    ids = grid.ids.numpy().astype(np.int64)
    assert np.array_equal(np.sort(ids), np.arange(ps.n)), "ids must be a permutation"
    cells = sorted_cells(grid)
    assert grid.cell_start.numpy()[-1] == ps.n  # CSR sums to N
    assert len(cells) == ps.n
    # Exactly the kernel's float32 rounding ...
    expect32 = linear_cell_numpy(
        cell_coords_numpy(ps.positions[ids], grid.layout, np.float32), grid.layout
    )
    assert np.array_equal(cells, expect32)
    # ... which differs from exact float64 arithmetic only next to a cell boundary: within
    # 2 float32 ulps of the largest cell coordinate (measured 0.18 ulps, test_10b).
    c64 = cell_coords_numpy(ps.positions[ids], grid.layout, np.float64)
    c32 = cell_coords_numpy(ps.positions[ids], grid.layout, np.float32)
    off = np.any(c64 != c32, axis=1)
    if off.any():
        f = (ps.positions[ids].astype(np.float64) - np.asarray(grid.layout.lo)) / grid.layout.h
        ulp = float(np.finfo(np.float32).eps) * float(np.abs(f).max())
        assert np.all(np.abs(c64[off] - c32[off]) <= 1)
        assert np.all(np.min(np.abs(f[off] - np.round(f[off])), axis=1) <= 2 * ulp)
    return int(off.sum())


@pytest.mark.parametrize("name", list(SCENES))
def test_10_each_particle_in_the_cell_of_its_centre(name):
    ps = SCENES[name]()
    check_cells_of_centres(ps, SphereCenterGrid.build(ps))


def test_10b_centres_a_hair_from_cell_walls():
    """2000 of 5000 centres moved to within 3e-7 (relative) of a cell wall of the same
    layout: float32 puts some in the neighbouring cell (measured 629), only there."""
    base = random_scene(5000)
    layout = SphereCenterGrid.build(base).layout
    rng = np.random.default_rng(5)
    pos = base.positions.astype(np.float64)
    lo_b, hi_b = pos.min(0), pos.max(0)
    inner = np.flatnonzero(np.all((pos > lo_b + 1) & (pos < hi_b - 1), axis=1))[:2000]
    walls = np.asarray(layout.lo) + rng.integers(1, np.asarray(layout.dims) - 1,
                                                 (len(inner), 3)) * layout.h  # fmt: skip
    pos[inner] = walls * (1 + rng.uniform(-3e-7, 3e-7, walls.shape))
    ps = ParticleSet(pos, base.radii, {n: base.attribute(n) for n in base.attribute_names})
    grid = SphereCenterGrid.build(ps)
    assert grid.layout == layout  # same bounds and count: the walls are the same
    assert check_cells_of_centres(ps, grid) > 100


@pytest.mark.parametrize("name", list(SCENES))
def test_11_records_are_the_input_in_cell_order(name):
    ps = SCENES[name]()
    grid = SphereCenterGrid.build(ps)
    ids = grid.ids.numpy()
    rec = records_numpy(grid.records)
    k = len(ps.attribute_names)
    assert np.array_equal(rec[:, :3], ps.positions[ids])
    assert np.array_equal(rec[:, 3], ps.radii[ids])
    assert np.array_equal(rec[:, 4 : 4 + k], ps.attributes[ids])
    assert np.all(rec[:, 4 + k :] == 0)


def _particle_sets() -> list[ParticleSet]:
    """One radius or one each, 0-4 attributes, positions a strided view of wider rows."""
    rng = np.random.default_rng(12)
    rows = rng.random((3000, 7)) * 20 - 10
    sets = [ParticleSet(rows[:, :3], 0.3), ParticleSet(rows[:, 2:5], np.abs(rows[:, 5]) + 0.1)]
    for k in range(1, 5):
        columns = {f"a{j}": rng.random(3000) * (j + 1) for j in range(k)}
        radii = 0.2 if k % 2 else rng.random(3000) + 0.05
        sets.append(ParticleSet(rows[:, 1:4], radii, columns))
    return sets


def test_11j_records_upload_is_the_layout_in_one_kernel():
    """Each particle's 8 floats are x y z r and its attributes, then zeros; every kind of
    particle set (one radius or many, any attribute count) runs the one upload kernel."""
    sets = _particle_sets()
    for ps in sets:
        rec = records_numpy(upload_records(ps))
        k = len(ps.attribute_names)
        assert rec.shape == (ps.n, 8)
        assert np.array_equal(rec[:, :3], ps.positions)
        assert np.array_equal(rec[:, 3], ps.radii)
        assert np.array_equal(rec[:, 4 : 4 + k], ps.attributes)
        assert np.all(rec[:, 4 + k :] == 0)
    _, fresh = compiled_kernels(lambda: upload_records(sets[0]),
                                lambda: [upload_records(ps) for ps in sets])  # fmt: skip
    assert fresh == []


@pytest.mark.parametrize("lambda_", [1.0, 8.0])
@pytest.mark.parametrize("name", ["uniform", "one-point", "flat", "line", "200k"])
def test_11b_each_cells_particles_in_input_order(name, lambda_):
    """The build's order is a stable sort by cell: numpy's stable argsort of the float32
    cells (dense cells included: 8 a cell, and 50 coincident centres in one; these sizes
    take the radix sort, test_11f and test_11g the counting sort, whose atomic slots alone
    misplaced 624 of the 200k particles at lambda 8, measured, where threads race for a
    cell)."""
    if name == "200k":
        ps = ParticleSet(np.random.default_rng(0).random((200_000, 3)) * 50, 0.3)
    else:
        ps = SCENES[name]()
    grid = SphereCenterGrid.build(ps, lambda_=lambda_)
    cells = linear_cell_numpy(cell_coords_numpy(ps.positions, grid.layout, np.float32),
                              grid.layout)  # fmt: skip
    assert np.array_equal(grid.ids.numpy(), np.argsort(cells, kind="stable"))


def check_sort(cells: np.ndarray, n_cells: int) -> None:
    """sort_by_cell and cell_starts on ``cells``: numpy's stable argsort, the sorted cells,
    and the CSR starts of the counts."""
    ids, key = sort_by_cell(UInt32(cells.astype(np.uint32)), n_cells)
    starts = cell_starts(key, n_cells)
    expected = np.argsort(cells, kind="stable")
    assert np.array_equal(ids.numpy(), expected)
    assert np.array_equal(key.numpy(), cells[expected])
    counts = np.bincount(cells, minlength=n_cells)
    assert np.array_equal(starts.numpy(), np.concatenate([[0], np.cumsum(counts)[:-1]]))


@pytest.mark.parametrize(
    "n, n_cells, layout",
    [(1, 3, "random"), (2, 2, "random"), (5, 1, "random"), (50_000, 60_000, "random"),
     (60_000, 1500, "random"), (9000, 40, "random"), (160_000, 20_000, "sorted"),
     (160_000, 20_000, "reversed"), (100_000, 5_000_000, "random"), (3000, 2048, "random"),
     (3000, 2049, "random")],
)  # fmt: skip
def test_11c_sort_by_cell_is_stable_for_any_pass_count(n, n_cells, layout):
    """The radix sort equals numpy's stable argsort for one pass (up to 2048 cells), two
    and three (5M cells), for crowded cells (225 and 8 items a cell), sparse ones, and input
    already sorted or reversed; empty cells take the next filled one's start."""
    cells = np.random.default_rng(n + n_cells).integers(0, n_cells, n)
    if layout != "random":
        cells = np.sort(cells)[:: 1 if layout == "sorted" else -1]
    check_sort(cells, n_cells)


def test_11d_sort_by_cell_of_nothing():
    ids, key = sort_by_cell(UInt32(), 7)
    assert dr.width(ids) == 0 and dr.width(key) == 0
    assert np.array_equal(cell_starts(key, 7).numpy(), np.zeros(7, np.uint32))


def check_slots(cells: np.ndarray, n_cells: int) -> None:
    """cell_slots on ``cells``: exact counts, and slots that number each cell's items 0..c-1."""
    counts, slots = cell_slots(UInt32(cells.astype(np.uint32)), n_cells)
    counts, slots = counts.numpy(), slots.numpy()
    assert np.array_equal(counts, np.bincount(cells, minlength=n_cells))
    assert np.all(slots < counts[cells])
    assert len(np.unique(cells.astype(np.int64) * len(cells) + slots)) == len(cells)


@pytest.mark.parametrize("path", ["default", "rounds to the end", "atomic", "one round"])
def test_11g_cell_slots_unique_in_every_path(path, monkeypatch):
    """The counting sort (the build's above RADIX_MAX_PARTICLES): each item's slot is unique
    in its cell and below its count, whether the slots come from rounds of plain stores,
    from atomics, or from both (cells of up to 225 items); and the grid built on them is
    still the stable sort by cell."""
    rng = np.random.default_rng(4)
    if path == "rounds to the end":
        monkeypatch.setattr(counting_sort, "MAX_SLOT_ROUNDS", 400)
        monkeypatch.setattr(counting_sort, "MAX_ROUND_OCCUPANCY", 1e9)
        monkeypatch.setattr(counting_sort, "ROUND_MIN_FRACTION", 1e9)
    elif path != "default":
        monkeypatch.setattr(counting_sort, "MAX_SLOT_ROUNDS", 0 if path == "atomic" else 1)
    for n, n_cells in ((1, 3), (2, 2), (50_000, 60_000), (60_000, 1500), (9000, 40)):
        check_slots(rng.integers(0, n_cells, n), n_cells)
    monkeypatch.setattr(sphere_center, "RADIX_MAX_PARTICLES", 0)
    ps = ParticleSet(rng.random((150_000, 3)) * 40, 0.3)
    grid = SphereCenterGrid.build(ps, lambda_=0.2)
    cells = linear_cell_numpy(cell_coords_numpy(ps.positions, grid.layout, np.float32),
                              grid.layout)  # fmt: skip
    assert np.array_equal(grid.ids.numpy(), np.argsort(cells, kind="stable"))


def test_11h_rounds_stop_where_cells_are_crowded():
    """About one item an occupied cell: rounds until few are left; eight: the first only,
    then atomics (every cell would need eight rounds over all the items)."""
    rng = np.random.default_rng(5)
    for per_cell, expected in ((1, range(3, 6)), (8, range(1, 2))):
        cells = rng.integers(0, 100_000 // per_cell, 100_000).astype(np.uint32)
        counts, slots, rounds = counting_sort._slots(UInt32(cells), 100_000 // per_cell,
                                                     counting_sort.MAX_SLOT_ROUNDS)  # fmt: skip
        assert rounds in expected, (per_cell, rounds)
        assert np.array_equal(counts.numpy(), np.bincount(cells, minlength=100_000 // per_cell))


def test_11i_crowded_input_in_spatial_order_skips_the_rounds():
    """Sorted input whose cells hold 8 items each looks crowded from its first items, and
    takes atomics alone; the same cells in random order, or sparse sorted ones, do not."""
    rng = np.random.default_rng(7)
    crowded = np.sort(rng.integers(0, 20_000, 160_000)).astype(np.uint32)
    sparse = np.sort(rng.integers(0, 200_000, 160_000)).astype(np.uint32)

    def looks_crowded(cells: np.ndarray, n_cells: int) -> bool:
        return counting_sort._looks_crowded(UInt32(cells), dr.empty(UInt32, n_cells))

    assert looks_crowded(crowded, 20_000)
    assert not looks_crowded(rng.permutation(crowded), 20_000)
    assert not looks_crowded(sparse, 200_000)
    for cells, n_cells in ((crowded, 20_000), (sparse, 200_000)):
        check_slots(cells.astype(np.int64), n_cells)


@pytest.mark.parametrize("name", ["uniform", "polydisperse", "one-point", "flat", "line"])
def test_11f_radix_and_counting_sorts_build_the_same_grid(name, monkeypatch):
    """Above RADIX_MAX_PARTICLES the build sorts by counting instead of by radix: both give
    the same grid bit for bit (ids, cell starts, records, macrocells), crowded cells too."""
    ps = SCENES[name]()
    built = []
    for limit in (10**9, 0):
        monkeypatch.setattr(sphere_center, "RADIX_MAX_PARTICLES", limit)
        grid = SphereCenterGrid.build(ps, lambda_=4.0)
        m = grid.macrocells.numpy()
        built.append([grid.ids.numpy(), grid.cell_start.numpy(), grid.records.numpy(),
                      m["count"], *m["vmin"], *m["vmax"]])  # fmt: skip
    for a, b in zip(*built, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("sort", ["radix", "counting"])
def test_11e_builds_of_any_data_compile_once(sort):
    """Builds of unlike data (a lattice, one particle a cell, few cells: one radix pass and
    no atomic slots; crowded cells, atomic slots; the same points shuffled, two passes): in
    a fresh process the build after the first compiles (or loads from disk) no kernel, in
    either order, by either sort."""
    script = """
import sys
import drjit as dr, numpy as np
from cgt_drjit import ParticleSet
from cgt_drjit.grid import SphereCenterGrid, sphere_center
sphere_center.RADIX_MAX_PARTICLES = LIMIT
lattice = np.stack(np.meshgrid(*[np.arange(20.0)] * 3), -1).reshape(-1, 3)
pos = np.random.default_rng(6).random((20_000, 3)) * [30, 20, 10]
scenes = {"lattice": (ParticleSet(lattice, 0.3), 64.0),
          "crowded": (ParticleSet(np.repeat(pos, 8, axis=0), 0.3), 1.0),
          "shuffled": (ParticleSet(pos[::-1] * 1.5, 0.3), 1.0)}
for name, first in enumerate(sys.argv[1:]):
    ps, lambda_ = scenes[first]
    if name:
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history()
    SphereCenterGrid.build(ps, lambda_)
history = dr.kernel_history((dr.KernelType.JIT,))
print(len(history), sum(1 for k in history if not k["cache_hit"] or k["cache_disk"]))
"""
    for order in (("lattice", "crowded"), ("crowded", "shuffled"), ("shuffled", "lattice")):
        code = script.replace("LIMIT", str(10**9 if sort == "radix" else 0))
        out = subprocess.run([sys.executable, "-c", code, *order], capture_output=True,
                             text=True, timeout=300, check=True).stdout  # fmt: skip
        launched, fresh = map(int, out.split()[-2:])
        assert launched > 0 and fresh == 0, f"{order}: {fresh} of {launched} kernels compiled"


@pytest.mark.parametrize("name", ["uniform", "polydisperse", "one-point", "flat", "line"])
@pytest.mark.parametrize("macrocell", [1, 3, 6])
def test_12_macrocell_counts_and_bounds_exact(name, macrocell):
    ps = SCENES[name]()
    grid = SphereCenterGrid.build(ps, macrocell=macrocell)
    lay = grid.layout
    ids = grid.ids.numpy()
    c = cell_coords_numpy(ps.positions[ids], lay, np.float32) // macrocell
    mx, my, _ = lay.macro_dims
    macro = c[:, 0] + mx * (c[:, 1] + my * c[:, 2])
    mc = grid.macrocells.numpy()
    assert np.array_equal(mc["count"], np.bincount(macro, minlength=lay.nmacrocells))
    for a in range(len(ps.attribute_names)):
        vals = ps.attributes[ids, a]
        lo = np.full(lay.nmacrocells, np.inf, np.float32)
        hi = np.full(lay.nmacrocells, -np.inf, np.float32)
        np.minimum.at(lo, macro, vals)
        np.maximum.at(hi, macro, vals)
        assert np.array_equal(mc["vmin"][a], lo)
        assert np.array_equal(mc["vmax"][a], hi)
    assert np.all(np.isinf(mc["vmin"][len(ps.attribute_names) :]))


def test_13_memory_accounting():
    ps = SCENES["uniform"]()
    grid = SphereCenterGrid.build(ps)
    expected = 32 * ps.n + 4 * (grid.layout.ncells + 1) + 4 * ps.n + grid.macrocells.memory_bytes
    assert grid.memory_bytes == expected
    assert set(grid.phase_ms) == {"insert", "merge", "macrocells"}
    assert all(v >= 0 for v in grid.phase_ms.values())
    # A build from particles also times its host side (bounds, layout, upload), which a
    # series step pays; one from records already uploaded has none.
    assert grid.prepare_ms > 0
    assert grid.total_ms == grid.prepare_ms + grid.build_ms
    again = SphereCenterGrid.build_from_records(grid.records, grid.layout, ps.n, ps.r_max)
    assert again.prepare_ms == 0.0 and again.total_ms == again.build_ms


def test_14_second_build_of_another_scene_compiles_nothing():
    other = ParticleSet(
        np.random.default_rng(9).random((7777, 3)) * [3, 90, 7],
        0.2,
        {"a0": np.ones(7777), "a1": np.zeros(7777)},
    )

    def first_build():
        SphereCenterGrid.build(random_scene(3000, seed=5))
        StandardGrid.build(random_scene(3000, seed=5))

    built = {}

    def second_build():
        built["sc"] = SphereCenterGrid.build(other)
        built["std"] = StandardGrid.build(other)

    history, compiled = compiled_kernels(first_build, second_build)
    assert built["sc"].layout.dims != SphereCenterGrid.build(random_scene(3000, seed=5)).layout.dims
    assert built["std"].n_refs > 0
    assert history, "the builds launched no JIT kernel at all?"
    assert not compiled, f"{len(compiled)} kernel(s) compiled for a grid of other dimensions"


# -- 3. standard grid ---------------------------------------------------------


def numpy_references(ps: ParticleSet, layout) -> set[tuple[int, int]]:
    """Every (cell, particle) pair whose cell the particle's bounding box overlaps."""
    r = ps.radii[:, None]
    lo = cell_coords_numpy(ps.positions - r, layout, np.float32)
    hi = cell_coords_numpy(ps.positions + r, layout, np.float32)
    pairs = set()
    for i in range(ps.n):
        xs, ys, zs = (range(lo[i, a], hi[i, a] + 1) for a in range(3))
        for z in zs:
            for y in ys:
                for x in xs:
                    pairs.add((int(linear_cell_numpy(np.array([x, y, z]), layout)), i))
    return pairs


@pytest.mark.parametrize("name", ["uniform", "polydisperse", "single", "one-point", "flat"])
def test_20_standard_grid_references_equal_enumeration(name):
    ps = SCENES[name]()
    grid = StandardGrid.build(ps)
    cells = sorted_cells(grid)
    refs = grid.refs.numpy()
    got = set(zip(cells.tolist(), refs.tolist(), strict=True))
    assert len(got) == len(refs), "a particle is referenced twice in one cell"
    assert got == numpy_references(ps, grid.layout)
    assert grid.cell_start.numpy()[-1] == grid.n_refs


def test_21_standard_grid_macrocells_cover_references():
    ps = SCENES["polydisperse"]()
    grid = StandardGrid.build(ps, macrocell=4)
    lay = grid.layout
    cells = sorted_cells(grid)
    refs = grid.refs.numpy()
    nx, ny, _ = lay.dims
    cx, cy, cz = cells % nx, (cells // nx) % ny, cells // (nx * ny)
    mx, my, _ = lay.macro_dims
    macro = cx // 4 + mx * (cy // 4 + my * (cz // 4))
    mc = grid.macrocells.numpy()
    assert np.array_equal(mc["count"], np.bincount(macro, minlength=lay.nmacrocells))
    for a in range(4):
        lo = np.full(lay.nmacrocells, np.inf, np.float32)
        np.minimum.at(lo, macro, ps.attributes[refs, a])
        assert np.array_equal(mc["vmin"][a], lo)


def test_22_standard_grid_uses_more_memory_than_sphere_center():
    ps = SCENES["uniform"]()
    std, sc = StandardGrid.build(ps), SphereCenterGrid.build(ps)
    assert std.n_refs >= ps.n
    assert std.memory_bytes > sc.memory_bytes - 4 * ps.n  # the id map is the only extra of sc
