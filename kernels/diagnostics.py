"""Blow-up detection and time-step inputs: maximum fluid speed and acceleration, and a count of
non-finite values."""

import warp as wp

from .phase import FLUID

wp.set_module_options({"enable_backward": False})


@wp.kernel
def check_fluid_state(
    # State in:
    phase_in: wp.array(dtype=wp.int32),
    positions_in: wp.array(dtype=wp.vec3),
    velocities_in: wp.array(dtype=wp.vec3),
    accelerations_in: wp.array(dtype=wp.vec3),
    density_in: wp.array(dtype=float),
    # Out: [0] max speed, [1] max |acceleration| of the finite particles.
    extremes_out: wp.array(dtype=float),
    # Out: [0] number of particles with a non-finite value.
    non_finite_out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if phase_in[i] != FLUID:
        return
    speed = wp.length(velocities_in[i])
    accel = wp.length(accelerations_in[i])
    size = wp.length(positions_in[i])
    rho = density_in[i]
    if wp.isfinite(speed) and wp.isfinite(size) and wp.isfinite(rho) and wp.isfinite(accel):
        wp.atomic_max(extremes_out, 0, speed)
        wp.atomic_max(extremes_out, 1, accel)
    else:
        wp.atomic_add(non_finite_out, 0, 1)
