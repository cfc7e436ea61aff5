"""Float64 NumPy reference of one DFSPH step (Bender & Koschier 2017), brute force, O(N²).

Written from the paper's equations and docs (kernels/dfsph.py states the discretisation this
project chose: the cubic B-spline for ρ, α and ∇W alike, ρ scaled by c so that the rest lattice
reads ρ0, Akinci boundary volumes, the warm start of Bender's implementation), with its own
kernel and lattice sums below (the viscosity of tests/reference_sph.py), so that the Warp passes
can be checked against it. No wall images: the reference covers ``walls = "none"``.

A step, for fluid particles F and solid samples S (lent mass m_j or Ψ_b, V_j = c lent_j/ρ0,
c = Σ_lattice W_poly6 / Σ_lattice W_cubic at the scene's spacing and h):

1. x += v Δt (fluid);
2. ρ_i = c Σ_j lent_j W(r_ij), θ_i = ρ_i/ρ0; g_i = Σ_{j≠i} V_j ∇W_ij;
   α_i = 1/(|g_i|² + Σ_{j∈F, j≠i} V_i V_j |∇W_ij|²) (0 if that is ≤ 10⁻⁶/h²);
3. divergence solve on v: s_i = max(Δt Dθ_i/Dt, 0), Dθ_i/Dt = Σ_j V_j (v_i − v_j)·∇W_ij, and
   s_i = 0 where i has fewer than ⌈0.75 × the lattice's neighbour count⌉ neighbours within h;
4. v* = v + Δt (g + a_viscosity + a_friction);
5. density solve on v*: s_i = max(θ_i + Δt Dθ_i/Dt − 1, 0).

Each solve: κ⁰_i = ω κ_prev,i where the first source is positive (else 0), applied; then
predict s, test mean(s) over the fluid particles with at least the minimum support ≤ tol and
max(s) over all of F ≤ 10 tol, or iterations ≥ cap, else
κ_i = ω s_i α_i/Δt² (ω the relaxation) and
v_i −= Δt [Σ_{j∈F} V_j (κ_i + κ_j) ∇W_ij + Σ_{b∈S} V_b κ_i ∇W_ib]. The applied κ summed is the
next warm start (the density solve's as p = ρ0 κ). With a Chebyshev radius ρ > 0 the k-th of
these steps (k ≥ 2) is weighted where that step's κ_i > 0: v^(k) ← v^(k−2) + ω_k (v^(k) − v^(k−2)),
the applied sum alike, v^(k−2) the velocity before the previous step (k = 1: after the warm
start), ω_2 = 2/(2 − ρ²), ω_(k+1) = 4/(4 − ρ² ω_k) (Wang 2015).
"""

from __future__ import annotations

import numpy as np

try:
    from . import reference_sph as ref
except ImportError:  # pragma: no cover - depends on how pytest imports the file
    import reference_sph as ref

WARM_START = 0.5
MAX_ERROR_FACTOR = 10.0
MIN_SUPPORT_FRACTION = 0.75


def w_cubic(r, h: float) -> np.ndarray:
    """Cubic B-spline with support h: σ(6q³ − 6q² + 1) (q ≤ ½), 2σ(1 − q)³ (q < 1), σ = 8/(πh³)."""
    q = np.asarray(r, np.float64) / h
    sigma = 8.0 / (np.pi * h**3)
    inner = sigma * (6.0 * q**3 - 6.0 * q**2 + 1.0)
    outer = 2.0 * sigma * np.clip(1.0 - q, 0.0, None) ** 3
    return np.where(q <= 0.5, inner, np.where(q < 1.0, outer, 0.0))


def grad_w_cubic(rvec, h: float) -> np.ndarray:
    """∇W of :func:`w_cubic` at r = x_i − x_j (0 at r = 0 and r ≥ h)."""
    rvec = np.asarray(rvec, np.float64)
    r = np.linalg.norm(rvec, axis=-1)
    q = r / h
    c = 8.0 / (np.pi * h**4)
    slope = np.where(q <= 0.5, c * (18.0 * q**2 - 12.0 * q), -6.0 * c * np.clip(1.0 - q, 0.0, None) ** 2)
    slope = np.where((q < 1.0) & (r > 0.0), slope, 0.0)
    return (slope / np.where(r > 0.0, r, 1.0))[..., None] * rvec


