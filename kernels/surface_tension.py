"""Momentum-conserving surface tension and adhesion: Akinci, Akinci & Teschner 2013,
"Versatile surface tension and adhesion for SPH fluids" (ACM TOG 32(6) 182).

Per fluid pair (i, j) within h, as accelerations (the paper's forces divided by m_i):

* cohesion (eq. 1): ``a = -γ m_j C(|r|) r̂``, with the cohesion kernel C of eq. 2;
* curvature (eq. 4): ``a = -γ w_ij (n_i - n_j)`` with the normals of eq. 3,
  ``n_i = h Σ_j m_j/ρ_j ∇W(r_ij)`` (poly6, this library's density kernel, for the paper's
  W); the paper's weight is m_i, ours ``w_ij = 2 m_j/(m_i + m_j)`` (m_i w_ij is the harmonic mean
  2 m_i m_j/(m_i + m_j), symmetric in i, j): the same for equal masses, and still pairwise
  antisymmetric when an eroded sample of another mass has joined the fluid;
* both scaled by ``K_ij = 2ρ0/(ρ_i + ρ_j)`` (eq. 5), symmetric, which strengthens the force
  where the kernel is truncated (the surface) without breaking the symmetry;
* adhesion to solid samples b (eq. 6): ``a = -β Ψ_b A(|r|) r̂``, the adhesion kernel A of eq. 7
  and Ψ_b the Akinci 2012 boundary mass (``state.boundary_mass``).

Every fluid pair term is antisymmetric (r̂_ji = -r̂_ij, n_j - n_i = -(n_i - n_j)), so the forces
m_i a_i sum to zero: the drop's momentum is conserved to round-off. γ and β come from σ and
the work of adhesion in :mod:`warp_erosion.model.model` (docs/physics.md §12).
"""

import functools

import warp as wp

from .fields import State
from .model import Model
from .neighbours import CellGrid, grid_loop
from .phase import FLUID, SOLID
from .smoothing import PI, grad_w_poly6, pow6, pow9

wp.set_module_options({"enable_backward": False})


@wp.func
def cohesion_kernel(r: float, h: float) -> float:
    """Akinci 2013 eq. 2: ``C(r) = 32/(π h⁹) × {(h - r)³ r³ for h/2 < r ≤ h;
    2 (h - r)³ r³ - h⁶/64 for 0 < r ≤ h/2; 0 otherwise}`` (repulsive below r ≈ 0.2 h)."""
    if not (r <= h) or r <= 0.0:
        return 0.0
    d = h - r
    c = d * d * d * r * r * r
    if 2.0 * r <= h:
        c = 2.0 * c - pow6(h) / 64.0
    return 32.0 / (PI * pow9(h)) * c


@wp.func
def adhesion_kernel(r: float, h: float) -> float:
    """Akinci 2013 eq. 7: ``A(r) = 0.007/h^3.25 (-4r²/h + 6r - 2h)^(1/4)`` for h/2 < r ≤ h, else 0."""
    if not (r <= h) or not (2.0 * r > h):
        return 0.0
    s = wp.max(-4.0 * r * r / h + 6.0 * r - 2.0 * h, 0.0)
    return 0.007 / wp.pow(h, 3.25) * wp.pow(s, 0.25)


@wp.struct
class TensionQuery:
    """What a term knows of fluid particle i."""

    x: wp.vec3
    n: wp.vec3
    rho: float
    mass: float
    i: int
    h: float
    rest_density: float
    cohesion: float
    adhesion: float


@wp.struct
class TensionData:
    state: State
    normals: wp.array(dtype=wp.vec3)


@wp.func
def normal_term(state: State, q: TensionQuery, j: int, n: wp.vec3) -> wp.vec3:
    """A fluid neighbour's part of n_i / h: m_j/ρ_j ∇W_poly6(r_ij)."""
    r = q.x - state.positions[j]
    if not (wp.dot(r, r) < q.h * q.h) or state.phase[j] != FLUID:
        return n
    return n + (state.mass[j] / state.density[j]) * grad_w_poly6(r, q.h)


@wp.kernel
def compute_akinci_normals(model: Model, grid: CellGrid, state: State, normals_out: wp.array(dtype=wp.vec3)):
    """Akinci 2013 eq. 3: ``n_i = h Σ_j m_j/ρ_j ∇W(r_ij)`` over fluid neighbours (0 for other
    phases). ``|n_i|`` is ≈ 0 inside the fluid and of order 1 at its surface; ∇W(x_i - x_j)
    points from i towards j, so n_i points into the fluid, as the colour-field gradient does."""
    i = grid.order[wp.tid()]
    if state.phase[i] != FLUID:
        normals_out[i] = wp.vec3(0.0)
        return
    q = TensionQuery()
    q.x = state.positions[i]
    q.h = model.smoothing_length
    n = wp.static(grid_loop(normal_term))(grid, q.x, q.h, state, q, wp.vec3(0.0))
    normals_out[i] = q.h * n


@functools.cache
def tension_term(with_adhesion: bool):
    """The pair term of the Akinci loop: fluid j ≠ i (cohesion + curvature, eq. 5) and, with
    adhesion, solid samples (eq. 6)."""

    @wp.func
    def term(data: TensionData, q: TensionQuery, j: int, a: wp.vec3) -> wp.vec3:
        if j == q.i:
            return a
        r = q.x - data.state.positions[j]
        d = wp.length(r)
        if not (d < q.h):
            return a
        phase_j = data.state.phase[j]
        out = a
        if phase_j == FLUID:
            m_j = data.state.mass[j]
            k_ij = 2.0 * q.rest_density / (q.rho + data.state.density[j])
            pair = (2.0 * m_j / (q.mass + m_j)) * (q.n - data.normals[j])
            if d > 1.0e-12 * q.h:  # coincident pair: no direction, no cohesion
                pair += (m_j * cohesion_kernel(d, q.h) / d) * r
            out -= (q.cohesion * k_ij) * pair
        if wp.static(with_adhesion):
            if phase_j == SOLID and d > 1.0e-12 * q.h:
                out -= (q.adhesion * data.state.boundary_mass[j] * adhesion_kernel(d, q.h) / d) * r
        return out

    return term


@functools.cache
def akinci_tension_kernel(with_adhesion: bool):
    """Kernel adding the Akinci 2013 surface-tension (and adhesion) acceleration of each fluid
    particle to ``accelerations_out``; reads the normals of :func:`compute_akinci_normals`."""
    loop = grid_loop(tension_term(with_adhesion))

    @wp.kernel(module="unique")
    def add_akinci_tension(
        model: Model,
        grid: CellGrid,
        state: State,
        normals: wp.array(dtype=wp.vec3),
        accelerations_out: wp.array(dtype=wp.vec3),
    ):
        i = grid.order[wp.tid()]
        if state.phase[i] != FLUID:
            return
        q = TensionQuery()
        q.x = state.positions[i]
        q.n = normals[i]
        q.rho = state.density[i]
        q.mass = state.mass[i]
        q.i = i
        q.h = model.smoothing_length
        q.rest_density = model.rest_density
        q.cohesion = model.cohesion
        q.adhesion = model.adhesion
        data = TensionData()
        data.state = state
        data.normals = normals
        a = wp.static(loop)(grid, q.x, q.h, data, q, wp.vec3(0.0))
        accelerations_out[i] = accelerations_out[i] + a

    return add_akinci_tension
