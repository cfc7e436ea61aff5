"""Density (poly6 sum) and pressure (equation of state), fused in one pass.

Paper §3: ``ρ_i = Σ_j m_j W_poly6(r_ij)``, then ``p_i = k(ρ_i - ρ0) - p0`` (ideal gas) or the
Tait form ``p_i = B((ρ_i/ρ0)^7 - 1)``, ``B = ρ0 c²/7`` (Becker & Teschner 2007). Solid samples
add their Akinci (2012) boundary mass ``Ψ_b = ρ0 V_b``; wall ghosts (:mod:`.boundary`) add the
mirror images of the fluid near each wall.

The kernels are built by a cached factory: the EOS, the clamp and the walls are compiled in
with ``wp.static`` rather than branched on at run time, so a scene pays only for what it has;
solids cost nothing here, since each neighbour's lent mass is packed beside its position.
"""

import functools

import warp as wp

from .boundary import near_wall_mask, near_wall_planes, reflect_position, wall_mode
from .neighbours import HOT_KERNEL_OPTIONS, CellGrid, cell_query, query_row
from .phase import FLUID, SOLID
from .smoothing import w_poly6

wp.set_module_options({"enable_backward": False})


@wp.func
def pressure_ideal_gas(rho: float, rest_density: float, stiffness: float, rest_pressure: float) -> float:
    """The paper's equation of state ``p = k(ρ - ρ0) - p0``."""
    return stiffness * (rho - rest_density) - rest_pressure


@wp.func
def pressure_tait(rho: float, rest_density: float, tait_b: float) -> float:
    """Tait equation of state ``p = B((ρ/ρ0)^7 - 1)``."""
    q = rho / rest_density
    q2 = q * q
    return tait_b * (q2 * q2 * q2 * q - 1.0)


@wp.kernel
def gather_sorted_particles(
    # Model:
    grid: CellGrid,
    dt: float,
    mass: wp.array(dtype=float),
    boundary_mass: wp.array(dtype=float),
    # State in:
    positions_in: wp.array(dtype=wp.vec3),
    velocities_in: wp.array(dtype=wp.vec3),
    accelerations_in: wp.array(dtype=wp.vec3),
    phase_in: wp.array(dtype=wp.int32),
    # Out, in sorted-slot order:
    points_out: wp.array(dtype=wp.vec4),  # position, and the mass lent to the density
    motion_out: wp.array(dtype=wp.vec4),  # predicted velocity v + a dt, and the phase
):
    """The per-neighbour inputs of the density and force loops, packed in slot order.

    Each candidate of a density query then costs one contiguous 16-byte load, and one of a
    force query two: neither loop reads through the sort's index. A fluid particle lends its
    mass, a solid sample its boundary mass Ψ_b, an inactive slot nothing.
    """
    k = wp.tid()
    i = grid.order[k]
    phase = phase_in[i]
    lent = float(0.0)
    if phase == FLUID:
        lent = mass[i]
    elif phase == SOLID:
        lent = boundary_mass[i]
    x = positions_in[i]
    v = velocities_in[i] + accelerations_in[i] * dt
    points_out[k] = wp.vec4(x[0], x[1], x[2], lent)
    motion_out[k] = wp.vec4(v[0], v[1], v[2], float(phase))


