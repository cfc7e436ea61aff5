"""Tests of the float64 NumPy SPH reference (tests/reference_sph.py) against analytic facts.

These check the reference itself (normalisation, derivatives by finite differences, lattice sums,
signs, conservation), so that it can then be trusted to check the Warp kernels.
"""

from __future__ import annotations

import numpy as np
import pytest

try:  # tests/ as a package or as a plain directory on sys.path (pytest's default rootdir mode)
    from . import reference_sph as ref
except ImportError:  # pragma: no cover - depends on how pytest imports the file
    import reference_sph as ref

H = 0.1


def _radial_integral(f, h, n=64):
    """∫_ball f(|x|) dV = ∫_0^h 4π r^2 f(r) dr by Gauss–Legendre quadrature over spherical shells."""
    t, w = np.polynomial.legendre.leggauss(n)
    r = 0.5 * h * (t + 1.0)
    return float(np.sum(0.5 * h * w * 4.0 * np.pi * r**2 * f(r)))


def _random_in_shell(rng, n, rmin, rmax):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * rng.uniform(rmin, rmax, size=(n, 1))


def _fd_gradient(f, x, eps):
    """Central-difference gradient of a scalar function of a point, at each row of x."""
    g = np.zeros_like(x)
    for a in range(3):
        e = np.zeros(3)
        e[a] = eps
        g[:, a] = (f(x + e) - f(x - e)) / (2.0 * eps)
    return g


def _fd_laplacian(f, x, eps):
    """7-point central-difference Laplacian of a scalar function of a point, at each row of x."""
    lap = -6.0 * f(x)
    for a in range(3):
        e = np.zeros(3)
        e[a] = eps
        lap = lap + f(x + e) + f(x - e)
    return lap / eps**2


# --------------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("h", [0.1, 1.0, 2.5])
@pytest.mark.parametrize("kernel", [ref.w_poly6, ref.w_spiky, ref.w_viscosity])
def test_kernels_integrate_to_one(kernel, h):
    # r^2 W(r) is a polynomial for all three (the viscosity kernel's h/2r term included), so 64-point
    # Gauss–Legendre is exact to rounding.
    assert _radial_integral(lambda r: kernel(r, h), h) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("h", [0.1, 1.0])
@pytest.mark.parametrize("grad", [ref.grad_w_poly6, ref.grad_w_spiky])
def test_gradient_first_moment(grad, h):
    # For a normalised kernel vanishing at r = h: ∫ x · ∇W dV = -3 ∫ W dV = -3 (integration by parts).
    def radial(r):
        rvec = np.stack([r, np.zeros_like(r), np.zeros_like(r)], axis=1)
        return np.einsum("ik,ik->i", rvec, grad(rvec, h))

    assert _radial_integral(radial, h) == pytest.approx(-3.0, abs=1e-12)


@pytest.mark.parametrize("h", [0.1, 1.0])
def test_laplacian_integrals(h):
    # ∫ ∇²W dV = flux of ∇W through r = h (zero for poly6), minus the flux into the origin; the
    # viscosity kernel's 1/r singularity gives 15/h^2 there (its point mass is not part of lap_w_viscosity).
    assert _radial_integral(lambda r: ref.lap_w_poly6(r, h), h) == pytest.approx(0.0, abs=1e-10 / h**2)
    assert _radial_integral(lambda r: ref.lap_w_viscosity(r, h), h) == pytest.approx(15.0 / h**2, rel=1e-12)


def test_kernels_vanish_outside_support():
    r = np.array([H, H * (1 + 1e-12), 1.5 * H, 10 * H])
    for f in (ref.w_poly6, ref.lap_w_poly6, ref.w_spiky, ref.w_viscosity, ref.lap_w_viscosity):
        assert np.all(f(r, H) == 0.0), f.__name__
    rvec = np.stack([r, np.zeros_like(r), np.zeros_like(r)], axis=1)
    for g in (ref.grad_w_poly6, ref.grad_w_spiky):
        assert np.all(g(rvec, H) == 0.0), g.__name__
    # and positive just inside
    assert ref.w_poly6(0.999 * H, H) > 0 and ref.lap_w_viscosity(0.999 * H, H) > 0


