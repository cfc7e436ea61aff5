"""Each SPH kernel against the float64 brute-force reference (tests/reference_sph.py).

Random particle sets include the awkward cases: coincident particles, a particle alone far
from the others, and particles far outside the neighbour grid's box (they share its border cells).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import reference_sph as ref
import warp as wp
from sph_harness import Particles

H = 0.1


def awkward_cloud(n=300, seed=0, offset=(0.0, 0.0, 0.0)):
    """Random points in a (4h)³ box, plus 5 coincident pairs, a triple, a lone far particle,
    and points well outside the grid's nominal range; returns positions and masses."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 4 * H, (n, 3))
    x[10:15] = x[0:5]  # coincident pairs
    x[20:23] = x[30]  # a triple
    x[40] = (40 * H, -30 * H, 25 * H)  # alone
    x[41:50] = rng.uniform(-60 * H, -56 * H, (9, 3))  # far outside the grid's box, some neighbours
    x += np.asarray(offset)
    m = rng.uniform(0.5, 1.5, n) * 1e-3
    return x, m


def rel_err(a, b):
    scale = np.abs(b).max()
    return np.abs(a - b).max() / (scale if scale > 0 else 1.0)


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (-5.3, 2.1, -0.7)])
def test_neighbour_lists_match_brute_force(device, offset):
    x, _ = awkward_cloud(offset=offset)
    p = Particles(x, H, device)
    lists = p.neighbour_lists()
    expected = ref.pairwise(x, H)
    for i, (got, want) in enumerate(zip(lists, expected, strict=True)):
        # float32 positions: a pair exactly at distance h may flip; there is none at this seed.
        np.testing.assert_array_equal(got, np.sort(want), err_msg=f"particle {i}")
    counts = p.neighbour_counts()
    np.testing.assert_array_equal(counts, [len(e) for e in expected])
    assert counts[40] == 1  # the lone particle sees only itself


def test_grid_negative_coordinates_match_brute_force(device):
    # Warp's hash grid was reported to miss neighbours at negative coordinates (NVIDIA/warp #1256).
    rng = np.random.default_rng(3)
    for lo, hi in ((-1.0, 1.0), (-5.0, -3.0)):
        x = rng.uniform(lo, hi, (4000, 3))
        p = Particles(x, 0.1, device, box=((lo,) * 3, (hi,) * 3))
        expected = np.array([len(e) for e in ref.pairwise(x, 0.1)])
        np.testing.assert_array_equal(p.neighbour_counts(), expected)


@pytest.mark.parametrize("cell_ratio", [0.25, 0.5, 1.0, 2.5])
def test_neighbours_do_not_depend_on_cell_size(device, cell_ratio):
    # Smaller cells only trim the candidates: the neighbours found stay the brute-force ones,
    # including those in border cells (points outside the box) and in rows cut by the sphere.
    x, _ = awkward_cloud(seed=4)
    p = Particles(x, H, device, box=((0.0, 0.0, 0.0), (0.4, 0.4, 0.4)), cell_ratio=cell_ratio)
    expected = ref.pairwise(x, H)
    np.testing.assert_array_equal(p.neighbour_counts(), [len(e) for e in expected])


def test_density_pass_lists_the_neighbours(device):
    x, m = awkward_cloud(seed=8)
    p = Particles(x, H, device, mass=m)
    p.density_pressure()
    order, counts = p.neighbours.order.numpy(), p.list_counts.numpy()
    table = p.lists.numpy()  # entry m of slot k at [m, k]
    expected = ref.pairwise(x, H)
    for k, i in enumerate(order):
        assert counts[k] == len(expected[i])
        np.testing.assert_array_equal(np.sort(order[table[: counts[k], k]]), np.sort(expected[i]))


