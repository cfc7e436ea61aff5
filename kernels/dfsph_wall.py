"""The constant-density solve's prediction of a particle's own wall images, evaluated where the
next position update puts the particle (kernels/dfsph_iterate.py's :func:`~.dfsph_iterate.predict_kernel`).

A fluid particle within h of a wall sees its own mirror images (the wall's fluid ghosts): their
part of θ_i is ``V_i Σ_m W(x_i − x_i^m)``, the image ``x_i^m`` at twice the wall distance d,
approaching at twice the normal speed. The linear prediction ``θ_i + Δt Dθ_i/Dt`` carries it to
first order in Δt only, and at an impact (d falling 0.1 h a step, DFSPH's CFL length) the cubic
spline's curvature at the image's q = 2d/h ≈ 0.5 makes the realised own-image density ~25%
larger than its linear change; then the position update's wall projection (dfsph_step.advect_kernel,
the box inset by ``margin``) moves a particle that would cross it to the margin, which the linear
prediction does not know either. The density solve therefore predicts

    θ*_i = θ_i + Δt Dθ_i/Dt − Δt D_own + V_i [Σ_m W(x*_i − x*_i^m) − Σ_m W(x_i − x_i^m)],

``D_own = V_i Σ_m (v_i − R_m v_i)·∇W(x_i − x_i^m)`` the own images' linear part of Dθ_i/Dt and
``x*_i`` = the wall projection of ``x_i + Δt v_i``: exactly the own-image density the next
density pass sums (the other neighbours stay linear; their images move with them).

The projection stops the neighbours too: a particle on the inset plane whose velocity points into
the wall does not move along it, though its velocity keeps the normal part (the solve pushes it
there again every step). The prediction therefore reads every fluid particle's velocity as the
position update realises it (:func:`realised_velocity`), ``ṽ_j = (P(x_j + Δt v_j) − x_j)/Δt``,
P the projection onto the inset box: the first-order change of the next density pass's θ_i, up
to the curvature of W. Measured on the 0.02 m dam break (cfl 0.4, CPU): its worst particle
(1.24%, predicted 0.39%) sat beside a neighbour on the back wall's inset plane moving into the wall
at 0.52 m/s; the linear term of that one pair read −1.40% of θ_i, the realised −0.61%
(docs/accuracy.md, issue 18).
"""

import functools

import warp as wp

from .boundary import near_wall_mask, near_wall_planes, reflect_position, reflect_velocity
from .integrate import wall_projection
from .smoothing import cubic_value_gradient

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
