"""Velocity Verlet, exactly as the paper writes it (§3, Swope et al. 1982).

1. ``x' = x + v dt + a dt²/2``, walls, grid cells  (:func:`integrate_positions_kernel`)
2. rebuild neighbours, compute ``a'`` at ``x'``  (density and force kernels)
3. ``v' = v + (a + a') dt / 2``; ``a ← a'``   (:func:`integrate_velocities`)

With XSPH (Monaghan 1989) the positions move with the smoothed velocity
``v̂ = v + ε Σ_j m_j/ρ̄_ij (v_j - v_i) W_ij`` in step 1; the velocities themselves are not changed.
"""

import functools

import warp as wp

from .boundary import wall_mode
from .neighbours import CellGrid, assign_cell, cell_query, query_row
from .phase import FLUID
from .smoothing import w_poly6

wp.set_module_options({"enable_backward": False})


@functools.cache
def integrate_positions_kernel(with_xsph: bool, walls: str = "none"):
    """Step 1 of Velocity Verlet, and what follows it on the way, in one pass.

    With ``with_xsph`` the XSPH correction is added to v. ``walls`` ("box", "floor", "none")
    compiles in the paper's wall projection: a fluid particle that left the box is put back
    on the wall and its normal velocity reflected with the restitution coefficient (the ghost
    particles of the density and force kernels keep particles off the walls; this is the
    backstop). Last, every particle's cell of the neighbour grid is assigned for the sort
    (``NeighbourGrid.begin`` zeroes the counts before, ``NeighbourGrid.sort`` follows).
    """
    with_walls, floor_only = wall_mode(walls)

    @wp.kernel(module="unique")
    def integrate_positions(
        # Model:
        dt: float,
        domain_lower: wp.vec3,
        domain_upper: wp.vec3,
        restitution: float,
        grid: CellGrid,
        # State in:
        phase_in: wp.array(dtype=wp.int32),
        accelerations_in: wp.array(dtype=wp.vec3),
        xsph_velocity_in: wp.array(dtype=wp.vec3),
        # State in/out:
        positions: wp.array(dtype=wp.vec3),
        velocities: wp.array(dtype=wp.vec3),
        # Out: the neighbour grid's keys, arrival ranks and (added to) cell counts.
        cell_keys_out: wp.array(dtype=wp.int32),
        cell_ranks_out: wp.array(dtype=wp.int32),
        cell_counts: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        x = positions[i]
        if phase_in[i] == FLUID:
            v = velocities[i]
            v_move = v
            if wp.static(with_xsph):
                v_move = v + xsph_velocity_in[i]
            x = x + v_move * dt + accelerations_in[i] * (0.5 * dt * dt)
            if wp.static(with_walls):
                for a in range(3):
                    if wp.static(floor_only):
                        if a != 1:
                            continue
                    if x[a] < domain_lower[a]:
                        x[a] = domain_lower[a]
                        if v[a] < 0.0:
                            v[a] = -restitution * v[a]
                    if wp.static(not floor_only):
                        if x[a] > domain_upper[a]:
                            x[a] = domain_upper[a]
                            if v[a] > 0.0:
                                v[a] = -restitution * v[a]
                velocities[i] = v
            positions[i] = x
        assign_cell(grid, i, x, cell_keys_out, cell_ranks_out, cell_counts)

    return integrate_positions


@wp.kernel
def integrate_velocities(
    dt: float,
    # State in:
    phase_in: wp.array(dtype=wp.int32),
    accelerations_new: wp.array(dtype=wp.vec3),
    # State in/out:
    velocities: wp.array(dtype=wp.vec3),
    accelerations: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if phase_in[i] != FLUID:
        return
    a_new = accelerations_new[i]
    velocities[i] = velocities[i] + (accelerations[i] + a_new) * (0.5 * dt)
    accelerations[i] = a_new


@wp.kernel
def compute_xsph_velocity(
    # Model:
    grid: CellGrid,
    smoothing_length: float,
    epsilon: float,
    mass: wp.array(dtype=float),
    # State in:
    positions_in: wp.array(dtype=wp.vec3),
    velocities_in: wp.array(dtype=wp.vec3),
    phase_in: wp.array(dtype=wp.int32),
    density_in: wp.array(dtype=float),
    # Out:
    xsph_velocity_out: wp.array(dtype=wp.vec3),
):
    """XSPH correction ``ε Σ_j m_j/ρ̄_ij (v_j - v_i) W_ij``, ρ̄_ij = (ρ_i + ρ_j)/2."""
    i = grid.order[wp.tid()]
    if phase_in[i] != FLUID:
        return
    h = smoothing_length
    x = positions_in[i]
    v_i = velocities_in[i]
    rho_i = density_in[i]
    dv = wp.vec3(0.0)
    q = cell_query(grid, x, h)
    for cz in range(q.lower[2], q.upper[2] + 1):
        for cy in range(q.lower[1], q.upper[1] + 1):
            slots = query_row(grid, q, cy, cz)
            for k in range(slots[0], slots[1]):
                j = grid.order[k]
                r2 = wp.length_sq(x - positions_in[j])
                if j != i and r2 < h * h and phase_in[j] == FLUID:
                    w = w_poly6(r2, h)
                    dv += (mass[j] / (0.5 * (rho_i + density_in[j])) * w) * (velocities_in[j] - v_i)
    xsph_velocity_out[i] = epsilon * dv
