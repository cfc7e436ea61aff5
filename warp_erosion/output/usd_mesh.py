"""How a time-sampled surface mesh maps onto a ``UsdGeom.Mesh`` prim: one table for the writer
(:class:`~warp_erosion.output.usd.UsdCacheWriter`) and the reader
(:func:`~warp_erosion.output.usd_reader.read_usd_frames`).

A surface is written per frame like a Points group: ``points``, ``faceVertexCounts``,
``faceVertexIndices``, ``normals`` (vertex interpolation) and ``extent`` are time samples, so
the topology may change from one frame to the next (a DCC tool reads each frame as it is; it
does not interpolate meshes whose counts differ). ``subdivisionScheme = none`` (a polygon
mesh, not a subdivision cage) is uniform and declared once in the root. Triangles are
counter-clockwise seen from outside, USD's default ``rightHanded`` orientation.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from pxr import Sdf, UsdGeom, Vt

from .usd_schema import EXTENT, Field, as_numpy, check_finite, declare_attribute

__all__ = ["MESH_FIELDS", "is_surface", "prepare_surface", "read_surface"]

_T = Sdf.ValueTypeNames
MESH_FIELDS: dict[str, Field] = {
    "vertices": Field("points", _T.Point3fArray, Vt.Vec3fArray, np.float32, 3, None, True),
    "normals": Field("normals", _T.Normal3fArray, Vt.Vec3fArray, np.float32, 3, "vertex", False),
    "face_vertex_counts": Field("faceVertexCounts", _T.IntArray, Vt.IntArray, np.int32, 1, None, False),
    "face_vertex_indices": Field("faceVertexIndices", _T.IntArray, Vt.IntArray, np.int32, 1, None, False),
}
"""The time-sampled attributes of a surface prim (the extent is computed)."""


def prepare_surface(name: str, mesh: Mapping[str, Any], length_scale: np.float32) -> dict[str, Any]:
    """Check one surface (``vertices`` (V, 3) [m], ``faces`` (F, 3) vertex indices, optional
    ``normals`` (V, 3)) and convert it to ``Vt`` arrays keyed by :data:`MESH_FIELDS`.

    Raises:
        ValueError: unknown key, bad shape, an index out of range, NaN/Inf.
    """
    unknown = sorted(set(mesh) - {"vertices", "faces", "normals"})
    if unknown:
        raise ValueError(f"surface {name!r}: unknown field {unknown[0]!r}; expected vertices, faces, normals")
    vertices = np.ascontiguousarray(as_numpy(mesh.get("vertices", np.zeros((0, 3)))), np.float32)
    faces = as_numpy(mesh.get("faces", np.zeros((0, 3), np.int32)))
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"surface {name!r}: vertices must have shape (V, 3), got {vertices.shape}")
    if faces.size and not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"surface {name!r}: faces must be integers, got dtype {faces.dtype}")
    faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3) if faces.size else np.zeros((0, 3), np.int32)
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"surface {name!r}: face indices must lie in [0, {len(vertices)})")
    check_finite(vertices, f"surface {name!r} vertices")
    points = Vt.Vec3fArray.FromNumpy(vertices * length_scale if length_scale != 1 else vertices)
    values = {
        "vertices": points,
        "face_vertex_counts": Vt.IntArray(len(faces), 3),
        "face_vertex_indices": Vt.IntArray.FromNumpy(faces.reshape(-1)),
        EXTENT.attribute: UsdGeom.PointBased.ComputeExtent(points),
    }
    if "normals" in mesh:
        normals = np.ascontiguousarray(as_numpy(mesh["normals"]), np.float32)
        if normals.shape != vertices.shape:
            raise ValueError(
                f"surface {name!r}: normals must have shape {vertices.shape}, got {normals.shape}"
            )
        check_finite(normals, f"surface {name!r} normals")
        values["normals"] = Vt.Vec3fArray.FromNumpy(normals)
    return values


def declare_surface(prim: Sdf.PrimSpec, *, root: bool) -> None:
    """The attribute specs of a surface on ``prim``; in the root also its uniform scheme."""
    for field in (EXTENT, *MESH_FIELDS.values()):
        declare_attribute(prim, field)
    if root and "subdivisionScheme" not in prim.attributes:
        spec = Sdf.AttributeSpec(prim, "subdivisionScheme", _T.Token, Sdf.VariabilityUniform)
        spec.default = UsdGeom.Tokens.none


def write_samples(layer: Sdf.Layer, world: Sdf.PrimSpec, name: str, values: dict, frame: int) -> None:
    """One frame of a surface (:func:`prepare_surface`'s values) as time samples in ``layer``."""
    prim = Sdf.PrimSpec(world, name, Sdf.SpecifierDef, "Mesh")
    for key, value in values.items():
        field = EXTENT if key == EXTENT.attribute else MESH_FIELDS[key]
        layer.SetTimeSample(declare_attribute(prim, field).path, frame, value)


def surface_samples(layer: Sdf.Layer, prim: Sdf.PrimSpec, frame: float) -> dict:
    """The values :func:`write_samples` wrote for ``frame`` on ``prim`` (a flattened cache)."""
    keys = {f.attribute: key for key, f in MESH_FIELDS.items()} | {EXTENT.attribute: EXTENT.attribute}
    values = {keys[a.name]: layer.QueryTimeSample(a.path, frame) for a in prim.attributes if a.name in keys}
    return {k: v for k, v in values.items() if v is not None}


def is_surface(prim) -> bool:
    """A prim (spec or ``Usd.Prim``) of a time-sampled surface: it has ``faceVertexIndices``."""
    attributes = prim.attributes if isinstance(prim, Sdf.PrimSpec) else None
    if attributes is not None:
        return "faceVertexIndices" in attributes
    return prim.HasAttribute("faceVertexIndices")


def read_surface(prim, time: float, meters: float) -> dict[str, np.ndarray] | None:
    """One frame of a ``UsdGeom.Mesh`` prim: ``vertices`` (V, 3) [m], ``faces`` (F, 3) (or,
    for polygons other than triangles, ``face_vertex_counts`` and ``face_vertex_indices``),
    ``normals`` where written; None where the prim has no points at ``time``."""
    points = prim.GetAttribute("points").Get(time)
    if points is None:
        return None
    out = {"vertices": np.array(points, np.float32).reshape(-1, 3) * np.float32(meters)}
    counts = np.array(prim.GetAttribute("faceVertexCounts").Get(time) or [], np.int32)
    indices = np.array(prim.GetAttribute("faceVertexIndices").Get(time) or [], np.int32)
    if np.all(counts == 3):
        out["faces"] = indices.reshape(-1, 3)
    else:
        out["face_vertex_counts"], out["face_vertex_indices"] = counts, indices
    normals = prim.GetAttribute("normals").Get(time) if prim.HasAttribute("normals") else None
    if normals is not None:
        out["normals"] = np.array(normals, np.float32).reshape(-1, 3)
    return out
