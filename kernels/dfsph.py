"""Divergence-free SPH (Bender & Koschier 2015, 2017): the kernels of its two pressure solves.

Units are relative: θ_i = ρ_i/ρ0, a neighbour's volume V_j = c m_j/ρ0 (a solid sample's Akinci
V_b = c Ψ_b/ρ0; c below). A step (passes/dfsph.py) is

1. ``x += v Δt`` (dfsph_step.advect_kernel), the neighbour grid, the packed gather;
2. θ_i and the factor α_i (:func:`density_factor_kernel`, 2017 eq. 11; kernels below);
3. the divergence-free solve: Jacobi iterations on v until mean(max(Dθ/Dt, 0)) Δt ≤ η_v
   (particles with fewer than ``min_support`` neighbours left out: a free surface's truncated
   kernel reads a divergence that is not there);
4. non-pressure accelerations (the WCSPH force kernel with the pressure terms at zero), ``v* = v + a Δt``;
5. the constant-density solve: Jacobi iterations on v* until mean(max(θ*_i − 1, 0)) ≤ η,
   θ*_i = θ_i + Δt Dθ_i/Dt (2017 eq. 9), a particle's own wall images and its neighbours' summed
   exactly where the next position update (with the same Δt: dfsph_step.advect_kernel) puts them,
   every velocity in it as that update realises it (stopped on the inset planes;
   kernels/dfsph_wall.py).

Both means run over the fluid particles with at least ``min_support`` neighbours (a free
surface's read 0 and would dilute the mean: on a hydrostatic column at 0.02 m the interior's
mean error fell from 0.14% to 0.13%, the 0.02 m dam break's max compression from 1.3% to 1.0%),
and both solves also iterate while one particle's source exceeds :data:`MAX_ERROR_FACTOR` × η.

**Listed pair coefficients.** The density pass stores, per listed pair e = (i, j) (j's wall
images folded in), ``G_e = Σ_m V_j ∇W(x_i − x_j^m)`` and ``H_e = Σ_m V_j R_m ∇W(x_i − x_j^m)``
(R_m the image's reflection; H_e = 0 for a solid), and ``g_i = Σ_e G_e``; an iteration then reads
``Dθ_i/Dt = v_i·g_i − Σ_e v_j·H_e`` and ``Σ_j V_j (κ_i + κ_j) ∇W_ij = κ_i g_i + Σ_e κ_j G_e``
instead of evaluating kernels and images again (a slot with more neighbours than the lists hold
is searched on the grid with the same terms evaluated in full). 24 B per list entry (1.3 kB a
particle at h = 2 spacings); measured at 10⁴ particles (CPU) an iteration's two loops fell from
15 ms to 3.5 ms (docs/performance.md).

One Jacobi iteration of either solve is two neighbour loops: :func:`predict_kernel` computes the
source s_i (θ*_i − 1, or Δt Dθ_i/Dt, clamped at 0 as the paper does, so that the solve only
pushes) and the stiffness ``κ_i = ω_J s_i α_i / Δt²`` (2017 eqs. 12, 15, relaxed by ω_J ≤ 1:
``Solve.relaxation``), and sums the residual;
:func:`update_kernel` applies ``v_i -= Δt Σ_j V_j (κ_i + κ_j) ∇W_ij`` (fluid neighbours and their
wall images, eq. 13) and ``v_i -= Δt Σ_b V_b κ_i ∇W_ib`` (solid samples: the pressure mirrored
onto the boundary, Akinci 2012 as in the paper's §4.3). κ has units m²/s²; p = ρ0 κ.
From a solve's second Jacobi step on, the update weights its step by Chebyshev's ω_k (Wang
2015, eq. 12): ``v^(k+1) = v^(k−1) + ω_k (v̂^(k+1) − v^(k−1))``, v̂ the plain step, Σκ alike
(``Solve.chebyshev``, advanced by dfsph_step.check_kernel; passes/dfsph.py's CHEBYSHEV_RADIUS),
for the particles whose constraint is active in that step (κ_i > 0); the others take the plain
step.

**Kernels.** One kernel for ρ, α and every ∇W, the cubic B-spline (smoothing.w_cubic), as
Bender & Koschier and SPlisHSPlasH use: the solve's prediction θ_i + Δt Σ_j V_j (v_i − v_j)·∇W_ij
is then the first-order change of the density it corrects, and one gradient for the divergence
and the pressure makes the solve's matrix ``D G`` symmetric positive semi-definite (``D`` the
divergence, ``G = Dᵀ``), which Jacobi needs. ρ_i = c Σ_j m_j W_ij with ``c = Σ_lattice W_poly6 /
Σ_lattice W_cubic`` (``Solve.density_scale``, 1.0098 at h = 2 spacings), since the particle mass
makes the poly6 sum of the rest lattice read ρ0. Measured on a hydrostatic column (0.01 m, CPU):
the first version's poly6 density with spiky solves left a max error of 10%, the cubic kernel
(with the per-particle test below) 0.93%; poly6 for ρ and solves blew up (its gradient peaks at
0.45 h, near the nearest neighbour at 0.5 h, and lets particles clump).
A κ_i alone changes θ*_i by −Δt² κ_i a_ii with ``a_ii = |g_i|² + Σ_j V_i V_j |∇W_ij|²``,
``g_i = Σ_j V_j ∇W_ij`` over every neighbour (fluid, wall images, solids), the second sum over
fluid neighbours and their images; α_i = 1/a_ii (0 where a_ii vanishes: a lone particle).

**Warm start** (2017 §4.1): each solve starts by applying ω κ of the previous step
(ω of :data:`WARM_START`); the applied total is stored (the density solve's as ``pressure = ρ0 κ``),
so that a resting fluid needs few iterations. The residual test runs on the device
(:func:`~.dfsph_step.check_kernel` sets the condition of ``wp.capture_while``), so a CUDA graph holds the
whole solve; per-frame statistics stay on the device until the frame ends.
"""

