"""Forces on fluid particles, as accelerations (force density / ρ_i), paper §3.

* pressure, symmetric form: ``a_p = -Σ_j m_j (p_i/ρ_i² + p_j/ρ_j²) ∇W_spiky(r_ij)``
  (the paper's ``f_p`` divided by ρ_i; compressed particles repel, pairwise forces cancel);
* viscosity: ``a_v = μ Σ_j m_j (v_j - v_i) / (ρ_i ρ_j) ∇²W_visc(r_ij)`` (the paper's ``f_v/ρ_i``);
* gravity: ``a_g = g`` (the paper's ``f_g = ρ_i g`` divided by ρ_i);
* walls: ghost particles, the mirror images of the fluid near each wall (boundary.py);
* solids (Akinci et al. 2012): pressure mirrored onto the boundary sample,
  ``a = -Σ_b Ψ_b (2 p_i/ρ_i²) ∇W_spiky``, and friction as viscosity against a solid at rest;
* surface tension (colour field): ``n_i = Σ_j m_j/ρ_j ∇W_poly6``,
  ``a_t = -σ ∇²c_i n_i / (|n_i| ρ_i)`` where ``|n_i| h`` exceeds the interior threshold.

Velocity Verlet needs a' at the new positions, and viscosity depends on the new velocity,
which is not known yet. We use the predicted velocity ``v + a dt`` (the usual practice named
in ../shared/design/PHYSICS.md §2) inside the viscosity term.
"""

import functools

import warp as wp

from .boundary import near_wall_mask, near_wall_planes, reflect_position, reflect_velocity, wall_mode
from .neighbours import HOT_KERNEL_OPTIONS, CellGrid, CellQuery, cell_query, query_row
from .phase import FLUID, SOLID
from .smoothing import grad_w_poly6, grad_w_spiky, lap_w_poly6, lap_w_viscosity

wp.set_module_options({"enable_backward": False})


@wp.func
def monaghan_pi(
    v_ij: wp.vec3, r_ij: wp.vec3, rho_i: float, rho_j: float, alpha: float, sound_speed: float, h: float
) -> float:
    """Monaghan (1992) artificial viscosity Π_ij, added to p_i/ρ_i² + p_j/ρ_j².

    ``Π = -α c ℓ μ / ρ̄`` with ``μ = ℓ v_ij·r_ij / (r² + 0.01 ℓ²)`` for approaching pairs
    (v_ij·r_ij < 0), 0 otherwise; ℓ = h/2 is the smoothing length of a kernel with support h.
    It damps the acoustic noise that weakly compressible SPH excites; the poly6 density and
    spiky gradient of the paper are not a consistent pair, and without damping a fluid at rest
    in a closed box gains energy (measured: 5 cm/s noise grew to 6 m/s within 0.85 s).
    """
    vr = wp.dot(v_ij, r_ij)
    if vr >= 0.0:
        return 0.0
    ell = 0.5 * h
    mu = ell * vr / (wp.dot(r_ij, r_ij) + 0.01 * ell * ell)
    return -alpha * sound_speed * mu / (0.5 * (rho_i + rho_j))


@wp.func
def solid_acceleration(
    r: wp.vec3,
    h: float,
    psi: float,
    p_term_i: float,
    v_i: wp.vec3,
    rho_i: float,
    rest_density: float,
    boundary_viscosity: float,
    alpha: float,
    sound_speed: float,
    with_alpha: bool,
) -> wp.vec3:
    """Acceleration of a fluid particle from one solid sample (or its wall image) at -r.

    Akinci 2012 with the pressure mirrored (p_b = p_i, ρ_b = ρ_i), friction as viscosity
    against a solid at rest, and the artificial viscosity a fluid neighbour at rest would give.
    """
    r2 = wp.dot(r, r)
    if not (r2 < h * h):
        return wp.vec3(0.0)
    coef = psi * 2.0 * p_term_i
    if with_alpha:
        coef += psi * monaghan_pi(v_i, r, rho_i, rest_density, alpha, sound_speed, h)
    lap = lap_w_viscosity(wp.sqrt(r2), h)
    return -coef * grad_w_spiky(r, h) - (boundary_viscosity * psi / (rho_i * rest_density) * lap) * v_i