def lattice_calibration(spacing: float, h: float) -> tuple[float, int]:
    """(c, minimum support): c = Σ W_poly6 / Σ W_cubic over the cubic lattice of ``spacing``
    within h (origin included), and ⌈0.75 × its neighbour count⌉."""
    n = int(np.ceil(h / spacing))
    axis = np.arange(-n, n + 1) * spacing
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    r = np.linalg.norm(grid, axis=1)
    r = r[r < h]
    poly6 = ref.w_poly6(r, h).sum()
    return float(poly6 / w_cubic(r, h).sum()), int(np.ceil(MIN_SUPPORT_FRACTION * (r.size - 1)))


def _pairs(x: np.ndarray, h: float, period=None):
    """x_i − x_j and its length; with ``period`` (per axis, 0 where bounded) the minimum image
    (exact for h ≤ half a period: a pair then has at most one image within h)."""
    rvec = x[:, None, :] - x[None, :, :]
    if period is not None:
        p = np.asarray(period, np.float64)
        rvec -= np.where(p > 0, p * np.round(rvec / np.where(p > 0, p, 1.0)), 0.0)
    r = np.linalg.norm(rvec, axis=2)
    return rvec, r


def dfsph_step(
    x,
    v,
    lent,
    fluid,
    *,
    dt: float,
    h: float,
    spacing: float,
    rho0: float,
    gravity,
    mu: float,
    kappa_density,
    kappa_divergence,
    tol_density: float,
    tol_divergence: float,
    cap_density: int,
    cap_divergence: int,
    relaxation: float = 1.0,
    chebyshev: float = 0.0,
    box=None,
    closed: bool = False,
) -> dict:
    """One step; returns positions, velocities, density, the applied κ of both solves, the
    iterations and the final mean residual of each solve, and whether each stopped at the cap
    unconverged (``capped``; density first, as ``iterations``) (float64). ``box`` = (lower, period):
    a box periodic along the axes of non-zero period (positions wrapped into it, pairs by the
    minimum image). ``closed``: the density solve targets max(1, mean θ over the fluid) (a box
    periodic along every axis, which the fluid fills)."""
    x = np.array(x, np.float64)
    v = np.array(v, np.float64)
    lent = np.asarray(lent, np.float64)
    fluid = np.asarray(fluid, bool)
    solid = ~fluid & (lent > 0)
    v_start = v.copy()
    x[fluid] += v[fluid] * dt
    period = None
    if box is not None:
        lower, period = (np.asarray(b, np.float64) for b in box)
        x = np.where(period > 0, lower + np.mod(x - lower, np.where(period > 0, period, 1.0)), x)
    rvec, r = _pairs(x, h, period)
    near = r < h
    scale, min_support = lattice_calibration(spacing, h)
    w = np.where(near, w_cubic(r, h), 0.0)
    rho = scale * (w * lent[None, :]).sum(axis=1)
    theta = rho / rho0
    target = max(1.0, float(theta[fluid].mean())) if closed and fluid.any() else 1.0
    vol = scale * lent / rho0
    grad = grad_w_cubic(rvec, h)  # ∇W(x_i − x_j), 0 at r = 0
    grad[~near] = 0.0
    support = (near & ~np.eye(len(x), dtype=bool) & (lent > 0)[None, :]).sum(axis=1)
    deficient = support < min_support
    g = np.einsum("j,ijk->ik", vol, grad)
    fluid_pair = fluid[None, :] & ~np.eye(len(x), dtype=bool)
    self_sum = vol * np.einsum("ij,j,ij->i", fluid_pair, vol, np.einsum("ijk,ijk->ij", grad, grad))
    diag = np.einsum("ik,ik->i", g, g) + self_sum
    alpha = np.where(diag > 1e-6 / h**2, 1.0 / np.where(diag > 0, diag, 1.0), 0.0)
    alpha[~fluid] = 0.0
    full = fluid & ~deficient  # the mean runs over fluid particles with a full neighbourhood
    n_full = max(int(full.sum()), 1)

    def rate(vel):
        vv = np.where(fluid[:, None], vel, 0.0)
        dv = vv[:, None, :] - vv[None, :, :]
        return np.einsum("j,ijk,ijk->i", vol * (fluid | solid), dv, grad)

    def push(vel, kappa):
        k_f = np.where(fluid, kappa, 0.0)
        coef = (k_f[:, None] + k_f[None, :]) * (vol * fluid)[None, :] + k_f[:, None] * (vol * solid)[None, :]
        out = vel - dt * np.einsum("ij,ijk->ik", coef, grad)
        return np.where(fluid[:, None], out, vel)

    converged_solves: list[bool] = []  # the divergence solve's, then the density solve's

    def solve(vel, source_of, previous, tol, cap):
        s = source_of(vel)
        kappa = np.where(fluid & (s > 0), WARM_START * previous, 0.0)
        applied = kappa.copy()
        v_prev, applied_prev = vel, applied  # the iterate before the last step
        vel = push(vel, kappa)
        iterations, omega = 0, 1.0
        while True:
            s = np.where(fluid, source_of(vel), 0.0)
            mean = s[full].sum() / n_full
            converged = mean <= tol and s.max() <= MAX_ERROR_FACTOR * tol
            if converged or iterations >= cap:
                converged_solves.append(converged)
                return vel, applied, iterations, mean
            kappa = relaxation * s * alpha / dt**2
            v_step, applied_step = push(vel, kappa), applied + kappa
            iterations += 1
            if iterations >= 2:
                omega = 2.0 / (2.0 - chebyshev**2) if iterations == 2 else 4.0 / (4.0 - chebyshev**2 * omega)
                active = fluid & (kappa > 0)
                v_step = np.where(active[:, None], v_prev + omega * (v_step - v_prev), v_step)
                applied_step = np.where(
                    active, applied_prev + omega * (applied_step - applied_prev), applied_step
                )
            v_prev, applied_prev = vel, applied
            vel, applied = v_step, applied_step

    v, k_div, it_div, res_div = solve(
        v,
        lambda vel: np.where(deficient, 0.0, np.maximum(dt * rate(vel), 0.0)),
        np.asarray(kappa_divergence, np.float64),
        tol_divergence,
        cap_divergence,
    )
    # Non-pressure accelerations: gravity, viscosity (fluid pairs), friction against solids at rest.
    lap = np.where(near, ref.lap_w_viscosity(r, h), 0.0)
    rho_safe = np.where(rho > 0, rho, 1.0)
    a = np.tile(np.asarray(gravity, np.float64), (len(x), 1))
    visc = mu * (lent * fluid)[None, :] * lap / (rho_safe[:, None] * rho_safe[None, :])
    np.fill_diagonal(visc, 0.0)
    a += np.einsum("ij,ijk->ik", visc, v[None, :, :] - v[:, None, :])
    friction = mu * (lent * solid)[None, :] * lap / (rho_safe[:, None] * rho0)
    a -= friction.sum(axis=1)[:, None] * v
    v = np.where(fluid[:, None], v + dt * a, v)
    v, k_den, it_den, res_den = solve(
        v,
        lambda vel: np.maximum(theta + dt * rate(vel) - target, 0.0),
        np.asarray(kappa_density, np.float64),
        tol_density,
        cap_density,
    )
    return {
        "positions": x,
        "velocities": np.where(fluid[:, None], v, v_start),
        "density": np.where(fluid, rho, 0.0),
        "kappa_density": np.where(fluid, k_den, 0.0),
        "kappa_divergence": np.where(fluid, k_div, 0.0),
        "iterations": (it_den, it_div),
        "residuals": (res_den, res_div),
        "capped": (not converged_solves[1], not converged_solves[0]),
    }
