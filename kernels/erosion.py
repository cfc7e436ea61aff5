"""Erosion of solid samples by the fluid (docs/physics.md §10; not implemented in the seed paper).

**Wall shear stress.** At a solid sample b (outward normal n_b, depth d_b below its mesh's
surface) each fluid neighbour j has a distance ``d_j = (x_j - x_b)·n_b - d_b`` from the sample's
tangent plane (the no-slip wall, docs/physics.md §9) and a tangential velocity
``v_t,j = v_j - (v_j·n_b) n_b``. With ``w_j = V_j W_poly6(r_bj)`` (V_j = m_j/ρ_j):

- ``shear_model = "laminar"``: ``τ_b = μ |Σ_j w_j d_j v_t,j| / Σ_j w_j d_j²`` — the kernel-weighted
  least-squares slope of v_t against d through the wall (v_t = 0 at d = 0), exact for a linear
  near-wall profile ``v_t = γ d`` (τ = μγ) whatever the weights, so a half-wetted sample needs no
  normalisation; a fluid particle at the wall plane (d → 0, at an edge the flow turns round, say)
  weighs nothing, where a ratio Σ w v_t / Σ w d would divide its slip velocity by ~0;
- ``shear_model = "log_law"`` (a smooth-wall function, as hydraulic engineering's excess-shear
  laws assume): the same weights' means ``U = |Σ w d v_t| / Σ w d`` at ``y = Σ w d² / Σ w d``
  (so that μU/y is the laminar τ) give the friction velocity u* of
  ``U/u* = (1/κ) ln(y u*/ν) + B`` (κ = 0.41, B = 5.2; a few Newton steps), and ``τ_b = ρ0 u*²``;
  below y⁺ = 11.06, where the two laws meet, the viscous sublayer's ``u⁺ = y⁺`` is kept, which
  is the laminar τ.

**Excess-shear-stress law** (Partheniades 1965): ``d remaining_b / dt = -k (τ_b - τ_c,b)`` where
τ_b > τ_c,b. ``remaining_b`` stays in [0, 1]: the decrement is clamped at 0. Once it reaches 0 the
sample detaches (:func:`detach_eroded_samples`): it becomes a fluid particle, keeping its mass,
and moves off with the local fluid velocity (the Shepard average ``Σ w v / Σ w``).
"""

import functools

import warp as wp

from .fields import State
from .model import Model
from .neighbours import NOT_PERIODIC, CellGrid, grid_loop
from .phase import FLUID, SOLID
from .smoothing import w_poly6

wp.set_module_options({"enable_backward": False})

KARMAN = wp.constant(0.41)
"""κ, von Kármán's constant of the log law."""
LOG_LAW_B = wp.constant(5.2)
"""B, the smooth-wall log law's additive constant."""
LOG_LAW_Y_PLUS = wp.constant(11.06)
"""y⁺ where the viscous sublayer's u⁺ = y⁺ meets u⁺ = ln(y⁺)/κ + B (κ = 0.41, B = 5.2)."""
NEWTON_STEPS = 8
"""Newton steps of the log law (from the sublayer's u*, left of the root: quadratic convergence
after the first step; 8 reach float32 round-off for y⁺ up to 1e6)."""


@wp.struct
class SampleQuery:
    x: wp.vec3
    h: float
    normal: wp.vec3
    depth: float
    v_b: wp.vec3
    """The sample's own velocity (a moving solid's; 0 for a static one)."""


@wp.struct
class NearWallSums:
    """Σ w v, Σ w (the Shepard velocity), Σ w d v_t, Σ w d, Σ w d² over a sample's fluid
    neighbours (v_t relative to the sample: a moving solid erodes in its own frame)."""

    v: wp.vec3
    w: float
    dv_t: wp.vec3
    wd: float
    wd2: float


@wp.func
def fluid_velocity_term(state: State, q: SampleQuery, i: int, acc: NearWallSums) -> NearWallSums:
    """A fluid neighbour's w = V_i W, w v_i, w d_i v_t,i, w d_i and w d_i² at a solid sample
    (d_i clamped at 0: fluid behind the tangent plane counts as on it)."""
    r = state.positions[i] - q.x
    r2 = wp.length_sq(r)
    if r2 < q.h * q.h and state.phase[i] == FLUID:  # distance first: most candidates are beyond h
        w = state.mass[i] / state.density[i] * w_poly6(r2, q.h)
        v = state.velocities[i] - q.v_b  # in the sample's frame; a static sample subtracts an exact 0
        wd = w * wp.max(wp.dot(r, q.normal) - q.depth, 0.0)
        out = acc
        out.v = acc.v + w * state.velocities[i]
        out.w = acc.w + w
        out.dv_t = acc.dv_t + wd * (v - wp.dot(v, q.normal) * q.normal)
        out.wd = acc.wd + wd
        out.wd2 = acc.wd2 + wd * wp.max(wp.dot(r, q.normal) - q.depth, 0.0)
        return out
    return acc


@wp.func
def laminar_shear(mu: float, dv_sum: float, wd2_sum: float) -> float:
    """τ = μ |Σ w d v_t| / Σ w d² (0 without fluid off the wall)."""
    if wd2_sum > 0.0:
        return mu * dv_sum / wd2_sum
    return 0.0


