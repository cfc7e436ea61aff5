"""One Jacobi iteration of DFSPH's two solves (Bender & Koschier 2015, 2017): the prediction
(source, κ, residual; :func:`predict_kernel`) and the velocity update (:func:`update_kernel`),
over the neighbour lists and the pair coefficients G_e, H_e that :mod:`.dfsph`'s density pass
stores, or over the grid where a list overflowed. The solve's state, the pair query and the
method are in :mod:`.dfsph`; the time loop's side of a solve (warm start, residual check,
position update) in :mod:`.dfsph_step`.
"""

import functools

import warp as wp

from .boundary import (
    near_wall_mask,
    reflect_velocity,
    wall_image_loop,
    wall_mode,
    walled_axes,
)
from .dfsph import (
    DENSITY,
    PairQuery,
    Row,
    Solve,
    pair_query,
    pair_row,
)
from .dfsph_wall import ImageQuery, neighbour_image_term, own_image_correction, realised_velocity
from .model import Model, Packed
from .neighbours import HOT_KERNEL_OPTIONS, NOT_PERIODIC, CellGrid, entry_loop, listed_loop, slot_loop
from .phase import FLUID, SOLID
from .smoothing import grad_w_cubic

wp.set_module_options({"enable_backward": False})

# --------------------------------------------------------------------------------------------------
# One Jacobi iteration: the prediction (source, κ, residual) and the velocity update
# --------------------------------------------------------------------------------------------------


@wp.struct
class Mover:
    """A fluid neighbour's velocity and volume, shared with its wall images."""

    v: wp.vec3
    volume: float
    kappa: float


@wp.func
def image_divergence(n: Mover, q: PairQuery, image: wp.vec3, m: int, acc: float) -> float:
    """A wall image moves with the reflected velocity (a solid's image, n.v = 0, stands still)."""
    return acc + n.volume * wp.dot(q.v - reflect_velocity(n.v, m), grad_w_cubic(q.x - image, q.h))


@functools.cache
def divergence_term(with_walls: bool, realised: bool = False, floor_only: bool = False, walled: int = 0b111):
    """Pair term of Dθ_i/Dt = Σ_j V_j (v_i − v_j)·∇W_ij (solids at rest; images reflected);
    ``realised``: a fluid v_j as the position update realises it (kernels/dfsph_wall.py's
    :func:`~.dfsph_wall.realised_velocity`, the box and Δt from ``q.box_lower``, ``q.box_upper``,
    ``q.step``), as the density prediction reads it."""
    moved = realised_velocity(floor_only, walled)

    @wp.func
    def term(packed: Packed, q: PairQuery, j: int, acc: float) -> float:
        n4 = packed.points[j]
        x_j = wp.vec3(n4[0], n4[1], n4[2])
        r = q.x - x_j
        if not (wp.dot(r, r) < q.h2):
            return acc
        m4 = packed.motion[j]
        n = Mover()
        n.volume = n4[3] * q.inv_rest_density
        n.v = wp.vec3(0.0)
        if int(m4[3]) == FLUID:
            n.v = wp.vec3(m4[0], m4[1], m4[2])
            if wp.static(realised):
                n.v = moved(x_j, n.v, q.step, q.box_lower, q.box_upper)
        out = acc + n.volume * wp.dot(q.v - n.v, grad_w_cubic(r, q.h))
        if wp.static(with_walls):
            out = wp.static(wall_image_loop(image_divergence))(
                x_j, q.wall_mask, q.planes, 1, q.wall_loop_end, n, q, out
            )
        return out

    return term


@wp.func
def listed_rate(packed: Packed, row: Row, j: int, t: int, acc: float) -> float:
    """The t-th listed pair's part of Dθ_i/Dt but v_i·g_i: −v_j·H_e."""
    m4 = packed.motion[j]
    return acc - wp.dot(wp.vec3(m4[0], m4[1], m4[2]), row.pairs[row.base + t * row.stride])


@wp.struct
class MovedRow:
    """:class:`~.dfsph.Row` with the slots' realised velocities (``Solve.realised``), which the
    listed density prediction reads (:func:`listed_realised_rate`)."""

    pairs: wp.array(dtype=wp.vec3)
    base: int
    stride: int
    realised: wp.array(dtype=wp.vec3)


