"""Surface tension in whole runs (issue 22): an isolated drop in zero gravity with no walls.

Akinci 2013 conserves momentum to round-off and rounds a block into a sphere without drift; the
Müller 2003 colour-field force (``"muller2003"``), not pairwise antisymmetric, does neither.
"""

from __future__ import annotations

import numpy as np
import pytest

from warp_erosion.config import load_scene_config
from warp_erosion.scene import Scene
from warp_erosion.solver import Simulation

SPACING = 0.01


def _drop(device, model: str, cells=(8, 8, 8), sigma: float = 1.0) -> Simulation:
    half = [c * SPACING / 2 for c in cells]
    scene = {
        "name": "drop",
        "simulation": {"fps": 30.0, "gravity": [0.0, 0.0, 0.0]},
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [0.4, 0.4, 0.4], "walls": "none"},
        "fluid": {
            "spacing": SPACING,
            "surface_tension": sigma,
            "surface_tension_model": model,
            "block": [{"shape": "box", "lower": [0.2 - a for a in half], "upper": [0.2 + a for a in half]}],
        },
    }
    return Simulation(Scene(load_scene_config(scene)), device=device)


def _momentum(sim: Simulation) -> np.ndarray:
    m = sim.state.mass.numpy().astype(np.float64)
    return (m[:, None] * sim.velocities().astype(np.float64)).sum(0)


def _shape(sim: Simulation) -> tuple[np.ndarray, float]:
    """(centre of mass, largest / smallest semi-axis of the inertia ellipsoid)."""
    x = sim.positions().astype(np.float64)
    m = sim.state.mass.numpy().astype(np.float64)
    c = (m[:, None] * x).sum(0) / m.sum()
    d = x - c
    second = np.einsum("n,ni,nj->ij", m, d, d) / m.sum()
    axes = np.sqrt(np.linalg.eigvalsh(second))
    return c, float(axes[-1] / axes[0])


def test_isolated_drop_conserves_momentum_over_1000_steps(device):
    sims = {model: _drop(device, model) for model in ("akinci2013", "muller2003")}
    drift = {}
    for model, sim in sims.items():
        m = sim.state.mass.numpy().astype(np.float64)
        sim.advance_steps(1000)
        v = sim.velocities().astype(np.float64)
        # float32 round-off of Σ m v: each particle's momentum to ~1e-7 of its size, the
        # errors adding like a random walk; 10× that over the run.
        scale = np.sqrt((m**2 * (v**2).sum(1)).sum()) * 1e-6 * np.sqrt(len(m))
        drift[model] = (np.abs(_momentum(sim)).max(), scale, np.abs(m[:, None] * v).sum())
    p, bound, moving = drift["akinci2013"]
    assert moving > 0.01  # the drop moves (≥ 1 cm/s on average): conservation is not trivial
    assert p < bound, drift
    assert drift["muller2003"][0] > 100 * bound  # the colour-field force is not antisymmetric


def test_block_rounds_to_a_sphere_and_stays_put(device):
    sim = _drop(device, "akinci2013", cells=(12, 6, 6))
    c0, ratio0 = _shape(sim)
    assert ratio0 > 1.9  # a 2:1:1 block
    sim.run(frames=30)  # 1 s: a few capillary times sqrt(ρ R³/σ) ≈ 0.1 s, viscously damped
    c, ratio = _shape(sim)
    assert ratio <= 1.05, ratio
    assert np.linalg.norm(c - c0) < 1e-5  # no drift (10 µm; a spacing is 10 mm)
    assert np.abs(sim.velocities()).max() < 0.1


@pytest.mark.slow
def test_cube_rounds_and_muller_stretches(device):
    # The case: a cube at σ = 1 N/m. Akinci keeps it round; Müller's force stretches it.
    akinci, muller = _drop(device, "akinci2013"), _drop(device, "muller2003")
    for sim in (akinci, muller):
        sim.run(frames=30)
    assert _shape(akinci)[1] <= 1.05
    assert _shape(muller)[1] > 1.1
