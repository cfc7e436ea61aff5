"""Surface and volume sampling of meshes, on every device."""

import math
import re

import numpy as np
import pytest
import trimesh
import warp as wp

from warp_erosion.mesh import MeshError, TriangleMesh, load_mesh
from warp_erosion.sampling import (
    DeviceSurfaceSamples,
    SurfaceSampler,
    sample_surface,
    sample_surface_arrays,
    sample_volume,
    write_ply,
)


@pytest.fixture(scope="module")
def bunny() -> TriangleMesh:
    return load_mesh("bunny")


@pytest.fixture(scope="module")
def sphere() -> TriangleMesh:
    return load_mesh("sphere")


def _closest_point_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from each point to its triangle (a, b, c) in float64.

    Closest-point regions of Ericson, Real-Time Collision Detection, §5.1.5.
    """
    p = points.astype(np.float64)
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2

    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        closest = a + ab * (vb * denom)[:, None] + ac * (vc * denom)[:, None]  # interior
        regions = [
            ((d1 <= 0) & (d2 <= 0), a),
            ((d3 >= 0) & (d4 <= d3), b),
            ((d6 >= 0) & (d5 <= d6), c),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * (d1 / (d1 - d3))[:, None]),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * (d2 / (d2 - d6))[:, None]),
            (
                (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
                b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[:, None],
            ),
        ]
    # Regions are tested in order; the first that holds wins.
    chosen = np.zeros(len(p), dtype=bool)
    result = np.empty_like(p)
    for mask, candidate in regions:
        take = mask & ~chosen
        result[take] = candidate[take]
        chosen |= take
    result[~chosen] = closest[~chosen]
    return np.linalg.norm(p - result, axis=1)


def test_point_triangle_distance_helper_on_known_cases():
    a, b, c = (np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    points = np.array(
        [[0.25, 0.25, 0.5], [2.0, 0.0, 0.0], [-1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [0.5, -2.0, 0.0]]
    )
    expected = [0.5, 1.0, math.sqrt(2.0), math.sqrt(0.5), 2.0]
    n = len(points)
    distances = _closest_point_distance(points, a.repeat(n, 0), b.repeat(n, 0), c.repeat(n, 0))
    np.testing.assert_allclose(distances, expected, rtol=1e-12)
    # Against trimesh's closest point on random triangles of a sphere, from random query points.
    sphere = trimesh.creation.icosphere(subdivisions=1)
    rng = np.random.default_rng(7)
    query = rng.normal(size=(500, 3))
    triangles = sphere.triangles[rng.integers(0, len(sphere.faces), size=500)]
    ours = _closest_point_distance(query, triangles[:, 0], triangles[:, 1], triangles[:, 2])
    theirs = np.linalg.norm(query - trimesh.triangles.closest_point(triangles, query), axis=1)
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-12)


def test_surface_samples_lie_on_their_triangles(device, bunny):
    samples = sample_surface(bunny, 100_000, seed=3, device=device)
    corners = [bunny.vertices[bunny.faces[samples.triangles, k]] for k in range(3)]
    distances = _closest_point_distance(samples.points, *corners)
    assert distances.max() <= 1e-5 * bunny.bounding_box_diagonal


def test_surface_samples_fill_triangles_uniformly(device):
    # One right triangle: uniform density means E[x] = E[y] = 1/3 and P(x + y < 1/sqrt(2)) = 1/2.
    # The paper's u, v ~ U[0,1] would put half of the points outside (x + y > 1).
    mesh = TriangleMesh(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), np.array([[0, 1, 2]]))
    points = sample_surface(mesh, 200_000, seed=1, device=device).points.astype(np.float64)
    assert (points[:, 0] >= 0).all() and (points[:, 1] >= 0).all() and (points.sum(axis=1) <= 1 + 1e-6).all()
    # Standard errors: sqrt(1/18 / 2e5) ~ 5e-4 for the means, 1.1e-3 for the fraction.
    np.testing.assert_allclose(points[:, :2].mean(axis=0), [1 / 3, 1 / 3], atol=3e-3)
    assert np.mean(points[:, 0] + points[:, 1] < 1 / math.sqrt(2.0)) == pytest.approx(0.5, abs=6e-3)


def _chi_square_survival_even_dof(statistic: float, dof: int) -> float:
    """P(X >= statistic) for X ~ chi-square with an even number of degrees of freedom (closed form)."""
    half = statistic / 2.0
    return math.exp(-half) * sum(half**i / math.factorial(i) for i in range(dof // 2))


def test_triangle_counts_follow_areas(device):
    # Five separate triangles whose areas span three decades; dof = 4.
    areas = np.array([4.0, 1.0, 0.25, 0.02, 0.003])
    vertices, faces = [], []
    for i, area in enumerate(areas):
        side = math.sqrt(2.0 * area)
        vertices += [[10.0 * i, 0.0, 0.0], [10.0 * i + side, 0.0, 0.0], [10.0 * i, side, 0.0]]
        faces.append([3 * i, 3 * i + 1, 3 * i + 2])
    mesh = TriangleMesh(np.array(vertices), np.array(faces), name="five_triangles")
    np.testing.assert_allclose(mesh.face_areas, areas, rtol=1e-12)

    count = 200_000
    observed = np.bincount(sample_surface(mesh, count, seed=11, device=device).triangles, minlength=5)
    expected = count * areas / areas.sum()
    statistic = float(((observed - expected) ** 2 / expected).sum())
    # Fixed seed, so this is one deterministic draw; p >= 1e-3 holds for it, and any systematic
    # bias of even 3% on the 4.0 face (statistic ~ 140, p ~ 1e-29) fails it.
    assert _chi_square_survival_even_dof(statistic, dof=4) >= 1e-3
    assert observed[-1] > 0


def _pcg(state: np.ndarray) -> np.ndarray:
    """Warp's rand_pcg hash (Jarzynski & Olano 2020) on uint32 arrays, as in warp/native/rand.h."""
    b = state * np.uint32(747796405) + np.uint32(2891336453)
    c = ((b >> ((b >> np.uint32(28)) + np.uint32(4))) ^ b) * np.uint32(277803737)
    return (c >> np.uint32(22)) ^ c


