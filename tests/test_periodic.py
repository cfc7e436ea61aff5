"""Periodic boxes ([domain].periodic): the neighbour loops see the periodic images, and the
density and force kernels sum them, against the float64 brute-force reference with minimum
image (tests/reference_sph.py); a lattice shifted across the seam sees what it saw in the middle."""

from __future__ import annotations

import numpy as np
import pytest
import reference_sph as ref
from sph_harness import Particles

import warp_erosion as we
from warp_erosion.config import SceneError, load_scene_config

H = 0.04
SPACING = 0.02
# x: 6.25 h (cells do not divide it: a part cell at the seam); z: exactly 2 h (the smallest box).
BOX = ((0.0, 0.0, 0.0), (0.25, 0.2, 0.08))
PERIODIC = (True, False, True)
PERIOD = np.array([0.25, 0.0, 0.08])


def jittered_lattice(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    upper = np.asarray(BOX[1])
    counts = np.round(upper / SPACING).astype(int)
    axes = [(np.arange(c) + 0.5) * SPACING for c in counts]
    x = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    x += rng.uniform(-0.3, 0.3, x.shape) * SPACING
    x[:, 1] = np.clip(x[:, 1], 0.001, 0.199)
    return wrap(x)


def wrap(x: np.ndarray) -> np.ndarray:
    """Into the box along the periodic axes, in float32 as the kernels hold it."""
    out = np.array(x, np.float64)
    for a in (0, 2):
        out[:, a] = np.mod(out[:, a], PERIOD[a])
    return out.astype(np.float32).astype(np.float64)


def periodic_particles(x, device, cell_ratio, **kw) -> Particles:
    return Particles(x, H, device, box=BOX, cell_ratio=cell_ratio, periodic=PERIODIC, **kw)


@pytest.fixture(params=[1.0, 0.5], ids=["cells_h", "cells_h/2"])
def cell_ratio(request) -> float:
    return request.param


def test_neighbours_match_minimum_image_reference(device, cell_ratio):
    x = jittered_lattice()
    p = periodic_particles(x, device, cell_ratio)
    with ref.minimum_image(PERIOD):
        expected = ref.pairwise(x, H)
    got = p.neighbour_lists()
    assert all(np.array_equal(g, e) for g, e in zip(got, expected, strict=True))
    counts = p.neighbour_counts()
    assert np.array_equal(counts, [len(e) for e in expected])
    # The seam is invisible: particles next to it have as many neighbours as those inside.
    assert counts.min() > 15


def _density_and_forces(x, device, cell_ratio, velocities):
    p = periodic_particles(x, device, cell_ratio, mass=np.full(len(x), 8e-3), velocities=velocities)
    rho, pressure = p.density_pressure(eos="tait", rest_density=1000.0, sound_speed=10.0)
    p.set_density_pressure(rho, pressure, lists=True)
    a_listed = p.accelerations(viscosity=0.1, rest_density=1000.0)
    p.set_density_pressure(rho, pressure, lists=False)
    a_grid = p.accelerations(viscosity=0.1, rest_density=1000.0)
    return rho, pressure, a_listed, a_grid


def test_seam_shift_sees_the_same_densities_and_forces(device, cell_ratio):
    x = jittered_lattice(1)
    v = np.random.default_rng(2).normal(0.0, 0.5, x.shape)
    shifted = wrap(x + np.array([0.5 * PERIOD[0] + 0.3 * SPACING, 0.0, 0.37 * PERIOD[2]]))
    m = np.full(len(x), 8e-3)
    results = []
    for pos in (x, shifted):
        rho, pressure, a_listed, a_grid = _density_and_forces(pos, device, cell_ratio, v)
        with ref.minimum_image(PERIOD):
            rho_ref = ref.density(pos, m, H)
            p_ref = ref.pressure_tait(rho_ref, 1000.0, 10.0)
            a_ref = ref.pressure_acceleration(pos, m, rho_ref, p_ref, H)
            a_ref += ref.viscosity_acceleration(pos, v, m, rho_ref, 0.1, H, symmetric=True)
        np.testing.assert_allclose(rho, rho_ref, rtol=2e-5)
        scale = np.abs(a_ref).max()
        np.testing.assert_allclose(a_listed, a_ref, atol=2e-3 * scale)
        np.testing.assert_allclose(a_grid, a_ref, atol=2e-3 * scale)
        results.append((rho, a_grid))
    # Same particle, same neighbourhood: the shift across the seam changes nothing but rounding.
    np.testing.assert_allclose(results[0][0], results[1][0], rtol=2e-5)
    np.testing.assert_allclose(results[0][1], results[1][1], atol=2e-3 * np.abs(results[0][1]).max())
    # Pairwise antisymmetric terms: the total force of a periodic box is zero.
    assert np.abs((m[:, None] * results[1][1]).sum(axis=0)).max() < 1e-4 * scale * m.sum()


def test_awkward_sets(device, cell_ratio):
    # A lone particle: only itself (its images lie 2 h away at the least).
    lone = periodic_particles(np.array([[0.001, 0.1, 0.079]]), device, cell_ratio)
    assert lone.neighbour_counts().tolist() == [1]
    # Two particles on either side of the x seam, 0.6 h apart through it, and a pair coincident
    # on the upper face (where rounding may leave a wrapped position).
    x = np.array([[0.0002, 0.1, 0.04], [0.2478, 0.1, 0.04], [0.25, 0.05, 0.08], [0.25, 0.05, 0.08]])
    p = periodic_particles(x, device, cell_ratio)
    with ref.minimum_image(PERIOD):
        expected = ref.pairwise(x, H)
    assert [g.tolist() for g in p.neighbour_lists()] == [e.tolist() for e in expected]
    assert [len(e) for e in expected] == [2, 2, 2, 2]
    # No particles at all.
    empty = periodic_particles(np.zeros((0, 3)), device, cell_ratio)
    assert empty.neighbour_counts().shape == (0,)


def periodic_scene(**domain) -> dict:
    return {
        "name": "periodic",
        "simulation": {"fps": 100.0, "frames": 2, "gravity": [0.0, 0.0, 0.0]},
        "domain": {"lower": [0, 0, 0], "upper": [0.16, 0.12, 0.08], "walls": "box", "periodic": ["x", "z"]}
        | domain,
        "fluid": {
            "spacing": 0.02,
            "viscosity": 0.01,
            "block": [{"lower": [0, 0, 0], "upper": [0.16, 0.12, 0.08], "velocity": [0.5, 0.0, 0.3]}],
        },
    }


def test_flow_through_the_seam_stays_uniform(device):
    """A full box moving uniformly along x and z: particles leave through one face and come back
    through the other, every position stays in the box, and the lattice stays a lattice (no
    wall there: the density of the seam layers is that of the middle ones)."""
    sim = we.Simulation(we.Scene(load_scene_config(periodic_scene())), device=device)
    plan = {p.name: p for p in sim.plan() if p.stage == "step"}
    assert plan["periodic"].enabled and plan["periodic"].fused
    rho0 = sim.density().copy()
    start = sim.positions().copy()
    sim.run(frames=2)
    x = sim.positions()
    assert np.all(x >= 0.0) and np.all(x[:, [0, 2]] <= [0.16, 0.08])
    # The particles are renumbered by cell each frame: compare the lattice as a set of points.
    expected = start + [0.01, 0.0, 0.006]
    d = x[:, None, :] - expected[None, :, :]
    d[..., [0, 2]] -= [0.16, 0.08] * np.round(d[..., [0, 2]] / [0.16, 0.08])
    nearest = np.sqrt((d * d).sum(axis=2)).min(axis=1)
    assert nearest.max() < 2e-4
    np.testing.assert_allclose(sim.density(), rho0, rtol=1e-4)
    np.testing.assert_allclose(sim.velocities()[:, [0, 2]], np.tile([0.5, 0.3], (len(x), 1)), atol=1e-3)


def test_bounded_scene_plans_no_periodic_pass():
    sim = we.Simulation(we.load_scene("drop"), device="cpu")
    entry = next(p for p in sim.plan() if p.name == "periodic")
    assert not entry.enabled and "periodic = []" in entry.reason


@pytest.mark.parametrize(
    ("domain", "fluid", "words"),
    [
        ({"periodic": ["x", "x"]}, {}, 'names axis "x" twice'),
        ({"periodic": ["w"]}, {}, '[domain].periodic[0] = "w": expected one of "x", "y", "z"'),
        ({"periodic": "x"}, {}, "[domain].periodic: expected a list of"),
        ({"periodic": ["z"], "upper": [0.16, 0.12, 0.07]}, {}, "0.07 m along z, less than 2 h = 0.08 m"),
        ({"periodic": ["y"], "walls": "floor"}, {}, "the floor lies on y"),
        ({}, {"surface_tension": 0.07}, "not supported in a periodic box"),
    ],
)
def test_bad_periodic_input_is_one_line(domain, fluid, words):
    scene = periodic_scene(**domain)
    scene["fluid"] |= fluid
    with pytest.raises(SceneError) as err:
        load_scene_config(scene)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_solid_across_the_seam_is_refused():
    scene = periodic_scene(upper=[0.16, 0.2, 0.08])
    scene["fluid"]["block"][0]["upper"] = [0.16, 0.1, 0.08]
    scene["solid"] = [{"mesh": "box", "scale": [0.1, 0.04, 0.08], "translation": [0.16, 0.15, 0.04]}]
    with pytest.raises(SceneError, match="crossing the periodic seam is not supported"):
        we.Scene(load_scene_config(scene))
