"""Physics checks of the solver as a whole (the SPH kernels one by one are in test_sph_kernels)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sph_harness import Particles

from warp_erosion.config import (
    DomainConfig,
    FluidBlock,
    FluidConfig,
    SceneConfig,
    SimulationConfig,
)
from warp_erosion.scene import Scene, fluid_particle_mass, poly6_lattice_sum
from warp_erosion.solver import Simulation

H = 0.1


def test_two_compressed_particles_repel(device):
    # Two particles half a support apart, heavy enough to be above rest density: p > 0.
    x = np.array([[0.5, 0.5, 0.5], [0.55, 0.5, 0.5]])
    p = Particles(x, H, device, mass=[1.0, 1.0])
    rho, pressure = p.density_pressure(rest_density=1.0, sound_speed=1.0)
    assert np.all(pressure > 0)
    a = p.accelerations()
    assert a[0, 0] < 0.0 < a[1, 0]  # pushed apart along the line joining them
    np.testing.assert_allclose(a[0], -a[1], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(a[:, 1:], 0.0, atol=1e-9 * np.abs(a).max())


def test_pairwise_forces_conserve_momentum(device):
    rng = np.random.default_rng(11)
    x = rng.uniform(0.0, 0.5, (500, 3))
    m = rng.uniform(0.5, 1.5, 500) * 1e-3
    v = rng.normal(0.0, 1.0, (500, 3))
    p = Particles(x, H, device, mass=m, velocities=v)
    p.density_pressure(rest_density=1.0, sound_speed=3.0)
    a = p.accelerations(viscosity=0.2, artificial_viscosity=0.1, sound_speed=3.0)
    total = (m[:, None] * a).sum(axis=0)
    scale = (m[:, None] * np.abs(a)).sum(axis=0)
    assert np.all(np.abs(total) < 1e-5 * scale)


@pytest.mark.parametrize("ratio", [1.5, 2.0, 3.0])
def test_kernel_normalises_inside_a_lattice(device, ratio):
    spacing = 0.05
    h = ratio * spacing
    k = (np.arange(13) - 6) * spacing
    x = np.stack([g.ravel() for g in np.meshgrid(k, k, k, indexing="ij")], axis=1)
    centre = int(np.argmin(np.linalg.norm(x, axis=1)))
    volume = spacing**3
    p = Particles(x, h, device, mass=np.full(len(x), volume))  # ρ0 = 1: Σ V W
    rho, _ = p.density_pressure(rest_density=1.0)
    assert rho[centre] == pytest.approx(poly6_lattice_sum(spacing, h) * volume, rel=1e-5)
    assert abs(rho[centre] - 1.0) < 0.06  # 0.949, 1.010, 1.002 at ratios 1.5, 2, 3
    # Σ V ∇W ≈ 0 at a lattice site: a uniform pressure gives no force there.
    p.set_density_pressure(np.ones(len(x)), np.ones(len(x)))
    a = p.accelerations(rest_density=1.0)
    assert np.linalg.norm(a[centre]) < 1e-4 / h


def test_calibrated_mass_gives_rest_density_in_the_interior(device):
    scene = _box_scene(
        upper=(0.3, 0.3, 0.3), block=((0.0, 0.0, 0.0), (0.3, 0.3, 0.3)), gravity=(0.0, 0.0, 0.0)
    )
    sim = Simulation(scene, device)
    # With wall ghosts every particle, at the walls and in the corners too, starts at ρ0.
    np.testing.assert_allclose(sim.density(), 1000.0, rtol=2e-5)


def test_free_fall_follows_velocity_verlet_exactly(device):
    cfg = SceneConfig(
        simulation=SimulationConfig(fps=10.0, time_step=0.01, gravity=(0.3, -9.81, 0.0)),
        domain=DomainConfig(lower=(-10.0, -10.0, -10.0), upper=(10.0, 10.0, 10.0), walls="none"),
        fluid=FluidConfig(
            spacing=0.05,
            block=[
                FluidBlock(shape="sphere", center=(0.0, 0.0, 0.0), radius=0.01, velocity=(1.0, 2.0, -0.5))
            ],
        ),
    )
    sim = Simulation(Scene(cfg), device)
    assert sim.particle_count == 1
    sim.run(frames=5)
    t = sim.time
    x = sim.positions()[0]
    expected = np.array([1.0, 2.0, -0.5]) * t + 0.5 * np.array([0.3, -9.81, 0.0]) * t * t
    np.testing.assert_allclose(x, expected, atol=2e-6)
    np.testing.assert_allclose(sim.velocities()[0], [1.0 + 0.3 * t, 2.0 - 9.81 * t, -0.5], atol=2e-6)


def _box_scene(upper, block, gravity=(0.0, -9.81, 0.0), spacing=0.02, **fluid) -> Scene:
    cfg = SceneConfig(
        simulation=SimulationConfig(fps=20.0, gravity=gravity),
        domain=DomainConfig(lower=(0.0, 0.0, 0.0), upper=upper, walls="box"),
        fluid=FluidConfig(spacing=spacing, block=[FluidBlock(lower=block[0], upper=block[1])], **fluid),
    )
    return Scene(cfg)


@pytest.mark.slow
def test_fluid_at_rest_in_a_box_stays_at_rest(device):
    height = 0.16
    scene = _box_scene(upper=(0.2, 0.3, 0.2), block=((0.0, 0.0, 0.0), (0.2, height, 0.2)))
    sim = Simulation(scene, device)
    top0 = sim.positions()[:, 1].max()
    sim.run(seconds=1.0)
    speed = np.linalg.norm(sim.velocities(), axis=1)
    v_ref = math.sqrt(2 * 9.81 * height)  # the speed of a fall through the column's height
    assert speed.max() < 0.1 * v_ref
    assert speed.mean() < 0.02 * v_ref
    assert abs(sim.positions()[:, 1].max() - top0) < 0.5 * 0.02  # level within half a spacing
    assert np.all(sim.positions()[:, 1] >= 0.0)


def test_particle_mass_matches_spacing_cube_to_lattice_error():
    f = FluidConfig(spacing=0.01, smoothing_ratio=2.0)
    m = fluid_particle_mass(f)
    assert m == pytest.approx(1000.0 * 0.01**3 / 1.0097751669, rel=1e-8)