@wp.func
def listed_realised_rate(packed: Packed, row: MovedRow, j: int, t: int, acc: float) -> float:
    """:func:`listed_rate` with the neighbour's realised velocity ṽ_j (``Solve.realised``,
    kernels/dfsph_step.realise_kernel): −ṽ_j·H_e."""
    return acc - wp.dot(row.realised[j], row.pairs[row.base + t * row.stride])


@wp.func
def listed_push(packed: Packed, row: Row, j: int, t: int, acc: wp.vec3) -> wp.vec3:
    """The t-th listed pair's part of Σ_j V_j (κ_i + κ_j) ∇W_ij but κ_i g_i: κ_j G_e (κ_j is 0
    for all but fluid slots)."""
    return acc + packed_kappa(packed, j) * row.pairs[row.base + t * row.stride]


@functools.cache
def predict_kernel(
    walls: str,
    mode: int,
    periodic: tuple[bool, bool, bool] = NOT_PERIODIC,
    realised: bool = True,
    images: bool = True,
):
    """The source s_i, κ_i = s_i α_i/Δt² and the residual sums of one Jacobi iteration.

    ``mode`` :data:`DENSITY`: s_i = max(θ_i + Δt Dθ_i/Dt − 1, 0); :data:`DIVERGENCE`:
    s_i = max(Δt Dθ_i/Dt, 0). Launched tiled: with ``accumulate`` each block adds (Σ s, fluid
    count, max s) once to ``solve.residual[3 mode : 3 mode + 3]`` (without: the source before the warm
    start, which only its sign is read of). ``periodic``: as :func:`density_factor_kernel`'s.
    ``realised`` (the density solve with walls): Dθ_i/Dt from the velocities the position update
    realises, v_i and every fluid v_j replaced by (P(x + Δt v) − x)/Δt, P its wall projection
    (kernels/dfsph_wall.py); the listed neighbours' are read from ``solve.realised``, which the
    kernel that last set the velocities keeps (dfsph_step.predict_velocity_kernel, :func:`update_kernel`
    with ``realise``). ``images`` (with ``realised``, no periodic axis): the neighbours' wall images
    summed exactly (:func:`~.dfsph_wall.neighbour_image_term`), at the solve's first prediction,
    held in ``solve.image_correction`` for its later ones."""
    with_walls, floor_only_flag = wall_mode(walls)
    floor_only = 1 if floor_only_flag else 0
    walled = walled_axes(periodic)
    realised = bool(realised) and with_walls and mode == DENSITY
    searched = slot_loop(divergence_term(with_walls, realised, floor_only_flag, walled), periodic)
    listed = entry_loop(listed_realised_rate if realised else listed_rate)
    moved = realised_velocity(floor_only_flag, walled)
    images = bool(images) and realised and not any(periodic)
    image_loop = listed_loop(neighbour_image_term(floor_only_flag, walled))

    @wp.func
    def image_correction(
        model: Model,
        grid: CellGrid,
        packed: Packed,
        dt: float,
        solve: Solve,
        q: PairQuery,
        k: int,
        count: int,
        accumulate: int,
    ) -> float:
        """The neighbours' images' part of θ*_k beyond the linear prediction, summed at the solve's
        first prediction after its warm start and held for its later iterations (0 in the sign-only
        prediction before the warm start)."""
        if accumulate == 0:
            return 0.0
        if solve.predictions[mode] != 0:
            return solve.image_correction[k]
        iq = ImageQuery()
        iq.x = q.x
        iq.v = q.v
        iq.mask = q.wall_mask
        iq.planes = q.planes
        iq.x_next = q.x + dt * q.v
        iq.mask_next = near_wall_mask(iq.x_next, model.lower, model.upper, q.h, floor_only) & wp.static(
            walled
        )
        iq.slot = k
        iq.h = q.h
        iq.dt = dt
        iq.inv_rest_density = q.inv_rest_density
        iq.realised = solve.realised
        value = wp.static(image_loop)(grid, q.x, q.h, packed.neighbours, count, k, packed, iq, float(0.0))
        solve.image_correction[k] = value
        return value

    @wp.kernel(module="unique", module_options=HOT_KERNEL_OPTIONS)
    def dfsph_predict(model: Model, grid: CellGrid, packed: Packed, dt: float, solve: Solve, accumulate: int):
        block, lane = wp.tid()
        k = block * wp.block_dim() + lane
        source = float(0.0)
        kappa = float(0.0)
        inner = float(0.0)  # the source of a particle with a full neighbourhood (the mean's)
        fluid = float(0.0)
        if k < packed.points.shape[0]:
            if int(packed.motion[k][3]) == FLUID:
                q = pair_query(
                    model,
                    packed,
                    k,
                    floor_only,
                    wp.static(with_walls),
                    solve.density_scale,
                    wp.static(walled),
                )
                if wp.static(realised):
                    inset = wp.vec3(solve.wall_margin)
                    q.box_lower = model.lower + inset
                    q.box_upper = model.upper - inset
                    q.step = dt
                    q.v = moved(q.x, q.v, dt, q.box_lower, q.box_upper)
                count = packed.neighbour_count[k]
                rate = float(0.0)
                if count <= q.capacity:
                    row = pair_row(solve, solve.pair_mirror, k, q.slots_total, q.capacity)
                    rate = wp.dot(q.v, solve.gradient[k])
                    if wp.static(realised):
                        mrow = MovedRow()
                        mrow.pairs = row.pairs
                        mrow.base = row.base
                        mrow.stride = row.stride
                        mrow.realised = solve.realised
                        rate = wp.static(listed)(packed.neighbours, count, k, packed, mrow, rate)
                    else:
                        rate = wp.static(listed)(packed.neighbours, count, k, packed, row, rate)
                else:
                    rate = wp.static(searched)(grid, q.x, q.h, packed, q, rate)
                if wp.static(mode == DENSITY):
                    own = float(0.0)
                    if wp.static(with_walls):
                        if q.wall_mask != 0:  # own images where the next position update puts x_i
                            own = wp.static(own_image_correction(floor_only_flag, walled))(
                                q.x,
                                q.v,
                                q.volume,
                                q.h,
                                dt,
                                model.lower,
                                model.upper,
                                solve.wall_margin,
                                model.restitution,
                            )
                            if wp.static(images):  # the neighbours' images, exactly
                                own = own + image_correction(
                                    model, grid, packed, dt, solve, q, k, count, accumulate
                                )
                    target = float(1.0)
                    if solve.closed == 1 and solve.theta_sum[1] > 0.0:
                        target = wp.max(1.0, solve.theta_sum[0] / solve.theta_sum[1])
                    source = wp.max(solve.theta[k] + dt * rate + own - target, 0.0)
                else:
                    source = wp.max(dt * rate, 0.0)
                    if solve.support[k] < solve.min_support:
                        source = 0.0
                kappa = solve.relaxation * source * solve.factor[k] / (dt * dt)
                if not (wp.isfinite(source) and wp.isfinite(kappa)):
                    source = 0.0
                    kappa = 0.0
                if solve.support[k] >= solve.min_support:
                    fluid = 1.0
                    inner = source
            t = packed.terms[k]
            packed.terms[k] = wp.vec2(kappa, t[1])
        total = wp.tile_sum(wp.tile(inner))
        counted = wp.tile_sum(wp.tile(fluid))
        largest = wp.tile_max(wp.tile(source))
        if lane == 0 and accumulate != 0:
            wp.atomic_add(solve.residual, 3 * mode, total[0])
            wp.atomic_add(solve.residual, 3 * mode + 1, counted[0])
            wp.atomic_max(solve.residual, 3 * mode + 2, largest[0])

    return dfsph_predict


