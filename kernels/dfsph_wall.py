"""What the walls do to the constant-density solve's prediction beyond its linear terms, evaluated
where the next position update puts the particles (kernels/dfsph_iterate.py's
:func:`~.dfsph_iterate.predict_kernel`; issue 18 for the last two parts).

**Own images.** A fluid particle within h of a wall sees its own mirror images (the wall's fluid
ghosts): their part of θ_i is ``V_i Σ_m W(x_i − x_i^m)``, the image ``x_i^m`` at twice the wall
distance d, approaching at twice the normal speed. The linear prediction ``θ_i + Δt Dθ_i/Dt``
carries it to first order in Δt only, and at an impact (d falling 0.1 h a step, DFSPH's CFL
length) the cubic spline's curvature at the image's q = 2d/h ≈ 0.5 makes the realised own-image
density ~25% larger than its linear change; then the position update's wall projection
(dfsph_step.advect_kernel, the box inset by ``margin``) moves a particle that would cross it to
the margin, which the linear prediction does not know either. The density solve therefore predicts

    θ*_i = θ_i + Δt Dθ_i/Dt − Δt D_own + V_i [Σ_m W(x*_i − x*_i^m) − Σ_m W(x_i − x_i^m)],

``D_own = V_i Σ_m (v_i − R_m v_i)·∇W(x_i − x_i^m)`` the own images' linear part of Dθ_i/Dt and
``x*_i`` = the wall projection of ``x_i + Δt v_i``: exactly the own-image density the next
density pass sums.

**Realised velocities.** The projection stops the neighbours too: a particle on the inset plane
whose velocity points into the wall does not move, though its velocity keeps the normal part
(the solve, relieving a compressed neighbour, pushes it toward the wall again). Every velocity in
the prediction is therefore the one the position update realises (:func:`realised_velocity`),
``ṽ_j = (P(x_j + Δt v_j) − x_j)/Δt``, P the projection onto the inset box. Measured on the
0.02 m dam break (cfl 0.4, CPU): its worst particle (1.24%, predicted 0.39%) sat beside a
neighbour on the back wall's inset plane moving into the wall at 0.52 m/s; the linear term of
that one pair read −1.40% of θ_i, the realised change −0.61% (docs/accuracy.md).

**Neighbours' images** (:func:`neighbour_image_term`): a neighbour's wall image approaches i at
the sum of their normal speeds, so at an impact its term has the own image's curvature: the small
dam break of the stability study read 1.15% where the solve had predicted 0 (a front particle
0.015 m from the right wall at 2.3 m/s, two neighbours' terms, their images' mostly, adding 2.7%
beyond the linear ones). They are summed exactly at x* too, once per solve, at its first prediction after the warm
start (the velocity changes of its later iterations change them to second order only), and held.
"""

import functools

import warp as wp

from .boundary import near_wall_mask, near_wall_planes, reflect_position, reflect_velocity
from .integrate import wall_projection
from .model import Packed
from .phase import FLUID
from .smoothing import cubic_value_gradient, w_cubic

wp.set_module_options({"enable_backward": False})


@wp.func
def own_images(x: wp.vec3, v: wp.vec3, h: float, mask: int, planes: wp.vec3) -> wp.vec2:
    """(Σ_m W(x − x^m), Σ_m (v − R_m v)·∇W(x − x^m)) over the particle's own wall images m of
    the walls in ``mask`` (edges and corners included), per unit volume."""
    out = wp.vec2(0.0)
    if mask == 0:
        return out
    for m in range(1, 8):
        if (m & mask) == m:
            r = x - reflect_position(x, m, planes)
            if wp.dot(r, r) < h * h:
                wg = cubic_value_gradient(r, h)
                grad = wp.vec3(wg[0], wg[1], wg[2])
                out = out + wp.vec2(wg[3], wp.dot(v - reflect_velocity(v, m), grad))
    return out


@functools.cache
def realised_velocity(floor_only: bool, walled: int = 0b111):
    """``moved(x, v, dt, lower, upper) -> vec3``: ``(P(x + Δt v) − x)/Δt``, P the position
    update's wall projection onto the box [lower, upper] (the domain inset by the margin), the
    velocity the next position update realises (``v`` itself where it crosses no wall; ``v``
    where ``dt`` ≤ 0)."""
    project = wall_projection(floor_only, walled)

    @wp.func
    def moved(x: wp.vec3, v: wp.vec3, dt: float, lower: wp.vec3, upper: wp.vec3) -> wp.vec3:
        if not (dt > 0.0):
            return v
        y = x + dt * v
        p = project(y, v, lower, upper, 0.0)
        out = v
        for a in range(3):
            if p.x[a] != y[a]:  # stopped on this axis: the displacement to the plane
                out[a] = (p.x[a] - x[a]) / dt
        return out

    return moved


