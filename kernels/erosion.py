"""Erosion of solid samples by the fluid (docs/physics.md §10; not implemented in the seed paper).

Excess-shear-stress law: each solid sample b keeps the fraction ``remaining_b`` of its material.
The fluid's velocity near b, ``v̄_b = Σ_i V_i v_i W(r_bi)`` (V_i = m_i/ρ_i, fluid neighbours
only), is split along the sample's outward normal n_b; its tangential part gives the wall shear
stress ``τ_b = μ |v̄_t| / d`` with d = h/2, the distance over which the no-slip solid brings the
fluid to rest. Then ``d remaining_b / dt = -k (τ_b - τ_c,b)`` where τ_b > τ_c,b. v̄ is not
normalised by Σ V W on purpose: a sample only half wetted (at a flat interface Σ V W ≈ 1/2) or
buried under other samples sees proportionally less of the flow.

``remaining_b`` stays in [0, 1]: the law's decrement is clamped at 0. Once it reaches 0 the
sample detaches (:func:`detach_eroded_samples`): it becomes a fluid particle, keeping its mass,
and moves off with the local fluid velocity (the Shepard average ``v̄_b / Σ V W``).
"""

import functools

import warp as wp

from .fields import State
from .model import Model
from .neighbours import NOT_PERIODIC, CellGrid, grid_loop
from .phase import FLUID, SOLID
from .smoothing import w_poly6

wp.set_module_options({"enable_backward": False})


@wp.struct
class SampleQuery:
    x: wp.vec3
    h: float


@wp.func
def fluid_velocity_term(state: State, q: SampleQuery, i: int, acc: wp.vec4) -> wp.vec4:
    """A fluid neighbour's V_i W v_i (xyz) and V_i W (w) at a solid sample."""
    r2 = wp.length_sq(q.x - state.positions[i])
    if r2 < q.h * q.h and state.phase[i] == FLUID:  # distance first: most candidates are beyond h
        w = state.mass[i] / state.density[i] * w_poly6(r2, q.h)
        v = wp.vec3(acc[0], acc[1], acc[2]) + w * state.velocities[i]
        return wp.vec4(v[0], v[1], v[2], acc[3] + w)
    return acc


@functools.cache
def erosion_kernel(periodic: tuple[bool, bool, bool] = NOT_PERIODIC):
    """:data:`erode_solid_samples`, summing the periodic images along the flagged axes."""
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
        acc = wp.static(loop)(grid, q.x, q.h, state, q, wp.vec4(0.0))
        v_sum = wp.vec3(acc[0], acc[1], acc[2])
        w_sum = acc[3]
        n = state.normals[b]
        v_t = v_sum - wp.dot(v_sum, n) * n
        tau = model.viscosity * wp.length(v_t) / (0.5 * q.h)
        state.shear_stress[b] = tau
        if w_sum > 0.0:
            state.fluid_velocity[b] = v_sum / w_sum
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
