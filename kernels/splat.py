"""Point splatting: visibility, attribute blending and deferred Phong shading of surface splats.

The three passes follow Botsch, Hornung, Zwicker & Kobbelt 2005, "High-quality surface splatting on
today's GPUs" (§3), here as Warp kernels instead of GPU raster passes:

1. :func:`splat_visibility` — one thread per splat walks its screen-space bounding box, intersects
   each pixel's view ray with the splat's disc and writes the hit depth, pushed back by
   ``depth_epsilon * radius``, into a depth image with ``wp.atomic_min``.
2. :func:`splat_accumulate` — the same walk; a fragment no deeper than that front depth (so within
   ε of the nearest surface) adds ``w * colour``, ``w * normal`` and ``w`` to the pixel, with the
   truncated Gaussian ``w = exp(-falloff * ρ²)`` of its distance ρ from the disc centre (in radii).
3. :func:`splat_shade` — one thread per pixel divides by ``Σw``, normalises the normal and applies
   Phong shading with directional lights; pixels no splat reached get the background.

A splat is a disc tangent to the surface (centre, unit normal, radius); the seed paper (§4) projects a
fragment onto the splat plane, p* = p - n ((p - c)·n) (the paper misprints the bracket), and keeps it
when |p* - c| ≤ r. Intersecting the pixel's view ray with the plane is the same test and also gives
the depth. Splats flagged *facing* (interior fluid, or anything without a normal) are discs turned
towards the eye and shaded as spheres (the normal of a sphere of the splat's radius under the pixel).

The pass-2 sums are fixed point in ``int32`` (:data:`ACCUM_SCALE` units per unit weight): integer
``atomic_add`` is associative, so an image is bit-identical from run to run on CUDA too, where float
atomics would add in thread order. ``wp.config.deterministic`` would give the same at the cost of
recording and sorting every atomic.

Also here: the splat radius from local spacing (k nearest neighbours in a ``wp.HashGrid``), colour-field
normals of fluid particles, and the mesh ray cast used as the reference silhouette for hole metrics.

Camera convention for every kernel (a :class:`PinholeView`): ``eye`` and an orthonormal ``right``, ``up``, ``forward`` basis;
pixel (i, j) (column, row; row 0 at the top) has the view ray
``forward + ((i + 0.5 - W/2) right + (H/2 - j - 0.5) up) / focal`` with ``focal`` in pixels. Its
forward component is 1, so the ray parameter of a hit is its view depth.
"""

import warp as wp

from .neighbours import hash_grid_loop
from .phase import FLUID
from .smoothing import grad_w_poly6, w_poly6

wp.set_module_options({"enable_backward": False})

ACCUM_SCALE = wp.constant(65536.0)
"""Fixed-point units per unit weight in the pass-2 sums: 2^-16 resolution, 32,768 full-weight
fragments per pixel before an ``int32`` channel overflows."""

ACCUM_CHANNELS = wp.constant(8)
"""Pass-2 channels per pixel: Σw·colour (3), Σw·normal (3), Σw (1), one pad to 32 bytes per pixel."""

KNN_MAX = wp.constant(16)
"""Largest k the nearest-neighbour radius kernel keeps (its insertion list is this long)."""

_knn_list = wp.types.vector(length=16, dtype=wp.float32)


@wp.struct
class PinholeView:
    """A pinhole camera as the kernels see it (``warp_erosion.render.Camera``, in world space)."""

    eye: wp.vec3
    right: wp.vec3
    up: wp.vec3
    forward: wp.vec3
    focal: float
    """Focal length [pixels]."""
    width: int
    height: int
    near: float
    """Nearest depth drawn [m]."""


@wp.func
def pixel_ray(i: int, j: int, view: PinholeView) -> wp.vec3:
    """View ray through the centre of pixel (i, j), scaled so that its forward component is 1."""
    sx = (float(i) + 0.5 - 0.5 * float(view.width)) / view.focal
    sy = (0.5 * float(view.height) - float(j) - 0.5) / view.focal
    return view.forward + sx * view.right + sy * view.up


@wp.func
def ray_disc_hit(eye: wp.vec3, ray: wp.vec3, centre: wp.vec3, normal: wp.vec3, radius: float) -> wp.vec2:
    """Ray parameter t (the view depth for a :func:`pixel_ray`) and ρ² = |hit - centre|² / r².

    ρ² > 1 means the ray misses the disc; an edge-on disc reports a miss.
    """
    denom = wp.dot(ray, normal)
    if wp.abs(denom) < 1.0e-12:
        return wp.vec2(-1.0, 2.0)
    t = wp.dot(centre - eye, normal) / denom
    hit = eye + t * ray
    return wp.vec2(t, wp.length_sq(hit - centre) / (radius * radius))


