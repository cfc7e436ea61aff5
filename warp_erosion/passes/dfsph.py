"""The passes of the divergence-free SPH solver (``[fluid] solver = "dfsph"``; kernels/dfsph.py, dfsph_iterate.py).

A step: ``dfsph_advect`` (x += v Δt, walls, cells), the grid sort and gather shared with WCSPH,
``dfsph_density`` (ρ, α, neighbour lists), ``dfsph_divergence`` (the divergence-free solve),
``dfsph_forces`` (non-pressure accelerations: the WCSPH force kernel with no pressure, and the
surface-tension pass after it), ``dfsph_pressure`` (v* = v + a Δt, the constant-density solve,
the velocities back into the state). Each solve is a warm start and Jacobi iterations under
``wp.capture_while``: its residual is tested on the device, so nothing reads back to the host
within a frame and a captured CUDA graph holds the solves (conditional nodes). The iteration
counts and residuals stay on the device until :func:`read_stats` (the time loop, each frame).
"""

from __future__ import annotations

import functools
import logging
import math

import numpy as np
import warp as wp

from ..kernels import dfsph as k_dfsph
from ..kernels import dfsph_iterate as k_iterate
from ..kernels import dfsph_step as k_step
from ..kernels import forces as k_forces
from .frame import reorder_buffers
from .registry import PassSpec

log = logging.getLogger(__name__)

SOLVES = {k_dfsph.DENSITY: "density", k_dfsph.DIVERGENCE: "divergence"}
"""The two solves by index: the constant-density and the divergence-free solve."""


def _enabled(features) -> bool:
    return features.dfsph


def _why_not(sim) -> str:
    return f'[fluid].solver = "{sim.config.fluid.solver}"'


MIN_SUPPORT_FRACTION = 0.75
"""A fluid particle with fewer neighbours than this fraction of an interior lattice particle's
is left out of the divergence-free solve (SPlisHSPlasH skips fewer than 20 of 26 in 3D at
h = 2 spacings: a truncated kernel at a free surface or a splash reads a divergence that the
missing neighbours would cancel)."""


WALL_MARGIN = 0.25
"""DFSPH's wall projection puts a particle that crossed a wall back a quarter spacing inside
(WCSPH's: onto the plane). On the plane a particle coincides with its own wall image, which adds
W(0) to its density (+32% a wall with the cubic kernel) while ∇W(0) = 0 gives the solve no
direction to push it: it stays pressed until it moves off and its stored κ kicks it. Measured on
the stability study's DFSPH cases (CPU): with the margin the small dam break, water viscosity,
surface tension and the 20 m/s impact end stable (energy gain ≤ 0.53%) instead of gaining
2.9–10% or blowing up; half a spacing pins the first layer and compresses the second (7% on the
0.02 m dam break)."""


REALISED_MOTION = True
"""The density solve predicts with the velocities the position update realises: a particle that
the wall projection stops on the inset plane moves only to it (kernels/dfsph_wall.py). Measured
(CPU, issue 18; docs/accuracy.md): the four dam-break rows' max compression 1.24 / 0.86 / 1.17 /
0.93% → 0.83 / 0.79 / 0.83 / 0.71%, the CPU time +3% (0.02 m, cfl 0.4)."""

EXACT_IMAGES = True
"""The density solve sums the wall images of a particle's neighbours where the next position
update puts both, as it does its own images (kernels/dfsph_wall.neighbour_image_term), once per
solve. Measured (CPU, issue 18; docs/accuracy.md): the stability study's small dam break 1.15% →
0.66% max compression, water viscosity 1.20% → 0.75%, surface tension 1.22% → 0.57%; the CPU
time of the 0.02 m dam break +7% more."""