@functools.cache
def density_pressure_kernel(eos: str, clamp_negative: bool, walls: str = "none"):
    """Kernel computing density and pressure of every fluid particle.

    ``eos`` is ``"tait"`` (``eos_a`` = B) or ``"ideal_gas"`` (``eos_a`` = k, ``eos_b`` = p0);
    ``walls`` is ``"box"``, ``"floor"`` or ``"none"``. Besides the state arrays it writes, in
    slot order, ``(p/ρ², ρ)`` of each fluid particle and its neighbour list for the force loop:
    the slots of the neighbours within h (itself included), entry m of slot k at
    ``m × slots + k`` (so that a warp's writes and reads are contiguous), at most
    ``capacity`` = ``neighbours_out.shape[0] / slots`` of them, and their true number (a count
    above the capacity tells the force kernel to search the grid again instead).
    """
    if eos not in ("tait", "ideal_gas"):
        raise NotImplementedError(f"equation of state {eos!r}")
    is_tait = eos == "tait"
    with_walls, floor_only_flag = wall_mode(walls)
    floor_only = 1 if floor_only_flag else 0

    @wp.kernel(module="unique", module_options=HOT_KERNEL_OPTIONS)
    def compute_density_pressure(
        # Model:
        grid: CellGrid,
        smoothing_length: float,
        rest_density: float,
        eos_a: float,
        eos_b: float,
        domain_lower: wp.vec3,
        domain_upper: wp.vec3,
        # In, slot order (gather_sorted_particles):
        points_in: wp.array(dtype=wp.vec4),
        motion_in: wp.array(dtype=wp.vec4),
        # State out:
        density_out: wp.array(dtype=float),
        pressure_out: wp.array(dtype=float),
        # Out, slot order:
        terms_out: wp.array(dtype=wp.vec2),
        neighbours_out: wp.array(dtype=wp.int32),
        neighbour_count_out: wp.array(dtype=wp.int32),
    ):
        k = wp.tid()
        if int(motion_in[k][3]) != FLUID:
            terms_out[k] = wp.vec2(0.0)
            neighbour_count_out[k] = 0
            return
        slots_total = points_in.shape[0]
        capacity = neighbours_out.shape[0] / slots_total
        count = int(0)
        p4 = points_in[k]
        x = wp.vec3(p4[0], p4[1], p4[2])
        h = smoothing_length
        h2 = h * h
        rho = float(0.0)
        wall_mask = int(0)
        planes = wp.vec3(0.0)
        if wp.static(with_walls):
            wall_mask = near_wall_mask(x, domain_lower, domain_upper, h, floor_only)
            planes = near_wall_planes(x, domain_lower, domain_upper, floor_only)
        # Particles away from every wall (most of them) skip the image loop altogether.
        wall_loop_end = int(1)
        if wall_mask != 0:
            wall_loop_end = 8
        q = cell_query(grid, x, h)
        for cz in range(q.lower[2], q.upper[2] + 1):
            for cy in range(q.lower[1], q.upper[1] + 1):
                slots = query_row(grid, q, cy, cz)
                for j in range(slots[0], slots[1]):
                    n4 = points_in[j]
                    x_j = wp.vec3(n4[0], n4[1], n4[2])
                    r2 = wp.length_sq(x - x_j)
                    # A wall image of j is never nearer than j itself: a candidate beyond h is skipped.
                    if not (r2 < h2):
                        continue
                    if count < capacity:
                        neighbours_out[count * slots_total + k] = j
                    count += 1
                    lent = n4[3]  # a fluid particle's mass, a solid sample's boundary mass
                    rho += lent * w_poly6(r2, h)
                    if wp.static(with_walls):
                        # Its images across every combination of the walls near i: the walls mirror
                        # solids too, or a solid touching a wall leaks there.
                        for m in range(1, wall_loop_end):
                            if (m & wall_mask) == m:
                                rho += lent * w_poly6(wp.length_sq(x - reflect_position(x_j, m, planes)), h)
        p = float(0.0)
        if wp.static(is_tait):
            p = pressure_tait(rho, rest_density, eos_a)
        else:
            p = pressure_ideal_gas(rho, rest_density, eos_a, eos_b)
        if wp.static(clamp_negative):
            p = wp.max(p, 0.0)
        i = grid.order[k]
        density_out[i] = rho
        pressure_out[i] = p
        terms_out[k] = wp.vec2(p / (rho * rho), rho)
        neighbour_count_out[k] = count

    return compute_density_pressure