@functools.cache
def fluid_forces_kernel(
    with_viscosity: bool, with_solids: bool, walls: str = "none", with_artificial_viscosity: bool = False
):
    """Kernel writing pressure + viscosity + gravity (+ solids, + wall ghosts, + Monaghan
    artificial viscosity) accelerations."""
    with_walls, floor_only_flag = wall_mode(walls)
    floor_only = 1 if floor_only_flag else 0

    @wp.kernel(module="unique", module_options=HOT_KERNEL_OPTIONS)
    def compute_fluid_forces(
        # Model:
        grid: CellGrid,
        smoothing_length: float,
        rest_density: float,
        viscosity: float,
        artificial_viscosity: float,
        sound_speed: float,
        boundary_viscosity: float,
        gravity: wp.vec3,
        domain_lower: wp.vec3,
        domain_upper: wp.vec3,
        # In, slot order (density.gather_sorted_particles, compute_density_pressure):
        points_in: wp.array(dtype=wp.vec4),  # position, lent mass (m_j, or Ψ_b of a solid)
        motion_in: wp.array(dtype=wp.vec4),  # predicted velocity, phase
        terms_in: wp.array(dtype=wp.vec2),  # p/ρ², ρ of a fluid particle
        neighbours_in: wp.array(dtype=wp.int32),  # neighbour lists (compute_density_pressure)
        neighbour_count_in: wp.array(dtype=wp.int32),
        # With integrate_dt > 0 the kernel also ends the Velocity Verlet step (no pass needs
        # the new accelerations before): v += (a + a') dt/2 with `accelerations_out` holding a.
        integrate_dt: float,
        # State in/out:
        velocities: wp.array(dtype=wp.vec3),
        accelerations_out: wp.array(dtype=wp.vec3),
    ):
        k = wp.tid()
        i = grid.order[k]
        m4 = motion_in[k]
        if int(m4[3]) != FLUID:
            if integrate_dt == 0.0:
                accelerations_out[i] = wp.vec3(0.0)
            return
        h = smoothing_length
        h2 = h * h
        p4 = points_in[k]
        x = wp.vec3(p4[0], p4[1], p4[2])
        terms_i = terms_in[k]
        p_term_i = terms_i[0]
        rho_i = terms_i[1]
        v_i = wp.vec3(m4[0], m4[1], m4[2])
        a = gravity
        wall_mask = int(0)
        planes = wp.vec3(0.0)
        if wp.static(with_walls):
            wall_mask = near_wall_mask(x, domain_lower, domain_upper, h, floor_only)
            planes = near_wall_planes(x, domain_lower, domain_upper, floor_only)
        # Particles away from every wall (most of them) skip the image loop altogether.
        wall_loop_end = int(1)
        if wall_mask != 0:
            wall_loop_end = 8
        # The density pass listed i's neighbours: loop over the list, so that every thread of a
        # warp does pair work in every iteration (a grid search spends most iterations on
        # candidates beyond h, with the threads that found a neighbour working alone). A list
        # that overflowed its capacity is replaced by the search.
        slots_total = points_in.shape[0]
        count = neighbour_count_in[k]
        listed = count <= neighbours_in.shape[0] / slots_total
        q = CellQuery()  # listed: rows 0…0, one pass of the row loops, over the list
        q.lower = wp.vec3i(0)
        q.upper = wp.vec3i(0)
        if not listed:
            q = cell_query(grid, x, h)
        for cz in range(q.lower[2], q.upper[2] + 1):
            for cy in range(q.lower[1], q.upper[1] + 1):
                slots = wp.vec2i(0, count)
                if not listed:
                    slots = query_row(grid, q, cy, cz)
                for t in range(slots[0], slots[1]):
                    j = t
                    if listed:
                        j = neighbours_in[t * slots_total + k]
                    n4 = points_in[j]
                    x_j = wp.vec3(n4[0], n4[1], n4[2])
                    r = x - x_j
                    r2 = wp.dot(r, r)
                    # A wall image of j is never nearer to i than j itself (both lie inside the box),
                    # so a candidate beyond h contributes nothing, image or not: skip it before any
                    # other load.
                    if not (r2 < h2):
                        continue
                    mj4 = motion_in[j]
                    phase_j = int(mj4[3])
                    m_j = n4[3]
                    if phase_j == FLUID:
                        terms_j = terms_in[j]
                        rho_j = terms_j[1]
                        pressure_coef = m_j * (p_term_i + terms_j[0])
                        viscosity_coef = viscosity * m_j / (rho_i * rho_j)
                        v_j = wp.vec3(mj4[0], mj4[1], mj4[2])
                        if j != k:
                            if wp.static(with_artificial_viscosity):
                                pressure_coef_ij = pressure_coef + m_j * monaghan_pi(
                                    v_i - v_j, r, rho_i, rho_j, artificial_viscosity, sound_speed, h
                                )
                                a -= pressure_coef_ij * grad_w_spiky(r, h)
                            else:
                                a -= pressure_coef * grad_w_spiky(r, h)
                            if wp.static(with_viscosity):
                                a += (viscosity_coef * lap_w_viscosity(wp.sqrt(r2), h)) * (v_j - v_i)
                        if wp.static(with_walls):
                            # Ghosts of j (i's own included) across every combination of near walls.
                            for m in range(1, wall_loop_end):
                                if (m & wall_mask) == m:
                                    r_ghost = x - reflect_position(x_j, m, planes)
                                    r2_ghost = wp.dot(r_ghost, r_ghost)
                                    if r2_ghost < h2:
                                        coef = pressure_coef
                                        if wp.static(with_artificial_viscosity):
                                            coef += m_j * monaghan_pi(
                                                v_i - reflect_velocity(v_j, m),
                                                r_ghost,
                                                rho_i,
                                                rho_j,
                                                artificial_viscosity,
                                                sound_speed,
                                                h,
                                            )
                                        a -= coef * grad_w_spiky(r_ghost, h)
                                        if wp.static(with_viscosity):
                                            lap = lap_w_viscosity(wp.sqrt(r2_ghost), h)
                                            a += (viscosity_coef * lap) * (reflect_velocity(v_j, m) - v_i)
                    if wp.static(with_solids):
                        if phase_j == SOLID:
                            for m in range(0, wall_loop_end):  # the sample (m = 0) and its wall images
                                if (m & wall_mask) == m:
                                    a += solid_acceleration(
                                        x - reflect_position(x_j, m, planes),
                                        h,
                                        m_j,  # Ψ_b
                                        p_term_i,
                                        v_i,
                                        rho_i,
                                        rest_density,
                                        boundary_viscosity,
                                        artificial_viscosity,
                                        sound_speed,
                                        wp.static(with_artificial_viscosity),
                                    )
        if integrate_dt > 0.0:
            velocities[i] = velocities[i] + (accelerations_out[i] + a) * (0.5 * integrate_dt)
        accelerations_out[i] = a

    return compute_fluid_forces