def lattice_sums(spacing: float, h: float) -> tuple[float, float, int]:
    """(Σ W_poly6, Σ W_cubic, neighbours) over an infinite cubic lattice of ``spacing`` within
    ``h`` of the origin (the origin in both sums, not among the neighbours), float64."""
    n = int(math.ceil(h / spacing))
    k = np.arange(-n, n + 1, dtype=np.float64) * spacing
    gx, gy, gz = np.meshgrid(k, k, k, indexing="ij")
    r = np.sqrt(gx * gx + gy * gy + gz * gz).ravel()
    r = r[r < h]
    q = r / h
    poly6 = 315.0 / (64.0 * math.pi * h**9) * (h * h - r * r) ** 3
    sigma = 8.0 / (math.pi * h**3)
    cubic = np.where(q <= 0.5, sigma * (6.0 * q**3 - 6.0 * q**2 + 1.0), 2.0 * sigma * (1.0 - q) ** 3)
    return float(poly6.sum()), float(cubic.sum()), int(r.size - 1)


def kernel_calibration(spacing: float, h: float) -> tuple[float, int]:
    """(c, minimum support) of the DFSPH density: ``c = Σ W_poly6 / Σ W_cubic`` over the rest
    lattice (the particle mass makes the poly6 sum read ρ0, kernels/dfsph.py uses the cubic
    spline), and :data:`MIN_SUPPORT_FRACTION` of the lattice's neighbour count."""
    poly6, cubic, neighbours = lattice_sums(spacing, h)
    return poly6 / cubic, int(math.ceil(MIN_SUPPORT_FRACTION * neighbours))


JACOBI_BOUND = 1.6
"""ω_J λ_max of the solves' Jacobi iterations (:func:`jacobi_relaxation`). With the Chebyshev
weights of :data:`CHEBYSHEV_RADIUS` ρ the iteration converges for the eigenvalues of α A in
[(1 − ρ)/ω_J, (1 + ρ)/ω_J] = [0.125, 1.125] λ_max of the rest lattice (Golub & Varga 1961: the
semi-iteration's polynomial stays below 1 there and below (1 − ρ)/ω_J, and grows above
(1 + ρ)/ω_J), a 12.5% margin over the lattice's λ_max for the disorder of a flow (plain Jacobi
at 1.9 had 5%)."""

CHEBYSHEV_RADIUS = 0.8
"""ρ of the Chebyshev semi-iteration over the solves' relaxed Jacobi steps (Wang 2015, eq. 12:
``v^(k+1) = v^(k−1) + ω_(k+1) (v̂^(k+1) − v^(k−1))``, v̂ the Jacobi step from v^k, the applied
Σκ alike, ω_1 = 1, ω_2 = 2/(2 − ρ²), ω_(k+1) = 4/(4 − ρ² ω_k); the warm start is not a step),
applied to the particles whose constraint is active in that step (κ_i > 0): only there is the
clamped problem linear. Weighting every particle released a block squeezed by 10% with 2.2× the
kinetic energy of plain Jacobi (the momentum carried the push past the clamp); active only,
1.05×. Measured (CPU, against relaxed Jacobi at ω_J λ_max = 1.9, every particle weighted): the
10⁴ dam break 3.33 → 2.53 density iterations a step at cfl 0.4 and 6.76 → 4.77 at 0.6
(density_error 8.5e-4); the hydrostatic column (1e-3) 4.54 → 3.28 at 0.02 m and 17.9 → 12.7 at
0.01 m, max |ρ/ρ0 − 1| 0.30% → 0.19% and 0.23% → 0.23%. Active only (8.5e-4): the dam break
2.66 (2.53 weighting all), 6.53 at density_error 3e-4 (6.19), the column 3.90 and 15.0 (3.79,
14.9). ρ = 0.9 at ω_J λ_max = 1.9 (the interval's top at λ_max, no margin) took the 0.02 m
column's max error to 1.2%; ρ = 0.7 saved less (3.6 and 14.3)."""


