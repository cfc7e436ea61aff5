"""Mesh to point cloud: surface samples (random or blue noise), volume samples, PLY output.

Two levels, one implementation:

- :class:`SurfaceSampler` holds a mesh's sampling tables on a device (built once) and launches the
  kernel; :func:`sample_surface_arrays` returns ``wp.array`` results that stay on the device, for
  the simulation and the benchmark.
- :func:`sample_surface` and :func:`sample_volume` are the same calls returning NumPy arrays.

Triangle choice (docs/physics.md §1): inverse-CDF sampling on the prefix sum of face areas. The prefix
sum is taken in float64 and divided by its last entry, so the last entry is exactly 1.0 and no
probability is lost to float32 round-off; it is then stored as float32. A guide table (Chen & Asau
1974) of 2^k >= F buckets narrows the ``wp.lower_bound`` search to about one face, with the same
result as a search of the whole CDF; this made the single-threaded CPU kernel ~4x faster on the
bunny. We chose the CDF over an alias table (also O(1)): it is built with one vectorised
``np.cumsum`` and ``np.searchsorted`` where Vose's alias construction is a sequential loop (slow
in Python for million-triangle meshes), it needs one random number per choice instead of two, and
it keeps faces in order, so a stratified or low-discrepancy u would carry over. Both methods are
limited by ``wp.randf``'s 2^-24 resolution: a face with probability below ~6e-8 gets a coarse rate.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import warp as wp

from warp_erosion.kernels import sampling as kernels
from warp_erosion.mesh import MeshError, TriangleMesh

__all__ = [
    "SURFACE_METHODS",
    "DeviceSurfaceSamples",
    "SurfaceSampler",
    "SurfaceSamples",
    "VolumeSamples",
    "sample_surface",
    "sample_surface_arrays",
    "sample_volume",
    "sample_volume_points",
    "write_ply",
]

SurfaceMethod = Literal["random", "blue_noise"]
SURFACE_METHODS: tuple[str, ...] = ("random", "blue_noise")

# Weighted sample elimination (Yuksel 2015): candidates per output sample and the
# weight-function parameters. The paper and its reference code (cyCodeBase cySampleElim.h) use
# beta = 0.65, kept here; 0.5 is also quoted for it, and any beta is accepted through
# ``blue_noise_beta``.
BLUE_NOISE_CANDIDATE_FACTOR = 5
BLUE_NOISE_ALPHA = 8.0
BLUE_NOISE_BETA = 0.65
BLUE_NOISE_GAMMA = 1.5

# Lattice nodes are indexed with int32 in the kernels.
_MAX_LATTICE_NODES = 2**31 - 1


@dataclass(frozen=True, eq=False)
class SurfaceSamples:
    """Surface samples as NumPy arrays."""

    points: np.ndarray
    """Sample positions [m], shape (N, 3), float32."""
    normals: np.ndarray
    """Unit normal of each sample's triangle, shape (N, 3), float32."""
    triangles: np.ndarray
    """Index of each sample's triangle in ``mesh.faces``, shape (N,), int32."""

    @property
    def count(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True, eq=False)
class DeviceSurfaceSamples:
    """Surface samples as Warp arrays on one device."""

    points: wp.array
    """Sample positions [m], shape [N], vec3."""
    normals: wp.array
    """Unit normal of each sample's triangle, shape [N], vec3."""
    triangles: wp.array
    """Index of each sample's triangle in ``mesh.faces``, shape [N], int32."""

    @property
    def count(self) -> int:
        return int(self.points.shape[0])

    def numpy(self) -> SurfaceSamples:
        """Copy to the host."""
        return SurfaceSamples(
            points=self.points.numpy().reshape(-1, 3),
            normals=self.normals.numpy().reshape(-1, 3),
            triangles=self.triangles.numpy(),
        )


@dataclass(frozen=True, eq=False)
class VolumeSamples:
    """Lattice samples of a solid's interior."""

    points: np.ndarray
    """Lattice nodes inside the mesh [m], shape (N, 3), float32."""
    spacing: float
    """Lattice spacing [m]."""
    volume_estimate: float
    """count × spacing³ [m³]: the volume the samples stand for."""
    exact_volume: float
    """The mesh's enclosed volume by the divergence theorem [m³]."""

    @property
    def count(self) -> int:
        return int(self.points.shape[0])

    @property
    def particle_volume(self) -> float:
        """Volume each sample stands for, spacing³ [m³]; particle mass = rest density × this."""
        return self.spacing**3