@wp.func
def colour_field(
    grid: CellGrid,
    h: float,
    mass: wp.array(dtype=float),
    positions_in: wp.array(dtype=wp.vec3),
    phase_in: wp.array(dtype=wp.int32),
    density_in: wp.array(dtype=float),
    x: wp.vec3,
) -> wp.vec4:
    """Colour field at x (paper §3): (n, ∇²c) with n = Σ_j m_j/ρ_j ∇W_poly6 and
    ∇²c = Σ_j m_j/ρ_j ∇²W_poly6 over fluid neighbours, packed as (n_x, n_y, n_z, ∇²c)."""
    normal = wp.vec3(0.0)
    laplacian = float(0.0)
    q = cell_query(grid, x, h)
    for cz in range(q.lower[2], q.upper[2] + 1):
        for cy in range(q.lower[1], q.upper[1] + 1):
            slots = query_row(grid, q, cy, cz)
            for k in range(slots[0], slots[1]):
                j = grid.order[k]
                r = x - positions_in[j]
                if not (wp.dot(r, r) < h * h) or phase_in[j] != FLUID:
                    continue
                volume = mass[j] / density_in[j]
                normal += volume * grad_w_poly6(r, h)
                laplacian += volume * lap_w_poly6(wp.dot(r, r), h)
    return wp.vec4(normal[0], normal[1], normal[2], laplacian)


@wp.kernel
def add_surface_tension(
    # Model:
    grid: CellGrid,
    smoothing_length: float,
    surface_tension: float,
    normal_threshold: float,
    mass: wp.array(dtype=float),
    # State in:
    positions_in: wp.array(dtype=wp.vec3),
    phase_in: wp.array(dtype=wp.int32),
    density_in: wp.array(dtype=float),
    # State in/out: the surface-tension acceleration is added.
    accelerations_out: wp.array(dtype=wp.vec3),
):
    i = grid.order[wp.tid()]
    if phase_in[i] != FLUID:
        return
    h = smoothing_length
    x = positions_in[i]
    field = colour_field(grid, h, mass, positions_in, phase_in, density_in, x)
    normal = wp.vec3(field[0], field[1], field[2])
    laplacian = field[3]
    n_len = wp.length(normal)
    if n_len >= normal_threshold and n_len > 0.0:
        accelerations_out[i] = (
            accelerations_out[i] - (surface_tension * laplacian / (n_len * density_in[i])) * normal
        )


@wp.kernel
def compute_colour_field(
    # Model:
    grid: CellGrid,
    smoothing_length: float,
    mass: wp.array(dtype=float),
    # State in:
    positions_in: wp.array(dtype=wp.vec3),
    phase_in: wp.array(dtype=wp.int32),
    density_in: wp.array(dtype=float),
    # Out:
    normal_out: wp.array(dtype=wp.vec3),
    laplacian_out: wp.array(dtype=float),
):
    """Colour-field gradient n_i and Laplacian ∇²c_i of fluid particles (diagnostics, rendering)."""
    i = grid.order[wp.tid()]
    if phase_in[i] != FLUID:
        normal_out[i] = wp.vec3(0.0)
        laplacian_out[i] = 0.0
        return
    h = smoothing_length
    x = positions_in[i]
    field = colour_field(grid, h, mass, positions_in, phase_in, density_in, x)
    normal = wp.vec3(field[0], field[1], field[2])
    laplacian = field[3]
    normal_out[i] = normal
    laplacian_out[i] = laplacian
