"""The time-step limits (warp_erosion/solver/timestep.py). The viscous limit is derived for the
predicted-velocity Verlet step the kernels take: stable up to dt = 1/λ (half of Euler's 2/λ),
with λ bounded by the lattice row sum, 30 ν/h². These tests pin the edge on the real kernels and
the automatic step for fluids as viscous as tar."""

from __future__ import annotations

import math

import numpy as np
import pytest

import warp_erosion as we
from warp_erosion.solver import SimulationBlowUp
from warp_erosion.solver.timestep import VISCOUS_STEP_FACTOR, step_limits, viscous_eigenvalue_bound


def test_viscous_limit_is_h_squared_over_30_nu():
    limits = step_limits(
        smoothing_length=0.04,
        sound_speed=25.0,
        max_speed=0.0,
        max_acceleration=0.0,
        viscosity=1e3,
        rest_density=1000.0,
        surface_tension=0.0,
    )
    assert limits.viscous == pytest.approx(0.04**2 / (30.0 * 1.0))
    bound, name = limits.bound(0.4)
    assert name == "viscous" and bound == limits.viscous


def test_viscous_factor_stays_under_the_lattice_row_sum_bound_at_every_smoothing_ratio():
    ratios = np.arange(1.05, 8.0 + 1e-9, 0.05)
    bounds = np.array([viscous_eigenvalue_bound(r) for r in ratios])
    assert np.all(VISCOUS_STEP_FACTOR * bounds <= 1.0), ratios[bounds.argmax()]
    assert bounds.max() > 29.5  # the row sum tends to the continuum 2 × 15/h²: 1/30 is not slack


@pytest.mark.parametrize(
    "ratio, expected_max, expected_row_sum",
    [(1.5, 17.88, 24.02), (2.0, 15.66, 26.90), (3.0, 15.27, 28.51)],
)
def test_lattice_eigenvalues_of_the_viscous_operator(ratio, expected_max, expected_row_sum):
    # The numbers of timestep.py's table; the largest eigenvalue never exceeds the row sum.
    lam_max = viscous_eigenvalue_bound(ratio, "max")
    assert lam_max == pytest.approx(expected_max, abs=0.01)
    assert viscous_eigenvalue_bound(ratio) == pytest.approx(expected_row_sum, abs=0.01)
    assert viscous_eigenvalue_bound(ratio, "checkerboard") <= lam_max <= viscous_eigenvalue_bound(ratio)
    with pytest.raises(ValueError, match="expected 'gershgorin'"):
        viscous_eigenvalue_bound(ratio, "largest")


def _pair(mu: float, time_step: float | None = None) -> we.Simulation:
    """Two fluid particles one spacing apart along x, no gravity, walls, pressure (the pair is
    below rest density: the clamp holds p at 0) or artificial viscosity: viscosity alone."""
    spacing = 0.02
    simulation: dict = {"gravity": [0.0, 0.0, 0.0]}
    if time_step is not None:
        simulation |= {"time_step": time_step, "fps": 1.0 / (10.0 * time_step)}
    scene = {
        "name": "viscous_pair",
        "simulation": simulation,
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [1.0, 1.0, 1.0], "walls": "none"},
        "fluid": {
            "spacing": spacing,
            "viscosity": mu,
            "artificial_viscosity": 0.0,
            "block": [{"shape": "box", "lower": [0.5, 0.5, 0.5], "upper": [0.54, 0.52, 0.52]}],
        },
    }
    return we.Simulation(we.load_scene(scene, device="cpu"), device="cpu")


def _pair_eigenvalue(sim: we.Simulation) -> float:
    """λ of the pair's antisymmetric mode: a_1 = μ m ∇²W(r)/(ρ1 ρ2) (v_2 - v_1) = -λ v_1."""
    x, rho = sim.positions(), sim.density().astype(np.float64)
    m = float(sim.state.mass.numpy()[0])
    h = sim.smoothing_length
    r = float(np.linalg.norm(x[1] - x[0]))
    lap = 45.0 / (math.pi * h**6) * (h - r)
    return 2.0 * sim.config.fluid.viscosity * m * lap / (rho[0] * rho[1])


@pytest.mark.parametrize("fraction, grows", [(0.95, False), (1.05, True)])
def test_the_step_is_stable_exactly_up_to_dt_times_lambda_one(fraction, grows):
    # Forward Euler would be stable up to 2/λ; Verlet with the predicted velocity inside the
    # viscous term is stable up to 1/λ: 5% either side decides it.
    mu = 100.0
    lam = _pair_eigenvalue(_pair(mu))
    sim = _pair(mu, time_step=fraction / lam)
    assert sim.dt == pytest.approx(fraction / lam, rel=1e-9)
    assert sim.particle_count == 2
    u = 1e-3
    sim.state.velocities.assign(np.array([[0.0, 0.0, u], [0.0, 0.0, -u]], np.float32))
    try:
        sim.advance_steps(300)
        speed = float(np.abs(sim.velocities()[:, 2]).max())
    except SimulationBlowUp:
        speed = math.inf
    if grows:
        assert speed > 100 * u  # |eigenvalue| 1.067 per step at dt λ = 1.05
    else:
        assert speed < u  # |eigenvalue| 0.934 at 0.95: the mode decays


@pytest.mark.parametrize("mu", [1e3, 1e4])
def test_automatic_step_keeps_a_tar_like_block_stable(mu):
    # dt ≤ 0.125 h²/ν (the old limit) blew these up within 20 steps.
    s = 0.02
    scene = {
        "name": "viscous_block",
        "simulation": {"fps": 1000.0 if mu < 5e3 else 3000.0},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [0.2, 0.2, 0.2], "walls": "box"},
        "fluid": {
            "spacing": s,
            "viscosity": mu,
            "block": [{"shape": "box", "lower": [0.04, 0.0, 0.04], "upper": [0.16, 0.12, 0.16]}],
        },
    }
    sim = we.Simulation(we.load_scene(scene, device="cpu"), device="cpu")
    rng = np.random.default_rng(3)  # every mode seeded, the checkerboard ones included
    v = rng.normal(0.0, 1e-3, (sim.particle_count, 3)).astype(np.float32)
    sim.state.velocities.assign(v)
    while sim.step_count < 300:
        sim.advance_frame()  # raises SimulationBlowUp if the step is unstable
    assert sim.dt_limit == "viscous"
    nu = mu / sim.config.fluid.rest_density
    assert sim.dt_bound == pytest.approx(sim.smoothing_length**2 / (30.0 * nu), rel=1e-9)
    assert 0.95 * sim.dt_bound < sim.dt <= sim.dt_bound  # a whole number of steps per frame
    assert float(np.linalg.norm(sim.velocities(), axis=1).max()) < 0.05