@pytest.mark.parametrize("mesh_name", ["bunny", "five_triangles"])
def test_guided_triangle_choice_equals_a_binary_search_of_the_whole_cdf(device, bunny, mesh_name):
    if mesh_name == "bunny":
        mesh = bunny
    else:  # areas 1 : 1e-3 : 1e-6 ... stress the guide buckets that hold many faces
        areas = np.array([1.0, 1e-3, 1e-6, 1e-6, 1e-6, 0.5])
        vertices = np.concatenate(
            [
                [[4.0 * i, 0, 0], [4.0 * i + math.sqrt(2 * a), 0, 0], [4.0 * i, math.sqrt(2 * a), 0]]
                for i, a in enumerate(areas)
            ]
        )
        mesh = TriangleMesh(vertices, np.arange(18).reshape(6, 3), name=mesh_name)
    count, seed = 100_000, 21
    sampler = SurfaceSampler(mesh, device)
    triangles = sampler.sample(count, seed=seed).triangles.numpy()
    # The kernel's first random number, u = (pcg(rand_init(seed, i)) >> 8) / 2^24, searched in the
    # full float32 CDF: the guide table must give the same face for every sample.
    state = _pcg(np.uint32(seed) + _pcg(np.arange(count, dtype=np.uint32)))
    u = ((_pcg(state) >> np.uint32(8)).astype(np.float64) / 2.0**24).astype(np.float32)
    expected = np.searchsorted(sampler.face_cdf.numpy(), u, side="left")
    np.testing.assert_array_equal(triangles, expected)


def test_normals_are_the_unit_normals_of_the_sample_triangles(device, bunny):
    samples = sample_surface(bunny, 20_000, seed=5, device=device)
    np.testing.assert_allclose(samples.normals, bunny.face_normals[samples.triangles], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(samples.normals, axis=1), 1.0, atol=1e-6)


def test_normals_point_outwards_on_a_sphere(device, sphere):
    samples = sample_surface(sphere, 5_000, seed=2, device=device)
    assert (np.einsum("ij,ij->i", samples.normals, samples.points) > 0.9).all()