@wp.func
def _tangent_slopes(x: float, z: float, radius: float) -> wp.vec2:
    """Slopes x/z of the two lines through the eye tangent to a circle (x, z, radius), z > radius."""
    denom = z * z - radius * radius
    root = radius * wp.sqrt(x * x + denom)
    return wp.vec2((x * z - root) / denom, (x * z + root) / denom)


@wp.func
def sphere_screen_bounds(view: PinholeView, centre: wp.vec3, radius: float) -> wp.vec4i:
    """Pixels (i0, i1, j0, j1), inclusive, whose centres lie in the exact perspective outline of the
    sphere that bounds a splat. Empty (i0 > i1) when off screen or closer than ``near``."""
    rel = centre - view.eye
    cz = wp.dot(rel, view.forward)
    if cz - radius < view.near:
        return wp.vec4i(1, 0, 1, 0)
    mx = _tangent_slopes(wp.dot(rel, view.right), cz, radius)
    my = _tangent_slopes(wp.dot(rel, view.up), cz, radius)
    width = view.width
    height = view.height
    focal = view.focal
    hw = 0.5 * float(width)
    hh = 0.5 * float(height)
    # Clamp in float before converting so a huge splat cannot overflow the int conversion.
    lo = -1.0
    hi_x = float(width)
    hi_y = float(height)
    i0 = int(wp.ceil(wp.clamp(hw + mx[0] * focal - 0.5, lo, hi_x)))
    i1 = int(wp.floor(wp.clamp(hw + mx[1] * focal - 0.5, lo, hi_x)))
    j0 = int(wp.ceil(wp.clamp(hh - my[1] * focal - 0.5, lo, hi_y)))
    j1 = int(wp.floor(wp.clamp(hh - my[0] * focal - 0.5, lo, hi_y)))
    return wp.vec4i(wp.max(i0, 0), wp.min(i1, width - 1), wp.max(j0, 0), wp.min(j1, height - 1))


@wp.func
def splat_disc_normal(centre: wp.vec3, normal: wp.vec3, facing: int, eye: wp.vec3) -> wp.vec3:
    """The disc's normal turned towards the eye; the view direction for facing or normal-less splats."""
    to_splat = centre - eye
    if facing != 0 or wp.length_sq(normal) < 1.0e-12:
        return -wp.normalize(to_splat)
    if wp.dot(normal, to_splat) > 0.0:
        return -normal
    return normal


@wp.func
def splat_is_culled(
    centre: wp.vec3, normal: wp.vec3, facing: int, eye: wp.vec3, backface_culling: int
) -> bool:
    """Back-facing oriented splats are skipped when culling is on: the front surface covers them."""
    if backface_culling == 0 or facing != 0:
        return False
    return wp.dot(normal, centre - eye) > 0.0


@wp.kernel
def splat_visibility(
    # Splats:
    positions: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
    radii: wp.array(dtype=float),
    facing: wp.array(dtype=wp.uint8),
    # Camera:
    view: PinholeView,
    # Settings:
    depth_epsilon: float,
    backface_culling: int,
    # Frame out:
    depth_out: wp.array(dtype=float),
):
    """Pass 1: front depth per pixel, each splat pushed ``depth_epsilon * radius`` away from the eye."""
    s = wp.tid()
    c = positions[s]
    r = radii[s]
    f = int(facing[s])
    if r <= 0.0 or splat_is_culled(c, normals[s], f, view.eye, backface_culling):
        return
    n = splat_disc_normal(c, normals[s], f, view.eye)
    box = sphere_screen_bounds(view, c, r)
    offset = depth_epsilon * r
    for j in range(box[2], box[3] + 1):
        for i in range(box[0], box[1] + 1):
            hit = ray_disc_hit(view.eye, pixel_ray(i, j, view), c, n, r)
            if hit[1] <= 1.0 and hit[0] > view.near:
                wp.atomic_min(depth_out, j * view.width + i, hit[0] + offset)


