"""Mesh to point cloud: surface samples, volume lattice samples, blue-noise weights.

Device side only; the launchers and the tables these kernels read live in
:mod:`warp_erosion.sampling`. See docs/physics.md §1 for the formulas and their sources.

Per-face table layout (``face_frames``, shape [face_count, 4], vec3), built once per mesh on the host:

- column 0 ``FRAME_ORIGIN``: vertex A [m]
- column 1 ``FRAME_EDGE_AB``: B - A [m]
- column 2 ``FRAME_EDGE_AC``: C - A [m]
- column 3 ``FRAME_NORMAL``: unit face normal, (B - A) x (C - A) normalised

One row is 48 contiguous bytes, so a sample gathers its triangle in one or two cache lines instead
of following faces -> vertices through two indirections.
"""

import warp as wp

from .neighbours import hash_grid_loop

wp.set_module_options({"enable_backward": False})

FRAME_ORIGIN = wp.constant(0)
FRAME_EDGE_AB = wp.constant(1)
FRAME_EDGE_AC = wp.constant(2)
FRAME_NORMAL = wp.constant(3)


@wp.func
def uniform_point_in_triangle(
    origin: wp.vec3, edge_ab: wp.vec3, edge_ac: wp.vec3, r1: float, r2: float
) -> wp.vec3:
    """Uniform point in triangle ABC from two U[0,1) numbers.

    Osada et al. 2002, "Shape distributions", §4.2:
    P = (1 - sqrt(r1)) A + sqrt(r1) (1 - r2) B + sqrt(r1) r2 C
      = A + sqrt(r1) ((1 - r2) (B - A) + r2 (C - A)).
    sqrt(r1) makes the density uniform in area; the paper's u, v ~ U[0,1], w = 1 - u - v would
    put half of the points outside the triangle.
    """
    s = wp.sqrt(r1)
    return origin + s * ((1.0 - r2) * edge_ab + r2 * edge_ac)


@wp.func
def inverse_cdf_guided(
    face_cdf: wp.array[float], face_guide: wp.array[wp.int32], guide_shift: int, bits: wp.uint32
):
    """First face with cdf >= u, u being the 24-bit uniform number ``wp.randf`` makes from ``bits``.

    Guide table (Chen & Asau 1974, "cutpoint" method): with G = 2^(24 - guide_shift) buckets,
    ``face_guide[g]`` is the first face with cdf >= g / G. The top bits of u give its bucket g
    exactly (no rounding), and the answer lies in [face_guide[g], face_guide[g + 1]], so the binary
    search spans about one face instead of all F. The result is identical to
    ``wp.lower_bound(face_cdf, wp.randf(state))``; on one CPU thread this search was ~90% of the
    sampling time before the guide.
    """
    m = bits >> wp.uint32(8)
    u = float(m) * (1.0 / 16777216.0)
    g = int(m >> wp.uint32(guide_shift))
    return wp.lower_bound(face_cdf, face_guide[g], face_guide[g + 1] + 1, u)


@wp.kernel
def sample_surface_random(
    # Model:
    face_cdf: wp.array[float],
    face_guide: wp.array[wp.int32],
    guide_shift: int,
    face_frames: wp.array2d[wp.vec3],
    seed: int,
    # State out:
    points_out: wp.array[wp.vec3],
    normals_out: wp.array[wp.vec3],
    triangles_out: wp.array[wp.int32],
):
    """One thread per sample: area-weighted face by inverse CDF, then a uniform point in it.

    ``face_cdf`` is the normalised prefix sum of the face areas (last entry exactly 1.0).
    """
    tid = wp.tid()
    rng = wp.rand_init(seed, tid)
    face = inverse_cdf_guided(face_cdf, face_guide, guide_shift, wp.randu(rng))
    r1 = wp.randf(rng)
    r2 = wp.randf(rng)
    points_out[tid] = uniform_point_in_triangle(
        face_frames[face, FRAME_ORIGIN],
        face_frames[face, FRAME_EDGE_AB],
        face_frames[face, FRAME_EDGE_AC],
        r1,
        r2,
    )
    normals_out[tid] = face_frames[face, FRAME_NORMAL]
    triangles_out[tid] = face