def test_kernel_closed_forms_at_origin():
    assert ref.w_poly6(0.0, H) == pytest.approx(315 / (64 * np.pi * H**3), rel=1e-15)
    assert ref.lap_w_poly6(0.0, H) == pytest.approx(-2835 / (32 * np.pi * H**5), rel=1e-15)
    assert ref.lap_w_viscosity(0.0, H) == pytest.approx(45 / (np.pi * H**5), rel=1e-15)
    assert np.all(ref.grad_w_poly6(np.zeros((1, 3)), H) == 0.0)


@pytest.mark.parametrize(
    ("w", "grad"), [(ref.w_poly6, ref.grad_w_poly6), (ref.w_spiky, ref.grad_w_spiky)], ids=["poly6", "spiky"]
)
def test_gradients_match_finite_differences(w, grad):
    rng = np.random.default_rng(1)
    x = _random_in_shell(rng, 200, 0.05 * H, 0.95 * H)
    fd = _fd_gradient(lambda y: w(np.linalg.norm(y, axis=1), H), x, 1e-5 * H)
    an = grad(x, H)
    scale = np.abs(an).max()
    np.testing.assert_allclose(an, fd, rtol=0, atol=1e-7 * scale)
    # direction convention: r_vec = x_i - x_j, gradient points back towards j (W decreases outward)
    assert np.all(np.einsum("ik,ik->i", an, x) < 0)


@pytest.mark.parametrize(
    ("w", "lap", "rmin"),
    [(ref.w_poly6, ref.lap_w_poly6, 0.0), (ref.w_viscosity, ref.lap_w_viscosity, 0.2)],
    ids=["poly6", "viscosity"],
)
def test_laplacians_match_finite_differences(w, lap, rmin):
    rng = np.random.default_rng(2)
    x = _random_in_shell(rng, 200, max(rmin, 0.01) * H, 0.95 * H)
    fd = _fd_laplacian(lambda y: w(np.linalg.norm(y, axis=1), H), x, 1e-4 * H)
    an = lap(np.linalg.norm(x, axis=1), H)
    scale = np.abs(an).max()
    np.testing.assert_allclose(an, fd, rtol=0, atol=1e-5 * scale)


def test_spiky_gradient_at_and_near_zero():
    # r^2 underflows below ~1e-154: such pairs count as coincident (gradient 0), never NaN/Inf
    tiny = np.array([[0.0, 0.0, 0.0], [1e-150, 0.0, 0.0], [1e-140, 1e-140, 0.0], [1e-300, 0.0, 0.0]])
    g = ref.grad_w_spiky(tiny, H)
    assert np.all(np.isfinite(g))
    assert np.all(g[0] == 0.0) and np.all(g[3] == 0.0)
    # where r is representable the magnitude tends to the cone's 45/(π h^4), direction -r_vec
    np.testing.assert_allclose(np.linalg.norm(g[1:3], axis=1), 45 / (np.pi * H**4), rtol=1e-12)
    assert g[1, 0] < 0 and g[2, 0] < 0 and g[2, 1] < 0


# --------------------------------------------------------------------------------------------------
# Lattice sums
# --------------------------------------------------------------------------------------------------

# Σ_j V W_poly6 at a lattice site of an infinite cubic lattice (V = spacing^3), measured by this reference.
MEASURED_KERNEL_SUM = {
    1.5: 0.9494170902206855,
    2.0: 1.009775166894685,
    3.0: 1.002189016010115,
    4.0: 0.9999977510978119,
}