import functools

import warp as wp

from .boundary import (
    near_wall_mask,
    near_wall_planes,
    reflect_velocity,
    wall_image_loop,
    wall_mode,
    walled_axes,
)
from .fields import State
from .model import Model, Packed
from .neighbours import HOT_KERNEL_OPTIONS, NOT_PERIODIC, CellGrid, slot_loop
from .phase import FLUID
from .smoothing import cubic_value_gradient, w_cubic

wp.set_module_options({"enable_backward": False})

WARM_START = (0.5, 0.5)
"""ω of the density and the divergence solve: the fraction of the previous step's applied
stiffness each starts with, where the first source is positive (2017 §4.1; halved as in
Bender's implementation, SPlisHSPlasH: the clamped sources only push, so the warm start must
decay where the fluid no longer needs it). Measured (hydrostatic column, CPU): ω = 1 for the
density solve ratchets up (at 0.02 m the column bounced at 0.25 m/s, a particle read 9.6% low
within 12 steps); ω = 1 with projected iterations (the applied total kept ≥ 0, increments of
either sign, half-weighted when negative) blew the dam break up and left 30% errors at 0.01 m."""

DENSITY, DIVERGENCE = 0, 1
"""The two solves (index of their counters and statistics)."""

STATS_STRIDE = 8
"""Statistics per solve in :attr:`Solve.stats`: [0] iterations summed over the frame's steps,
[1] most in one step, [2] solves, [3] solves that hit the iteration cap, [4] the last solve's
final residual, [5] the largest final residual, [6] final residuals summed, [7] the largest
final max s_i."""

MAX_ERROR_FACTOR = wp.constant(10.0)
"""A solve also iterates while one particle's source exceeds this × its tolerance (the paper
tests the mean only; averaged over a fluid whose free surface and splashes read 0, the mean
lets a few particles at a wall or an impact compress by percents before any iteration runs,
and correcting that at once in one step throws the fluid back: a hydrostatic column at 0.02 m
bounced at 0.27 m/s)."""


