"""Boundaries: box/floor walls by ghost particles, and Akinci (2012) boundary volumes of solids.

Walls are planes of the domain box. Each fluid particle j within h of a wall has a ghost, its
mirror image across that wall, with the same mass, density and pressure and its normal
velocity reversed (free slip) (Colagrossi & Landrini 2003). Near an edge or a corner the images
across two and three walls are added too (the method of images for perpendicular planes);
with single reflections only, a fluid touching several walls gained energy and blew up
(measured: a box full of fluid with 5 cm/s random velocities reached 14 m/s in 0.35 s), while
a fluid on the floor alone stayed stable. A particle near a wall therefore
sees a full kernel: the first lattice layer, half a spacing from the wall, starts at exactly the
interior density, and a particle pressed against the wall meets its own ghost, whose pressure
pushes it back ever harder as it comes closer. The mirror of j is never closer to i than j
itself, so the ghosts that matter are found among i's ordinary grid neighbours: walls cost
no extra particles and no extra query.

We tried first a rest-density continuum behind each wall (closed-form integrals of the poly6
kernel and spiky gradient over a half-space). It is exact at the start but gives no firm wall:
as a particle nears the wall the continuum adds density only as fast as the fluid side loses it,
so a resting column's bottom layer sinks onto the floor and rebounds, and a fluid at rest in a
box boiled at ~2 m/s mean speed (measured). Ghosts fixed it.

The paper's walls (position projection with restitution, in the Verlet position kernel of
integrate.py) stay as a backstop so that no particle
ever leaves the box.
"""

import functools
from typing import Any

import warp as wp

from .fields import State
from .model import Model
from .neighbours import NOT_PERIODIC, CellGrid, grid_loop
from .phase import SOLID
from .smoothing import w_poly6

wp.set_module_options({"enable_backward": False})


def wall_mode(walls: str) -> tuple[bool, bool]:
    """(with walls, floor only) for ``[domain].walls``."""
    return {"box": (True, False), "floor": (True, True), "none": (False, False)}[walls]


def walled_axes(periodic: tuple[bool, bool, bool]) -> int:
    """Bit a set for each axis that may have walls: the axes that are not periodic. Kernels
    compiled for a periodic box AND the near-wall mask with it (no ghosts across a seam)."""
    return sum(1 << a for a in range(3) if not periodic[a])


@wp.func
def near_wall_mask(x: wp.vec3, lower: wp.vec3, upper: wp.vec3, h: float, floor_only: int) -> int:
    """Bit a set when x lies within h of a wall normal to axis a (the floor only, if asked)."""
    mask = int(0)
    for a in range(3):
        near = x[a] - lower[a] < h
        if floor_only == 0:
            near = near or upper[a] - x[a] < h
        elif a != 1:
            near = False
        if near:
            mask = mask | (1 << a)
    return mask


@wp.func
def near_wall_planes(x: wp.vec3, lower: wp.vec3, upper: wp.vec3, floor_only: int) -> wp.vec3:
    """Coordinate of the nearer wall plane on each axis (the floor on y, if floor only)."""
    planes = lower
    if floor_only == 0:
        for a in range(3):
            if upper[a] - x[a] < x[a] - lower[a]:
                planes[a] = upper[a]
    return planes


@wp.func
def reflect_position(x: wp.vec3, mask: int, planes: wp.vec3) -> wp.vec3:
    """Image of x across the wall planes of the axes in ``mask`` (1, 2 or 3 reflections)."""
    g = x
    for a in range(3):
        if (mask >> a) & 1 == 1:
            g[a] = 2.0 * planes[a] - x[a]
    return g


@wp.func
def reflect_velocity(v: wp.vec3, mask: int) -> wp.vec3:
    """Free-slip ghost velocity: components normal to the reflecting walls reversed."""
    g = v
    for a in range(3):
        if (mask >> a) & 1 == 1:
            g[a] = -v[a]
    return g


@functools.cache
def wall_image_loop(term):
    """``loop(x_j, mask, planes, first, end, data, query, acc) -> acc``: ``acc = term(data,
    query, image, m, acc)`` for each combination ``m`` in ``first … end-1`` of the walls in
    ``mask`` (bit a: the wall normal to axis a), ``image`` the reflection of ``x_j`` across
    them (m = 0 is x_j itself). ``end`` = 1 skips the loop, 8 covers edges and corners."""

    @wp.func
    def loop(x_j: wp.vec3, mask: int, planes: wp.vec3, first: int, end: int, data: Any, query: Any, acc: Any):
        total = acc
        for m in range(first, end):
            if (m & mask) == m:
                total = wp.static(term)(data, query, reflect_position(x_j, m, planes), m, total)
        return total

    return loop


@wp.struct
class SolidQuery:
    x: wp.vec3
    h: float


@wp.func
def solid_kernel_sum(state: State, query: SolidQuery, j: int, s: float) -> float:
    if state.phase[j] == SOLID:
        return s + w_poly6(wp.length_sq(query.x - state.positions[j]), query.h)
    return s


@functools.cache
def boundary_mass_kernel(periodic: tuple[bool, bool, bool] = NOT_PERIODIC):
    """:data:`compute_boundary_mass`, summing the periodic images along the flagged axes."""
    loop = grid_loop(solid_kernel_sum, periodic=periodic)

    @wp.kernel(module="unique")
    def compute_boundary_mass(model: Model, grid: CellGrid, state: State):
        """Boundary mass Ψ_b that each solid sample lends the fluid's density and pressure.

        A single layer of surface samples (``akinci = 1``) uses Akinci et al. 2012:
        ``V_b = 1 / Σ_k W(r_bk)`` over solid neighbours (self included), ``Ψ_b = ρ0 V_b``: a sample in
        a sparse patch stands for more wall, so one layer seals the fluid like a thick wall would.
        A volume-sampled solid (``akinci = 0``) already has its layers beneath; Akinci's formula would
        count the missing half-space above its outer layer as wall (measured: the first fluid layer
        on a volume-sampled slab started 4.5% over ρ0 and boiled), so its samples lend the mass of
        the fluid lattice they replace, ``Ψ_b = m_b``: the solid is frozen fluid.
        """
        i = grid.order[wp.tid()]
        if state.phase[i] != SOLID:
            state.boundary_mass[i] = 0.0
            return
        if model.akinci[state.object_id[i]] == 0:
            state.boundary_mass[i] = state.mass[i]
            return
        q = SolidQuery()
        q.x = state.positions[i]
        q.h = model.smoothing_length
        s = wp.static(loop)(grid, q.x, q.h, state, q, float(0.0))
        state.boundary_mass[i] = model.rest_density / s

    return compute_boundary_mass


compute_boundary_mass = boundary_mass_kernel()