@pytest.mark.parametrize("ratio", sorted(MEASURED_KERNEL_SUM))
def test_kernel_sum_values(ratio):
    s = 0.05
    got = ref.kernel_sum(s, ratio * s)
    assert got == pytest.approx(MEASURED_KERNEL_SUM[ratio], rel=1e-12)  # scale-free, reproducible
    tol = {1.5: 0.06, 2.0: 0.011, 3.0: 0.0025, 4.0: 1e-5}[ratio]
    assert abs(got - 1.0) < tol


def test_lattice_partition_of_unity_and_zero_gradient_at_h_over_spacing_2():
    s = 0.05
    h = 2.0 * s
    x = ref.lattice([0, 0, 0], [0.5, 0.5, 0.5], s)  # 11^3 points
    assert len(x) == 11**3
    vol = s**3
    depth = np.min(np.minimum(x, 0.5 - x), axis=1)  # distance to the block's faces
    interior = depth > h - 1e-12  # full kernel support inside the block
    assert interior.sum() == 7**3
    rho0 = 1000.0
    m = np.full(len(x), rho0 * vol)
    rho = ref.density(x, m, h)
    # Σ_j V_j W_ij: measured 1.009775 at every interior site (|err| 0.0098) — tolerance 0.011
    sums = rho[interior] / rho0
    np.testing.assert_allclose(sums, ref.kernel_sum(s, h), rtol=1e-12)
    assert np.max(np.abs(sums - 1.0)) < 0.011
    # Σ_j V_j ∇W_ij at interior sites: exactly zero by lattice symmetry, measured ~1e-17/h — tolerance 1e-12/h
    for grad in (ref.grad_w_poly6, ref.grad_w_spiky):
        g = np.array([(vol * grad(x[i] - x, h)).sum(axis=0) for i in np.flatnonzero(interior)])
        assert np.abs(g).max() * h < 1e-12
    # so a uniform pressure gives no acceleration inside
    p = np.full(len(x), 123.0)
    a = ref.pressure_acceleration(x, m, rho, p, h)
    assert np.abs(a[interior]).max() < 1e-9 * 123.0 / (rho0 * h)
    # ... while the outermost layer is pushed outward (positive pressure expands the block). The second
    # layer is pushed slightly inward: its outer neighbours have lower ρ, hence larger p/ρ², at equal p.
    centre = np.full(3, 0.25)
    outer = depth < 1e-12
    assert np.all(np.einsum("ik,ik->i", a[outer], x[outer] - centre) > 0)


def test_lattice_helper():
    x = ref.lattice([0.0, -1.0, 2.0], [0.3, -0.8, 2.0], 0.1)
    assert x.shape == (4 * 3 * 1, 3)
    assert x.dtype == np.float64
    np.testing.assert_allclose(x.min(axis=0), [0.0, -1.0, 2.0])
    np.testing.assert_allclose(x.max(axis=0), [0.3, -0.8, 2.0])


# --------------------------------------------------------------------------------------------------
# Neighbours and density
# --------------------------------------------------------------------------------------------------


def test_pairwise_matches_loop_and_includes_self():
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.3, 0.3, size=(150, 3))
    x[10] = x[11]  # coincident pair
    x[20] = x[21] + np.array([H, 0.0, 0.0])  # exactly h apart along x: excluded (strict <)
    nb = ref.pairwise(x, H)
    for i in range(len(x)):
        expect = [j for j in range(len(x)) if np.sqrt(np.sum((x[i] - x[j]) ** 2)) < H]
        assert nb[i].tolist() == expect
        assert i in nb[i]
        assert nb[i].dtype == np.int64
    assert 11 in nb[10] and 10 in nb[11]
    d = np.linalg.norm(x[20] - x[21])
    assert (21 in nb[20]) == (d < H)


