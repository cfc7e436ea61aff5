"""Erosion of solid samples by the fluid (PHYSICS.md §5; not implemented in the seed paper).

Excess-shear-stress law: each solid sample b keeps the fraction ``remaining_b`` of its material.
The fluid's velocity near b, ``v̄_b = Σ_i V_i v_i W(r_bi)`` (V_i = m_i/ρ_i, fluid neighbours
only), is split along the sample's outward normal n_b; its tangential part gives the wall shear
stress ``τ_b = μ |v̄_t| / d`` with d = h/2, the distance over which the no-slip solid brings the
fluid to rest. Then ``d remaining_b / dt = -k (τ_b - τ_c,b)`` where τ_b > τ_c,b. v̄ is not
normalised by Σ V W on purpose: a sample only half wetted (at a flat interface Σ V W ≈ 1/2) or
buried under other samples sees proportionally less of the flow.

Once ``remaining_b ≤ 0`` the sample detaches (:func:`detach_eroded_samples`): it becomes a fluid
particle, keeping its mass, and moves off with the local fluid velocity (the Shepard average
``v̄_b / Σ V W``).
"""

import warp as wp

from .neighbours import CellGrid, cell_query, query_row
from .phase import FLUID, SOLID
from .smoothing import w_poly6

wp.set_module_options({"enable_backward": False})


@wp.kernel
def erode_solid_samples(
    # Model:
    grid: CellGrid,
    smoothing_length: float,
    dt: float,
    viscosity: float,
    erosion_rate: wp.array(dtype=float),  # per object [1/(Pa·s)]
    critical_stress: wp.array(dtype=float),  # per sample [Pa]
    mass: wp.array(dtype=float),
    # State in:
    positions_in: wp.array(dtype=wp.vec3),
    velocities_in: wp.array(dtype=wp.vec3),
    phase_in: wp.array(dtype=wp.int32),
    density_in: wp.array(dtype=float),
    normals_in: wp.array(dtype=wp.vec3),
    object_id_in: wp.array(dtype=wp.int32),
    exposed_in: wp.array(dtype=wp.int32),
    # State in/out:
    remaining: wp.array(dtype=float),
    # Out:
    shear_stress_out: wp.array(dtype=float),
    fluid_velocity_out: wp.array(dtype=wp.vec3),
):
    b = grid.order[wp.tid()]
    if phase_in[b] != SOLID or exposed_in[b] == 0:
        return
    rate = erosion_rate[object_id_in[b]]
    if rate <= 0.0:
        return
    h = smoothing_length
    x = positions_in[b]
    v_sum = wp.vec3(0.0)
    w_sum = float(0.0)
    q = cell_query(grid, x, h)
    for cz in range(q.lower[2], q.upper[2] + 1):
        for cy in range(q.lower[1], q.upper[1] + 1):
            slots = query_row(grid, q, cy, cz)
            for k in range(slots[0], slots[1]):
                i = grid.order[k]
                r2 = wp.length_sq(x - positions_in[i])
                if r2 < h * h and phase_in[i] == FLUID:  # distance first: most candidates are beyond h
                    w = mass[i] / density_in[i] * w_poly6(r2, h)
                    v_sum += w * velocities_in[i]
                    w_sum += w
    n = normals_in[b]
    v_t = v_sum - wp.dot(v_sum, n) * n
    tau = viscosity * wp.length(v_t) / (0.5 * h)
    shear_stress_out[b] = tau
    if w_sum > 0.0:
        fluid_velocity_out[b] = v_sum / w_sum
    excess = tau - critical_stress[b]
    if excess > 0.0:
        remaining[b] = remaining[b] - rate * excess * dt


@wp.kernel
def detach_eroded_samples(
    # State in:
    remaining_in: wp.array(dtype=float),
    fluid_velocity_in: wp.array(dtype=wp.vec3),
    # State in/out:
    phase: wp.array(dtype=wp.int32),
    velocities: wp.array(dtype=wp.vec3),
    accelerations: wp.array(dtype=wp.vec3),
    # Out: [0] += number detached.
    detached_out: wp.array(dtype=wp.int32),
):
    """Solid samples with nothing remaining become fluid particles (mass unchanged)."""
    b = wp.tid()
    if phase[b] != SOLID or remaining_in[b] > 0.0:
        return
    phase[b] = FLUID
    velocities[b] = fluid_velocity_in[b]
    accelerations[b] = wp.vec3(0.0)
    wp.atomic_add(detached_out, 0, 1)


@wp.kernel
def mark_exposed_samples(
    # Model:
    grid: CellGrid,
    smoothing_length: float,
    # State in:
    positions_in: wp.array(dtype=wp.vec3),
    phase_in: wp.array(dtype=wp.int32),
    depth_in: wp.array(dtype=float),
    # State in/out: once exposed, a sample stays exposed.
    exposed: wp.array(dtype=wp.int32),
):
    """Flag the solid samples the fluid can reach: those within h of their mesh's surface, and
    those with a fluid particle (an eroded sample of the layer above, say) within h.

    Samples deeper than h sit under other samples: no fluid is within their kernel, so the
    erosion law would give them τ = 0. Skipping them saves the erosion kernel's neighbour loop,
    which is long in a finely sampled solid (~1,000 candidates per sample in the default scene:
    it cost as much as the force pass). Run at set-up and after each frame's detachment, so a
    sample uncovered during a frame starts eroding from the next one.
    """
    b = grid.order[wp.tid()]
    if phase_in[b] != SOLID or exposed[b] == 1:
        return
    h = smoothing_length
    if depth_in[b] < h:
        exposed[b] = 1
        return
    x = positions_in[b]
    q = cell_query(grid, x, h)
    for cz in range(q.lower[2], q.upper[2] + 1):
        for cy in range(q.lower[1], q.upper[1] + 1):
            slots = query_row(grid, q, cy, cz)
            for k in range(slots[0], slots[1]):
                i = grid.order[k]
                if wp.length_sq(x - positions_in[i]) < h * h and phase_in[i] == FLUID:
                    exposed[b] = 1
                    return
