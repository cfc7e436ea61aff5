"""Issue 22's kernels against the float64 references of tests/reference_fidelity.py: Akinci 2013
normals, surface tension and adhesion; Bonet & Lok 1999 matrices and the corrected pressure
force. Random clouds with coincident pairs, a triple and a lone particle; a lone particle and
an empty set on their own."""

from __future__ import annotations

import numpy as np
import reference_fidelity as rf
import reference_sph as ref
import warp as wp
from sph_harness import Particles, model_struct
from test_sph_kernels import H, awkward_cloud, rel_err

from warp_erosion.kernels import correction as k_correction
from warp_erosion.kernels import forces as k_forces
from warp_erosion.kernels import surface_tension as k_tension

GAMMA, BETA, RHO0 = 0.8, 0.3, 1.0


def _akinci(p: Particles, rho, psi=None, adhesion=False):
    """(normals, accelerations) of the Akinci kernels on ``p`` with densities ``rho``."""
    d = p.device
    if psi is not None:
        p.boundary_mass = wp.array(np.asarray(psi, np.float32), dtype=float, device=d)
    model = model_struct(d, smoothing_length=H, rest_density=RHO0, cohesion=GAMMA, adhesion=BETA)
    st = p.state(wp.array(np.asarray(rho, np.float32), dtype=float, device=d))
    normals = wp.zeros(p.n, dtype=wp.vec3, device=d)
    out = wp.zeros(p.n, dtype=wp.vec3, device=d)
    wp.launch(k_tension.compute_akinci_normals, p.n, [model, p.grid, st, normals], device=d)
    wp.launch(k_tension.akinci_tension_kernel(adhesion), p.n, [model, p.grid, st, normals, out], device=d)
    return normals.numpy(), out.numpy()


def test_cohesion_and_adhesion_kernels_match_the_paper(device):
    r = np.concatenate([[0.0, 0.5 * H, H, 1.2 * H], np.linspace(0.0, 1.1 * H, 97)])

    @wp.kernel
    def evaluate(r: wp.array(dtype=float), h: float, c: wp.array(dtype=float), a: wp.array(dtype=float)):
        i = wp.tid()
        c[i] = k_tension.cohesion_kernel(r[i], h)
        a[i] = k_tension.adhesion_kernel(r[i], h)

    rr = wp.array(r.astype(np.float32), dtype=float, device=device)
    c, a = (wp.zeros(len(r), dtype=float, device=device) for _ in range(2))
    wp.launch(evaluate, len(r), [rr, H, c, a], device=device)
    c_ref, a_ref = rf.cohesion_kernel(r, H), rf.adhesion_kernel(r, H)
    assert rel_err(c.numpy(), c_ref) < 1e-5
    assert rel_err(a.numpy(), a_ref) < 1e-4
    assert c.numpy()[0] == 0.0 and c.numpy()[3] == 0.0 and a.numpy()[3] == 0.0
    assert c_ref[1] > 0 and np.any(c_ref < 0)  # attractive at h/2, repulsive near 0


def test_akinci_normals_and_forces_match_reference(device):
    x, m = awkward_cloud(seed=7)
    fluid = np.ones(len(x), bool)
    rho = ref.density(x, m, H)
    p = Particles(x, H, device, mass=m)
    normals, a = _akinci(p, rho)
    n_ref = rf.akinci_normals(x, m, rho, fluid, H)
    a_ref = rf.akinci_acceleration(x, m, rho, fluid, np.zeros(len(x)), RHO0, GAMMA, BETA, H)
    assert rel_err(normals, n_ref) < 1e-4
    assert rel_err(a, a_ref) < 1e-4
    assert np.all(a[40] == 0.0)  # the lone particle
    # Pairwise antisymmetric: the forces m a sum to zero (a float32 round-off of the largest).
    total = (m[:, None] * a.astype(np.float64)).sum(0)
    assert np.abs(total).max() < 1e-5 * np.abs(m[:, None] * a).sum()


