"""Triangle meshes: loading, placing and checking the solid a point cloud is sampled from.

:func:`load_mesh` reads a file (OBJ, STL, PLY, GLB/GLTF, OFF through trimesh; USD through pxr) or
builds a built-in mesh by name, applies scale -> rotation -> translation, and returns a validated
:class:`TriangleMesh`. Every problem with the input is a :class:`MeshError` that names the file or
the built-in and says what was expected.
"""

from __future__ import annotations

import difflib
import logging
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .errors import InputError, one_line

__all__ = ["BUILTIN_MESHES", "MeshError", "TriangleMesh", "load_mesh", "resolve_mesh_source"]

logger = logging.getLogger(__name__)

BUILTIN_MESHES = ("bunny", "sphere", "box", "torus", "cylinder", "cone")
"""Names :func:`load_mesh` accepts instead of a file.

- ``bunny``: the Stanford bunny shipped with warp-lang (``bunny.usd``, prim ``/root/bunny``),
  12,200 triangles, watertight, Y-up, about 1.6 m tall.
- ``sphere``: icosphere of radius 1 m (4 subdivisions, 5,120 triangles).
- ``box``: cube of edge 1 m centred at the origin.
- ``torus``: major radius 1 m, minor radius 0.25 m, about the z axis (64 x 32 sections).
- ``cylinder``: radius 0.5 m, height 1 m, centred at the origin, axis along y (64 sections).
- ``cone``: base radius 0.5 m at y = -0.5, apex at y = +0.5 (64 sections).
"""

TRIMESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")

# "file.usd:/prim/path": the prim path starts with "/" and follows a USD file name.
_USD_PRIM_PATTERN = re.compile(r"^(?P<file>.+\.usd[acz]?):(?P<prim>/.*)$", re.IGNORECASE)

# A face is degenerate when its area is below this fraction of the squared bounding-box diagonal:
# far below float32 position resolution, so sampling could never tell it from a zero-area face.
_DEGENERATE_AREA_FRACTION = 1e-12


class MeshError(InputError):
    """A mesh source that cannot be used: missing file, unknown name, empty or invalid geometry."""