@pytest.mark.parametrize("count", [1_000, 10_000, 100_000])
def test_paper_sample_sizes_on_the_bunny(device, bunny, count):
    samples = sample_surface(bunny, count, device=device)
    assert samples.points.shape == (count, 3) and samples.points.dtype == np.float32
    assert samples.normals.shape == (count, 3) and samples.normals.dtype == np.float32
    assert samples.triangles.shape == (count,) and samples.triangles.dtype == np.int32
    assert samples.triangles.min() >= 0 and samples.triangles.max() < bunny.face_count
    lo, hi = bunny.bounds
    assert (samples.points >= lo - 1e-6).all() and (samples.points <= hi + 1e-6).all()
    # Every triangle gets about count * share of the area; over the whole surface, the mean
    # sample position is the area centroid.
    centroid = (bunny.face_areas[:, None] * bunny.vertices[bunny.faces].mean(axis=1)).sum(0) / bunny.area
    np.testing.assert_allclose(samples.points.mean(axis=0), centroid, atol=6.0 * 0.5 / math.sqrt(count))


def test_spacing_sets_the_count_to_area_over_spacing_squared(device, bunny):
    spacing = 0.02
    samples = sample_surface(bunny, spacing=spacing, device=device)
    assert samples.count == math.ceil(bunny.area / spacing**2)


def test_face_cdf_ends_at_exactly_one(device, bunny):
    cdf = SurfaceSampler(bunny, device).face_cdf.numpy()
    assert cdf[-1] == 1.0
    assert (np.diff(cdf) >= 0).all()


def test_same_seed_gives_identical_points_and_different_seeds_differ(device, bunny):
    first = sample_surface(bunny, 10_000, seed=42, device=device)
    again = sample_surface(bunny, 10_000, seed=42, device=device)
    other = sample_surface(bunny, 10_000, seed=43, device=device)
    np.testing.assert_array_equal(first.points, again.points)
    np.testing.assert_array_equal(first.triangles, again.triangles)
    assert np.mean(np.all(first.points == other.points, axis=1)) < 1e-3


def test_device_arrays_match_the_numpy_result(device, bunny):
    sampler = SurfaceSampler(bunny, device)
    arrays = sample_surface_arrays(sampler, 1_000, seed=9)
    assert isinstance(arrays, DeviceSurfaceSamples)
    assert arrays.points.device == wp.get_device(device) and arrays.points.dtype == wp.vec3
    assert arrays.triangles.dtype == wp.int32
    np.testing.assert_array_equal(
        arrays.points.numpy(), sample_surface(bunny, 1_000, seed=9, device=device).points
    )


def test_sampler_reuses_preallocated_output(device, bunny):
    sampler = SurfaceSampler(bunny, device)
    out = sampler.allocate(500)
    assert sampler.sample(500, seed=1, out=out) is out
    np.testing.assert_array_equal(out.points.numpy(), sampler.sample(500, seed=1).points.numpy())
    with pytest.raises(ValueError, match="out holds 500 samples; expected count=400"):
        sampler.sample(400, out=out)


def _min_pairwise_distance(points: np.ndarray) -> float:
    p = points.astype(np.float64)
    squared = (p * p).sum(1)
    d2 = squared[:, None] + squared[None, :] - 2.0 * p @ p.T
    np.fill_diagonal(d2, np.inf)
    return float(np.sqrt(max(d2.min(), 0.0)))


def test_blue_noise_spreads_samples_further_apart_than_random(device, bunny):
    count = 2_000
    random = sample_surface(bunny, count, seed=4, device=device)
    blue = sample_surface(bunny, count, seed=4, method="blue_noise", device=device)
    assert blue.count == count
    r_max = math.sqrt(bunny.area / (2.0 * math.sqrt(3.0) * count))  # densest packing radius
    blue_min, random_min = _min_pairwise_distance(blue.points), _min_pairwise_distance(random.points)
    # Measured: random 0.03 r_max, blue noise 1.38 r_max (2 r_max is the hexagonal-packing bound).
    assert blue_min > 10.0 * random_min
    assert blue_min > 1.0 * r_max
    # Still on the surface, with their own triangles' normals.
    corners = [bunny.vertices[bunny.faces[blue.triangles, k]] for k in range(3)]
    assert _closest_point_distance(blue.points, *corners).max() <= 1e-5 * bunny.bounding_box_diagonal
    np.testing.assert_allclose(blue.normals, bunny.face_normals[blue.triangles], atol=1e-6)