def test_akinci_adhesion_matches_reference(device):
    rng = np.random.default_rng(8)
    fluid_x = rng.uniform(0.0, 0.3, (120, 3))
    solid_x = rng.uniform(0.0, 0.3, (80, 3))
    solid_x[3] = fluid_x[3]  # a sample coincident with a fluid particle
    x = np.concatenate([fluid_x, solid_x])
    m = np.concatenate([rng.uniform(0.5, 1.5, 120) * 1e-3, np.zeros(80)])
    phase = np.concatenate([np.zeros(120), np.ones(80)])
    fluid = phase == 0
    psi = np.concatenate([np.zeros(120), rng.uniform(0.5, 1.5, 80) * 1e-3])
    rho = np.where(fluid, ref.density(x, np.where(fluid, m, 0.0), H), 0.0)
    p = Particles(x, H, device, mass=m, phase=phase)
    _, a = _akinci(p, rho, psi, adhesion=True)
    a_ref = rf.akinci_acceleration(x, m, np.where(fluid, rho, 1.0), fluid, psi, RHO0, GAMMA, BETA, H)
    assert rel_err(a[fluid], a_ref[fluid]) < 1e-4
    assert np.all(a[~fluid] == 0.0)
    _, without = _akinci(p, rho, psi, adhesion=False)
    assert np.abs(a[fluid] - without[fluid]).max() > 1e-3 * np.abs(a_ref).max()  # the term acts


def test_lone_and_empty_sets_get_no_surface_tension(device):
    p = Particles([[0.5, 0.5, 0.5]], H, device, mass=[1e-3])
    normals, a = _akinci(p, [1.0])
    assert np.all(normals == 0.0) and np.all(a == 0.0)
    empty = Particles(np.zeros((0, 3)), H, device)
    normals, a = _akinci(empty, np.zeros(0))
    assert normals.shape == (0, 3) and a.shape == (0, 3)
    assert _correction(empty, np.zeros(0))[0].shape == (0, 3, 3)


def _correction(p: Particles, rho, pressure=None):
    """(L per particle, corrected pressure acceleration) from the kernels on ``p``."""
    d = p.device
    pressure = np.zeros(p.n) if pressure is None else pressure
    if p.n:
        p.set_density_pressure(rho, pressure)
    p._gather()
    packed = p.packed()
    mats = wp.zeros(p.n, dtype=wp.mat33, device=d)
    model = model_struct(d, smoothing_length=H, rest_density=RHO0)
    wp.launch(k_correction.correction_kernel(False, "none"), p.n, [model, p.grid, packed, mats], device=d)
    packed.correction = mats
    out = wp.zeros(p.n, dtype=wp.vec3, device=d)
    kernel = k_forces.fluid_forces_kernel(False, False, "none", False, True)
    wp.launch(kernel, p.n, [model, p.grid, packed, 0.0, p.v, out], device=d)
    order = p.neighbours.order.numpy()
    by_particle = np.empty((p.n, 3, 3), np.float32)
    by_particle[order[: p.n]] = mats.numpy()
    return by_particle, out.numpy()


def test_bonet_lok_matrices_and_corrected_pressure_match_reference(device):
    x, m = awkward_cloud(seed=9)
    rho = ref.density(x, m, H)
    pressure = ref.pressure_tait(rho, 1.0, 3.0)
    p = Particles(x, H, device, mass=m)
    mats, a = _correction(p, rho, pressure)
    floor = float(k_correction.DET_FLOOR)
    mats_ref = rf.bonet_lok_matrices(x, m / rho, H, floor)
    det = np.linalg.det(rf.bonet_lok_moments(x, m / rho, H))
    clear = np.abs(det - floor) > 0.05 * floor  # float32 may decide the floor either way
    assert clear.sum() > 250 and np.any(det[clear] < floor) and np.any(det[clear] > floor)
    assert rel_err(mats[clear], mats_ref[clear]) < 1e-3
    np.testing.assert_array_equal(mats[40], np.eye(3))  # the lone particle: no correction
    a_ref = rf.corrected_pressure_acceleration(x, m, rho, pressure, mats_ref, H)
    assert rel_err(a[clear], a_ref[clear]) < 1e-3


def test_bonet_lok_corrects_the_lattice_moment(device):
    # Inside a lattice at h = 2 spacings, V = s³: Σ V ∇W ⊗ (x_j - x_i) = 0.956 I (the
    # uncorrected gradient is 4.4% too weak), so L = I / 0.956, isotropic.
    s = H / 2
    x = ref.lattice((0, 0, 0), (10 * s, 10 * s, 10 * s), s)
    m = np.full(len(x), 1.0 * s**3)
    centre = np.argmin(np.linalg.norm(x - 5 * s, axis=1))
    rho = np.full(len(x), 1.0)
    p = Particles(x, H, device, mass=m)
    mats, _ = _correction(p, rho)
    mats_ref = rf.bonet_lok_matrices(x, m / rho, H, float(k_correction.DET_FLOOR))
    np.testing.assert_allclose(mats[centre], mats_ref[centre], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(mats[centre], np.eye(3) / 0.9563, rtol=1e-3, atol=1e-5)