class SurfaceSampler:
    """A mesh's surface-sampling tables on one device: build once, sample many times.

    Building copies the face CDF and the per-face frames (see :mod:`warp_erosion.kernels.sampling`)
    to the device; :meth:`sample` is then a single kernel launch.
    """

    def __init__(self, mesh: TriangleMesh, device: wp.DeviceLike = None):
        self.mesh = mesh
        self.device = wp.get_device(device)

        cdf = np.cumsum(mesh.face_areas, dtype=np.float64)
        cdf /= cdf[-1]
        cdf[-1] = 1.0
        a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
        frames = np.stack([a, b - a, c - a, mesh.face_normals], axis=1)

        cdf32 = cdf.astype(np.float32)
        # Guide table over G = 2^k >= F buckets (k <= 24, the bits of wp.randf): bucket g starts
        # at the first face with cdf >= g / G. g / G is exact in float32, so this matches the
        # kernel's comparison bit for bit.
        guide_bits = min(24, max(0, math.ceil(math.log2(mesh.face_count))))
        bucket_starts = np.arange(2**guide_bits + 1, dtype=np.float64) / 2**guide_bits
        guide = np.searchsorted(cdf32, bucket_starts.astype(np.float32), side="left")

        self.face_cdf = wp.array(cdf32, dtype=wp.float32, device=self.device)
        """Normalised prefix sum of face areas, shape [F], float32, last entry 1.0."""
        self.face_guide = wp.array(
            np.minimum(guide, mesh.face_count - 1).astype(np.int32), dtype=wp.int32, device=self.device
        )
        """First face of each CDF bucket, shape [2^k + 1], int32."""
        self.guide_shift = 24 - guide_bits
        """24 - k: the bucket of a 24-bit uniform number m is m >> guide_shift."""
        self.face_frames = wp.array(frames.astype(np.float32), dtype=wp.vec3, device=self.device)
        """Per-face origin, two edges and unit normal [m], shape [F, 4], vec3."""

    @property
    def area(self) -> float:
        """Surface area of the mesh [m²]."""
        return self.mesh.area

    def allocate(self, count: int) -> DeviceSurfaceSamples:
        """Uninitialised output arrays for ``count`` samples on this sampler's device."""
        return DeviceSurfaceSamples(
            points=wp.empty(count, dtype=wp.vec3, device=self.device),
            normals=wp.empty(count, dtype=wp.vec3, device=self.device),
            triangles=wp.empty(count, dtype=wp.int32, device=self.device),
        )

    def sample(
        self, count: int, seed: int = 0, out: DeviceSurfaceSamples | None = None
    ) -> DeviceSurfaceSamples:
        """``count`` area-uniform random samples (asynchronous launch; the arrays are ready in stream order).

        Args:
            count: number of samples, > 0.
            seed: RNG seed; sample i uses ``wp.rand_init(seed, i)``: the same seed gives the same
                triangles on every device (points equal up to float32 rounding), and the first n
                samples do not depend on ``count``.
            out: arrays of exactly ``count`` samples to write into, e.g. from :meth:`allocate`.
        """
        count = _positive_count(count)
        seed = _seed(seed)
        if out is None:
            out = self.allocate(count)
        elif out.count != count:
            raise ValueError(f"out holds {out.count} samples; expected count={count}")
        wp.launch(
            kernels.sample_surface_random,
            dim=count,
            inputs=[self.face_cdf, self.face_guide, self.guide_shift, self.face_frames, seed],
            outputs=[out.points, out.normals, out.triangles],
            device=self.device,
        )
        return out


def sample_surface_arrays(
    mesh: TriangleMesh | SurfaceSampler,
    count: int | None = None,
    *,
    spacing: float | None = None,
    seed: int = 0,
    method: SurfaceMethod = "random",
    device: wp.DeviceLike = None,
    blue_noise_beta: float = BLUE_NOISE_BETA,
) -> DeviceSurfaceSamples:
    """Surface samples as device arrays; see :func:`sample_surface` for the arguments.

    Passing a :class:`SurfaceSampler` instead of a mesh skips rebuilding its tables.
    """
    if method not in SURFACE_METHODS:
        raise ValueError(
            f"method={method!r}: unknown surface sampling method; expected one of {SURFACE_METHODS}"
        )
    sampler = _sampler(mesh, device)
    count = _surface_count(sampler.area, count, spacing)
    if method == "blue_noise":
        return _blue_noise(sampler, count, seed, blue_noise_beta)
    return sampler.sample(count, seed)


