"""Meshing a weighted particle set on a Warp device: the colour field on a node grid
(kernels/surface.py), Warp's marching cubes, optional Taubin smoothing, field normals.

One :class:`SurfaceMesher` serves the particle array of one simulation (or any point array):
:meth:`SurfaceMesher.build` sorts the particles into a neighbour grid once, and
:meth:`SurfaceMesher.mesh` meshes any set of them (the fluid, one solid object) from there.
Everything runs on the device; the host reads back the set's bounds (one copy, to size the node
grid) and the marching cubes read back their vertex and triangle counts.

Marching cubes: ``warp.geometry.IsoSurfaceMarchingCubes.extract`` (Warp 1.20; the older
``wp.MarchingCubes`` is its deprecated alias). Its kernels are plain Warp kernels, so it runs on
the CPU as on CUDA; it shares each vertex between the cells around its edge, so a surface that
stays inside the grid comes out closed and manifold. The node grid is padded by R plus one cell
around the set, where φ = 0, so every surface stays inside.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass

import numpy as np
import warp as wp
import warp.geometry  # noqa: F401  (wp.geometry.IsoSurfaceMarchingCubes)

from ..kernels import surface as k_surface
from ..neighbours import NeighbourGrid

log = logging.getLogger(__name__)

__all__ = ["MAX_NODES", "SurfaceMesh", "SurfaceMesher", "SurfaceOptions", "mesh_points"]

MAX_NODES = 2**26
"""Most nodes of one field grid (67 M: ~3 GB with the marching cubes' own buffers); a set
spread wider gets coarser cells (×1.25 until it fits), with a warning."""

TAUBIN_LAMBDA, TAUBIN_MU = 0.5, -0.53
"""Taubin (1995) λ|μ smoothing: each pass a shrinking step λ and an inflating step μ, |μ| > λ, so
that the mesh is smoothed without the shrinkage of plain Laplacian steps."""


@dataclass(frozen=True)
class SurfaceOptions:
    """How a surface is reconstructed; lengths in multiples of the set's particle spacing."""

    radius: float = 2.0
    """Kernel support R over the spacing (splashsurf's ``smoothing_length`` × 2 × radius)."""
    cell: float = 0.5
    """Edge of the marching-cubes cells over the spacing."""
    iso: float = 0.6
    """Level of φ that is the surface (φ ≈ 1 inside; splashsurf's default 0.6)."""
    smoothing: int = 0
    """Taubin λ|μ smoothing passes over the mesh (0: none)."""

    @classmethod
    def of(cls, output) -> SurfaceOptions:
        """The options of an :class:`~warp_erosion.config.OutputConfig`."""
        return cls(output.surface_radius, output.surface_cell, output.surface_iso, output.surface_smoothing)


class SurfaceMesh:
    """A triangle mesh of one surface: device arrays, with NumPy copies made on first use.

    ``vertices`` (V, 3) float32 [m], ``faces`` (F, 3) int32 (counter-clockwise seen from
    outside), ``normals`` (V, 3) float32 unit outward vertex normals; ``cell`` the marching-cubes
    cell [m] it was made with; ``object_index`` the solid object it is the surface of (-1: fluid).
    """

    def __init__(
        self,
        name: str,
        vertices: wp.array,
        faces: wp.array,
        normals: wp.array,
        cell: float,
        object_index: int = -1,
    ):
        self.name = name
        self.object_index = int(object_index)
        self.device_vertices, self.device_faces, self.device_normals = vertices, faces, normals
        self.cell = float(cell)

    @functools.cached_property
    def vertices(self) -> np.ndarray:
        return self.device_vertices.numpy().reshape(-1, 3)

    @functools.cached_property
    def faces(self) -> np.ndarray:
        return self.device_faces.numpy().reshape(-1, 3)

    @functools.cached_property
    def normals(self) -> np.ndarray:
        return self.device_normals.numpy().reshape(-1, 3)

    def __len__(self) -> int:
        return self.device_faces.shape[0] // 3

    @property
    def volume(self) -> float:
        """Enclosed volume [m³] (divergence theorem Σ v0 · (v1 × v2) / 6, float64); meaningful
        for a closed mesh."""
        v = self.vertices.astype(np.float64)
        a, b, c = (v[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def to_trimesh(self):
        """A ``trimesh.Trimesh`` of the mesh (not processed: vertices and faces as they are)."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, vertex_normals=self.normals, process=False)

    def __repr__(self) -> str:
        return f"SurfaceMesh({self.name!r}, {len(self.vertices)} vertices, {len(self)} triangles)"


def node_grid(lower, upper, cell: float, pad: float, max_nodes: int = MAX_NODES):
    """(lower corner, cell, nodes per axis) of a node grid covering [lower, upper] padded by
    ``pad``, its corner on the lattice of ``cell`` from the origin (so that a set moving between
    frames keeps the same nodes); the cell grows ×1.25 until at most ``max_nodes`` nodes."""
    lower, upper = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    size = float(cell)
    while True:
        corner = np.floor((lower - pad - size) / size) * size
        dims = np.ceil((upper + pad + size - corner) / size).astype(np.int64) + 1
        if int(np.prod(dims)) <= max_nodes:
            return corner, size, tuple(int(d) for d in dims)
        size *= 1.25


class SurfaceMesher:
    """Meshes sets of one particle array on ``device`` (see the module notes).

    Args:
        capacity: most particles :meth:`build` is given.
        lower, upper: the box the neighbour grid covers (particles outside it still count:
            they fall into its border cells).
        cell_size: the neighbour grid's cells [m] (any size gives the same sums; about the
            kernel support is quick).
    """

    def __init__(self, device, capacity: int, lower, upper, cell_size: float, max_nodes: int = MAX_NODES):
        self.device = wp.get_device(device)
        self.capacity = max(int(capacity), 1)
        self.neighbours = NeighbourGrid(lower, upper, cell_size, self.capacity, self.device)
        self.max_nodes = int(max_nodes)
        self.positions: wp.array | None = None
        self._weights = wp.zeros(self.capacity, dtype=float, device=self.device)
        self._scale = wp.zeros(self.capacity, dtype=float, device=self.device)
        self._bounds = wp.zeros(6, dtype=float, device=self.device)
        self._count = wp.zeros(1, dtype=wp.int32, device=self.device)
        self._fields: dict[tuple, wp.array] = {}
        self.warned_coarse = False

    def build(self, positions: wp.array) -> None:
        """Sort ``positions`` (the particles of every set to come) into the neighbour grid."""
        self.positions = positions
        self.neighbours.build(positions)

    def data(self, radius: float) -> k_surface.SurfaceData:
        d = k_surface.SurfaceData()
        d.positions = self.positions
        d.weights = self._weights
        d.scale = self._scale
        d.radius = float(radius)
        return d

    def select(self, kind: int, object_index: int, phase, object_id, remaining) -> tuple[int, np.ndarray]:
        """Weights of a set (:func:`kernels.surface.select_set`); returns its size and bounds."""
        n = self.positions.shape[0]
        self._bounds.fill_(math.inf)
        self._count.zero_()
        if n:
            wp.launch(
                k_surface.select_set,
                n,
                [int(kind), int(object_index), self.positions, phase, object_id, remaining],
                [self._weights, self._bounds, self._count],
                device=self.device,
            )
        bounds = self._bounds.numpy()
        return int(self._count.numpy()[0]), np.stack([bounds[:3], -bounds[3:]])

    def field(self, radius: float, lower, cell: float, dims) -> wp.array:
        """−φ on the node grid (after :meth:`select` and :meth:`scale`)."""
        key = tuple(dims)
        if key not in self._fields:
            self._fields = {key: wp.zeros(key, dtype=float, device=self.device)}  # one kept
        field = self._fields[key]
        wp.launch(
            k_surface.node_field,
            key,
            [self.neighbours.grid, self.data(radius), wp.vec3(*(float(v) for v in lower)), float(cell)],
            [field],
            device=self.device,
        )
        return field

    def scale(self, radius: float) -> None:
        """w_i / n_i of the selected set."""
        n = self.positions.shape[0]
        if n:
            wp.launch(
                k_surface.particle_scale,
                n,
                [self.neighbours.grid, self.data(radius)],
                [self._scale],
                device=self.device,
            )

    def mesh(
        self,
        name: str,
        kind: int,
        object_index: int,
        spacing: float,
        options: SurfaceOptions,
        phase,
        object_id,
        remaining,
    ) -> SurfaceMesh:
        """The surface of one set of the particles given to :meth:`build`: the fluid
        (``kind`` 0) or solid object ``object_index`` (``kind`` 1), from the state arrays."""
        radius, cell = options.radius * spacing, options.cell * spacing
        count, (low, high) = self.select(kind, object_index, phase, object_id, remaining)
        if count == 0:
            return self.empty(name, cell, object_index)
        self.scale(radius)
        corner, size, dims = node_grid(low, high, cell, radius, self.max_nodes)
        if size > cell * (1 + 1e-9) and not self.warned_coarse:
            log.warning(
                "surface %r: a %s node grid of %g m cells would exceed %d nodes; meshing with %g m cells",
                name, "×".join(str(int(math.ceil(d * size / cell))) for d in dims), cell, self.max_nodes, size,
            )  # fmt: skip
            self.warned_coarse = True
        field = self.field(radius, corner, size, dims)
        upper = corner + size * (np.asarray(dims) - 1)
        vertices, faces = wp.geometry.IsoSurfaceMarchingCubes.extract(
            field, threshold=-float(options.iso), lower=tuple(corner.tolist()), upper=tuple(upper.tolist())
        )
        if faces.shape[0] == 0:
            return self.empty(name, size, object_index)
        vertices = self.smooth(vertices, faces, options.smoothing)
        return SurfaceMesh(name, vertices, faces, self.normals(radius, vertices), size, object_index)

    def smooth(self, vertices: wp.array, faces: wp.array, passes: int) -> wp.array:
        """``passes`` Taubin λ|μ passes (float atomics: on CUDA the sums' order, and so the last
        bits, vary from run to run)."""
        if passes <= 0:
            return vertices
        v = vertices.shape[0]
        sums = wp.zeros(v, dtype=wp.vec3, device=self.device)
        counts = wp.zeros(v, dtype=float, device=self.device)
        other = wp.empty_like(vertices)
        for _ in range(passes):
            for factor in (TAUBIN_LAMBDA, TAUBIN_MU):
                sums.zero_()
                counts.zero_()
                wp.launch(
                    k_surface.edge_sums,
                    faces.shape[0] // 3,
                    [vertices, faces],
                    [sums, counts],
                    device=self.device,
                )
                wp.launch(
                    k_surface.umbrella_step, v, [factor, sums, counts, vertices], [other], device=self.device
                )
                vertices, other = other, vertices
        return vertices

    def normals(self, radius: float, vertices: wp.array) -> wp.array:
        out = wp.empty(vertices.shape[0], dtype=wp.vec3, device=self.device)
        wp.launch(
            k_surface.vertex_normals,
            vertices.shape[0],
            [self.neighbours.grid, self.data(radius), vertices],
            [out],
            device=self.device,
        )
        return out

    def field_at(self, points: np.ndarray, radius: float) -> np.ndarray:
        """φ at ``points`` (host (M, 3)) for the last selected and scaled set (tests)."""
        points = wp.array(np.asarray(points, np.float32).reshape(-1, 3), dtype=wp.vec3, device=self.device)
        out = wp.zeros(points.shape[0], dtype=float, device=self.device)
        if points.shape[0]:
            wp.launch(
                k_surface.point_field,
                points.shape[0],
                [self.neighbours.grid, self.data(radius), points],
                [out],
                device=self.device,
            )
        return out.numpy()

    def empty(self, name: str, cell: float, object_index: int = -1) -> SurfaceMesh:
        """A mesh of no triangles (an empty set, or one too thin for the iso level)."""
        vec = wp.zeros(0, dtype=wp.vec3, device=self.device)
        return SurfaceMesh(
            name, vec, wp.zeros(0, dtype=wp.int32, device=self.device), vec, cell, object_index
        )


def set_arrays(weights: np.ndarray | None, count: int, device) -> tuple[wp.array, wp.array, wp.array]:
    """(phase, object_id, remaining) that make ``count`` points one set: all fluid, or, with
    ``weights``, solid object 0 with ``remaining`` = weights."""
    if weights is None:
        phase = np.zeros(count, np.int32)
        remaining = np.ones(count, np.float32)
    else:
        phase = np.ones(count, np.int32)
        remaining = np.asarray(weights, np.float32).reshape(count)
    return (
        wp.array(phase, dtype=wp.int32, device=device),
        wp.zeros(count, dtype=wp.int32, device=device),
        wp.array(remaining, dtype=float, device=device),
    )


def mesh_points(
    points: np.ndarray,
    spacing: float,
    options: SurfaceOptions | None = None,
    *,
    weights: np.ndarray | None = None,
    device=None,
    name: str = "surface",
) -> SurfaceMesh:
    """The surface of a point set (host (N, 3) [m]) of particle ``spacing`` [m]: each point of
    weight 1, or ``weights`` (as a solid's ``remaining``; 0 leaves a point out)."""
    options = options or SurfaceOptions()
    if not spacing > 0 or not math.isfinite(spacing):
        raise ValueError(f"spacing = {spacing!r}: expected a positive length in metres")
    points = np.asarray(points, np.float32).reshape(-1, 3)
    device = wp.get_device(device)
    finite = points[np.all(np.isfinite(points), axis=1)]
    low = finite.min(axis=0) if len(finite) else np.zeros(3)
    high = finite.max(axis=0) if len(finite) else np.ones(3)
    radius = options.radius * spacing
    mesher = SurfaceMesher(device, len(points), low, high + radius, radius)
    mesher.build(wp.array(points, dtype=wp.vec3, device=device))
    arrays = set_arrays(weights, len(points), device)
    kind = k_surface.KIND_FLUID if weights is None else k_surface.KIND_SOLID
    return mesher.mesh(name, kind, 0 if weights is not None else -1, spacing, options, *arrays)