@functools.cache
def own_image_correction(floor_only: bool, walled: int = 0b111):
    """``correction(x, v, volume, h, dt, lower, upper, margin, restitution) -> float``: what
    the own images add to θ*_i beyond the linear prediction (module docstring), 0 away from
    the walls. ``lower``/``upper`` the box, ``margin`` the position update's inset [m];
    ``walled``: the axes that may have walls (:func:`~.boundary.walled_axes` of a periodic box)."""
    project = wall_projection(floor_only, walled)
    flag = 1 if floor_only else 0

    @wp.func
    def correction(
        x: wp.vec3,
        v: wp.vec3,
        volume: float,
        h: float,
        dt: float,
        lower: wp.vec3,
        upper: wp.vec3,
        margin: float,
        restitution: float,
    ) -> float:
        now = own_images(
            x,
            v,
            h,
            near_wall_mask(x, lower, upper, h, flag) & walled,
            near_wall_planes(x, lower, upper, flag),
        )
        inset = wp.vec3(margin)
        moved = project(x + dt * v, v, lower + inset, upper - inset, restitution)
        x_next = moved.x
        mask_next = near_wall_mask(x_next, lower, upper, h, flag) & walled
        after = own_images(x_next, v, h, mask_next, near_wall_planes(x_next, lower, upper, flag))
        return volume * (after[0] - now[0] - dt * now[1])

    return correction


@wp.struct
class ImageQuery:
    """Particle i of :func:`neighbour_image_term`: now (x, its near walls and their planes) and
    where the next position update puts it (x_next, the walls within h there), its realised
    velocity, and every slot's."""

    x: wp.vec3
    v: wp.vec3
    mask: int
    planes: wp.vec3
    x_next: wp.vec3
    mask_next: int
    slot: int
    h: float
    dt: float
    inv_rest_density: float
    realised: wp.array(dtype=wp.vec3)
    """ṽ of every slot (``Solve.realised``)."""


@functools.cache
def neighbour_image_term(floor_only: bool, walled: int = 0b111):
    """Pair term of what the wall images of i's neighbours add to θ*_i beyond the linear
    prediction: ``V_j [Σ_m W(x*_i − x*_j^m') − Σ_m W(x_i − x_j^m) − Δt Σ_m (ṽ_i − R_m ṽ_j)·∇W(x_i − x_j^m)]``,
    m over the images across the walls near x_i (m ≥ 1), m' those of the walls within h of x*_i,
    reflected across the same planes as at x_i, x* = x + Δt ṽ (ṽ of ``q.realised``,
    :func:`realised_velocity`; a solid sample at rest), for the neighbours j ≠ i within h.

    The planes stay those of x_i (``q.planes``): in a channel narrower than
    2h a particle crossing its middle switches the density pass's images from one wall to the
    other (boundary.near_wall_planes takes the nearer), a jump of the discretisation that the
    solve should not chase. Measured (hydrostatic column 0.02 m, 3 layers deep between walls 0.06 m
    apart, CPU): with the planes of x*_i its interior max |ρ/ρ0 − 1| read 0.82% (a particle near
    the surface, pushed off the middle), with those of x_i 0.18% (0.16% without this term)."""

    @wp.func
    def term(packed: Packed, q: ImageQuery, j: int, acc: float) -> float:
        if j == q.slot:
            return acc
        p4 = packed.points[j]
        x_j = wp.vec3(p4[0], p4[1], p4[2])
        h2 = q.h * q.h
        d = q.x - x_j
        if not (wp.dot(d, d) < h2):
            return acc
        v_j = wp.vec3(0.0)
        if int(packed.motion[j][3]) == FLUID:
            v_j = q.realised[j]
        x_j_next = x_j + q.dt * v_j
        total = float(0.0)
        for m in range(1, 8):
            if (m & q.mask) == m:
                r = q.x - reflect_position(x_j, m, q.planes)
                if wp.dot(r, r) < h2:
                    wg = cubic_value_gradient(r, q.h)
                    grad = wp.vec3(wg[0], wg[1], wg[2])
                    total = total - wg[3] - q.dt * wp.dot(q.v - reflect_velocity(v_j, m), grad)
            if (m & q.mask_next) == m:
                r = q.x_next - reflect_position(x_j_next, m, q.planes)
                total = total + w_cubic(wp.dot(r, r), q.h)
        return acc + p4[3] * q.inv_rest_density * total

    return term