@wp.struct
class Solve:
    """The scratch of both solves, in slot order, and their device-side counters."""

    factor: wp.array(dtype=float)
    """α_i = 1/a_ii [m²] (0 for non-fluid slots)."""
    theta: wp.array(dtype=float)
    """θ_i = ρ_i/ρ0."""
    kappa_sum: wp.array(dtype=float)
    """κ applied so far in this solve [m²/s²] (the next step's warm start)."""
    residual: wp.array(dtype=float)
    """[3 m : 3 m + 3]: Σ s_i and the count over fluid particles with a full neighbourhood
    (support ≥ ``min_support``), and max s_i over all fluid, of the last prediction of solve m."""
    predictions: wp.array(dtype=wp.int32)
    """[m]: predictions made in the current solve m (iterations + 1)."""
    condition: wp.array(dtype=wp.int32)
    """[0]: 1 while the running solve iterates (``wp.capture_while``)."""
    stats: wp.array(dtype=float)
    """Per-frame statistics, :data:`STATS_STRIDE` per solve."""
    support: wp.array(dtype=wp.int32)
    """Neighbours (wall images included, itself not) of each fluid slot within h."""
    gradient: wp.array(dtype=wp.vec3)
    """g_i = Σ_j V_j ∇W_ij over every neighbour and image of slot i [1/m]."""
    pair_gradient: wp.array(dtype=wp.vec3)
    """Entry e of the neighbour lists (``packed.neighbours``): G_e = Σ_m V_j ∇W(x_i − x_j^m) over
    j and its wall images m, the pressure's coefficient of κ_i + κ_j."""
    pair_mirror: wp.array(dtype=wp.vec3)
    """Entry e: H_e = Σ_m V_j R_m ∇W(x_i − x_j^m) (R_m the image's reflection; 0 for a solid j),
    so that Σ_m V_j (v_i − R_m v_j)·∇W_m = v_i·G_e − v_j·H_e."""
    density_scale: float
    """c: ρ_i = c Σ_j m_j W_ij, so that the interior of the rest lattice reads ρ0 with the cubic
    kernel (the masses are set for the poly6 sum; c = Σ_lattice W_poly6 / Σ_lattice W_cubic)."""
    relaxation: float
    """ω_J of the Jacobi iterations: κ_i = ω_J s_i α_i / Δt² (passes/dfsph.py's
    ``jacobi_relaxation``; 1 is the paper's, which overshoots the lattice's fastest modes)."""
    by_row: int
    """Layout of G, H (:class:`Row`): 1 on the CPU, 0 on CUDA."""
    min_support: int
    """Fewer neighbours than this: the divergence solve leaves the particle alone (a free-surface
    particle's truncated kernel reads a divergence that is not there)."""
    theta_sum: wp.array(dtype=float)
    """[0] Σ θ_i and [1] the count over fluid particles, summed by the density pass (zeroed
    before it): the mean θ̄ of a closed box."""
    closed: int
    """1 in a box periodic along x, y and z: the fluid fills it, so its mean density is mass over
    volume and no solve can lower it; the density solve then targets max(1, θ̄) instead of 1 (the
    disorder's positive bias of the summation density left alone, docs/accuracy.md)."""
    wall_margin: float
    """The position update's wall inset [m] (passes/dfsph.py's WALL_MARGIN × spacing), which the
    density solve's own-image prediction projects onto (kernels/dfsph_wall.py)."""
    previous_velocity: wp.array(dtype=wp.vec3)
    """v_i before the last update (the Chebyshev step's v^(k−1))."""
    previous_kappa_sum: wp.array(dtype=float)
    """Σκ_i before the last update."""
    chebyshev: wp.array(dtype=float)
    """[0]: ω_k of the next update (1: a plain relaxed Jacobi step), set by the warm start and
    advanced by dfsph_step.check_kernel."""
    chebyshev_radius: float
    """ρ of the Chebyshev semi-iteration (0: plain relaxed Jacobi; passes/dfsph.py's
    CHEBYSHEV_RADIUS)."""
    realised: wp.array(dtype=wp.vec3)
    """ṽ of each slot: its velocity as the next position update realises it (a fluid slot's
    (P(x + Δt v) − x)/Δt, P the wall projection; kernels/dfsph_step.realise_kernel), which the
    density solve's listed prediction reads."""
    image_correction: wp.array(dtype=float)
    """What the wall images of slot k's neighbours add to θ*_k beyond the linear prediction, summed
    at the density solve's first prediction and held for its iterations (kernels/dfsph_wall.py)."""


@wp.struct
class PairQuery:
    """What the pair terms know of the fluid particle in slot ``slot``."""

    x: wp.vec3
    v: wp.vec3
    slot: int
    h: float
    h2: float
    inv_rest_density: float
    volume: float
    kappa: float
    wall_mask: int
    wall_loop_end: int
    planes: wp.vec3
    slots_total: int
    capacity: int
    row_base: int
    row_stride: int
    pair_gradient: wp.array(dtype=wp.vec3)
    pair_mirror: wp.array(dtype=wp.vec3)
    box_lower: wp.vec3
    """The position update's inset box (the density prediction's realised velocities,
    kernels/dfsph_wall.py; unset elsewhere)."""
    box_upper: wp.vec3
    step: float
    """Δt of that position update (0: unset)."""