@wp.func
def image_push(n: Mover, q: PairQuery, image: wp.vec3, m: int, acc: wp.vec3) -> wp.vec3:
    """A wall image of j pushes with j's stiffness (a solid's image, n.kappa = 0, with κ_i)."""
    return acc + (n.volume * (q.kappa + n.kappa)) * grad_w_cubic(q.x - image, q.h)


@functools.cache
def push_term(with_walls: bool):
    """Pair term of Σ_j V_j (κ_i + κ_j) ∇W_ij (solids: κ_j = 0, the pressure mirrored)."""

    @wp.func
    def term(packed: Packed, q: PairQuery, j: int, acc: wp.vec3) -> wp.vec3:
        n4 = packed.points[j]
        x_j = wp.vec3(n4[0], n4[1], n4[2])
        r = q.x - x_j
        if not (wp.dot(r, r) < q.h2):
            return acc
        n = Mover()
        n.volume = n4[3] * q.inv_rest_density
        n.v = wp.vec3(0.0)
        n.kappa = float(0.0)
        phase_j = int(packed.motion[j][3])
        if phase_j == FLUID:
            n.kappa = packed_kappa(packed, j)
        out = acc
        if phase_j == FLUID or phase_j == SOLID:
            out = acc + (n.volume * (q.kappa + n.kappa)) * grad_w_cubic(r, q.h)
            if wp.static(with_walls):
                out = wp.static(wall_image_loop(image_push))(
                    x_j, q.wall_mask, q.planes, 1, q.wall_loop_end, n, q, out
                )
        return out

    return term