def test_grid_sorts_points_into_cells(device):
    from warp_erosion.neighbours import NeighbourGrid

    rng = np.random.default_rng(6)
    x = rng.uniform(-0.2, 1.2, (500, 3))  # some outside the box: clamped into border cells
    x[100:300] = x[5]  # one crowded cell: CUDA's atomics hand out its ranks in any order
    grid = NeighbourGrid((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 0.1, len(x), device)
    grid.build(wp.array(x.astype(np.float32), dtype=wp.vec3, device=device))
    order, first = grid.order.numpy(), grid.first.numpy()
    assert sorted(order.tolist()) == list(range(len(x)))  # a permutation
    cells = np.clip(np.floor(x / 0.1), 0, 9).astype(int)
    key = cells[:, 0] + 10 * (cells[:, 1] + 10 * cells[:, 2])
    np.testing.assert_array_equal(np.diff(key[order]) >= 0, True)  # slots in cell order
    assert first[0] == 0 and first[-1] == len(x) and len(first) == 1001
    np.testing.assert_array_equal(np.diff(first), np.bincount(key, minlength=1000))
    # Stable: within a cell, particles keep their index order (the order of a stable sort).
    np.testing.assert_array_equal(order, np.argsort(key, kind="stable"))


def test_grid_coarsens_a_domain_much_larger_than_its_particles():
    from warp_erosion.neighbours import CELLS_PER_PARTICLE_LIMIT, grid_shape

    size, dims = grid_shape((0.0, 0.0, 0.0), (100.0, 100.0, 100.0), 0.01, 1000)
    assert size > 0.01 and np.prod(dims) <= CELLS_PER_PARTICLE_LIMIT * 1000 + 4096
    size, dims = grid_shape((0.0, 0.0, 0.0), (1.0, 0.5, 0.25), 0.1, 1000)
    assert size == 0.1 and dims == (10, 5, 3)


def test_non_finite_particle_finds_no_neighbours_and_spoils_none(device):
    x, _ = awkward_cloud(seed=7)
    expected = [len(e) for e in ref.pairwise(x, H)]
    x[3] = np.nan
    p = Particles(x, H, device)
    counts = p.neighbour_counts()
    assert counts[3] == 0
    others = np.array([np.count_nonzero(np.linalg.norm(x - x[i], axis=1) < H) for i in range(len(x))])
    np.testing.assert_array_equal(np.delete(counts, 3), np.delete(others, 3))
    assert expected != list(counts)  # particle 3 had neighbours before it went bad


@pytest.mark.parametrize("eos", ["tait", "ideal_gas"])
@pytest.mark.parametrize("clamp", [False, True])
def test_density_and_pressure_match_reference(device, eos, clamp):
    x, m = awkward_cloud()
    p = Particles(x, H, device, mass=m)
    rho, pressure = p.density_pressure(
        eos=eos, clamp=clamp, rest_density=1.0, sound_speed=3.0, stiffness=9.0, rest_pressure=0.5
    )
    rho_ref = ref.density(x, m, H)
    if eos == "tait":
        p_ref = ref.pressure_tait(rho_ref, 1.0, 3.0, clamp_negative=clamp)
    else:
        p_ref = ref.pressure_ideal(rho_ref, 9.0, 1.0, 0.5, clamp_negative=clamp)
    assert rel_err(rho, rho_ref) < 1e-5
    assert rel_err(pressure, p_ref) < 1e-4
    assert np.all(np.isfinite(rho)) and np.all(np.isfinite(pressure))
    if clamp:
        assert pressure.min() >= 0.0


def test_lone_particle_density_is_its_self_contribution(device):
    p = Particles([[0.5, 0.5, 0.5]], H, device, mass=[2.0])
    rho, _ = p.density_pressure()
    assert rho[0] == pytest.approx(2.0 * 315.0 / (64.0 * np.pi * H**3), rel=1e-6)
    a = p.accelerations(gravity=(0.0, -9.81, 0.0), viscosity=0.1)
    np.testing.assert_allclose(a, [[0.0, -9.81, 0.0]], rtol=1e-6)


def test_empty_particle_set_launches_cleanly(device):
    p = Particles(np.zeros((0, 3)), H, device)
    rho, pressure = p.density_pressure()
    assert rho.shape == (0,) and pressure.shape == (0,)
    assert p.accelerations(viscosity=0.1).shape == (0, 3)


@pytest.mark.parametrize("lists", ["listed", "searched", "overflowing"])
def test_pressure_acceleration_matches_reference(device, lists):
    # The force kernel loops over the density pass's neighbour lists, searches the grid where
    # there are none, and mixes both where some lists overflow their capacity (here 12).
    x, m = awkward_cloud(seed=1)
    p = Particles(x, H, device, mass=m, list_capacity=12 if lists == "overflowing" else 64)
    rho_ref = ref.density(x, m, H)
    p_ref = ref.pressure_tait(rho_ref, 1.0, 3.0)
    p.set_density_pressure(rho_ref, p_ref, lists=lists != "searched")
    if lists == "overflowing":
        counts = p.list_counts.numpy()
        assert (counts > 12).any() and (counts <= 12).any()
    a = p.accelerations()
    a_ref = ref.pressure_acceleration(x, m, rho_ref, p_ref, H)
    assert np.all(np.isfinite(a))
    assert rel_err(a, a_ref) < 1e-4


def test_viscosity_acceleration_matches_reference(device):
    x, m = awkward_cloud(seed=2)
    rng = np.random.default_rng(7)
    v = rng.normal(0.0, 1.0, x.shape)
    p = Particles(x, H, device, mass=m, velocities=v)
    rho_ref = ref.density(x, m, H)
    p.set_density_pressure(rho_ref, np.zeros(len(x)))  # isolate viscosity
    a = p.accelerations(viscosity=0.3)
    a_ref = ref.viscosity_acceleration(x, v, m, rho_ref, 0.3, H)
    assert rel_err(a, a_ref) < 1e-4


def test_surface_tension_matches_reference(device):
    x, m = awkward_cloud(seed=4)
    p = Particles(x, H, device, mass=m)
    rho_ref = ref.density(x, m, H)
    p.set_density_pressure(rho_ref, np.zeros(len(x)))
    normal_ref, lap_ref = ref.color_field(x, m, rho_ref, H)
    normal, lap = p.colour_field()
    assert rel_err(normal, normal_ref) < 1e-4
    assert rel_err(lap, lap_ref) < 1e-4
    # A threshold at the median |n| makes about half the particles interior; keep away from
    # particles within 1% of it, where float32 rounding may decide differently.
    norms = np.linalg.norm(normal_ref, axis=1)
    threshold = float(np.median(norms))
    a = p.accelerations(surface_tension=0.07, threshold=threshold)
    a_ref = ref.surface_tension_acceleration(x, m, rho_ref, 0.07, threshold, H)
    clear = np.abs(norms - threshold) > 0.01 * threshold
    assert clear.sum() > 200
    assert rel_err(a[clear], a_ref[clear]) < 1e-4
    assert np.all(a[norms < 0.99 * threshold] == 0.0)


def test_boundary_volume_and_solid_density_match_reference(device):
    rng = np.random.default_rng(5)
    fluid = rng.uniform(0.0, 0.4, (150, 3))
    solid = rng.uniform(0.0, 0.4, (120, 3))
    solid[5] = solid[6]  # coincident solid samples
    x = np.concatenate([fluid, solid])
    m = np.concatenate([rng.uniform(0.5, 1.5, 150) * 1e-3, np.zeros(120)])
    phase = np.concatenate([np.zeros(150), np.ones(120)])
    p = Particles(x, H, device, mass=m, phase=phase)
    psi = p.boundary_volume_mass(rest_density=1.0)
    v_ref = ref.boundary_volume(solid, H)
    assert rel_err(psi[150:], 1.0 * v_ref) < 1e-5
    assert np.all(psi[:150] == 0.0)
    rho, pressure = p.density_pressure(rest_density=1.0, sound_speed=3.0)
    rho_ref = ref.fluid_density_with_boundary(fluid, m[:150], solid, v_ref, 1.0, H)
    assert rel_err(rho[:150], rho_ref) < 1e-5
    a = p.accelerations(rest_density=1.0, solids=True)
    # Fluid-fluid pressure plus the mirrored boundary pressure, no friction (v = 0).
    p_ref = ref.pressure_tait(rho_ref, 1.0, 3.0)
    a_ref = ref.pressure_acceleration(fluid, m[:150], rho_ref, p_ref, H)
    a_ref += ref.boundary_pressure_acceleration(fluid, rho_ref, p_ref, solid, v_ref, 1.0, H)
    assert rel_err(a[:150], a_ref) < 1e-4
    assert np.all(a[150:] == 0.0)


def _images(x, lower, upper):
    """All 27 images of x across the box walls (identity included): the method of images."""
    out = []
    for choice in itertools.product((0, 1, 2), repeat=3):
        g = x.copy()
        for axis, c in enumerate(choice):
            if c == 1:
                g[:, axis] = 2 * lower[axis] - g[:, axis]
            elif c == 2:
                g[:, axis] = 2 * upper[axis] - g[:, axis]
        out.append(g)
    return out


@pytest.mark.parametrize("split_walls", [False, True], ids=["one_loop", "split"])
def test_wall_ghosts_match_method_of_images(device, split_walls):
    rng = np.random.default_rng(6)
    x = rng.uniform(0.0, 1.0, (400, 3))
    x[:60, 0] = rng.uniform(0.0, 0.05, 60)  # crowd a wall, an edge and a corner
    x[60:90, :2] = rng.uniform(0.0, 0.05, (30, 2))
    x[90:100] = rng.uniform(0.95, 1.0, (10, 3))
    m = rng.uniform(0.5, 1.5, 400) * 1e-3
    v = rng.normal(0.0, 1.0, (400, 3))
    p = Particles(x, H, device, mass=m, velocities=v)
    rho, pressure = p.density_pressure(
        rest_density=1.0, sound_speed=3.0, walls="box", split_walls=split_walls
    )
    images = _images(x, (0, 0, 0), (1, 1, 1))
    all_x = np.concatenate(images)
    all_m = np.tile(m, 27)
    rho_ref = ref.density(np.concatenate([x, all_x[400:]]), all_m, H)[:400]
    assert rel_err(rho, rho_ref) < 1e-5
    p_ref = ref.pressure_tait(rho_ref, 1.0, 3.0)
    a = p.accelerations(rest_density=1.0, walls="box", split_walls=split_walls)
    # Pressure from real neighbours and from images; an image of j has j's density and pressure.
    xs = np.concatenate([x, all_x[400:]])
    a_ref = ref.pressure_acceleration(xs, all_m, np.tile(rho_ref, 27), np.tile(p_ref, 27), H)[:400]
    # Self-images: pressure_acceleration skips j == i only for the real particle, as the kernel.
    assert rel_err(a, a_ref) < 1e-4


@pytest.mark.parametrize("count", [0, 1, 257, 3001])
def test_stability_check_kernel_matches_numpy(device, count):
    """Block-reduced maxima and non-finite count against float64 NumPy, for counts that leave a
    partial last block, with solids (ignored), NaN and infinite values among the fluid."""
    from warp_erosion.kernels import diagnostics as k_diagnostics

    rng = np.random.default_rng(count)
    phase = np.where(rng.uniform(size=count) < 0.8, 0, 1).astype(np.int32)
    x, v, a = (rng.normal(size=(count, 3)) * s for s in (1.0, 3.0, 50.0))
    rho = rng.uniform(900.0, 1100.0, count)
    if count > 3:
        v[1, 0], x[2, 2], rho[3] = np.nan, np.inf, np.nan
        v[count - 1] = 1e6  # the fastest, in the last (partial) block
        phase[[1, 2, 3, count - 1]] = 0
        v[phase == 1] *= 1e3  # solids never count
    block = k_diagnostics.check_block_dim(wp.get_device(device).is_cuda)
    extremes = wp.zeros(2, dtype=float, device=device)
    bad = wp.zeros(1, dtype=wp.int32, device=device)
    from warp_erosion.kernels.fields import State

    state = State()
    state.positions, state.velocities, state.accelerations = (
        wp.array(q.astype(np.float32), dtype=wp.vec3, device=device) for q in (x, v, a)
    )
    state.density = wp.array(rho.astype(np.float32), dtype=float, device=device)
    state.phase = wp.array(phase, dtype=wp.int32, device=device)
    wp.launch_tiled(
        k_diagnostics.check_fluid_state,
        dim=[(count + block - 1) // block],
        block_dim=block,
        device=device,
        inputs=[count, state],
        outputs=[extremes, bad],
    )
    fluid = phase == 0
    finite = fluid & np.all(np.isfinite(np.hstack([x, v, a, rho[:, None]])), axis=1)
    speed = np.linalg.norm(v[finite], axis=1).max(initial=0.0)
    accel = np.linalg.norm(a[finite], axis=1).max(initial=0.0)
    assert bad.numpy()[0] == np.count_nonzero(fluid & ~finite)
    np.testing.assert_allclose(extremes.numpy(), [speed, accel], rtol=1e-6)