@wp.func
def pair_query(
    model: Model, packed: Packed, k: int, floor_only: int, with_walls: bool, density_scale: float, walled: int
) -> PairQuery:
    """What the pair terms know of slot k; ``walled``: the axes that may have walls (the
    non-periodic ones, :func:`~.boundary.walled_axes`), the near-wall mask ANDed with it."""
    p4 = packed.points[k]
    m4 = packed.motion[k]
    q = PairQuery()
    q.x = wp.vec3(p4[0], p4[1], p4[2])
    q.v = wp.vec3(m4[0], m4[1], m4[2])
    q.slot = k
    q.h = model.smoothing_length
    q.h2 = q.h * q.h
    q.inv_rest_density = density_scale / model.rest_density  # V_j = c m_j / ρ0
    q.volume = p4[3] * q.inv_rest_density
    q.kappa = 0.0
    q.wall_mask = int(0)
    q.planes = wp.vec3(0.0)
    if with_walls:
        q.wall_mask = near_wall_mask(q.x, model.lower, model.upper, q.h, floor_only) & walled
        q.planes = near_wall_planes(q.x, model.lower, model.upper, floor_only)
    q.wall_loop_end = int(1)
    if q.wall_mask != 0:
        q.wall_loop_end = 8
    q.slots_total = packed.points.shape[0]
    q.capacity = packed.neighbours.shape[0]
    q.step = 0.0
    return q


# --------------------------------------------------------------------------------------------------
# Density and the factor α
# --------------------------------------------------------------------------------------------------


@wp.struct
class FactorSum:
    rho: float
    grad: wp.vec3
    pair: wp.vec3
    mirror: wp.vec3
    self_sum: float
    rate: float
    count: int
    support: int


@wp.struct
class Lender:
    """A neighbour (or its image) in the factor sums: the mass it lends, whether it is fluid,
    and its velocity (0 for a solid)."""

    lent: float
    fluid: int
    v: wp.vec3
    mirror: int


@wp.func
def add_factor(acc: FactorSum, q: PairQuery, r: wp.vec3, n: Lender) -> FactorSum:
    """One neighbour (or image) at x_i − r: its mass in ρ, V_j ∇W_ij in the gradient sum, its
    part of Dθ_i/Dt, and, fluid, V_i V_j |∇W_ij|² in the diagonal's second sum."""
    out = acc
    if not (wp.dot(r, r) < q.h2):
        return out
    wg = cubic_value_gradient(r, q.h)
    out.rho = acc.rho + n.lent * wg[3]
    if n.lent > 0.0:
        out.support = acc.support + 1
    vol = n.lent * q.inv_rest_density
    grad = wp.vec3(wg[0], wg[1], wg[2])
    out.grad = acc.grad + vol * grad
    out.pair = acc.pair + vol * grad
    out.rate = acc.rate + vol * wp.dot(q.v - n.v, grad)
    if n.fluid == 1:
        out.self_sum = acc.self_sum + q.volume * vol * wp.dot(grad, grad)
        out.mirror = acc.mirror + vol * reflect_velocity(grad, n.mirror)
    return out


@wp.func
def image_factor(n: Lender, q: PairQuery, image: wp.vec3, m: int, acc: FactorSum) -> FactorSum:
    mirrored = n
    mirrored.v = reflect_velocity(n.v, m)
    mirrored.mirror = m
    return add_factor(acc, q, q.x - image, mirrored)


@functools.cache
def factor_term(with_walls: bool):
    """The pair term of the density pass: ρ (the WCSPH density sum, images included), both
    gradient sums and the diagonal's self sum, listing each neighbour and its G_e, H_e for the
    solves."""

    @wp.func
    def term(packed: Packed, q: PairQuery, j: int, acc: FactorSum) -> FactorSum:
        n4 = packed.points[j]
        x_j = wp.vec3(n4[0], n4[1], n4[2])
        r = q.x - x_j
        if not (wp.dot(r, r) < q.h2):
            return acc
        out = acc
        out.count = acc.count + 1
        out.pair = wp.vec3(0.0)
        out.mirror = wp.vec3(0.0)
        m4 = packed.motion[j]
        n = Lender()
        n.mirror = int(0)
        n.lent = n4[3]
        n.fluid = wp.where(int(m4[3]) == FLUID, 1, 0)
        n.v = wp.vec3(0.0)
        if n.fluid == 1:
            n.v = wp.vec3(m4[0], m4[1], m4[2])
        if j == q.slot:  # itself: its mass in ρ, no gradient
            out.rho = out.rho + n.lent * w_cubic(0.0, q.h)
        else:
            out = add_factor(out, q, r, n)
        if wp.static(with_walls):
            out = wp.static(wall_image_loop(image_factor))(
                x_j, q.wall_mask, q.planes, 1, q.wall_loop_end, n, q, out
            )
        if acc.count < q.capacity:
            packed.neighbours[acc.count, q.slot] = j
            e = q.row_base + acc.count * q.row_stride
            q.pair_gradient[e] = out.pair
            q.pair_mirror[e] = out.mirror
        return out

    return term