@functools.cache
def jacobi_eigenvalue(smoothing_ratio: float, samples: int = 25) -> float:
    """λ_max of α A on the infinite rest lattice (h = ``smoothing_ratio`` spacings, interior, no
    clamping), A the solves' matrix (the change of s_i per unit κ_j, over Δt²) and α = 1/a_ii.

    With κ_j = exp(i k·x_j), ∇W antisymmetric and Σ_j ∇W_j = 0 on the lattice, one update and one
    prediction change s by −|b(k)|² with ``b(k) = Σ_j V sin(k·r_j) ∇W(r_j)``, while
    ``a_ii = Σ_j V² |∇W(r_j)|²``; so λ(k) = |Σ_j sin(k·r_j) ∇W_j|² / Σ_j |∇W_j|² (V cancels),
    maximised over ``samples``³ wave vectors of [0, π]³ (float64). 2.82 at h = 2 spacings, 17.6
    at 4: plain Jacobi (ω = 1), the paper's, overshoots the lattice's fastest modes."""
    n = math.ceil(smoothing_ratio)
    axis = np.arange(-n, n + 1, dtype=np.float64)
    r = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    d = np.linalg.norm(r, axis=1)
    r, d = r[(d > 0) & (d < smoothing_ratio)], d[(d > 0) & (d < smoothing_ratio)]
    q = d / smoothing_ratio
    slope = np.where(q <= 0.5, 18.0 * q * q - 12.0 * q, -6.0 * (1.0 - q) ** 2)  # ∇W up to a constant
    grad = (slope / d)[:, None] * r
    k = np.linspace(0.0, math.pi, samples)
    waves = np.stack(np.meshgrid(k, k, k, indexing="ij"), -1).reshape(-1, 3)
    b = np.sin(waves @ r.T) @ grad
    return float(np.max(np.einsum("ij,ij->i", b, b)) / np.sum(grad * grad))


def jacobi_relaxation(smoothing_ratio: float) -> float:
    """ω of the solves (κ_i = ω s_i α_i/Δt²): ``min(1, JACOBI_BOUND / λ_max)``
    (:func:`jacobi_eigenvalue`), 0.567 at h = 2 spacings, 0.091 at 4. Measured (CPU, plain
    Jacobi before the Chebyshev weights): at h = 4 spacings ω = 1 blew up by step 10 and
    ω = 0.5 gained 11% energy, ω = 0.16 ran stable; at h = 2 spacings ω = 0.7 against 1 took the
    hydrostatic column's max error from 0.72% to 0.33% (0.02 m) and from 1.1% to 0.29% (0.01 m),
    its pressure L2 error from 0.56 to 0.12 (0.02 m)."""
    return min(1.0, JACOBI_BOUND / jacobi_eigenvalue(float(smoothing_ratio)))


SOLVE_BLOCK = 128
"""Threads per block of the solves' tiled prediction launches on CUDA (each block sums its
residuals in registers and adds one atomic per quantity); 1 on the CPU."""


def _solve(ws) -> k_dfsph.Solve:
    """The solves' scratch (slot order) and counters, made once per workspace."""
    if "dfsph.solve" not in ws.scratch:
        n = ws.particle_count
        s = k_dfsph.Solve()
        s.factor = ws.scratch_array("dfsph.factor", n, float)
        s.theta = ws.scratch_array("dfsph.theta", n, float)
        s.kappa_sum = ws.scratch_array("dfsph.kappa_sum", n, float)
        s.residual = ws.scratch_array("dfsph.residual", 6, float)
        s.predictions = ws.scratch_array("dfsph.predictions", 2, wp.int32)
        s.condition = ws.scratch_array("dfsph.condition", 1, wp.int32)
        s.stats = ws.scratch_array("dfsph.stats", 2 * k_dfsph.STATS_STRIDE, float)
        s.support = ws.scratch_array("dfsph.support", n, wp.int32)
        s.gradient = ws.scratch_array("dfsph.gradient", n, wp.vec3)
        entries = ws.packed.neighbours.size
        s.pair_gradient = ws.scratch_array("dfsph.pair_gradient", entries, wp.vec3)
        s.pair_mirror = ws.scratch_array("dfsph.pair_mirror", entries, wp.vec3)
        s.theta_sum = ws.scratch_array("dfsph.theta_sum", 2, float)
        s.closed = 1 if all(ws.features.periodic) else 0
        s.by_row = 0 if ws.cuda_variants else 1
        fl = ws.config.fluid
        s.relaxation = jacobi_relaxation(fl.smoothing_ratio)
        s.density_scale, s.min_support = kernel_calibration(fl.spacing, fl.smoothing_length)
        s.wall_margin = WALL_MARGIN * fl.spacing
        s.previous_velocity = ws.scratch_array("dfsph.previous_velocity", n, wp.vec3)
        s.previous_kappa_sum = ws.scratch_array("dfsph.previous_kappa_sum", n, float)
        s.chebyshev = ws.scratch_array("dfsph.chebyshev", 1, float)
        s.chebyshev_radius = CHEBYSHEV_RADIUS
        s.image_correction = ws.scratch_array("dfsph.image_correction", n, float)
        s.realised = ws.scratch_array("dfsph.realised", n, wp.vec3)
        ws.scratch["dfsph.solve"] = s
    return ws.scratch["dfsph.solve"]


