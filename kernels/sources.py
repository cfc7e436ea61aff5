"""Emitters and sinks: fluid particles taken from inactive slots and handed back to them.

Emission of one layer (or one refill of a box) is a short sequence of launches, all on the
device and all deterministic:

1. :func:`flag_inactive` and an exclusive scan give each inactive slot its rank among them;
   :func:`list_free` lists the free slots in index order.
2. :func:`test_sites`: a lattice site x_s is accepted when no active particle lies within
   ``radius`` (the emitter's clearance, at least half the fluid spacing) of it:
   ``min_j |x_s - x_j| ≥ radius ≥ s/2`` over fluid and solid
   particles (a neighbour-grid query; inactive slots are parked out of the grid or skipped).
3. an exclusive scan of the acceptances numbers the accepted sites e = 0, 1, ...;
   :func:`place_sites_kernel` puts accepted site e into free slot e (while there is one) as a fluid
   particle of mass m = ρ0 s³ at the emitter's velocity, with id ``id_base + emitted + e``;
4. :func:`count_emission` (one thread) adds the placed count and mass to the budget, and the
   accepted sites that found no slot to ``dropped`` (the host warns).

A sink (:func:`retire_kernel`) turns every fluid particle inside it into an inactive slot:
its mass and count go to the budget (float64 atomics of float32 masses: exact sums, so
their order cannot matter) and the slot is cleared (:func:`clear_slot`) to the one state every
inactive slot holds, which is also how the scene's spare slots start (the solid-only fields
only in a scene with solid samples: elsewhere they are empty, kernels/fields.py).
"""

import functools

import warp as wp

from .fields import State
from .neighbours import Ball, CellGrid, ball, grid_loop
from .phase import FLUID, INACTIVE

wp.set_module_options({"enable_backward": False})

EMITTED = wp.constant(0)
"""Index of the emitted particles (counts) / emitted mass (masses) in the budget arrays."""
SUNK = wp.constant(1)
"""Index of the sunk particles / sunk mass."""
DROPPED = wp.constant(2)
"""Index of the accepted sites that found no free slot (counts only)."""
BUDGET_ENTRIES = 3

SINK_BOX = wp.constant(0)
"""A sink between ``a`` (lower) and ``b`` (upper)."""
SINK_HALF_SPACE = wp.constant(1)
"""A sink where (x - a)·b > 0: ``a`` a point of the plane, ``b`` its normal into the sink."""


@wp.func
def clear_slot(state: State, i: int):
    """The fields every particle has, of slot i, set to the inactive state: at the origin, at
    rest, massless, no id (a scene with solid samples clears theirs too,
    :func:`clear_solid_fields`)."""
    zero = wp.vec3(0.0)
    state.phase[i] = INACTIVE
    state.positions[i] = zero
    state.velocities[i] = zero
    state.accelerations[i] = zero
    state.density[i] = 0.0
    state.pressure[i] = 0.0
    state.mass[i] = 0.0
    state.ids[i] = wp.int64(-1)


@wp.func
def clear_solid_fields(state: State, i: int):
    """The solid-only fields of slot i (kernels/fields.py ``SOLIDS``) set to their ``absent``
    values: no object, nothing eroded (``remaining`` 1, as a fresh slot). Compiled in only
    where the scene has solid samples: elsewhere these fields are empty."""
    zero = wp.vec3(0.0)
    state.boundary_mass[i] = 0.0
    state.normals[i] = zero
    state.object_id[i] = -1
    state.critical_stress[i] = 0.0
    state.depth[i] = 0.0
    state.exposed[i] = 0
    state.remaining[i] = 1.0
    state.shear_stress[i] = 0.0
    state.fluid_velocity[i] = zero


@wp.kernel
def flag_inactive(phase: wp.array(dtype=wp.int32), flags: wp.array(dtype=wp.int32)):
    i = wp.tid()
    flags[i] = wp.where(phase[i] == INACTIVE, 1, 0)


@wp.kernel
def list_free(
    flags: wp.array(dtype=wp.int32), rank: wp.array(dtype=wp.int32), free_list: wp.array(dtype=wp.int32)
):
    """free_list[r] = the r-th inactive slot (in index order)."""
    i = wp.tid()
    if flags[i] != 0:
        free_list[rank[i]] = i


@wp.func
def occupied_term(state: State, q: Ball, j: int, n: int) -> int:
    """One more where particle j is active and within the ball."""
    if state.phase[j] != INACTIVE and wp.length_sq(state.positions[j] - q.x) < q.r2:
        return n + 1
    return n