def sample_surface(
    mesh: TriangleMesh | SurfaceSampler,
    count: int | None = None,
    *,
    spacing: float | None = None,
    seed: int = 0,
    method: SurfaceMethod = "random",
    device: wp.DeviceLike = None,
    blue_noise_beta: float = BLUE_NOISE_BETA,
) -> SurfaceSamples:
    """Sample points on a mesh surface, uniformly by area.

    Args:
        mesh: the mesh, or a :class:`SurfaceSampler` built from it.
        count: number of samples, > 0. Give exactly one of ``count`` and ``spacing``.
        spacing: mean sample spacing [m], > 0: N = ceil(area / spacing²).
        seed: RNG seed; the same seed gives the same samples (see :meth:`SurfaceSampler.sample`).
        method: ``"random"`` (independent area-uniform samples, Osada et al. 2002) or
            ``"blue_noise"`` (weighted sample elimination, Yuksel 2015: 5N random candidates, the
            N best spread kept; no clumps, at ~5x the sampling cost plus a host-side heap pass).
        device: Warp device; default the current default device.
        blue_noise_beta: weight-limiting β of the blue-noise method (Yuksel 2015, "weight limiting").

    Returns:
        Points, their triangles' unit normals and triangle indices.
    """
    return sample_surface_arrays(
        mesh,
        count,
        spacing=spacing,
        seed=seed,
        method=method,
        device=device,
        blue_noise_beta=blue_noise_beta,
    ).numpy()


def sample_volume_points(mesh: TriangleMesh, spacing: float, *, device: wp.DeviceLike = None) -> wp.array:
    """Lattice nodes of spacing ``spacing`` inside the mesh, as a device array (shape [N], vec3, [m]).

    The lattice is centred on the mesh's bounding box and its cells of volume spacing³ cover the
    box. A node is kept when its generalised winding number is above 0.5
    (``wp.mesh_query_point_sign_winding_number``); the flags are compacted on the device with an
    exclusive prefix sum (``wp.utils.array_scan``).

    The mesh must be closed (:attr:`~warp_erosion.mesh.TriangleMesh.is_closed`), not manifold:
    the winding number is an integer off the surface whenever every edge is walked equally often
    each way, so an edge shared by four faces (common where scanned or modelled parts touch) is
    handled (two cubes sharing an edge sample to exactly their volume, tests/test_sampling.py; issue 15
    reports a 50k-triangle scan with 16 such edges within 0.2% of its volume).
    """
    spacing = _positive_spacing(spacing)
    problem = mesh.closure_problem()
    if problem:
        raise MeshError(
            f"{mesh.name}: volume sampling needs a closed, consistently wound mesh, and {problem}; "
            "repair it (e.g. trimesh.repair.fill_holes, trimesh.repair.fix_winding) or sample its "
            "surface instead"
        )
    device = wp.get_device(device)
    lo, hi = mesh.bounds
    # One node per cell of a grid of cubes of side `spacing` covering the box, centred on it:
    # a box whose sides are whole multiples of the spacing gets its nodes half a spacing inside
    # its faces, never on them (where the inside test is a coin toss and leaves holes).
    dims = np.maximum(np.ceil((hi - lo) / spacing - 1e-9).astype(np.int64), 1)
    node_count = int(np.prod(dims))
    if node_count > _MAX_LATTICE_NODES:
        raise ValueError(
            f"spacing={spacing!r}: a {dims[0]} x {dims[1]} x {dims[2]} lattice ({node_count} nodes) over "
            f"the bounding box of {mesh.name}; expected at most {_MAX_LATTICE_NODES} nodes, "
            "use a larger spacing"
        )
    origin = 0.5 * (lo + hi) - 0.5 * (dims - 1) * spacing

    warp_mesh = wp.Mesh(
        points=wp.array(mesh.vertices.astype(np.float32), dtype=wp.vec3, device=device),
        indices=wp.array(mesh.faces.reshape(-1), dtype=wp.int32, device=device),
        support_winding_number=True,
    )
    lattice_dims = wp.vec3i(*(int(d) for d in dims))
    lattice_origin = wp.vec3(*origin.astype(np.float32))
    max_dist = 2.0 * float(np.linalg.norm(hi - lo)) + 4.0 * spacing

    inside = wp.empty(node_count, dtype=wp.int32, device=device)
    wp.launch(
        kernels.flag_lattice_inside,
        dim=node_count,
        inputs=[warp_mesh.id, lattice_dims, lattice_origin, float(spacing), max_dist],
        outputs=[inside],
        device=device,
    )
    offsets = wp.empty_like(inside)
    wp.utils.array_scan(inside, offsets, inclusive=False)
    count = int(
        offsets[node_count - 1 : node_count].numpy()[0] + inside[node_count - 1 : node_count].numpy()[0]
    )

    points = wp.empty(count, dtype=wp.vec3, device=device)
    if count > 0:
        wp.launch(
            kernels.compact_lattice_inside,
            dim=node_count,
            inputs=[lattice_dims, lattice_origin, float(spacing), inside, offsets],
            outputs=[points],
            device=device,
        )
    return points