@wp.func
def lattice_point(index: int, lattice_dims: wp.vec3i, lattice_origin: wp.vec3, spacing: float) -> wp.vec3:
    """Position of lattice node ``index`` (x fastest, then y, then z)."""
    i = index % lattice_dims[0]
    j = (index // lattice_dims[0]) % lattice_dims[1]
    k = index // (lattice_dims[0] * lattice_dims[1])
    return lattice_origin + spacing * wp.vec3(float(i), float(j), float(k))


@wp.kernel
def flag_lattice_inside(
    # Model:
    mesh: wp.uint64,
    lattice_dims: wp.vec3i,
    lattice_origin: wp.vec3,
    spacing: float,
    max_dist: float,
    # State out:
    inside_out: wp.array[wp.int32],
):
    """inside_out[i] = 1 where lattice node i is inside the mesh by the generalised winding number.

    ``max_dist`` must exceed the distance from every node to the surface (the bounding-box
    diagonal does): the query reports a sign only when it finds a closest point within it.
    """
    tid = wp.tid()
    p = lattice_point(tid, lattice_dims, lattice_origin, spacing)
    query = wp.mesh_query_point_sign_winding_number(mesh, p, max_dist)
    flag = wp.int32(0)
    if query.result and query.sign < 0.0:
        flag = wp.int32(1)
    inside_out[tid] = flag


@wp.kernel
def compact_lattice_inside(
    # Model:
    lattice_dims: wp.vec3i,
    lattice_origin: wp.vec3,
    spacing: float,
    # State in:
    inside_in: wp.array[wp.int32],
    offsets_in: wp.array[wp.int32],
    # State out:
    points_out: wp.array[wp.vec3],
):
    """Scatter the flagged nodes to ``points_out[offsets_in[i]]`` (exclusive prefix sum of the flags)."""
    tid = wp.tid()
    if inside_in[tid] != 0:
        points_out[offsets_in[tid]] = lattice_point(tid, lattice_dims, lattice_origin, spacing)


@wp.func
def elimination_weight(distance: float, d_min: float, d_max: float, alpha: float) -> float:
    """Yuksel 2015 weight function with weight limiting: w = (1 - max(d, d_min) / d_max)^alpha."""
    d = wp.max(distance, d_min)
    return wp.pow(1.0 - d / d_max, alpha)


@wp.struct
class CandidateQuery:
    p: wp.vec3
    i: int
    d_min: float
    d_max: float
    alpha: float
    slot: int
    neighbours: wp.array(dtype=wp.int32)
    pair_weights: wp.array(dtype=float)


@wp.func
def closer_count(candidates: wp.array(dtype=wp.vec3), q: CandidateQuery, j: int, count: int) -> int:
    if j != q.i and wp.length(candidates[j] - q.p) < q.d_max:
        return count + 1
    return count


@wp.kernel
def count_candidate_neighbours(
    # Model:
    grid: wp.uint64,
    d_max: float,
    # State in:
    candidates_in: wp.array[wp.vec3],
    # State out:
    counts_out: wp.array[wp.int32],
):
    """Number of other candidates strictly closer than ``d_max`` to each candidate."""
    tid = wp.tid()
    q = CandidateQuery()
    q.p = candidates_in[tid]
    q.i = tid
    q.d_max = d_max
    counts_out[tid] = wp.static(hash_grid_loop(closer_count))(grid, q.p, d_max, candidates_in, q, int(0))


@wp.struct
class WeightSum:
    total: float
    slot: int


@wp.func
def weight_term(candidates: wp.array(dtype=wp.vec3), q: CandidateQuery, j: int, acc: WeightSum) -> WeightSum:
    """List j with its pair weight w_ij where it is closer than d_max, and sum the weights."""
    if j == q.i:
        return acc
    d = wp.length(candidates[j] - q.p)
    if not (d < q.d_max):
        return acc
    out = acc
    w = elimination_weight(d, q.d_min, q.d_max, q.alpha)
    q.neighbours[acc.slot] = j
    q.pair_weights[acc.slot] = w
    out.total = acc.total + w
    out.slot = acc.slot + 1
    return out


@wp.kernel
def gather_candidate_weights(
    # Model:
    grid: wp.uint64,
    d_min: float,
    d_max: float,
    alpha: float,
    # State in:
    candidates_in: wp.array[wp.vec3],
    offsets_in: wp.array[wp.int32],
    # State out:
    neighbours_out: wp.array[wp.int32],
    pair_weights_out: wp.array[float],
    weights_out: wp.array[float],
):
    """Neighbour lists (CSR at ``offsets_in``), pair weights w_ij and each candidate's total weight.

    Same traversal and distance test as :func:`count_candidate_neighbours`, so each row fills
    exactly the slots counted for it.
    """
    tid = wp.tid()
    q = CandidateQuery()
    q.p = candidates_in[tid]
    q.i = tid
    q.d_min = d_min
    q.d_max = d_max
    q.alpha = alpha
    q.neighbours = neighbours_out
    q.pair_weights = pair_weights_out
    acc = WeightSum()
    acc.slot = offsets_in[tid]
    acc = wp.static(hash_grid_loop(weight_term))(grid, q.p, d_max, candidates_in, q, acc)
    weights_out[tid] = acc.total