@wp.func
def log_law_friction_velocity(u: float, y: float, nu: float) -> float:
    """u* of the smooth-wall log law ``u/u* = (1/κ) ln(y u*/ν) + B`` for the velocity u at distance
    y, or the viscous sublayer's ``sqrt(ν u / y)`` where its y⁺ ≤ 11.06. Newton on
    ``f(u*) = u* (ln(y u*/ν)/κ + B) - u`` (increasing and convex), from the sublayer's u*."""
    if not (u > 0.0 and y > 0.0 and nu > 0.0):
        return 0.0
    u_star = wp.sqrt(nu * u / y)
    if y * u_star / nu <= LOG_LAW_Y_PLUS:
        return u_star
    for _ in range(NEWTON_STEPS):
        log_term = wp.log(y * u_star / nu)
        f = u_star * (log_term / KARMAN + LOG_LAW_B) - u
        u_star = u_star - f / ((log_term + 1.0) / KARMAN + LOG_LAW_B)
    return u_star


@functools.cache
def erosion_kernel(periodic: tuple[bool, bool, bool] = NOT_PERIODIC, log_law: bool = False):
    """:data:`erode_solid_samples`, summing the periodic images along the flagged axes; with
    ``log_law`` the wall function of ``[erosion].shear_model = "log_law"`` is compiled in."""
    loop = grid_loop(fluid_velocity_term, periodic=periodic)

    @wp.kernel(module="unique")
    def erode_solid_samples(model: Model, grid: CellGrid, dt: float, state: State):
        """Applies the erosion law over ``dt`` to the exposed samples of erodible objects; records
        τ (``shear_stress``) and the Shepard fluid velocity (``fluid_velocity``)."""
        b = grid.order[wp.tid()]
        if state.phase[b] != SOLID or state.exposed[b] == 0:
            return
        rate = model.erosion_rate[state.object_id[b]]
        if rate <= 0.0:
            return
        q = SampleQuery()
        q.x = state.positions[b]
        q.h = model.smoothing_length
        q.normal = state.normals[b]
        q.depth = state.depth[b]
        q.v_b = state.velocities[b]
        sums = wp.static(loop)(grid, q.x, q.h, state, q, NearWallSums())
        dv_sum = wp.length(sums.dv_t)
        tau = float(0.0)
        if wp.static(log_law):
            if sums.wd > 0.0:
                nu = model.viscosity / model.rest_density
                u_star = log_law_friction_velocity(dv_sum / sums.wd, sums.wd2 / sums.wd, nu)
                tau = model.rest_density * u_star * u_star
        else:
            tau = laminar_shear(model.viscosity, dv_sum, sums.wd2)
        state.shear_stress[b] = tau
        if sums.w > 0.0:
            state.fluid_velocity[b] = sums.v / sums.w
        excess = tau - state.critical_stress[b]
        if excess > 0.0:
            # Clamped at 0: a sample cannot lose more material than it has. The law's overshoot in
            # the last interval before detachment (−1.149 in the default scene) meant nothing, and
            # an erosion rate large enough to overflow float32 would have left −inf to write.
            state.remaining[b] = wp.max(state.remaining[b] - rate * excess * dt, 0.0)

    return erode_solid_samples


erode_solid_samples = erosion_kernel()


@wp.kernel
def detach_eroded_samples(
    state: State,
    # Out: [0] += number detached.
    detached_out: wp.array(dtype=wp.int32),
):
    """Solid samples with nothing remaining become fluid particles (mass unchanged), moving
    off with the local fluid velocity."""
    b = wp.tid()
    if state.phase[b] != SOLID or state.remaining[b] > 0.0:
        return
    state.phase[b] = FLUID
    state.velocities[b] = state.fluid_velocity[b]
    state.accelerations[b] = wp.vec3(0.0)
    wp.atomic_add(detached_out, 0, 1)


@wp.func
def fluid_count_term(state: State, q: SampleQuery, i: int, n: int) -> int:
    if wp.length_sq(q.x - state.positions[i]) < q.h * q.h and state.phase[i] == FLUID:
        return n + 1
    return n


@functools.cache
def exposure_kernel(periodic: tuple[bool, bool, bool] = NOT_PERIODIC):
    """:data:`mark_exposed_samples`, seeing the periodic images along the flagged axes."""
    loop = grid_loop(fluid_count_term, periodic=periodic)

    @wp.kernel(module="unique")
    def mark_exposed_samples(model: Model, grid: CellGrid, state: State):
        """Flag the solid samples the fluid can reach (``exposed``; once exposed, a sample stays
        exposed): those within h of their mesh's surface, and those with a fluid particle (an
        eroded sample of the layer above, say) within h.

        Samples deeper than h sit under other samples: no fluid is within their kernel, so the
        erosion law would give them τ = 0. Skipping them saves the erosion kernel's neighbour loop,
        which is long in a finely sampled solid (~1,000 candidates per sample in the default scene:
        it cost as much as the force pass). Run at set-up and after each frame's detachment, so a
        sample uncovered during a frame starts eroding from the next one.
        """
        b = grid.order[wp.tid()]
        if state.phase[b] != SOLID or state.exposed[b] == 1:
            return
        h = model.smoothing_length
        if state.depth[b] < h:
            state.exposed[b] = 1
            return
        q = SampleQuery()
        q.x = state.positions[b]
        q.h = h
        if wp.static(loop)(grid, q.x, h, state, q, int(0)) > 0:
            state.exposed[b] = 1

    return mark_exposed_samples


mark_exposed_samples = exposure_kernel()