@functools.cache
def density_factor_kernel(
    walls: str = "none", split_walls: bool = False, periodic: tuple[bool, bool, bool] = NOT_PERIODIC
):
    """θ_i, ρ_i (into the state), α_i and the neighbour lists (as the WCSPH density pass lists
    them) of every fluid slot, and the divergence solve's first source max(Δt Dθ_i/Dt, 0) in
    ``packed.terms`` = (source, ρ) (its warm start acts only where it is positive).
    ``split_walls`` (CPU): a slot near no wall runs a copy of the loop without the image loop,
    as the WCSPH density kernel's. ``periodic`` (x, y, z flags): the loops sum the periodic
    images (each image a list entry of its own, with its own pair coefficients) and the walls of
    those axes are dropped."""
    with_walls, floor_only_flag = wall_mode(walls)
    floor_only = 1 if floor_only_flag else 0
    walled = walled_axes(periodic)
    loop = slot_loop(factor_term(with_walls), periodic)
    interior_loop = slot_loop(factor_term(False), periodic)
    split = with_walls and split_walls

    @wp.kernel(module="unique", module_options=HOT_KERNEL_OPTIONS)
    def dfsph_density_factor(
        model: Model, grid: CellGrid, packed: Packed, dt: float, state: State, solve: Solve
    ):
        k = wp.tid()
        if int(packed.motion[k][3]) != FLUID:
            packed.terms[k] = wp.vec2(0.0)
            packed.neighbour_count[k] = 0
            solve.factor[k] = 0.0
            solve.theta[k] = 0.0
            solve.support[k] = 0
            solve.gradient[k] = wp.vec3(0.0)
            return
        q = pair_query(
            model, packed, k, floor_only, wp.static(with_walls), solve.density_scale, wp.static(walled)
        )
        row = pair_row(solve, solve.pair_gradient, k, q.slots_total, q.capacity)
        q.row_base = row.base
        q.row_stride = row.stride
        q.pair_gradient = solve.pair_gradient
        q.pair_mirror = solve.pair_mirror
        acc = FactorSum()
        if wp.static(split) and q.wall_mask == 0:  # the WCSPH density kernel's split_walls (CPU)
            acc = wp.static(interior_loop)(grid, q.x, q.h, packed, q, acc)
        else:
            acc = wp.static(loop)(grid, q.x, q.h, packed, q, acc)
        diag = wp.dot(acc.grad, acc.grad) + acc.self_sum
        factor = float(0.0)
        if diag > 1.0e-6 / q.h2:
            factor = 1.0 / diag
        i = grid.order[k]
        rho = acc.rho * solve.density_scale
        state.density[i] = rho
        source = wp.max(dt * acc.rate, 0.0)
        if not wp.isfinite(source) or acc.support < solve.min_support:
            source = 0.0
        packed.terms[k] = wp.vec2(source, rho)
        packed.neighbour_count[k] = acc.count
        solve.factor[k] = factor
        solve.theta[k] = acc.rho * q.inv_rest_density
        if solve.closed == 1:
            wp.atomic_add(solve.theta_sum, 0, acc.rho * q.inv_rest_density)
            wp.atomic_add(solve.theta_sum, 1, 1.0)
        solve.support[k] = acc.support
        solve.gradient[k] = acc.grad

    return dfsph_density_factor


@wp.struct
class Row:
    """Where slot k's listed pair coefficients lie: entry t at ``base + t × stride`` of ``pairs``,
    a slot's entries contiguous on the CPU (``Solve.by_row``: one thread walks them in cache-line
    order), the lists' own ``t × slots + k`` on CUDA (a warp reads consecutive slots together)."""

    pairs: wp.array(dtype=wp.vec3)
    base: int
    stride: int


@wp.func
def pair_row(solve: Solve, pairs: wp.array(dtype=wp.vec3), k: int, slots_total: int, capacity: int) -> Row:
    row = Row()
    row.pairs = pairs
    row.base = k
    row.stride = slots_total
    if solve.by_row != 0:
        row.base = k * capacity
        row.stride = 1
    return row