@wp.kernel
def splat_accumulate(
    # Splats:
    positions: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
    radii: wp.array(dtype=float),
    facing: wp.array(dtype=wp.uint8),
    colors: wp.array(dtype=wp.vec3),
    # Camera:
    view: PinholeView,
    # Settings:
    falloff: float,
    backface_culling: int,
    # Frame in:
    depth_in: wp.array(dtype=float),
    # Frame out:
    accum_out: wp.array2d(dtype=wp.int32),
):
    """Pass 2: blend the fragments within ε of the front surface, Σw·colour, Σw·normal, Σw."""
    s = wp.tid()
    c = positions[s]
    r = radii[s]
    f = int(facing[s])
    if r <= 0.0 or splat_is_culled(c, normals[s], f, view.eye, backface_culling):
        return
    n = splat_disc_normal(c, normals[s], f, view.eye)
    color = colors[s]
    box = sphere_screen_bounds(view, c, r)
    for j in range(box[2], box[3] + 1):
        for i in range(box[0], box[1] + 1):
            ray = pixel_ray(i, j, view)
            hit = ray_disc_hit(view.eye, ray, c, n, r)
            p = j * view.width + i
            if hit[1] <= 1.0 and hit[0] > view.near and hit[0] <= depth_in[p]:
                shading_normal = n
                if f != 0:
                    # Sphere impostor: the in-disc offset (length ρ) plus the height above the disc.
                    offset = (view.eye + hit[0] * ray - c) / r
                    shading_normal = offset + wp.sqrt(wp.max(1.0 - hit[1], 0.0)) * n
                w = ACCUM_SCALE * wp.exp(-falloff * hit[1])
                wc = w * color
                wn = w * shading_normal
                wp.atomic_add(accum_out, p, 0, wp.int32(wp.round(wc[0])))
                wp.atomic_add(accum_out, p, 1, wp.int32(wp.round(wc[1])))
                wp.atomic_add(accum_out, p, 2, wp.int32(wp.round(wc[2])))
                wp.atomic_add(accum_out, p, 3, wp.int32(wp.round(wn[0])))
                wp.atomic_add(accum_out, p, 4, wp.int32(wp.round(wn[1])))
                wp.atomic_add(accum_out, p, 5, wp.int32(wp.round(wn[2])))
                wp.atomic_add(accum_out, p, 6, wp.int32(wp.round(w)))


@wp.func
def phong(
    albedo: wp.vec3,
    normal: wp.vec3,
    to_eye: wp.vec3,
    light_directions: wp.array(dtype=wp.vec3),
    light_radiance: wp.array(dtype=wp.vec3),
    ambient: float,
    specular: float,
    shininess: float,
) -> wp.vec3:
    """Phong (1975): k_a·albedo + Σ_l L_l (albedo max(0, n·l) + k_s max(0, r·v)^shininess),
    r = 2 (n·l) n - l; ``light_directions`` point from the surface towards each light."""
    out = ambient * albedo
    for k in range(light_directions.shape[0]):
        l_dir = light_directions[k]
        n_dot_l = wp.dot(normal, l_dir)
        if n_dot_l > 0.0:
            reflected = 2.0 * n_dot_l * normal - l_dir
            highlight = specular * wp.pow(wp.max(wp.dot(reflected, to_eye), 0.0), shininess)
            out += wp.cw_mul(light_radiance[k], n_dot_l * albedo + wp.vec3(highlight))
    return out


@wp.kernel
def splat_shade(
    # Frame in:
    accum_in: wp.array2d(dtype=wp.int32),
    # Camera:
    view: PinholeView,
    # Lights and material:
    light_directions: wp.array(dtype=wp.vec3),
    light_radiance: wp.array(dtype=wp.vec3),
    ambient: float,
    specular: float,
    shininess: float,
    background: wp.vec3,
    # Frame out:
    image_out: wp.array2d(dtype=wp.vec3),
    weight_out: wp.array2d(dtype=float),
):
    """Pass 3: normalise the blended attributes and shade each pixel (deferred Phong)."""
    j, i = wp.tid()
    p = j * view.width + i
    sum_w = accum_in[p, 6]
    if sum_w <= 0:
        image_out[j, i] = background
        weight_out[j, i] = 0.0
        return
    inv_w = 1.0 / float(sum_w)
    albedo = wp.vec3(float(accum_in[p, 0]), float(accum_in[p, 1]), float(accum_in[p, 2])) * inv_w
    normal_sum = wp.vec3(float(accum_in[p, 3]), float(accum_in[p, 4]), float(accum_in[p, 5]))
    to_eye = -wp.normalize(pixel_ray(i, j, view))
    normal = to_eye
    if wp.length_sq(normal_sum) > 0.0:
        normal = wp.normalize(normal_sum)
    rgb = phong(albedo, normal, to_eye, light_directions, light_radiance, ambient, specular, shininess)
    image_out[j, i] = wp.vec3(
        wp.clamp(rgb[0], 0.0, 1.0), wp.clamp(rgb[1], 0.0, 1.0), wp.clamp(rgb[2], 0.0, 1.0)
    )
    weight_out[j, i] = float(sum_w) / ACCUM_SCALE