@wp.func
def packed_kappa(packed: Packed, j: int) -> float:
    """κ_j of the current iteration: the solves keep it in ``packed.terms[j][0]``, beside ρ_j
    (where the WCSPH force kernel reads p/ρ², so dfsph_step.clear_kappa zeroes it before that runs)."""
    return packed.terms[j][0]


@functools.cache
def update_kernel(
    walls: str = "none", periodic: tuple[bool, bool, bool] = NOT_PERIODIC, realise: bool = False
):
    """``v_i -= Δt Σ_j V_j (κ_i + κ_j) ∇W_ij`` over the listed neighbours and their images
    (κ_j read from ``packed.terms``, see :func:`packed_kappa`); ``kappa_sum += κ_i``. Where
    ``solve.chebyshev[0]`` ω ≠ 1 and κ_i > 0 both are then extrapolated from their values before
    the last update, ``y ← y_prev + ω (y − y_prev)``; every update keeps its inputs as the next's
    y_prev.
    ``periodic``: as :func:`density_factor_kernel`'s. ``realise`` (the density solve with walls):
    also ``solve.realised[k]`` = (P(x + Δt v) − x)/Δt of the new v (:func:`~.dfsph_wall.realised_velocity`),
    which the next prediction reads for the neighbours (a slot that is not fluid keeps a stale
    value there, read only against its H_e = 0)."""
    with_walls, floor_only_flag = wall_mode(walls)
    moved = realised_velocity(floor_only_flag, walled_axes(periodic))
    realise = bool(realise) and with_walls
    floor_only = 1 if floor_only_flag else 0
    walled = walled_axes(periodic)
    searched = slot_loop(push_term(with_walls), periodic)
    listed = entry_loop(listed_push)

    @wp.kernel(module="unique", module_options=HOT_KERNEL_OPTIONS)
    def dfsph_update(model: Model, grid: CellGrid, packed: Packed, dt: float, solve: Solve):
        k = wp.tid()
        m4 = packed.motion[k]
        if int(m4[3]) != FLUID:
            return
        q = pair_query(
            model, packed, k, floor_only, wp.static(with_walls), solve.density_scale, wp.static(walled)
        )
        q.kappa = packed.terms[k][0]
        count = packed.neighbour_count[k]
        push = wp.vec3(0.0)
        if count <= q.capacity:
            row = pair_row(solve, solve.pair_gradient, k, q.slots_total, q.capacity)
            push = q.kappa * solve.gradient[k]
            push = wp.static(listed)(packed.neighbours, count, k, packed, row, push)
        else:
            push = wp.static(searched)(grid, q.x, q.h, packed, q, push)
        v = q.v - dt * push
        applied = solve.kappa_sum[k] + q.kappa
        omega = solve.chebyshev[0]
        # Only where the constraint is active (κ_i > 0): where the clamp holds s_i at 0 the
        # momentum would carry the push past it (a squeezed block released with 2× the energy).
        if omega != 1.0 and q.kappa > 0.0:
            v_before = solve.previous_velocity[k]
            sum_before = solve.previous_kappa_sum[k]
            v = v_before + omega * (v - v_before)
            applied = sum_before + omega * (applied - sum_before)
        solve.previous_velocity[k] = q.v
        solve.previous_kappa_sum[k] = solve.kappa_sum[k]
        packed.motion[k] = wp.vec4(v[0], v[1], v[2], m4[3])
        solve.kappa_sum[k] = applied
        if wp.static(realise):
            inset = wp.vec3(solve.wall_margin)
            solve.realised[k] = moved(q.x, v, dt, model.lower + inset, model.upper - inset)

    return dfsph_update