def sample_volume(mesh: TriangleMesh, spacing: float, *, device: wp.DeviceLike = None) -> VolumeSamples:
    """Fill a closed mesh with a cubic lattice of spacing ``spacing`` [m] (docs/physics.md §1).

    Returns the nodes inside, with ``volume_estimate = count × spacing³`` next to the mesh's exact
    volume so the discretisation error can be read off.

    Raises:
        ValueError: ``spacing`` not a positive number, or a lattice too large.
        MeshError: the mesh is open or inconsistently wound (the inside test needs a closed
            surface); the message says which, with the number of edges.
    """
    points = sample_volume_points(mesh, spacing, device=device).numpy().reshape(-1, 3)
    spacing = float(spacing)
    return VolumeSamples(
        points=points,
        spacing=spacing,
        volume_estimate=points.shape[0] * spacing**3,
        exact_volume=mesh.volume,
    )


def write_ply(path: str | Path, points: np.ndarray, normals: np.ndarray) -> Path:
    """Write a point cloud with normals as binary PLY (x y z nx ny nz, float32) through trimesh."""
    import trimesh

    points = np.asarray(points, dtype=np.float32)
    normals = np.asarray(normals, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {points.shape}")
    if normals.shape != points.shape:
        raise ValueError(f"normals: expected shape {points.shape} like points, got {normals.shape}")
    cloud = trimesh.Trimesh(vertices=points, faces=None, vertex_normals=normals, process=False)
    data = trimesh.exchange.ply.export_ply(cloud, encoding="binary", vertex_normal=True)
    path = Path(path)
    path.write_bytes(data)
    return path


def _sampler(mesh: TriangleMesh | SurfaceSampler, device: wp.DeviceLike) -> SurfaceSampler:
    if isinstance(mesh, SurfaceSampler):
        if device is not None and wp.get_device(device) != mesh.device:
            raise ValueError(
                f"device={device!r}: the SurfaceSampler lives on {mesh.device}; expected None or that device"
            )
        return mesh
    if not isinstance(mesh, TriangleMesh):
        raise TypeError(f"mesh: expected a TriangleMesh or SurfaceSampler, got {type(mesh).__name__}")
    return SurfaceSampler(mesh, device)


def _surface_count(area: float, count: int | None, spacing: float | None) -> int:
    if (count is None) == (spacing is None):
        raise ValueError(
            f"count={count!r}, spacing={spacing!r}: expected exactly one of count (number of samples) "
            "and spacing (mean distance between samples [m])"
        )
    if count is not None:
        return _positive_count(count)
    spacing = _positive_spacing(spacing)
    return max(1, math.ceil(area / spacing**2))


def _positive_count(count) -> int:
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count <= 0:
        raise ValueError(f"count={count!r}: expected a positive integer number of samples")
    if count > 2**31 - 1:
        raise ValueError(f"count={count!r}: expected at most {2**31 - 1} samples (int32 indices)")
    return int(count)


def _positive_spacing(spacing) -> float:
    if isinstance(spacing, bool) or not isinstance(spacing, int | float | np.integer | np.floating):
        raise ValueError(f"spacing={spacing!r}: expected a positive distance [m]")
    if not math.isfinite(spacing) or spacing <= 0:
        raise ValueError(f"spacing={spacing!r}: expected a positive, finite distance [m]")
    return float(spacing)


def _seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed={seed!r}: expected an integer")
    # rand_init takes a 32-bit int: wrap other seeds into its range (identity on [-2^31, 2^31)).
    return (int(seed) + 2**31) % 2**32 - 2**31


def _blue_noise(sampler: SurfaceSampler, count: int, seed: int, beta: float) -> DeviceSurfaceSamples:
    """Weighted sample elimination (Yuksel 2015) over 5 × count random candidates.

    Distances are Euclidean in 3D; the weight radius uses the 2D (surface) bound
    r_max = sqrt(A / (2 sqrt(3) N)) (Yuksel 2015), d_max = 2 r_max, and weight limiting
    d_min = d_max β (1 - (N/M)^γ). Pair weights come from a Warp hash grid and kernel; the
    elimination itself (pop the heaviest sample, lower its neighbours' weights) is inherently
    sequential and runs on the host with a binary heap whose keys are refreshed lazily.
    """
    if not (isinstance(beta, int | float) and 0.0 <= beta < 1.0):
        raise ValueError(f"blue_noise_beta={beta!r}: expected a number in [0, 1)")
    device = sampler.device
    candidate_count = BLUE_NOISE_CANDIDATE_FACTOR * count
    candidates = sampler.sample(candidate_count, seed)

    r_max = math.sqrt(sampler.area / (2.0 * math.sqrt(3.0) * count))
    d_max = 2.0 * r_max
    d_min = d_max * beta * (1.0 - (count / candidate_count) ** BLUE_NOISE_GAMMA)

    lo, hi = sampler.mesh.bounds
    cells = np.clip(np.ceil((hi - lo) / d_max), 1, 128).astype(int)
    grid = wp.HashGrid(int(cells[0]), int(cells[1]), int(cells[2]), device=device)
    grid.build(candidates.points, d_max)

    counts = wp.empty(candidate_count, dtype=wp.int32, device=device)
    wp.launch(
        kernels.count_candidate_neighbours,
        dim=candidate_count,
        inputs=[grid.id, d_max, candidates.points],
        outputs=[counts],
        device=device,
    )
    offsets = wp.empty_like(counts)
    wp.utils.array_scan(counts, offsets, inclusive=False)
    offsets_host = offsets.numpy()
    counts_host = counts.numpy()
    pair_count = int(offsets_host[-1] + counts_host[-1])
    neighbours = wp.empty(max(pair_count, 1), dtype=wp.int32, device=device)
    pair_weights = wp.empty(max(pair_count, 1), dtype=wp.float32, device=device)
    weights = wp.empty(candidate_count, dtype=wp.float32, device=device)
    wp.launch(
        kernels.gather_candidate_weights,
        dim=candidate_count,
        inputs=[grid.id, d_min, d_max, BLUE_NOISE_ALPHA, candidates.points, offsets],
        outputs=[neighbours, pair_weights, weights],
        device=device,
    )

    keep = _eliminate(
        weights.numpy().astype(np.float64),
        np.append(offsets_host, pair_count),
        neighbours.numpy()[:pair_count],
        pair_weights.numpy()[:pair_count].astype(np.float64),
        count,
    )
    if keep.size != count:
        raise AssertionError(f"sample elimination kept {keep.size} samples; expected {count}")
    return DeviceSurfaceSamples(
        points=wp.array(candidates.points.numpy()[keep], dtype=wp.vec3, device=device),
        normals=wp.array(candidates.normals.numpy()[keep], dtype=wp.vec3, device=device),
        triangles=wp.array(candidates.triangles.numpy()[keep], dtype=wp.int32, device=device),
    )


def _eliminate(
    weights: np.ndarray,
    offsets: np.ndarray,
    neighbours: np.ndarray,
    pair_weights: np.ndarray,
    keep_count: int,
) -> np.ndarray:
    """Indices (ascending) of the ``keep_count`` samples left after removing the heaviest one at a time.

    Weights only ever decrease, so every heap key is an upper bound of its sample's weight. A popped
    key that is stale (above the current weight) is pushed back with the current weight; a popped
    key that is current is the true maximum. This keeps the heap at one entry per sample instead of
    one per update, which halves the run time of the pure-Python loop.
    """
    weight = weights.tolist()
    start = offsets.tolist()
    nbr = neighbours.tolist()
    pair = pair_weights.tolist()
    alive = [True] * len(weight)
    heap = [(-w, i) for i, w in enumerate(weight)]
    heapq.heapify(heap)
    remaining = len(weight)
    pop, push = heapq.heappop, heapq.heappush
    while remaining > keep_count:
        negative_key, i = pop(heap)
        current = weight[i]
        if -negative_key != current:
            push(heap, (-current, i))
            continue
        alive[i] = False
        remaining -= 1
        for slot in range(start[i], start[i + 1]):
            j = nbr[slot]
            if alive[j]:
                weight[j] -= pair[slot]
    return np.flatnonzero(np.asarray(alive))