@wp.kernel
def raycast_mesh_depth(
    # Mesh:
    mesh: wp.uint64,
    # Camera:
    view: PinholeView,
    # Frame out:
    hit_out: wp.array2d(dtype=wp.int32),
    depth_out: wp.array2d(dtype=float),
):
    """Reference silhouette and view depth of a triangle mesh through the same pixel rays."""
    j, i = wp.tid()
    ray = pixel_ray(i, j, view)
    length = wp.length(ray)
    query = wp.mesh_query_ray(mesh, view.eye, ray / length, 1.0e30)
    if query.result:
        hit_out[j, i] = 1
        depth_out[j, i] = query.t / length
    else:
        hit_out[j, i] = 0
        depth_out[j, i] = 0.0


@wp.struct
class Nearest:
    """The ``found`` (≤ k) smallest squared distances so far, sorted, in ``best``."""

    best: _knn_list
    found: int


@wp.struct
class NearestQuery:
    x: wp.vec3
    i: int
    k: int
    r2_max: float


@wp.func
def nearest_term(positions: wp.array(dtype=wp.vec3), q: NearestQuery, j: int, acc: Nearest) -> Nearest:
    """Insert j's squared distance into the sorted prefix, dropping the largest when full."""
    if j == q.i:
        return acc
    d2 = wp.length_sq(q.x - positions[j])
    if d2 > q.r2_max:
        return acc
    if acc.found == q.k and d2 >= acc.best[q.k - 1]:
        return acc
    out = acc
    m = wp.min(acc.found, q.k - 1)
    while m > 0 and out.best[m - 1] > d2:
        out.best[m] = out.best[m - 1]
        m -= 1
    out.best[m] = d2
    out.found = wp.min(acc.found + 1, q.k)
    return out


@wp.kernel
def splat_radius_knn(
    # Neighbours:
    grid: wp.uint64,
    positions: wp.array(dtype=wp.vec3),
    search_radius: float,
    # Settings:
    k: int,
    scale: float,
    # State in/out:
    neighbour_count: wp.array(dtype=wp.int32),
    radii_out: wp.array(dtype=float),
):
    """Splat radius = ``scale`` × mean distance to the k nearest other samples.

    The k smallest squared distances within ``search_radius`` are kept by insertion into a sorted
    list of at most :data:`KNN_MAX`. A sample that already has ``k`` neighbours from an earlier,
    smaller radius is skipped (its answer is exact); one with fewer is redone by the caller with a
    larger radius. ``neighbour_count`` says how many were found.
    """
    i = wp.tid()
    if neighbour_count[i] >= k:
        return
    q = NearestQuery()
    q.x = positions[i]
    q.i = i
    q.k = k
    q.r2_max = search_radius * search_radius
    nearest = Nearest()
    nearest.best = _knn_list()
    nearest = wp.static(hash_grid_loop(nearest_term))(grid, q.x, search_radius, positions, q, nearest)
    found = nearest.found
    total = float(0.0)
    for m in range(found):
        total += wp.sqrt(nearest.best[m])
    neighbour_count[i] = found
    if found > 0:
        radii_out[i] = scale * total / float(found)
    else:
        radii_out[i] = 0.0


@wp.struct
class FluidVolumes:
    """The fluid samples a colour field sums over."""

    positions: wp.array(dtype=wp.vec3)
    volumes: wp.array(dtype=float)
    phase: wp.array(dtype=wp.int32)


@wp.struct
class ColourAt:
    """A point where the colour field is evaluated, ``i`` the sample there (-1: none), h."""

    x: wp.vec3
    i: int
    h: float


@wp.func
def colour_term(fluid: FluidVolumes, q: ColourAt, j: int, acc: wp.vec4) -> wp.vec4:
    """A fluid sample's V_j (∇W_poly6, W_poly6) at q.x: (∇c, c) summed."""
    if j == q.i or fluid.phase[j] != FLUID:
        return acc
    r = q.x - fluid.positions[j]
    v = fluid.volumes[j]
    g = wp.vec3(acc[0], acc[1], acc[2]) + v * grad_w_poly6(r, q.h)
    return wp.vec4(g[0], g[1], g[2], acc[3] + v * w_poly6(wp.length_sq(r), q.h))