def test_volume_estimate_of_the_sphere_is_within_two_percent(device, sphere):
    volume = sample_volume(sphere, 0.04, device=device)
    assert volume.exact_volume == pytest.approx(sphere.volume)
    assert volume.volume_estimate == pytest.approx(volume.count * 0.04**3)
    assert volume.particle_volume == pytest.approx(0.04**3)
    assert abs(volume.volume_estimate / volume.exact_volume - 1.0) < 0.02
    assert (np.linalg.norm(volume.points, axis=1) < 1.0).all()


def test_volume_estimate_of_the_bunny_is_within_two_percent(device, bunny):
    volume = sample_volume(bunny, 0.03, device=device)
    assert volume.count > 30_000
    assert abs(volume.volume_estimate / bunny.volume - 1.0) < 0.02


def test_volume_samples_are_exactly_the_lattice_nodes_inside(device):
    # A convex icosphere: a node is inside iff it is behind every face plane. The lattice is the one
    # sample_volume_points documents: ceil(extent / spacing) nodes per axis (one per covering cell),
    # centred on the box.
    shape = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    sphere = TriangleMesh(shape.vertices, shape.faces, name="icosphere2")
    spacing = 0.1
    points = sample_volume(sphere, spacing, device=device).points.astype(np.float64)

    lo, hi = sphere.bounds
    dims = np.maximum(np.ceil((hi - lo) / spacing - 1e-9).astype(int), 1)
    origin = 0.5 * (lo + hi) - 0.5 * (dims - 1) * spacing
    index = np.stack(np.meshgrid(*(np.arange(d) for d in dims), indexing="ij"), axis=-1).reshape(-1, 3)
    nodes = origin + spacing * index
    offsets = np.einsum("fj,fj->f", sphere.vertices[sphere.faces[:, 0]], sphere.face_normals)
    farthest = (nodes @ sphere.face_normals.T - offsets).max(axis=1)
    clear = np.abs(farthest) > 1e-4  # nodes on the surface may go either way in float32
    expected = set(map(tuple, index[(farthest < 0) & clear].tolist()))
    ambiguous = set(map(tuple, index[~clear].tolist()))

    got_index = np.rint((points - origin) / spacing).astype(int)
    np.testing.assert_allclose(points, origin + spacing * got_index, atol=1e-5)  # on the lattice
    got = set(map(tuple, got_index.tolist()))
    assert len(got) == len(points)  # the compaction wrote each node once
    assert expected <= got
    assert got - expected <= ambiguous
    assert len(expected) > 3000


def test_volume_sampling_rejects_an_open_mesh(device, sphere):
    opened = TriangleMesh(sphere.vertices, sphere.faces[1:], name="open_sphere")
    with pytest.raises(MeshError, match="open_sphere: volume sampling needs a closed") as error:
        sample_volume(opened, 0.1, device=device)
    assert "it is open: 3 boundary edges have an unmatched side (holes)" in str(error.value)
    assert "inconsistent" not in str(error.value)


def test_volume_sampling_tells_a_misoriented_mesh_from_an_open_one(device, sphere):
    faces = sphere.faces.copy()
    faces[0] = faces[0, ::-1]  # one triangle wound the wrong way: closed, but not oriented
    flipped = TriangleMesh(sphere.vertices, faces, name="flipped_one")
    with pytest.raises(
        MeshError, match="flipped_one: .*3 edges join triangles wound in opposite senses"
    ) as error:
        sample_volume(flipped, 0.1, device=device)
    assert "open" not in str(error.value).split("needs a closed")[1]


def two_cubes_sharing_an_edge() -> TriangleMesh:
    """Unit cubes [0,1]³ and [1,2]×[1,2]×[0,1], vertices merged: the edge x = y = 1 belongs to four
    triangles, two walked each way. Closed and oriented, not manifold; volume 2."""
    a = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    b = trimesh.creation.box(bounds=[[1, 1, 0], [2, 2, 1]])
    vertices = np.concatenate([a.vertices, b.vertices])
    faces = np.concatenate([a.faces, b.faces + len(a.vertices)])
    unique, inverse = np.unique(vertices.round(9), axis=0, return_inverse=True)
    return TriangleMesh(unique, inverse.reshape(-1)[faces], name="two_cubes")