def _divergence_stiffness(ws) -> wp.array:
    """The divergence solve's applied κ of the last step, per particle: carried from step to
    step (reordered with the persistent fields, saved in checkpoints)."""
    return ws.carried_array("divergence_stiffness", ws.particle_count, float)


def _solved_dt(ws) -> wp.array:
    """[0]: the Δt of the last density solve, the next position update's step (0: none yet)."""
    return ws.scratch_array("dfsph.solved_dt", 1, float)


def _prepare(ws) -> None:
    _solve(ws)
    _solved_dt(ws)
    _divergence_stiffness(ws)
    reorder_buffers(ws)


def _advect(ws) -> None:
    f, g = ws.features, ws.neighbours
    g.begin()
    kernel = k_step.advect_kernel(f.xsph, f.walls, f.periodic)
    ws.launch(
        "dfsph_advect",
        kernel,
        [
            ws.model,
            ws.grid,
            ws.dt,
            _solved_dt(ws),
            _solve(ws).wall_margin,
            ws.state.struct,
            g.keys,
            g.ranks,
            g.cell_counts,
        ],
    )


def _density(ws) -> None:
    f = ws.features
    kernel = k_dfsph.density_factor_kernel(f.walls, ws.split_walls, f.periodic)
    dt = ws.dt if ws.stage == "step" else 0.0
    s = _solve(ws)
    s.theta_sum.zero_()
    ws.launch("dfsph_density", kernel, [ws.model, ws.grid, ws.packed, dt, ws.state.struct, s])


def _run_solve(
    ws, mode: int, previous: wp.array, scale: float, tolerance: float, cap: int, *, sourced: bool
) -> None:
    """Warm start (where the source is positive: computed here unless ``sourced``, the density
    pass having left it), then Jacobi iterations (update, predict, check) while the device says so."""
    s, n, dev = _solve(ws), ws.particle_count, ws.device
    walls, periodic = ws.features.walls, ws.features.periodic
    realise = mode == k_dfsph.DENSITY and REALISED_MOTION
    update = k_iterate.update_kernel(walls, periodic, realise)
    predict = k_iterate.predict_kernel(walls, mode, periodic, REALISED_MOTION, EXACT_IMAGES)
    check = k_step.check_kernel(mode)
    block = SOLVE_BLOCK if ws.cuda_variants else 1
    blocks = (n + block - 1) // block
    common = [ws.model, ws.grid, ws.packed, ws.dt, s]

    def prediction(accumulate: int) -> None:
        wp.launch_tiled(predict, dim=[blocks], inputs=[*common, accumulate], block_dim=block, device=dev)

    def iterate() -> None:
        wp.launch(update, n, common, device=dev)
        prediction(1)
        wp.launch(check, 1, [s, tolerance, cap], device=dev)

    if not sourced:
        prediction(0)
    omega = k_dfsph.WARM_START[mode]
    wp.launch(k_step.warm_start, n, [ws.grid, ws.packed, previous, omega * scale, s], device=dev)
    iterate()  # the warm start applied, and its residual
    wp.capture_while(s.condition, iterate)


def _divergence(ws) -> None:
    fl = ws.config.fluid
    with ws.counted("dfsph_divergence"):
        _run_solve(
            ws,
            k_dfsph.DIVERGENCE,
            _divergence_stiffness(ws),
            1.0,
            fl.divergence_error,
            fl.max_divergence_iterations,
            sourced=True,
        )
        wp.launch(
            k_step.store_kappa,
            ws.particle_count,
            [ws.grid, ws.packed, 1.0, _solve(ws), _divergence_stiffness(ws)],
            device=ws.device,
        )


