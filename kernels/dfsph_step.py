"""The DFSPH kernels around its two solves (kernels/dfsph.py and dfsph_iterate.py have the
solves' pair loops): the position update, the warm start and the stored stiffness,
v* = v + Δt a, the write-back, and the one-thread convergence check between Jacobi iterations."""

import functools

import warp as wp

from .boundary import wall_mode, walled_axes
from .dfsph import MAX_ERROR_FACTOR, STATS_STRIDE, Solve
from .dfsph_wall import realised_velocity
from .fields import State
from .integrate import confinement
from .model import Model, Packed
from .neighbours import NOT_PERIODIC, CellGrid, assign_cell
from .phase import FLUID

wp.set_module_options({"enable_backward": False})


@functools.cache
def advect_kernel(with_xsph: bool, walls: str = "none", periodic: tuple[bool, bool, bool] = NOT_PERIODIC):
    """``x += (v + v_xsph) Δt`` of fluid particles (DFSPH's position update, symplectic Euler),
    Δt the step the last density solve predicted with (``solved_dt[0]``, :func:`keep_dt`; the
    current ``dt_now`` before any solve): the solve bounds θ_i + Δt Dθ_i/Dt, so a position update
    with the next frame's Δt (the step changes at frame boundaries) would realise another density
    (2017 Alg. 1 updates x with the solve's own Δt). Then the wall projection of the WCSPH
    position kernel onto the box shrunk by ``margin`` [m] on each side (passes/dfsph.py's
    WALL_MARGIN), and every particle's grid cell. Along the axes flagged ``periodic`` a particle
    is wrapped back into the box instead (no walls there)."""
    with_walls, _ = wall_mode(walls)
    confine = confinement(walls, periodic)

    @wp.kernel(module="unique")
    def dfsph_advect(
        model: Model,
        grid: CellGrid,
        dt_now: float,
        solved_dt: wp.array(dtype=float),
        margin: float,
        state: State,
        cell_keys_out: wp.array(dtype=wp.int32),
        cell_ranks_out: wp.array(dtype=wp.int32),
        cell_counts: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        x = state.positions[i]
        dt = solved_dt[0]
        if not (dt > 0.0):  # no solve yet (the first step, a restored checkpoint)
            dt = dt_now
        if state.phase[i] == FLUID:
            v = state.velocities[i]
            v_move = v
            if wp.static(with_xsph):
                v_move = v + state.xsph_velocity[i]
            x = x + v_move * dt
            inset = wp.vec3(margin)
            moved = wp.static(confine)(
                x, v, model.lower + inset, model.upper - inset, model.restitution, model.lower, grid.period
            )
            x = moved.x
            if wp.static(with_walls):  # only a wall changes v
                state.velocities[i] = moved.v
            state.positions[i] = x
        assign_cell(grid, i, x, cell_keys_out, cell_ranks_out, cell_counts)

    return dfsph_advect


@wp.kernel
def clear_kappa(packed: Packed):
    """``packed.terms`` = (0, ρ): the force kernel then adds no pressure."""
    k = wp.tid()
    packed.terms[k] = wp.vec2(0.0, packed.terms[k][1])


@wp.kernel
def warm_start(grid: CellGrid, packed: Packed, previous: wp.array(dtype=float), scale: float, solve: Solve):
    """κ_i = ``scale`` × ``previous[i]`` (ω and the unit folded into ``scale``; the last step's applied κ, in particle order) for
    fluid slots whose source (``packed.terms[k][0]``) is positive, 0 elsewhere (as Bender's
    implementation: a particle that is not compressing gets no push), staged for the first
    update; the solve's applied sum restarts."""
    k = wp.tid()
    kappa = float(0.0)
    if int(packed.motion[k][3]) == FLUID and packed.terms[k][0] > 0.0:
        kappa = scale * previous[grid.order[k]]
        if not wp.isfinite(kappa):
            kappa = 0.0
    solve.kappa_sum[k] = 0.0
    if k == 0:
        solve.chebyshev[0] = 1.0
    t = packed.terms[k]
    packed.terms[k] = wp.vec2(kappa, t[1])


@wp.kernel
def store_kappa(grid: CellGrid, packed: Packed, scale: float, solve: Solve, stored: wp.array(dtype=float)):
    """``stored[i]`` = ``scale`` × the κ applied in this solve (the next step's warm start)."""
    k = wp.tid()
    value = float(0.0)
    if int(packed.motion[k][3]) == FLUID:
        value = scale * solve.kappa_sum[k]
    stored[grid.order[k]] = value


@functools.cache
def predict_velocity_kernel(
    walls: str = "none", periodic: tuple[bool, bool, bool] = NOT_PERIODIC, realise: bool = False
):
    """v* = v + Δt a_nonpressure of fluid slots (a in particle order); with ``realise`` also
    ``solve.realised[k]`` = ṽ* = (P(x + Δt v*) − x)/Δt, P the position update's wall projection
    onto the box inset by ``solve.wall_margin`` (:func:`~.dfsph_wall.realised_velocity`), which
    the density solve's first prediction reads (its updates keep it: dfsph_iterate.update_kernel)."""
    with_walls, floor_only = wall_mode(walls)
    moved = realised_velocity(floor_only, walled_axes(periodic))
    realise = bool(realise) and with_walls

    @wp.kernel
    def dfsph_predict_velocity(
        model: Model,
        grid: CellGrid,
        packed: Packed,
        dt: float,
        accelerations: wp.array(dtype=wp.vec3),
        solve: Solve,
    ):
        k = wp.tid()
        m4 = packed.motion[k]
        if int(m4[3]) != FLUID:
            return
        v = wp.vec3(m4[0], m4[1], m4[2]) + dt * accelerations[grid.order[k]]
        packed.motion[k] = wp.vec4(v[0], v[1], v[2], m4[3])
        if wp.static(realise):
            p4 = packed.points[k]
            inset = wp.vec3(solve.wall_margin)
            solve.realised[k] = moved(
                wp.vec3(p4[0], p4[1], p4[2]), v, dt, model.lower + inset, model.upper - inset
            )

    return dfsph_predict_velocity


@wp.kernel
def write_velocities(grid: CellGrid, packed: Packed, dt: float, state: State):
    """The solved velocities back into the state; a = (v_new − v_old)/Δt, the step's whole
    acceleration (the force limit of the time step and the stability check read it). Measured:
    with the non-pressure acceleration instead (the pressure as a constraint that does not bound
    Δt, as in SPlisHSPlasH) the impacts ran at longer steps and the 0.02 m dam break's max
    compression rose from 1.3% to 5.6% (front MAE 0.21 → 0.30)."""
    k = wp.tid()
    m4 = packed.motion[k]
    i = grid.order[k]
    if int(m4[3]) != FLUID:
        return
    v = wp.vec3(m4[0], m4[1], m4[2])
    if dt > 0.0:
        state.accelerations[i] = (v - state.velocities[i]) / dt
    state.velocities[i] = v


@wp.kernel
def keep_dt(dt: float, solved_dt: wp.array(dtype=float)):
    """``solved_dt[0]`` = the Δt the density solve just predicted with (the next position
    update's step: :func:`advect_kernel`); on the device, so a captured graph replays it."""
    solved_dt[0] = dt


@functools.cache
def check_kernel(mode: int):
    """One thread: the mean source of the last prediction against ``tolerance`` and its largest
    against :data:`MAX_ERROR_FACTOR` × ``tolerance``; sets
    ``solve.condition`` (iterate again while above it and under ``max_iterations``), and once
    the solve ends adds it to the frame's statistics. Clears the residual sums for the next."""

    @wp.kernel
    def dfsph_check(solve: Solve, tolerance: float, max_iterations: int):
        total = solve.residual[3 * mode]
        count = solve.residual[3 * mode + 1]
        largest = solve.residual[3 * mode + 2]
        solve.residual[3 * mode] = 0.0
        solve.residual[3 * mode + 1] = 0.0
        solve.residual[3 * mode + 2] = 0.0
        mean = float(0.0)
        if count > 0.0:
            mean = total / count
        predictions = solve.predictions[mode] + 1
        iterations = predictions - 1
        # NaN counts as converged: the stability check names it.
        converged = mean <= tolerance and not (largest > MAX_ERROR_FACTOR * tolerance)
        if not converged and iterations < max_iterations:
            solve.predictions[mode] = predictions
            solve.condition[0] = 1
            # ω of the next update, the solve's Jacobi step number ``predictions`` (the warm
            # start's update came first; Wang 2015 eq. 12): 1, then 2/(2 − ρ²), 4/(4 − ρ² ω).
            rho2 = solve.chebyshev_radius * solve.chebyshev_radius
            omega = float(1.0)
            if predictions == 2:
                omega = 2.0 / (2.0 - rho2)
            elif predictions > 2:
                omega = 4.0 / (4.0 - rho2 * solve.chebyshev[0])
            solve.chebyshev[0] = omega
            return
        solve.predictions[mode] = 0
        solve.condition[0] = 0
        base = mode * STATS_STRIDE
        it = float(iterations)
        solve.stats[base + 0] = solve.stats[base + 0] + it
        solve.stats[base + 1] = wp.max(solve.stats[base + 1], it)
        solve.stats[base + 2] = solve.stats[base + 2] + 1.0
        if not converged:
            solve.stats[base + 3] = solve.stats[base + 3] + 1.0
        solve.stats[base + 4] = mean
        solve.stats[base + 5] = wp.max(solve.stats[base + 5], mean)
        solve.stats[base + 6] = solve.stats[base + 6] + mean
        solve.stats[base + 7] = wp.max(solve.stats[base + 7], largest)

    return dfsph_check