def test_density_self_term_and_brute_force():
    assert ref.density(np.zeros((1, 3)), [2.0], H)[0] == pytest.approx(2.0 * 315 / (64 * np.pi * H**3))
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 0.3, size=(100, 3))
    m = rng.uniform(0.5, 2.0, size=100)
    rho = ref.density(x, m, H)
    for i in range(0, 100, 7):
        expect = sum(
            m[j] * 315 / (64 * np.pi * H**9) * max(H**2 - np.sum((x[i] - x[j]) ** 2), 0.0) ** 3
            for j in range(100)
        )
        assert rho[i] == pytest.approx(expect, rel=1e-12)


def test_blocked_evaluation_matches_single_block(monkeypatch):
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 0.25, size=(120, 3))
    v = rng.normal(size=(120, 3))
    m = rng.uniform(0.5, 2.0, size=120)
    rho = ref.density(x, m, H)
    p = rng.normal(size=120)
    full = [ref.pressure_acceleration(x, m, rho, p, H), ref.viscosity_acceleration(x, v, m, rho, 0.1, H)]
    full += list(ref.color_field(x, m, rho, H))
    monkeypatch.setattr(ref, "_BLOCK_PAIRS", 500)  # forces blocks of 4 rows
    blocked = [ref.pressure_acceleration(x, m, rho, p, H), ref.viscosity_acceleration(x, v, m, rho, 0.1, H)]
    blocked += list(ref.color_field(x, m, rho, H))
    np.testing.assert_allclose(ref.density(x, m, H), rho, rtol=1e-14)
    for a, b in zip(full, blocked, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * np.abs(a).max())


# --------------------------------------------------------------------------------------------------
# Equations of state
# --------------------------------------------------------------------------------------------------


def test_equations_of_state():
    rho = np.array([900.0, 1000.0, 1100.0])
    np.testing.assert_allclose(ref.pressure_ideal(rho, 3.0, 1000.0, 5.0), [-305.0, -5.0, 295.0])
    np.testing.assert_allclose(
        ref.pressure_ideal(rho, 3.0, 1000.0, 5.0, clamp_negative=True), [0.0, 0.0, 295.0]
    )
    b = 1000.0 * 20.0**2 / 7.0
    np.testing.assert_allclose(ref.pressure_tait(rho, 1000.0, 20.0), b * ((rho / 1000.0) ** 7 - 1.0))
    assert ref.pressure_tait(1000.0, 1000.0, 20.0) == 0.0
    assert ref.pressure_tait(900.0, 1000.0, 20.0, clamp_negative=True) == 0.0
    # linearisation: dp/dρ at ρ0 is c^2
    d = 1e-6
    assert (ref.pressure_tait(1000.0 + d, 1000.0, 20.0) - ref.pressure_tait(1000.0 - d, 1000.0, 20.0)) / (
        2 * d
    ) == pytest.approx(400.0, rel=1e-6)


# --------------------------------------------------------------------------------------------------
# Pressure and viscosity: signs and conservation
# --------------------------------------------------------------------------------------------------


def test_two_particles_compressed_repel_and_stretched_attract():
    x = np.array([[0.0, 0.0, 0.0], [0.4 * H, 0.0, 0.0]])
    m = np.array([1.0, 1.0])
    rho = ref.density(x, m, H)
    for p_val, sign in ((50.0, +1.0), (-50.0, -1.0)):
        p = np.array([p_val, p_val])
        a = ref.pressure_acceleration(x, m, rho, p, H)
        sep = x[0] - x[1]
        assert sign * np.dot(a[0], sep) > 0  # p > 0: particle 0 moves away from particle 1
        assert sign * np.dot(a[1], -sep) > 0
        np.testing.assert_allclose(a[0], -a[1], rtol=1e-14)
        assert np.all(a[:, 1:] == 0.0)
        # closed form: |a| = m (2 p/ρ^2) 45/(π h^6) (h - r)^2
        r = 0.4 * H
        expect = m[1] * 2 * p_val / rho[0] ** 2 * 45 / (np.pi * H**6) * (H - r) ** 2
        assert a[0, 0] == pytest.approx(-expect, rel=1e-13)  # particle 0 is at -x of particle 1