def _forces(ws) -> None:
    f = ws.features
    kernel = k_forces.fluid_forces_kernel(
        f.viscosity,
        f.solids,
        f.walls,
        False,
        viscosity_model=f.viscosity_model,
        periodic=f.periodic,
        split_walls=ws.split_walls,
    )
    with ws.counted("dfsph_forces"):
        wp.launch(k_step.clear_kappa, ws.particle_count, [ws.packed], device=ws.device)
        wp.launch(
            kernel,
            ws.particle_count,
            [ws.model, ws.grid, ws.packed, 0.0, ws.state.velocities, ws.state.accelerations_new],
            device=ws.device,
        )


def _pressure(ws) -> None:
    fl, s, n, dev = ws.config.fluid, _solve(ws), ws.particle_count, ws.device
    rho0 = float(fl.rest_density)
    with ws.counted("dfsph_pressure"):
        f = ws.features
        predict_velocity = k_step.predict_velocity_kernel(f.walls, f.periodic, REALISED_MOTION)
        wp.launch(
            predict_velocity,
            n,
            [ws.model, ws.grid, ws.packed, ws.dt, ws.state.accelerations_new, s],
            device=dev,
        )
        _run_solve(
            ws,
            k_dfsph.DENSITY,
            ws.state.pressure,
            1.0 / rho0,
            fl.density_error,
            fl.max_density_iterations,
            sourced=False,
        )
        # p = ρ0 κ: the pressure field, and the next step's warm start.
        wp.launch(k_step.store_kappa, n, [ws.grid, ws.packed, rho0, s, ws.state.pressure], device=dev)
        wp.launch(k_step.write_velocities, n, [ws.grid, ws.packed, ws.dt, ws.state.struct], device=dev)
        wp.launch(k_step.keep_dt, 1, [ws.dt, _solved_dt(ws)], device=dev)


def read_stats(ws, reset: bool = True) -> dict[str, dict[str, float]] | None:
    """Iterations and residuals of both solves since the last read (None if the solver is not
    DFSPH or no step ran): per solve ``iterations`` (mean per step), ``max_iterations`` (most
    in a step), ``steps``, ``capped`` (steps that hit the cap), ``residual`` (the last step's
    final residual), ``max_residual``, ``mean_residual``, ``max_source`` (the largest single
    particle's final source). Reads back to the host: call it
    between frames, not within one."""
    if "dfsph.solve" not in ws.scratch:
        return None
    stats = _solve(ws).stats
    values = stats.numpy().astype(np.float64)
    if reset:
        stats.zero_()
    out = {}
    for mode, name in SOLVES.items():
        v = values[mode * k_dfsph.STATS_STRIDE : (mode + 1) * k_dfsph.STATS_STRIDE]
        steps = v[2]
        if steps <= 0:
            return None
        out[name] = {
            "iterations": v[0] / steps,
            "max_iterations": v[1],
            "steps": steps,
            "capped": v[3],
            "residual": v[4],
            "max_residual": v[5],
            "mean_residual": v[6] / steps,
            "max_source": v[7],
        }
    return out


def describe_stats(stats: dict[str, dict[str, float]]) -> str:
    """One line: each solve's mean and most iterations per step and its largest residual."""
    parts = []
    for name, s in stats.items():
        capped = f", {s['capped']:.0f} steps at the cap" if s["capped"] else ""
        parts.append(
            f"{name} {s['iterations']:.1f} it/step (max {s['max_iterations']:.0f}), "
            f"residual ≤ {100 * s['max_residual']:.3g}%{capped}"
        )
    return "DFSPH " + "; ".join(parts)


