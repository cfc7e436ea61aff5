"""Surface meshes of particle sets: the smoothed colour field on a grid, and what the mesh needs.

Device side only; the host (grid sizing, marching cubes, mesh smoothing loops) lives in
:mod:`warp_erosion.surface`. The field is the one splashsurf reconstructs from (Löschner et al.,
splashsurf; the colour field of Müller et al. 2003 §4.4 normalised per particle, as in
Yu & Turk 2013 §3 before their anisotropic kernels), summed over a set of particles, each with a
weight w_j (1 for fluid, ``remaining`` for a solid's samples, 0 outside the set)::

    n_j   = Σ_{k in set} W(|x_j - x_k|, R)              number density of particle j
    φ(x)  = Σ_{j in set} w_j / n_j · W(|x - x_j|, R)    ≈ 1 inside the set, 0 away from it

so that φ is ≈ 1 in the bulk whatever the spacing, ≈ ½ on a flat surface layer, and a solid's
field sinks where its samples erode (w_j → 0). W is the cubic B-spline (Monaghan 1992,
eq. 2.6 with support R = 2 h_M): with q = 2 r / R,

    W(r, R) = 8 / (π R³) · (1 - 3/2 q² + 3/4 q³)   for q < 1,
              8 / (π R³) · 1/4 (2 - q)³            for 1 ≤ q < 2,     0 beyond.

The field is stored negated (−φ) on a node grid: Warp's marching cubes orients its triangles
outward around the region *below* the threshold, as for a signed distance, so the threshold −iso
gives outward-facing triangles around {φ > iso}. Vertex normals are −∇φ / |∇φ| (the SPH colour
normal, Müller et al. 2003 eq. 15), summed exactly at each vertex rather than differenced on
the grid. Every sum goes through the project's neighbour loop (kernels/neighbours.py) over a
neighbour grid of the particles, so it is deterministic: no atomics but the bounds'
min/max, which commute.
"""

import warp as wp

from .neighbours import Ball, CellGrid, ball, grid_loop

wp.set_module_options({"enable_backward": False})

KIND_FLUID = wp.constant(0)
KIND_SOLID = wp.constant(1)


@wp.struct
class SurfaceData:
    """A weighted particle set and its kernel (the ``data`` of the terms below)."""

    positions: wp.array(dtype=wp.vec3)
    """Every particle's position [m] (the neighbour grid's)."""
    weights: wp.array(dtype=float)
    """w_j: > 0 for the particles of the set, 0 for the rest."""
    scale: wp.array(dtype=float)
    """w_j / n_j (0 outside the set), from :func:`particle_scale`."""
    radius: float
    """Kernel support R [m]."""


@wp.func
def spline(r: float, radius: float) -> float:
    """The cubic B-spline W(r, R) of support R (module docstring)."""
    q = 2.0 * r / radius
    sigma = 8.0 / (wp.pi * radius * radius * radius)
    if q < 1.0:
        return sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return sigma * 0.25 * t * t * t
    return 0.0


@wp.func
def spline_slope(r: float, radius: float) -> float:
    """dW/dr of :func:`spline`."""
    q = 2.0 * r / radius
    sigma = 8.0 / (wp.pi * radius * radius * radius)
    dq = 2.0 / radius
    if q < 1.0:
        return sigma * dq * (-3.0 * q + 2.25 * q * q)
    if q < 2.0:
        t = 2.0 - q
        return -sigma * dq * 0.75 * t * t
    return 0.0


@wp.func
def density_term(data: SurfaceData, query: Ball, j: int, acc: float) -> float:
    """n_i: W to every particle of the set within R (itself included)."""
    if data.weights[j] > 0.0:
        r2 = wp.length_sq(data.positions[j] - query.x)
        if r2 < query.r2:
            return acc + spline(wp.sqrt(r2), data.radius)
    return acc


@wp.func
def colour_term(data: SurfaceData, query: Ball, j: int, acc: float) -> float:
    """φ(x): w_j / n_j W(|x - x_j|)."""
    s = data.scale[j]
    if s > 0.0:
        r2 = wp.length_sq(data.positions[j] - query.x)
        if r2 < query.r2:
            return acc + s * spline(wp.sqrt(r2), data.radius)
    return acc


@wp.func
def gradient_term(data: SurfaceData, query: Ball, j: int, acc: wp.vec3) -> wp.vec3:
    """∇φ(x): w_j / n_j W'(r) (x - x_j) / r."""
    s = data.scale[j]
    if s > 0.0:
        d = query.x - data.positions[j]
        r2 = wp.length_sq(d)
        if r2 < query.r2 and r2 > 0.0:
            r = wp.sqrt(r2)
            return acc + d * (s * spline_slope(r, data.radius) / r)
    return acc