def test_compression_from_eos_repels():
    # Density above rest from the reference itself, pressure from the Tait EOS: the pair flies apart.
    x = np.array([[0.0, 0.0, 0.0], [0.3 * H, 0.1 * H, -0.2 * H]])
    m = np.array([1.0, 3.0])
    rho = ref.density(x, m, H)
    p = ref.pressure_tait(rho, rho0=0.5 * rho.min(), c=10.0)
    assert np.all(p > 0)
    a = ref.pressure_acceleration(x, m, rho, p, H)
    assert np.dot(a[0] - a[1], x[0] - x[1]) > 0


def _random_cloud(seed, n=200):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 0.3, size=(n, 3))
    v = rng.normal(size=(n, 3))
    m = rng.uniform(0.2, 3.0, size=n)  # very unequal masses, so ρ_i ≠ ρ_j
    rho = ref.density(x, m, H)
    return x, v, m, rho, rng


def test_pressure_conserves_momentum():
    x, _, m, rho, rng = _random_cloud(6)
    p = rng.normal(0, 100.0, size=len(x))
    a = ref.pressure_acceleration(x, m, rho, p, H)
    total = (m[:, None] * a).sum(axis=0)
    scale = np.abs(m[:, None] * a).sum()
    assert np.abs(total).max() < 1e-13 * scale
    # angular momentum too: pair forces are central
    torque = np.cross(x, m[:, None] * a).sum(axis=0)
    assert np.abs(torque).max() < 1e-13 * scale * 0.3


@pytest.mark.parametrize("symmetric", [False, True])
def test_viscosity_conserves_momentum(symmetric):
    x, v, m, rho, _ = _random_cloud(7)
    a = ref.viscosity_acceleration(x, v, m, rho, 0.3, H, symmetric=symmetric)
    total = (m[:, None] * a).sum(axis=0)
    scale = np.abs(m[:, None] * a).sum()
    assert np.abs(total).max() < 1e-13 * scale


def test_viscosity_forms_agree_and_detect_asymmetric_variant():
    x, v, m, rho, _ = _random_cloud(8)
    mu = 0.3
    a_m = ref.viscosity_acceleration(x, v, m, rho, mu, H)
    a_s = ref.viscosity_acceleration(x, v, m, rho, mu, H, symmetric=True)
    np.testing.assert_allclose(a_m, a_s, rtol=1e-12, atol=1e-12 * np.abs(a_s).max())
    # The seed paper's first line, μ Σ m_j (v_j - v_i)/ρ_i · ∇²W / ρ_i (ρ_i instead of ρ_j), does not
    # conserve momentum: check that the momentum test above would catch it.
    lap = ref.lap_w_viscosity(np.linalg.norm(x[:, None] - x[None], axis=2), H)
    dv = v[None, :, :] - v[:, None, :]
    a_bad = mu * np.einsum("ij,ijk->ik", m[None, :] / rho[:, None] ** 2 * lap, dv)
    total_bad = (m[:, None] * a_bad).sum(axis=0)
    assert np.abs(total_bad).max() > 1e-3 * np.abs(m[:, None] * a_bad).sum()


def test_viscosity_uniform_motion_and_two_particle_damping():
    x, _, m, rho, _ = _random_cloud(9, n=50)
    v = np.tile([1.0, -2.0, 0.5], (len(x), 1))
    assert np.abs(ref.viscosity_acceleration(x, v, m, rho, 0.3, H)).max() < 1e-9
    x2 = np.array([[0.0, 0.0, 0.0], [0.5 * H, 0.0, 0.0]])
    v2 = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    m2 = np.ones(2)
    a = ref.viscosity_acceleration(x2, v2, m2, ref.density(x2, m2, H), 0.3, H)
    assert a[0, 1] < 0 < a[1, 1]  # relative velocity decays


# --------------------------------------------------------------------------------------------------
# Colour field and surface tension
# --------------------------------------------------------------------------------------------------