@wp.kernel
def color_field_normals(
    # Neighbours:
    grid: wp.uint64,
    positions: wp.array(dtype=wp.vec3),
    volumes: wp.array(dtype=float),
    phase: wp.array(dtype=wp.int32),
    # Settings:
    smoothing_length: float,
    surface_threshold: float,
    # Out:
    normals_out: wp.array(dtype=wp.vec3),
    facing_out: wp.array(dtype=wp.uint8),
):
    """Outward surface normal of each fluid particle from the colour field (Müller et al. 2003, §5):
    n_i = Σ_j V_j ∇W_poly6(x_i - x_j, h), ∇W_poly6(r) = -945/(32π h⁹) (h² - |r|²)² r, over fluid j.

    n_i points into the fluid, so the splat normal is -n_i/|n_i|. Where |n_i| h < ``surface_threshold``
    the particle is interior: normal zero, flagged facing (drawn as a sphere). Other phases get zero
    and are not flagged.
    """
    i = wp.tid()
    if phase[i] != FLUID:
        normals_out[i] = wp.vec3(0.0)
        facing_out[i] = wp.uint8(0)
        return
    fluid = FluidVolumes()
    fluid.positions = positions
    fluid.volumes = volumes
    fluid.phase = phase
    q = ColourAt()
    q.x = positions[i]
    q.i = i
    q.h = smoothing_length
    acc = wp.static(hash_grid_loop(colour_term))(grid, q.x, q.h, fluid, q, wp.vec4(0.0))
    grad = wp.vec3(acc[0], acc[1], acc[2])
    h = smoothing_length
    magnitude = wp.length(grad)
    if magnitude * h >= surface_threshold:
        normals_out[i] = -grad / magnitude
        facing_out[i] = wp.uint8(0)
    else:
        normals_out[i] = wp.vec3(0.0)
        facing_out[i] = wp.uint8(1)


@wp.kernel
def surface_splats(
    # Neighbours:
    grid: wp.uint64,
    positions: wp.array(dtype=wp.vec3),
    volumes: wp.array(dtype=float),
    phase: wp.array(dtype=wp.int32),
    normals: wp.array(dtype=wp.vec3),
    # Settings:
    smoothing_length: float,
    offset: float,
    iso: float,
    per_particle: int,
    # Out, per_particle entries per particle:
    positions_out: wp.array(dtype=wp.vec3),
    normals_out: wp.array(dtype=wp.vec3),
    valid_out: wp.array(dtype=wp.uint8),
):
    """Extra splats for rendering only (the seed paper's last future-work item).

    Around each fluid surface particle (a non-zero ``normals`` entry), ``per_particle`` points
    start on a ring of radius ``offset`` in its tangent plane and are moved onto the colour-field
    iso-surface c(p) = Σ_j V_j W_poly6(p - x_j) = ``iso`` by Newton steps along ∇c (to 1%); each
    gets the outward normal -∇c/|∇c| there. Interior, non-fluid and non-converging points are
    flagged invalid. The simulation never sees these points.
    """
    tid = wp.tid()
    i = tid // per_particle
    k = tid - i * per_particle
    n = normals[i]
    valid_out[tid] = wp.uint8(0)
    if phase[i] != FLUID or wp.length_sq(n) < 0.25:
        return
    # Tangent basis of the particle's surface.
    helper = wp.vec3(1.0, 0.0, 0.0)
    if wp.abs(n[0]) > 0.9:
        helper = wp.vec3(0.0, 1.0, 0.0)
    t1 = wp.normalize(wp.cross(n, helper))
    t2 = wp.cross(n, t1)
    angle = 2.0 * wp.pi * (float(k) + 0.5) / float(per_particle)
    x = positions[i]
    p = x + offset * (wp.cos(angle) * t1 + wp.sin(angle) * t2)
    h = smoothing_length
    h2 = h * h
    fluid = FluidVolumes()
    fluid.positions = positions
    fluid.volumes = volumes
    fluid.phase = phase
    q = ColourAt()
    q.i = -1
    q.h = h
    grad = wp.vec3(0.0)
    converged = int(0)
    for _step in range(8):
        q.x = p
        acc = wp.static(hash_grid_loop(colour_term))(grid, p, h, fluid, q, wp.vec4(0.0))
        c = acc[3]
        grad = wp.vec3(acc[0], acc[1], acc[2])
        g2 = wp.length_sq(grad)
        if g2 * h2 < 1.0e-6:
            return
        if wp.abs(c - iso) < 0.01 * iso:
            converged = 1
            break
        p = p - ((c - iso) / g2) * grad
    if converged == 0:
        return  # Newton did not settle: no splat rather than a stray one
    if wp.length(p - x) > h:
        return  # wandered off: no splat rather than a stray one
    positions_out[tid] = p
    normals_out[tid] = -wp.normalize(grad)
    valid_out[tid] = wp.uint8(1)
