"""Velocity Verlet, exactly as the paper writes it (§3, Swope et al. 1982).

1. ``x' = x + v dt + a dt²/2``            (:func:`integrate_positions`)
2. rebuild neighbours, compute ``a'`` at ``x'``  (density and force kernels)
3. ``v' = v + (a + a') dt / 2``; ``a ← a'``   (:func:`integrate_velocities`)
"""

import warp as wp

from .phase import FLUID

wp.set_module_options({"enable_backward": False})


@wp.kernel
def integrate_positions(
    dt: float,
    # State in:
    phase_in: wp.array(dtype=wp.int32),
    velocities_in: wp.array(dtype=wp.vec3),
    accelerations_in: wp.array(dtype=wp.vec3),
    # State in/out:
    positions: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if phase_in[i] != FLUID:
        return
    positions[i] = positions[i] + velocities_in[i] * dt + accelerations_in[i] * (0.5 * dt * dt)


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