def test_color_field_matches_finite_differences_of_c():
    x, _, m, rho, _ = _random_cloud(10, n=80)
    vol = m / rho

    def c(y):  # c(y) = Σ_j m_j/ρ_j W_poly6(|y - x_j|), self included
        return ref.w_poly6(np.linalg.norm(y[:, None, :] - x[None, :, :], axis=2), H) @ vol

    n, lap = ref.color_field(x, m, rho, H)
    np.testing.assert_allclose(n, _fd_gradient(c, x, 1e-5 * H), rtol=0, atol=1e-7 * np.abs(n).max())
    # poly6 is only C² at r = h, so the FD Laplacian has an O(eps) error for neighbours near r = h
    np.testing.assert_allclose(lap, _fd_laplacian(c, x, 1e-4 * H), rtol=0, atol=1e-5 * np.abs(lap).max())


def test_surface_tension_on_a_ball():
    s = 0.1
    h = 3.0 * s
    x = ref.lattice([-1, -1, -1], [1, 1, 1], s)
    x = x[np.linalg.norm(x, axis=1) < 0.6]
    m = np.full(len(x), 1000.0 * s**3)
    rho = ref.density(x, m, h)
    n, lap = ref.color_field(x, m, rho, h)
    rad = np.linalg.norm(x, axis=1)
    outer = rad > 0.6 - s
    inner = rad < 0.6 - h - s
    # normals of the outer layer point into the fluid (towards the centre); measured min cos 0.95
    cos_in = -np.einsum("ik,ik->i", n[outer], x[outer]) / (rad[outer] * np.linalg.norm(n[outer], axis=1))
    assert cos_in.min() > 0.9
    # deep inside |n| is tiny (measured max 0.0136/len); on the surface it is large (min 1.92/len)
    thr = 0.3
    assert np.linalg.norm(n[inner], axis=1).max() < thr < np.linalg.norm(n[outer], axis=1).min()
    a = ref.surface_tension_acceleration(x, m, rho, 0.07, thr, h)
    assert np.all(a[inner] == 0.0)
    assert np.all(-np.einsum("ik,ik->i", a[outer], x[outer]) > 0)  # surface pulled inward
    # closed form where applied
    i = np.flatnonzero(outer)[0]
    np.testing.assert_allclose(a[i], -0.07 * lap[i] * n[i] / np.linalg.norm(n[i]) / rho[i], rtol=1e-14)


# --------------------------------------------------------------------------------------------------
# Boundary particles (Akinci 2012)
# --------------------------------------------------------------------------------------------------


def test_boundary_volume():
    s = 0.05
    h = 2.0 * s
    solid = ref.lattice([0, 0, 0], [0.4, 0.4, 0.4], s)
    vb = ref.boundary_volume(solid, h)
    interior = np.all((solid >= h - 1e-12) & (solid <= 0.4 - h + 1e-12), axis=1)
    np.testing.assert_allclose(vb[interior], s**3 / ref.kernel_sum(s, h), rtol=1e-12)
    assert np.all(vb[~interior] > vb[interior].max() * (1 - 1e-12))  # fewer neighbours, larger volume
    assert ref.boundary_volume(np.zeros((1, 3)), h)[0] == pytest.approx(1.0 / ref.w_poly6(0.0, h))


def _wall_setup():
    s = 0.05
    h = 2.0 * s
    solid = ref.lattice([-0.3, -0.3, -0.1], [0.3, 0.3, 0.0], s)  # 3 layers, top at z = 0
    vb = ref.boundary_volume(solid, h)
    fluid = np.array([[0.0, 0.0, 0.6 * s], [0.01, -0.02, 1.5 * s], [0.1, 0.1, 3.0 * s]])
    return s, h, solid, vb, fluid


