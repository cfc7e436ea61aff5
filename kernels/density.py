"""Density (poly6 sum) and pressure (equation of state), fused in one pass.

Paper §3: ``ρ_i = Σ_j m_j W_poly6(r_ij)``, then ``p_i = k(ρ_i - ρ0) - p0`` (ideal gas) or the
Tait form ``p_i = B((ρ_i/ρ0)^7 - 1)``, ``B = ρ0 c²/7`` (Becker & Teschner 2007). Solid samples
add their Akinci (2012) boundary mass ``Ψ_b = ρ0 V_b``; wall ghosts (:mod:`.boundary`) add the
mirror images of the fluid near each wall.

The kernels are built by a cached factory: the EOS, the clamp, solids and walls are compiled in
with ``wp.static`` rather than branched on at run time, so a scene pays only for what it has.
"""

import functools

import warp as wp

from .boundary import near_wall_mask, near_wall_planes, reflect_position, wall_mode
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


@functools.cache
def density_pressure_kernel(eos: str, clamp_negative: bool, with_solids: bool, walls: str = "none"):
    """Kernel computing density and pressure of every fluid particle.

    ``eos`` is ``"tait"`` (``eos_a`` = B) or ``"ideal_gas"`` (``eos_a`` = k, ``eos_b`` = p0);
    ``walls`` is ``"box"``, ``"floor"`` or ``"none"``.
    """
    if eos not in ("tait", "ideal_gas"):
        raise NotImplementedError(f"equation of state {eos!r}")
    is_tait = eos == "tait"
    with_walls, floor_only_flag = wall_mode(walls)
    floor_only = 1 if floor_only_flag else 0

    @wp.kernel(module="unique")
    def compute_density_pressure(
        # Model:
        grid: wp.uint64,
        smoothing_length: float,
        rest_density: float,
        eos_a: float,
        eos_b: float,
        mass: wp.array(dtype=float),
        boundary_mass: wp.array(dtype=float),
        domain_lower: wp.vec3,
        domain_upper: wp.vec3,
        # State in:
        positions_in: wp.array(dtype=wp.vec3),
        phase_in: wp.array(dtype=wp.int32),
        # State out:
        density_out: wp.array(dtype=float),
        pressure_out: wp.array(dtype=float),
    ):
        tid = wp.tid()
        i = wp.hash_grid_point_id(grid, tid)
        if phase_in[i] != FLUID:
            return
        x = positions_in[i]
        h = smoothing_length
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
        for j in wp.hash_grid_query(grid, x, h):
            x_j = positions_in[j]
            r2 = wp.length_sq(x - x_j)
            # A wall image of j is never nearer than j itself: a candidate beyond h is skipped.
            if not (r2 < h * h):
                continue
            # What j lends the density: a fluid particle its mass, a solid sample its boundary mass.
            phase_j = phase_in[j]
            lent = float(0.0)
            if phase_j == FLUID:
                lent = mass[j]
            if wp.static(with_solids):
                if phase_j == SOLID:
                    lent = boundary_mass[j]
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
        density_out[i] = rho
        pressure_out[i] = p

    return compute_density_pressure