@wp.kernel
def test_sites(
    grid: CellGrid,
    state: State,
    sites: wp.array(dtype=wp.vec3),
    shift: wp.vec3,
    radius: float,
    accept_out: wp.array(dtype=wp.int32),
):
    """accept_out[s] = 1 where no active particle lies within ``radius`` of site s + shift."""
    s = wp.tid()
    x = sites[s] + shift
    n = wp.static(grid_loop(occupied_term))(grid, x, radius, state, ball(x, radius), int(0))
    accept_out[s] = wp.where(n == 0, 1, 0)


@wp.func
def free_count(flags: wp.array(dtype=wp.int32), rank: wp.array(dtype=wp.int32)) -> int:
    """Inactive slots in all (the exclusive scan's last entry plus the last flag)."""
    n = flags.shape[0]
    return rank[n - 1] + flags[n - 1]


@functools.cache
def place_sites_kernel(solids: bool):
    """The emission kernel (``place_sites``, below), clearing the solid-only fields of the
    slots it fills where the scene has solid samples (``solids``)."""

    @wp.kernel(module="unique")
    def place_sites(
        sites: wp.array(dtype=wp.vec3),
        shift: wp.vec3,
        velocity: wp.vec3,
        accept: wp.array(dtype=wp.int32),
        accept_rank: wp.array(dtype=wp.int32),
        flags: wp.array(dtype=wp.int32),
        free_rank: wp.array(dtype=wp.int32),
        free_list: wp.array(dtype=wp.int32),
        mass: float,
        rest_density: float,
        gravity: wp.vec3,
        id_base: wp.int64,
        counts: wp.array(dtype=wp.int64),
        state: State,
    ):
        """Accepted site e becomes a fluid particle in free slot e (while free slots last): at
        rest density, zero pressure, accelerating under gravity (Verlet's a until the next force
        pass), id ``id_base + emitted + e``."""
        s = wp.tid()
        if accept[s] == 0:
            return
        e = accept_rank[s]
        if e >= free_count(flags, free_rank):
            return
        i = free_list[e]
        clear_slot(state, i)  # what a fresh particle shares with a retired one, then its own
        if wp.static(solids):
            clear_solid_fields(state, i)
        state.phase[i] = FLUID
        state.positions[i] = sites[s] + shift
        state.velocities[i] = velocity
        state.accelerations[i] = gravity
        state.density[i] = rest_density
        state.mass[i] = mass
        state.ids[i] = id_base + counts[EMITTED] + wp.int64(e)

    return place_sites


@wp.kernel
def count_emission(
    accept: wp.array(dtype=wp.int32),
    accept_rank: wp.array(dtype=wp.int32),
    flags: wp.array(dtype=wp.int32),
    free_rank: wp.array(dtype=wp.int32),
    mass: float,
    counts: wp.array(dtype=wp.int64),
    masses: wp.array(dtype=wp.float64),
):
    """One thread: placed = min(accepted, free) added to the emitted count and placed × m to
    the emitted mass (an exact float64 product); the rest of the accepted to ``dropped``."""
    last = accept.shape[0] - 1
    accepted = accept_rank[last] + accept[last]
    placed = wp.min(accepted, free_count(flags, free_rank))
    counts[EMITTED] = counts[EMITTED] + wp.int64(placed)
    counts[DROPPED] = counts[DROPPED] + wp.int64(accepted - placed)
    masses[EMITTED] = masses[EMITTED] + wp.float64(placed) * wp.float64(mass)


@wp.func
def in_sink(x: wp.vec3, kind: int, a: wp.vec3, b: wp.vec3) -> bool:
    if kind == SINK_BOX:
        return (
            x[0] >= a[0] and x[1] >= a[1] and x[2] >= a[2] and x[0] <= b[0] and x[1] <= b[1] and x[2] <= b[2]
        )
    return wp.dot(x - a, b) > 0.0


@functools.cache
def retire_kernel(solids: bool):
    """The sink kernel (``retire_in_sinks``, below), clearing the solid-only fields of the
    slots it retires where the scene has solid samples (``solids``): an eroded sample that
    became fluid carries its object and erosion state into the sink."""

    @wp.kernel(module="unique")
    def retire_in_sinks(
        kinds: wp.array(dtype=wp.int32),
        a: wp.array(dtype=wp.vec3),
        b: wp.array(dtype=wp.vec3),
        counts: wp.array(dtype=wp.int64),
        masses: wp.array(dtype=wp.float64),
        state: State,
    ):
        """Fluid particles inside any sink become inactive slots; their count and mass go to the
        budget's ``SUNK`` entries."""
        i = wp.tid()
        if state.phase[i] != FLUID:
            return
        x = state.positions[i]
        for k in range(kinds.shape[0]):
            if in_sink(x, kinds[k], a[k], b[k]):
                wp.atomic_add(counts, SUNK, wp.int64(1))
                wp.atomic_add(masses, SUNK, wp.float64(state.mass[i]))
                clear_slot(state, i)
                if wp.static(solids):
                    clear_solid_fields(state, i)
                return

    return retire_in_sinks