@dataclass(frozen=True, eq=False, repr=False)
class TriangleMesh:
    """An immutable triangle mesh with consistent outward winding expected for volume work.

    Construction validates the arrays (shape, finite coordinates, face indices in range) and drops
    zero-area faces with a logged warning; a mesh with nothing left raises :class:`MeshError`.
    The arrays are stored read-only so the cached areas and normals cannot go stale.
    """

    vertices: np.ndarray
    """Vertex positions [m], shape (V, 3), float64."""
    faces: np.ndarray
    """Vertex indices of each triangle, counter-clockwise seen from outside, shape (F, 3), int32."""
    name: str = "mesh"
    """Where the mesh came from (built-in name or file), used in messages."""

    def __post_init__(self) -> None:
        vertices = np.array(self.vertices, dtype=np.float64, copy=True)
        faces_in = np.asarray(self.faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise MeshError(f"{self.name}: vertices must have shape (V, 3), got {vertices.shape}")
        if faces_in.size == 0 or vertices.shape[0] == 0:
            raise MeshError(
                f"{self.name}: the mesh is empty ({vertices.shape[0]} vertices, {faces_in.size // 3} "
                "triangles); expected at least one triangle"
            )
        if faces_in.ndim != 2 or faces_in.shape[1] != 3:
            raise MeshError(f"{self.name}: faces must have shape (F, 3) triangles, got {faces_in.shape}")
        if not np.issubdtype(faces_in.dtype, np.integer):
            raise MeshError(
                f"{self.name}: faces must hold integer vertex indices, got dtype {faces_in.dtype}"
            )
        bad = ~np.isfinite(vertices).all(axis=1)
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            raise MeshError(
                f"{self.name}: {int(bad.sum())} of {vertices.shape[0]} vertices have NaN or Inf coordinates "
                f"(first: vertex {first} = {vertices[first].tolist()}); expected finite positions"
            )
        if faces_in.min() < 0 or faces_in.max() >= vertices.shape[0]:
            raise MeshError(
                f"{self.name}: face indices span [{int(faces_in.min())}, {int(faces_in.max())}] but "
                f"there are {vertices.shape[0]} vertices; expected indices in [0, {vertices.shape[0] - 1}]"
            )
        faces = faces_in.astype(np.int32)

        areas = _face_areas(vertices, faces)
        diagonal = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
        degenerate = areas <= _DEGENERATE_AREA_FRACTION * diagonal**2
        if degenerate.all():
            raise MeshError(
                f"{self.name}: all {faces.shape[0]} triangles have zero area; expected a surface with area"
            )
        if degenerate.any():
            logger.warning(
                "%s: removed %d zero-area triangles of %d", self.name, int(degenerate.sum()), faces.shape[0]
            )
            faces = faces[~degenerate]

        vertices.setflags(write=False)
        faces.setflags(write=False)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)

    def __repr__(self) -> str:
        # Short: a mesh stands in scene configs and error messages, where its arrays would not fit.
        return f"TriangleMesh({self.name!r}, {self.vertex_count} vertices, {self.face_count} triangles)"

    @property
    def vertex_count(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def face_count(self) -> int:
        return int(self.faces.shape[0])

    @cached_property
    def face_areas(self) -> np.ndarray:
        """Area of each triangle [m²], shape (F,), float64."""
        areas = _face_areas(self.vertices, self.faces)
        areas.setflags(write=False)
        return areas

    @cached_property
    def face_normals(self) -> np.ndarray:
        """Unit normal of each triangle, (B - A) x (C - A) normalised, shape (F, 3), float64."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        n.setflags(write=False)
        return n

    @property
    def area(self) -> float:
        """Total surface area [m²]."""
        return float(self.face_areas.sum())

    @cached_property
    def volume(self) -> float:
        """Enclosed volume [m³] by the divergence theorem: sum over faces of A · (B x C) / 6.

        Exact for a closed, consistently wound mesh (positive when the normals point outwards);
        meaningless for an open one — check :attr:`is_closed` first.
        """
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)

    @property
    def bounds(self) -> np.ndarray:
        """Axis-aligned bounding box [m]: row 0 the minimum corner, row 1 the maximum, shape (2, 3)."""
        used = self.vertices[np.unique(self.faces)]
        return np.stack([used.min(axis=0), used.max(axis=0)])

    @property
    def bounding_box_diagonal(self) -> float:
        """Length of the bounding-box diagonal [m]."""
        lo, hi = self.bounds
        return float(np.linalg.norm(hi - lo))

    @cached_property
    def is_watertight(self) -> bool:
        """Closed, consistently wound and manifold: every directed edge occurs once and its
        reverse once. The strictest test; volume sampling needs only :attr:`is_closed`."""
        edges = self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
        n = np.int64(self.vertex_count)
        keys = edges[:, 0] * n + edges[:, 1]
        reverse = edges[:, 1] * n + edges[:, 0]
        unique = np.unique(keys)
        if unique.size != keys.size:
            return False
        return bool(np.isin(reverse, unique, assume_unique=False).all())

    @cached_property
    def edge_counts(self) -> dict[str, int]:
        """How the triangles meet along their edges (undirected edges, each counted once), from
        the balance of each edge: how often it is walked one way minus the other way.

        - ``"open"``: an odd balance, so one side is unmatched: the rim of a hole (an edge of one
          triangle) or of a dangling sheet;
        - ``"misoriented"``: an even balance other than 0: neighbours that disagree on which side
          is outside;
        - ``"non_manifold"``: edges of more than two triangles (scans and CAD exports have them
          where parts touch); balanced ones do not open the surface.
        """
        edges = self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
        forward = edges[:, 0] < edges[:, 1]
        low = np.where(forward, edges[:, 0], edges[:, 1])
        high = np.where(forward, edges[:, 1], edges[:, 0])
        keys, inverse = np.unique(low * np.int64(self.vertex_count) + high, return_inverse=True)
        uses = np.bincount(inverse, minlength=keys.size)
        balance = np.bincount(inverse, weights=np.where(forward, 1, -1), minlength=keys.size).astype(np.int64)
        return {
            "open": int(np.count_nonzero(balance % 2)),
            "misoriented": int(np.count_nonzero((balance != 0) & (balance % 2 == 0))),
            "non_manifold": int(np.count_nonzero(uses > 2)),
        }

    @property
    def is_closed(self) -> bool:
        """Every edge is walked as often in one direction as in the other: a closed, consistently
        wound surface, manifold or not. That is what the generalised winding number (Jacobson
        et al. 2013) needs to be 1 inside and 0 outside, so volume sampling asks only this; an
        edge shared by four faces, two each way, is fine."""
        counts = self.edge_counts
        return counts["open"] == 0 and counts["misoriented"] == 0

    def closure_problem(self) -> str:
        """Why the mesh is not closed, in words ("" when it is): open edges (holes) and
        misoriented ones are told apart, with their counts, and non-manifold edges are said not
        to be the problem."""
        counts = self.edge_counts
        problems = []
        if counts["open"]:
            problems.append(f"it is open: {counts['open']} boundary edges have an unmatched side (holes)")
        if counts["misoriented"]:
            problems.append(
                f"{counts['misoriented']} edges join triangles wound in opposite senses (inconsistent "
                "orientation)"
            )
        if problems and counts["non_manifold"]:
            problems.append(
                f"non-manifold edges ({counts['non_manifold']}, shared by more than two triangles) are not "
                "the problem"
            )
        return "; ".join(problems)

    def to_trimesh(self):
        """The same geometry as a ``trimesh.Trimesh`` (no merging or repair)."""
        import trimesh

        return trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False)


def _face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def load_mesh(
    source: str | Path | TriangleMesh | object,
    *,
    scale: float | Sequence[float] = 1.0,
    rotation: Sequence[float] = (0.0, 0.0, 0.0),
    translation: Sequence[float] = (0.0, 0.0, 0.0),
) -> TriangleMesh:
    """Load a mesh file, build a built-in mesh or take a mesh in memory, then place it.

    Args:
        source: a file path (OBJ, STL, PLY, GLB, GLTF, OFF via trimesh; USD/USDA/USDC/USDZ via pxr,
            optionally ``"file.usd:/prim/path"`` to pick one ``UsdGeom.Mesh``, else all meshes of the
            stage are merged in world space; a relative path is resolved against the working
            directory), one of :data:`BUILTIN_MESHES`, a :class:`TriangleMesh` or a
            ``trimesh.Trimesh``.
        scale: uniform factor or per-axis (sx, sy, sz), applied first. A negative determinant
            mirrors the mesh; the winding is flipped so normals still point outwards.
        rotation: Euler angles [deg] about the fixed x, then y, then z axes (R = Rz Ry Rx),
            applied after scaling.
        translation: offset [m], applied last.

    Returns:
        The placed mesh. A closed mesh that is wound inside out (negative volume) is flipped, with a
        warning.

    Raises:
        MeshError: missing or unreadable file, unknown built-in name, unsupported suffix, empty mesh,
            NaN/Inf vertices, only zero-area triangles.
        ValueError: a malformed ``scale``, ``rotation`` or ``translation``.
    """
    transform = _placement_matrix(scale, rotation)
    offset = _vector3("translation", translation)

    vertices, faces, name = _read_source(source)
    vertices = vertices @ transform.T + offset
    if np.linalg.det(transform) < 0.0:
        faces = faces[:, ::-1]

    mesh = TriangleMesh(vertices, faces, name)
    if mesh.is_closed and mesh.volume < 0.0:
        logger.warning(
            "%s: closed mesh is wound inside out (volume %.6g); flipping its faces", name, mesh.volume
        )
        mesh = TriangleMesh(mesh.vertices, mesh.faces[:, ::-1], name)
    return mesh


def as_triangle_mesh(value: object) -> TriangleMesh | None:
    """``value`` as a :class:`TriangleMesh` if it is a mesh in memory (a TriangleMesh, or a
    ``trimesh.Trimesh`` copied without merging or repair), else None."""
    if isinstance(value, TriangleMesh):
        return value
    trimesh = sys.modules.get("trimesh")  # a Trimesh can only exist once trimesh is imported
    if trimesh is not None and isinstance(value, trimesh.Trimesh):
        name = str(value.metadata.get("file_name") or "trimesh")
        return TriangleMesh(np.asarray(value.vertices), np.asarray(value.faces), name)
    return None


def resolve_mesh_source(source: str | Path, base: Path, rule: str = "the working directory") -> str:
    """The mesh a ``mesh`` value names: a built-in name as it is, a file as its absolute path
    (a relative path joined to ``base``; a USD ``:/prim/path`` suffix kept).

    A built-in name loses to a file of that name in ``base``, as it always has to one in the
    working directory. ``rule`` says in messages what ``base`` is ("the scene file's folder").

    Raises:
        MeshError: a NUL byte, an unknown built-in name, or a file that does not exist (the
            message names the resolved path and the rule).
    """
    text = str(source)
    if "\x00" in text:
        raise MeshError("the mesh path contains a NUL byte; expected a file path or a built-in mesh name")
    base = Path(base)
    prim = ""
    match = _USD_PRIM_PATTERN.match(text)
    if match and not _exists(base / text):
        text, prim = match.group("file"), ":" + match.group("prim")
    path = Path(text)
    resolved = path if path.is_absolute() else base / path
    if _exists(resolved):
        return str(resolved) + prim
    if isinstance(source, str) and not prim and text.lower() in BUILTIN_MESHES:
        return text
    looks_like_file = path.suffix != "" or "/" in text or "\\" in text or bool(prim)
    if isinstance(source, str) and not looks_like_file:
        hint = difflib.get_close_matches(text.lower(), BUILTIN_MESHES, n=1)
        suggestion = f" Did you mean '{hint[0]}'?" if hint else ""
        raise MeshError(
            f"unknown mesh '{text}': not a file and not a built-in mesh; expected a file path or one of "
            f"{', '.join(BUILTIN_MESHES)}.{suggestion}"
        )
    shown = str(resolved) if len(str(resolved)) <= 300 else str(resolved)[:300] + "…"
    where = "" if path.is_absolute() else f" (a relative mesh path is resolved against {rule})"
    raise MeshError(f"mesh file not found: {shown}{where}")


def _exists(path: Path) -> bool:
    """``path.exists()``, with a name too long for the file system (or otherwise unusable)
    counted as absent rather than raised."""
    try:
        return path.exists()
    except (OSError, ValueError):
        return False


def _vector3(argument: str, value: float | Sequence[float]) -> np.ndarray:
    try:
        vector = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{argument}={value!r}: expected three numbers") from error
    if vector.shape != (3,) or not np.isfinite(vector).all():
        raise ValueError(f"{argument}={value!r}: expected three finite numbers")
    return vector


def _placement_matrix(scale: float | Sequence[float], rotation: Sequence[float]) -> np.ndarray:
    """R @ S: scale first, then rotate about x, y, z (fixed axes)."""
    if np.ndim(scale) == 0:
        try:
            scale = [float(scale)] * 3
        except (TypeError, ValueError) as error:
            raise ValueError(f"scale={scale!r}: expected a number or three numbers") from error
    factors = _vector3("scale", scale)
    if (factors == 0.0).any():
        raise ValueError(f"scale={scale!r}: expected non-zero factors (a zero factor flattens the mesh)")
    rx, ry, rz = np.radians(_vector3("rotation", rotation))
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    rot_x = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    rot_y = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rot_z = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return rot_z @ rot_y @ rot_x @ np.diag(factors)


def _read_source(source) -> tuple[np.ndarray, np.ndarray, str]:
    """(vertices, faces, name) from a mesh in memory, a built-in name or a file path (relative
    to the working directory)."""
    mesh = as_triangle_mesh(source)
    if mesh is not None:
        return np.array(mesh.vertices), np.array(mesh.faces), mesh.name
    if not isinstance(source, str | Path):
        raise MeshError(
            f"mesh source of type {type(source).__name__}: expected a file path, a built-in mesh name, "
            "a TriangleMesh or a trimesh.Trimesh"
        )
    resolved = resolve_mesh_source(source, Path.cwd())
    if resolved == str(source) and isinstance(source, str) and source.lower() in BUILTIN_MESHES:
        return _builtin(source.lower())

    prim_path = None
    match = _USD_PRIM_PATTERN.match(resolved)
    if match and not _exists(Path(resolved)):
        resolved, prim_path = match.group("file"), match.group("prim")
    path = Path(resolved)
    if path.is_dir():
        raise MeshError(f"mesh source {path} is a directory; expected a mesh file")

    suffix = path.suffix.lower()
    if suffix in USD_SUFFIXES:
        return _read_usd(path, prim_path)
    if prim_path is not None:
        raise MeshError(f"{path}: a prim path ({prim_path}) only applies to USD files")
    if suffix in TRIMESH_SUFFIXES:
        return _read_trimesh(path)
    raise MeshError(
        f"{path}: unsupported mesh format '{suffix or '(no suffix)'}'; expected one of "
        f"{', '.join(TRIMESH_SUFFIXES + USD_SUFFIXES)}"
    )


def _builtin(name: str) -> tuple[np.ndarray, np.ndarray, str]:
    if name == "bunny":
        import warp.examples

        path = Path(warp.examples.get_asset_directory()) / "bunny.usd"
        vertices, faces, _ = _read_usd(path, "/root/bunny")
        return vertices, faces, "bunny"

    import trimesh

    if name == "sphere":
        shape = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    elif name == "box":
        shape = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    elif name in ("cylinder", "cone"):
        if name == "cylinder":
            shape = trimesh.creation.cylinder(radius=0.5, height=1.0, sections=64)
        else:
            shape = trimesh.creation.cone(radius=0.5, height=1.0, sections=64)
            shape.apply_translation((0.0, 0.0, -0.5))
        # trimesh builds them along z; the library is Y-up.
        shape.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1.0, 0.0, 0.0)))
    else:
        shape = trimesh.creation.torus(
            major_radius=1.0, minor_radius=0.25, major_sections=64, minor_sections=32
        )
    return np.asarray(shape.vertices, dtype=np.float64), np.asarray(shape.faces), name


def _read_trimesh(path: Path) -> tuple[np.ndarray, np.ndarray, str]:
    import trimesh

    kind = path.suffix.lower().lstrip(".").upper()
    try:
        # process=False: trimesh's processing silently drops vertices with NaN/Inf coordinates
        # and the faces that use them (a tetrahedron with one NaN corner keeps 1 of its 4 faces),
        # so the raw data is checked first and processed after.
        loaded = trimesh.load_mesh(str(path), process=False)
    except (ImportError, UnicodeError):
        # Text formats whose bytes are not UTF-8 make trimesh guess the encoding with an optional
        # package; either way the file is not a mesh we can read.
        raise MeshError(
            f"{path}: not a readable {kind} file (its bytes are not text trimesh can decode)"
        ) from None
    except Exception as error:  # trimesh raises many types for malformed files
        detail = one_line(str(error))[:200] or type(error).__name__
        raise MeshError(f"{path}: not a readable {kind} file ({detail})") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{path}: holds no triangle mesh (got {type(loaded).__name__}); expected triangles")
    if len(loaded.faces) == 0:
        raise MeshError(f"{path}: the mesh is empty (0 triangles); expected at least one triangle")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(vertices).all(axis=1))
    if bad.size:
        first = int(bad[0])
        raise MeshError(
            f"{path}: {bad.size} of {len(vertices)} vertices have NaN or Inf coordinates (first: vertex "
            f"{first}, counting from 0, = {vertices[first].tolist()}); expected finite positions"
        )
    loaded.process()
    # Texture seams and split normals duplicate vertices; merge them so the topology (and hence
    # the watertightness) is that of the surface, not of its UV layout.
    loaded.merge_vertices(merge_tex=True, merge_norm=True)
    return np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces), path.name


def _read_usd(path: Path, prim_path: str | None) -> tuple[np.ndarray, np.ndarray, str]:
    from pxr import Usd, UsdGeom

    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as error:  # pxr raises Tf.ErrorException
        raise MeshError(f"{path}: could not be opened as a USD stage ({error})") from error
    if stage is None:
        raise MeshError(f"{path}: could not be opened as a USD stage")

    meshes = [prim for prim in stage.Traverse() if prim.IsA(UsdGeom.Mesh)]
    if prim_path is not None:
        prim = stage.GetPrimAtPath(prim_path)
        if not prim or not prim.IsValid():
            available = ", ".join(str(p.GetPath()) for p in meshes) or "none"
            raise MeshError(f"{path}: no prim at {prim_path}; UsdGeom.Mesh prims in the file: {available}")
        if not prim.IsA(UsdGeom.Mesh):
            raise MeshError(
                f"{path}:{prim_path} is a {prim.GetTypeName() or 'typeless prim'}, not a UsdGeom.Mesh"
            )
        meshes = [prim]
        name = f"{path.name}:{prim_path}"
    else:
        if not meshes:
            raise MeshError(f"{path}: the stage holds no UsdGeom.Mesh prim; expected at least one")
        name = path.name

    all_vertices, all_faces, base = [], [], 0
    for prim in meshes:
        vertices, faces = _usd_mesh_triangles(prim, f"{path}:{prim.GetPath()}")
        all_vertices.append(vertices)
        all_faces.append(faces + base)
        base += vertices.shape[0]
    return np.concatenate(all_vertices), np.concatenate(all_faces), name


def _usd_mesh_triangles(prim, label: str) -> tuple[np.ndarray, np.ndarray]:
    """World-space vertices and fan-triangulated faces of one UsdGeom.Mesh prim."""
    from pxr import Usd, UsdGeom

    mesh = UsdGeom.Mesh(prim)
    time = Usd.TimeCode.EarliestTime()
    points = mesh.GetPointsAttr().Get(time)
    counts = mesh.GetFaceVertexCountsAttr().Get(time)
    indices = mesh.GetFaceVertexIndicesAttr().Get(time)
    if points is None or counts is None or indices is None or len(points) == 0 or len(counts) == 0:
        raise MeshError(f"{label}: the mesh is empty (no points or faces); expected at least one triangle")
    vertices = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    if counts.sum() != indices.size:
        raise MeshError(
            f"{label}: faceVertexCounts sum to {int(counts.sum())} but there are {indices.size} "
            "faceVertexIndices; expected them to match"
        )
    if (counts < 3).any():
        raise MeshError(f"{label}: {int((counts < 3).sum())} faces have fewer than 3 vertices")

    # Fan triangulation of each polygon: (v0, vk, vk+1) for k = 1 .. n-2.
    triangle_counts = counts - 2
    starts = np.repeat(np.cumsum(counts) - counts, triangle_counts)
    k = np.arange(triangle_counts.sum()) - np.repeat(
        np.cumsum(triangle_counts) - triangle_counts, triangle_counts
    )
    faces = np.stack([indices[starts], indices[starts + k + 1], indices[starts + k + 2]], axis=1)

    world = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time), dtype=np.float64)
    # Gf matrices act on row vectors: p_world = p @ M[:3, :3] + M[3, :3].
    vertices = vertices @ world[:3, :3] + world[3, :3]
    left_handed = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
    if left_handed != (np.linalg.det(world[:3, :3]) < 0.0):
        faces = faces[:, ::-1]
    return vertices, faces
