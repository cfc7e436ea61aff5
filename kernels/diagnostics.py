"""Blow-up detection and time-step inputs (maximum fluid speed and acceleration, a count of
non-finite values), and a count of fluid particles that have got inside a solid."""

import functools

import warp as wp

from .fields import State
from .model import Model
from .neighbours import NOT_PERIODIC, CellGrid, grid_loop
from .phase import FLUID, SOLID
from .smoothing import w_poly6

wp.set_module_options({"enable_backward": False})


CHECK_BLOCK = 256
"""Threads per block of :func:`check_fluid_state` on CUDA: each block reduces its particles'
maxima in shared memory and adds one atomic per quantity. One atomic per particle on a single
address serialised: 51 µs at 62,500 particles and 118 µs at 10⁶ on an H100."""


def check_block_dim(cuda: bool) -> int:
    """Block size of :func:`check_fluid_state`: :data:`CHECK_BLOCK` for CUDA (``cuda``, the
    workspace's ``cuda_variants``); 1 for the CPU, where Warp runs tiled launches one thread per
    block unless ``wp.config.enable_cpu_blocks`` is set, and a larger request would be cut to 1."""
    return CHECK_BLOCK if cuda else 1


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


INSIDE_COVER = wp.constant(0.9)
"""Solid cover Σ_b m_b W(x − x_b) / ρ0 (volume-sampled samples) at or above which a fluid
particle counts as inside a solid. Volume samples carry the mass of the fluid lattice they
replace, so the cover is 1 inside intact material and 1/2 on a flat face; 0.9 is reached about
0.4 h below a flat face (the poly6 mass beyond a plane at 0.4 h is 10%). Much lower would count
fluid in the pits and channels that erosion digs (≈ 0.6–0.7 at h = 2 spacings)."""


@wp.struct
class CoverQuery:
    x: wp.vec3
    h: float
    inv_rest_density: float
    akinci: wp.array(dtype=wp.int32)


@wp.func
def solid_cover_term(state: State, q: CoverQuery, j: int, acc: wp.vec3) -> wp.vec3:
    """(cover by volume samples, r² to the nearest single-layer sample, the fluid particle's
    height above that sample along its outward normal)."""
    if state.phase[j] != SOLID:
        return acc
    d = q.x - state.positions[j]
    r2 = wp.length_sq(d)
    if r2 >= q.h * q.h:
        return acc
    if q.akinci[state.object_id[j]] == 0:
        return wp.vec3(acc[0] + state.mass[j] * q.inv_rest_density * w_poly6(r2, q.h), acc[1], acc[2])
    if r2 < acc[1]:
        return wp.vec3(acc[0], r2, wp.dot(d, state.normals[j]))
    return acc


@functools.cache
def fluid_in_solids_kernel(periodic: tuple[bool, bool, bool] = NOT_PERIODIC):
    """:data:`count_fluid_in_solids`, seeing the periodic images along the flagged axes."""
    loop = grid_loop(solid_cover_term, periodic=periodic)

    @wp.kernel(module="unique")
    def count_fluid_in_solids(
        model: Model,
        grid: CellGrid,
        state: State,
        # Out: [0] += fluid particles inside a solid.
        inside_out: wp.array(dtype=wp.int32),
    ):
        """Counts the fluid particles inside a solid: in a volume-sampled solid, a cover of at least
        :data:`INSIDE_COVER` (about 0.4 h or more below its surface); in a single layer of surface
        samples, more than h/2 behind the nearest sample (along its outward normal), that sample
        within h. A particle that tunnelled further than h into a shell is not seen: nothing of the
        state is there to tell inside from outside.

        Eroded samples that became fluid (``object_id`` ≥ 0) are left out: one detaches where it
        sat, often still enclosed by intact samples (in the default scene 1 to 10 of them at a time
        from t ≈ 1.2 s, at 0.1 m/s), which is erosion at work, not fluid that broke in."""
        i = grid.order[wp.tid()]
        if state.phase[i] != FLUID or state.object_id[i] >= 0:
            return
        q = CoverQuery()
        q.x = state.positions[i]
        q.h = model.smoothing_length
        q.inv_rest_density = 1.0 / model.rest_density
        q.akinci = model.akinci
        acc = wp.static(loop)(grid, q.x, q.h, state, q, wp.vec3(0.0, q.h * q.h, 0.0))
        if acc[0] >= INSIDE_COVER or (acc[1] < q.h * q.h and acc[2] < -0.5 * q.h):
            wp.atomic_add(inside_out, 0, 1)

    return count_fluid_in_solids


count_fluid_in_solids = fluid_in_solids_kernel()