def test_fluid_density_with_boundary():
    s, h, solid, vb, fluid = _wall_setup()
    rho0 = 1000.0
    mf = np.full(len(fluid), rho0 * s**3)
    no_solid = ref.fluid_density_with_boundary(fluid, mf, np.zeros((0, 3)), np.zeros(0), rho0, h)
    np.testing.assert_allclose(no_solid, ref.density(fluid, mf, h), rtol=1e-15)
    with_solid = ref.fluid_density_with_boundary(fluid, mf, solid, vb, rho0, h)
    combined = ref.density(np.vstack([fluid, solid]), np.concatenate([mf, rho0 * vb]), h)[: len(fluid)]
    np.testing.assert_allclose(with_solid, combined, rtol=1e-13)
    assert with_solid[0] > no_solid[0] and with_solid[2] == no_solid[2]  # third particle is out of reach


def test_boundary_pressure_is_mirrored_pressure_and_repels():
    s, h, solid, vb, fluid = _wall_setup()
    rho0 = 1000.0
    rho = np.array([1010.0, 1005.0, 1000.0])
    p = np.array([200.0, 150.0, 80.0])
    a = ref.boundary_pressure_acceleration(fluid, rho, p, solid, vb, rho0, h)
    a_half = ref.boundary_pressure_acceleration(fluid, rho, p, solid, vb, rho0, h, mirrored=False)
    np.testing.assert_allclose(a, 2.0 * a_half, rtol=1e-15)
    assert a[0, 2] > 0 and a[1, 2] > 0  # pushed away from the wall (+z)
    assert np.all(a[2] == 0.0)  # out of reach
    np.testing.assert_allclose(a[0, :2], 0.0, atol=1e-10 * a[0, 2])  # centred over the lattice: no shear
    # identity: equals pressure_acceleration with the samples as particles m_b = ρ0 V_b, ρ_b = ρ_i, p_b = p_i
    for i in range(len(fluid)):
        xs = np.vstack([fluid[i : i + 1], solid])
        ms = np.concatenate([[1.0], rho0 * vb])
        rs = np.full(len(xs), rho[i])
        ps = np.full(len(xs), p[i])
        np.testing.assert_allclose(
            ref.pressure_acceleration(xs, ms, rs, ps, h)[0], a[i], rtol=1e-13, atol=1e-13 * np.abs(a).max()
        )


# --------------------------------------------------------------------------------------------------
# Coincident points
# --------------------------------------------------------------------------------------------------


def test_coincident_points_give_no_nan():
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.5, 0.5, 0.5]])
    v = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, 0, 0], [0, 0, 0]])
    m = np.ones(len(x))
    rho = ref.density(x, m, H)
    p = ref.pressure_tait(rho, 0.5 * rho.min(), 10.0)
    nb = ref.pairwise(x, H)
    assert nb[0].tolist() == [0, 1, 2, 3] and nb[4].tolist() == [4]
    outs = [
        rho,
        ref.pressure_acceleration(x, m, rho, p, H),
        ref.viscosity_acceleration(x, v, m, rho, 0.1, H),
        ref.viscosity_acceleration(x, v, m, rho, 0.1, H, symmetric=True),
        *ref.color_field(x, m, rho, H),
        ref.surface_tension_acceleration(x, m, rho, 0.07, 0.0, H),  # threshold 0: |n| = 0 for particle 4
        ref.boundary_volume(x, H),
        ref.fluid_density_with_boundary(x, m, x, ref.boundary_volume(x, H), 1000.0, H),
        ref.boundary_pressure_acceleration(x, rho, p, x, ref.boundary_volume(x, H), 1000.0, H),
    ]
    for o in outs:
        assert o.dtype == np.float64
        assert np.all(np.isfinite(o))
    # the three coincident particles only feel particle 3, identically
    a = outs[1]
    np.testing.assert_allclose(a[0], a[1], rtol=1e-15)
    np.testing.assert_allclose(a[0], a[2], rtol=1e-15)
    assert np.all(outs[6][4] == 0.0)  # isolated particle: no surface tension