@wp.kernel
def select_set(
    kind: int,
    object_index: int,
    positions_in: wp.array(dtype=wp.vec3),
    phase_in: wp.array(dtype=wp.int32),
    object_id_in: wp.array(dtype=wp.int32),
    remaining_in: wp.array(dtype=float),
    # Out: w_i, and (min x, min y, min z, -max x, -max y, -max z) of the set (filled with +inf
    # before), and the number in the set.
    weights_out: wp.array(dtype=float),
    bounds_out: wp.array(dtype=float),
    count_out: wp.array(dtype=wp.int32),
):
    """The set of a surface: fluid particles (w = 1) or one solid object's attached samples
    (w = ``remaining`` clamped to [0, 1]; a sample used up to 0 leaves the set)."""
    i = wp.tid()
    w = float(0.0)
    if kind == KIND_FLUID:
        if phase_in[i] == 0:
            w = 1.0
    elif phase_in[i] == 1 and object_id_in[i] == object_index:
        w = wp.clamp(remaining_in[i], 0.0, 1.0)
    x = positions_in[i]
    if not (wp.abs(x[0]) + wp.abs(x[1]) + wp.abs(x[2]) < 1.0e30):  # NaN or far away: left out
        w = 0.0
    weights_out[i] = w
    if w > 0.0:
        wp.atomic_add(count_out, 0, 1)
        for a in range(3):
            wp.atomic_min(bounds_out, a, x[a])
            wp.atomic_min(bounds_out, 3 + a, -x[a])


@wp.kernel
def particle_scale(
    grid: CellGrid,
    data: SurfaceData,
    # Out: w_i / n_i (0 outside the set).
    scale_out: wp.array(dtype=float),
):
    """n_i of each particle of the set (launched over the grid's sorted slots)."""
    i = grid.order[wp.tid()]
    w = data.weights[i]
    s = float(0.0)
    if w > 0.0:
        x = data.positions[i]
        n = wp.static(grid_loop(density_term))(grid, x, data.radius, data, ball(x, data.radius), float(0.0))
        s = w / n  # n ≥ W(0) > 0: the particle itself
    scale_out[i] = s


@wp.kernel
def node_field(
    grid: CellGrid,
    data: SurfaceData,
    lower: wp.vec3,
    cell: float,
    # Out: −φ at each node (the marching cubes' sign, module docstring).
    field_out: wp.array3d(dtype=float),
):
    """φ at node (i, j, k) = ``lower`` + cell · (i, j, k)."""
    i, j, k = wp.tid()
    x = lower + cell * wp.vec3(float(i), float(j), float(k))
    phi = wp.static(grid_loop(colour_term))(grid, x, data.radius, data, ball(x, data.radius), float(0.0))
    field_out[i, j, k] = -phi


@wp.kernel
def point_field(
    grid: CellGrid,
    data: SurfaceData,
    points_in: wp.array(dtype=wp.vec3),
    # Out: φ at each point.
    field_out: wp.array(dtype=float),
):
    """φ at arbitrary points (tests, diagnostics)."""
    t = wp.tid()
    x = points_in[t]
    field_out[t] = wp.static(grid_loop(colour_term))(
        grid, x, data.radius, data, ball(x, data.radius), float(0.0)
    )


@wp.kernel
def vertex_normals(
    grid: CellGrid,
    data: SurfaceData,
    vertices_in: wp.array(dtype=wp.vec3),
    # Out: the unit outward normal −∇φ/|∇φ| at each vertex ((0, 0, 0) where ∇φ = 0).
    normals_out: wp.array(dtype=wp.vec3),
):
    t = wp.tid()
    x = vertices_in[t]
    g = wp.static(grid_loop(gradient_term))(grid, x, data.radius, data, ball(x, data.radius), wp.vec3(0.0))
    length = wp.length(g)
    n = wp.vec3(0.0)
    if length > 0.0:
        n = -g / length
    normals_out[t] = n


@wp.kernel
def edge_sums(
    vertices_in: wp.array(dtype=wp.vec3),
    faces_in: wp.array(dtype=wp.int32),
    # In/out (zeroed before): Σ of the edge neighbours of each vertex, and how many.
    sums_out: wp.array(dtype=wp.vec3),
    counts_out: wp.array(dtype=float),
):
    """Umbrella operator, first half: each triangle adds its edges' far ends to both ends (an
    interior edge is seen from its two triangles, which doubles every weight alike)."""
    f = wp.tid()
    for e in range(3):
        a = faces_in[3 * f + e]
        b = faces_in[3 * f + (e + 1) % 3]
        wp.atomic_add(sums_out, a, vertices_in[b])
        wp.atomic_add(sums_out, b, vertices_in[a])
        wp.atomic_add(counts_out, a, 1.0)
        wp.atomic_add(counts_out, b, 1.0)


@wp.kernel
def umbrella_step(
    factor: float,
    sums_in: wp.array(dtype=wp.vec3),
    counts_in: wp.array(dtype=float),
    vertices_in: wp.array(dtype=wp.vec3),
    # Out: x + factor · (mean of the neighbours − x).
    vertices_out: wp.array(dtype=wp.vec3),
):
    """Umbrella operator, second half (Taubin 1995: λ > 0 smooths, μ < 0 undoes the shrinkage)."""
    v = wp.tid()
    x = vertices_in[v]
    c = counts_in[v]
    if c > 0.0:
        x = x + factor * (sums_in[v] / c - x)
    vertices_out[v] = x