def test_a_closed_non_manifold_mesh_is_volume_sampled(device):
    mesh = two_cubes_sharing_an_edge()
    assert mesh.edge_counts == {"open": 0, "misoriented": 0, "non_manifold": 1}
    assert mesh.is_closed and not mesh.is_watertight
    samples = sample_volume(mesh, 0.1, device=device)
    assert samples.count == 2000  # every lattice node of both cubes, none in the empty quadrants
    assert samples.volume_estimate == pytest.approx(mesh.volume) == pytest.approx(2.0)
    inside_a = np.all(samples.points < 1.0, axis=1)
    inside_b = (samples.points[:, 0] > 1.0) & (samples.points[:, 1] > 1.0)
    assert (inside_a | inside_b).all() and inside_a.sum() == 1000


def test_write_ply_round_trips_points_and_normals(tmp_path, device, bunny):
    samples = sample_surface(bunny, 1_000, seed=8, device=device)
    path = write_ply(tmp_path / "bunny_points.ply", samples.points, samples.normals)
    cloud = trimesh.load(path)
    assert isinstance(cloud, trimesh.PointCloud)
    np.testing.assert_array_equal(np.asarray(cloud.vertices, dtype=np.float32), samples.points)
    # trimesh reads point clouds without normals, so read the binary body ourselves.
    data = path.read_bytes()
    header_end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:header_end].decode()
    assert "format binary_little_endian" in header and "element vertex 1000" in header
    assert re.search(r"property float nx\nproperty float ny\nproperty float nz", header)
    body = np.frombuffer(data[header_end : header_end + 1000 * 24], dtype="<f4").reshape(-1, 6)
    np.testing.assert_array_equal(body[:, :3], samples.points)
    np.testing.assert_array_equal(body[:, 3:], samples.normals)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"count": 0}, r"count=0: expected a positive integer"),
        ({"count": -5}, r"count=-5: expected a positive integer"),
        ({"count": 10.5}, r"count=10\.5: expected a positive integer"),
        ({"count": True}, r"count=True: expected a positive integer"),
        ({}, r"count=None, spacing=None: expected exactly one of count"),
        ({"count": 10, "spacing": 0.1}, r"count=10, spacing=0\.1: expected exactly one of count"),
        ({"spacing": 0.0}, r"spacing=0\.0: expected a positive"),
        ({"spacing": -0.1}, r"spacing=-0\.1: expected a positive"),
        ({"spacing": float("nan")}, r"spacing=nan: expected a positive"),
        (
            {"count": 10, "method": "poisson"},
            r"method='poisson': unknown surface sampling method.*'blue_noise'",
        ),
        ({"count": 10, "seed": 1.5}, r"seed=1\.5: expected an integer"),
    ],
)
def test_bad_surface_arguments_are_named_in_the_error(device, bunny, kwargs, message):
    with pytest.raises(ValueError, match=message):
        sample_surface(bunny, device=device, **kwargs)


@pytest.mark.parametrize(
    ("spacing", "message"), [(0.0, r"spacing=0\.0"), (-1.0, r"spacing=-1\.0"), ("a", "spacing='a'")]
)
def test_bad_volume_spacing_is_named_in_the_error(device, sphere, spacing, message):
    with pytest.raises(ValueError, match=message):
        sample_volume(sphere, spacing, device=device)


def test_too_fine_a_lattice_is_refused_before_allocating(device, sphere):
    with pytest.raises(ValueError, match=r"spacing=1e-05.*nodes"):
        sample_volume(sphere, 1e-5, device=device)


def test_bench_rows_report_the_documented_keys(device):
    from warp_erosion.bench.sampling import bench_sampling

    rows = bench_sampling(device, sizes=(2_000,), repeats=1)
    timed = [row for row in rows if row["samples"] == 2_000]
    assert [row["name"].split(" ")[0] for row in timed] == ["warp", "warp", "trimesh.sample.sample_surface"]
    for row in rows:
        assert set(row) == {"name", "device", "samples", "ms", "samples_per_s", "ratio_vs_trimesh"}
        assert row["ms"] > 0.0
    for row in timed:
        assert row["samples_per_s"] == pytest.approx(2_000 / (row["ms"] * 1e-3))
    assert timed[2]["ratio_vs_trimesh"] == 1.0