def report_frame(sim) -> None:
    """Log the frame's iteration counts and residuals (a warning where a solve hit its cap);
    kept as ``sim.solver_stats``."""
    stats = read_stats(sim.workspace)
    sim.solver_stats = stats
    if stats is None:
        return
    line = f"frame {sim.frame}: " + describe_stats(stats)
    capped = [name for name, s in stats.items() if s["capped"]]
    if capped:
        fl = sim.config.fluid
        caps = {"density": fl.max_density_iterations, "divergence": fl.max_divergence_iterations}
        keys = {"density": "max_density_iterations", "divergence": "max_divergence_iterations"}
        detail = ", ".join(f"the {n} solve hit [fluid].{keys[n]} = {caps[n]}" for n in capped)
        log.warning(
            "%s: %s; its residual stayed above the tolerance (a smaller step or a larger cap)", line, detail
        )
    else:
        log.info("%s", line)


def _realised(sim) -> str:
    """The plan's note on the walls in the density prediction (kernels/dfsph_wall.py)."""
    if sim.features.walls == "none" or not REALISED_MOTION:
        return ""
    images = "its own and its neighbours' wall images" if EXACT_IMAGES else "its own wall images"
    return (
        "; ρ* predicted with the velocities the position update realises (a particle the wall "
        f"projection stops moves only to the inset plane), {images} summed where they go"
    )


def _last(sim) -> str:
    stats = getattr(sim, "solver_stats", None)
    return (
        f"; last frame: {describe_stats(stats)}" if stats else "; iterations and residuals logged each frame"
    )


DFSPH_ADVECT = PassSpec(
    "dfsph_advect",
    ("step",),
    "dfsph_advect",
    _enabled,
    lambda sim: "DFSPH: x' = x + v Δt (symplectic Euler; v from the last step's solves)",
    _advect,
    why_not=_why_not,
)


DFSPH_DENSITY = PassSpec(
    "dfsph_density",
    ("setup", "step", ("frame end", "detached")),
    "dfsph_density_factor",
    _enabled,
    lambda sim: (
        "cubic-spline density (calibrated to ρ0 on the rest lattice) and the DFSPH factor α"
        + (", with solid boundary volumes" if sim.features.solids else "")
    ),
    _density,
    why_not=_why_not,
    prepare=_prepare,
)


DFSPH_DIVERGENCE = PassSpec(
    "dfsph_divergence",
    ("step",),
    "dfsph_update/predict/check",
    _enabled,
    lambda sim: (
        f"divergence-free solve: Chebyshev-weighted Jacobi (ω_J = "
        f"{jacobi_relaxation(sim.config.fluid.smoothing_ratio):.3g}, ρ = {CHEBYSHEV_RADIUS:g}) "
        f"until mean Dρ/Dt·Δt/ρ0 ≤ {sim.config.fluid.divergence_error:g} "
        f"(≤ {sim.config.fluid.max_divergence_iterations} iterations), warm-started"
    ),
    _divergence,
    why_not=_why_not,
)


DFSPH_FORCES = PassSpec(
    "dfsph_forces",
    ("step",),
    "compute_fluid_forces",
    _enabled,
    lambda sim: (
        "non-pressure accelerations: gravity"
        + (f" + viscosity μ = {sim.config.fluid.viscosity:g} Pa·s" if sim.features.viscosity else "")
        + (" (Morris 1997 Laplacian)" if sim.features.viscosity_model == "morris" else "")
        + (" + solid friction" if sim.features.solids else "")
        + " (the WCSPH force kernel, pressure zero)"
    ),
    _forces,
    why_not=_why_not,
)


DFSPH_PRESSURE = PassSpec(
    "dfsph_pressure",
    ("step",),
    "dfsph_update/predict/check",
    _enabled,
    lambda sim: (
        (
            f"constant-density solve on v* = v + a Δt: Chebyshev-weighted Jacobi "
            f"(ω_J = {jacobi_relaxation(sim.config.fluid.smoothing_ratio):.3g}, ρ = {CHEBYSHEV_RADIUS:g}) "
            f"until mean (ρ*/ρ0 - 1)+ ≤ "
            f"{sim.config.fluid.density_error:g} and its largest ≤ "
            f"{float(k_dfsph.MAX_ERROR_FACTOR) * sim.config.fluid.density_error:g} "
            f"(≤ {sim.config.fluid.max_density_iterations} iterations), warm-started; p = ρ0 κ"
        )
        + _realised(sim)
        + _last(sim)
    ),
    _pressure,
    why_not=_why_not,
)
