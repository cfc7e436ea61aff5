"""Blow-up detection and time-step inputs: maximum fluid speed and acceleration, and a count of
non-finite values."""

import warp as wp

from .fields import State
from .phase import FLUID

wp.set_module_options({"enable_backward": False})


CHECK_BLOCK = 256
"""Threads per block of :func:`check_fluid_state` on CUDA: each block reduces its particles'
maxima in shared memory and adds one atomic per quantity. One atomic per particle on a single
address serialised: 51 µs at 62,500 particles and 118 µs at 10⁶ on an H100."""


def check_block_dim(device: wp.Device) -> int:
    """Block size of :func:`check_fluid_state` on ``device``: :data:`CHECK_BLOCK` on CUDA; 1 on
    the CPU, where Warp runs tiled launches one thread per block unless
    ``wp.config.enable_cpu_blocks`` is set, and a larger request would be cut to 1."""
    return CHECK_BLOCK if device.is_cuda else 1


@wp.kernel
def check_fluid_state(
    count: int,
    # In: phase, positions, velocities, accelerations, density.
    state: State,
    # Out: [0] max speed, [1] max |acceleration| of the finite particles (atomic maxima).
    extremes_out: wp.array(dtype=float),
    # Out: [0] number of particles with a non-finite value (added to).
    non_finite_out: wp.array(dtype=wp.int32),
):
    """Launched tiled, over ``count`` particles in blocks (every thread of a block reaches the
    reductions, those past the end with zeros)."""
    block, lane = wp.tid()
    i = block * wp.block_dim() + lane
    speed = float(0.0)
    accel = float(0.0)
    bad = int(0)
    if i < count:
        if state.phase[i] == FLUID:
            v = wp.length(state.velocities[i])
            a = wp.length(state.accelerations[i])
            size = wp.length(state.positions[i])
            if wp.isfinite(v) and wp.isfinite(size) and wp.isfinite(state.density[i]) and wp.isfinite(a):
                speed = v
                accel = a
            else:
                bad = 1
    top_speed = wp.tile_max(wp.tile(speed))
    top_accel = wp.tile_max(wp.tile(accel))
    bad_count = wp.tile_sum(wp.tile(bad))
    if lane == 0:
        wp.atomic_max(extremes_out, 0, top_speed[0])
        wp.atomic_max(extremes_out, 1, top_accel[0])
        if bad_count[0] > 0:
            wp.atomic_add(non_finite_out, 0, bad_count[0])
