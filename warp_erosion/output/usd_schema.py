"""How a particle group maps onto a ``UsdGeom.Points`` prim: one table for the writer and the reader.

:class:`~warp_erosion.output.usd.UsdCacheWriter` converts each field of a group dict with the entry
of :data:`FIELDS` named after it (:func:`prepare_group`), and
:func:`~warp_erosion.output.usd_reader.read_usd_frames` turns the attributes back with the same
entries, so a field added here is written and read alike. The layer-building helpers below are
shared by both of the writer's layouts.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from pxr import Gf, Sdf, UsdGeom, Vt

from ..model import Phase

__all__ = ["split_by_phase"]

ROOT_PRIM = "World"
"""Every prim of a cache lives under ``/World`` (the default prim)."""


@dataclass(frozen=True)
class Field:
    """How one entry of a group dict maps onto a ``UsdGeom.Points`` attribute."""

    attribute: str
    """USD attribute name on the Points prim."""
    type_name: Any
    """``Sdf.ValueTypeNames`` entry."""
    vt_array: Any
    """``Vt`` array class the values are converted to."""
    dtype: Any
    """numpy dtype written (input is converted to it)."""
    components: int
    """3 for vectors (shape (N, 3)), 1 for scalars (shape (N,))."""
    interpolation: str | None
    """Primvar interpolation metadata, or None where the schema fixes it."""
    is_length: bool
    """A length (or length per second): divided by metersPerUnit on write."""


_T = Sdf.ValueTypeNames
_VERTEX = "vertex"
FIELDS: dict[str, Field] = {
    # key: Field(attribute, type_name, vt_array, dtype, components, interpolation, is_length)
    "positions": Field("points", _T.Point3fArray, Vt.Vec3fArray, np.float32, 3, None, True),
    "velocities": Field("velocities", _T.Vector3fArray, Vt.Vec3fArray, np.float32, 3, None, True),
    "ids": Field("ids", _T.Int64Array, Vt.Int64Array, np.int64, 1, None, False),
    "widths": Field("widths", _T.FloatArray, Vt.FloatArray, np.float32, 1, _VERTEX, True),
    "normals": Field("normals", _T.Normal3fArray, Vt.Vec3fArray, np.float32, 3, _VERTEX, False),
    "density": Field("primvars:density", _T.FloatArray, Vt.FloatArray, np.float32, 1, _VERTEX, False),
    "pressure": Field("primvars:pressure", _T.FloatArray, Vt.FloatArray, np.float32, 1, _VERTEX, False),
    "phase": Field("primvars:phase", _T.IntArray, Vt.IntArray, np.int32, 1, _VERTEX, False),
    # The erosion state, so a DCC tool can shade or split by it: the fraction of each solid sample
    # not yet eroded, the solid object a sample belongs to, and, on fluid particles, the object an
    # eroded sample came from (-1 for fluid that was fluid from the start).
    "remaining": Field("primvars:remaining", _T.FloatArray, Vt.FloatArray, np.float32, 1, _VERTEX, False),
    "object_id": Field("primvars:object_id", _T.IntArray, Vt.IntArray, np.int32, 1, _VERTEX, False),
    "origin_object": Field("primvars:origin_object", _T.IntArray, Vt.IntArray, np.int32, 1, _VERTEX, False),
    "colors": Field("primvars:displayColor", _T.Color3fArray, Vt.Vec3fArray, np.float32, 3, _VERTEX, False),
}
REQUIRED_FIELDS = ("positions", "velocities", "ids", "widths")
"""Fields every non-empty group must bring (the rest are optional)."""
EXTENT = Field("extent", _T.Float3Array, Vt.Vec3fArray, np.float32, 3, None, True)
"""Computed by the writer from the points and widths, never given."""
FIELD_BY_ATTRIBUTE = {f.attribute: name for name, f in FIELDS.items()}

DEFAULT_GROUP_COLORS = {
    Phase.FLUID.label: (0.12, 0.40, 0.85),
    Phase.SOLID.label: (0.55, 0.40, 0.26),
    Phase.INACTIVE.label: (0.5, 0.5, 0.5),
}
"""displayColor (linear RGB) of a group named after a phase when a frame brings no ``colors``."""
FALLBACK_COLOR = (0.6, 0.6, 0.6)
"""displayColor of any other group without ``colors``."""


def as_numpy(value: Any) -> np.ndarray:
    """``value`` as a NumPy array: warp arrays (and torch tensors) expose ``.numpy()``, and a CUDA
    warp array cannot go through ``np.asarray``."""
    if not isinstance(value, np.ndarray) and hasattr(value, "numpy"):
        value = value.numpy()
    return np.asarray(value)


def suggest(name: str, choices) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or ""."""
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_finite(array: np.ndarray, where: str) -> None:
    """Raise ValueError if ``array`` holds NaN or Inf (min/max propagate both, and allocate nothing)."""
    if array.size == 0 or (np.isfinite(array.min()) and np.isfinite(array.max())):
        return
    rows = array.reshape(len(array), -1) if array.ndim else array.reshape(1, 1)
    bad = np.flatnonzero(~np.isfinite(rows).all(axis=1))
    raise ValueError(
        f"{where} holds a non-finite value ({rows[bad[0]].tolist()}) at index {bad[0]} "
        f"({bad.size} bad entries in all); refusing to write NaN/Inf to USD. "
        "Check the simulation for a blow-up (time step, stiffness) before this frame."
    )


def prepare_group(
    group: str,
    fields: Mapping[str, Any],
    *,
    length_scale: np.float32,
    color: tuple[float, float, float],
) -> dict[str, Any]:
    """Check one group's arrays and convert them to ``Vt`` arrays in stage units (lengths times
    ``length_scale``); add the ``extent`` and, when none is given, a ``colors`` array of ``color``.

    Raises:
        ValueError: unknown field, bad shape or dtype, a required field missing, NaN/Inf.
    """
    unknown = [key for key in fields if key not in FIELDS]
    if unknown:
        key = unknown[0]
        raise ValueError(
            f"group {group!r}: unknown field {key!r}{suggest(key, FIELDS)}; expected some of {sorted(FIELDS)}"
        )
    arrays = {key: as_numpy(value) for key, value in fields.items()}
    positions = arrays.get("positions")
    if positions is not None and (positions.ndim != 2 or positions.shape[1] != 3):
        raise ValueError(f"group {group!r} field 'positions': expected shape (N, 3), got {positions.shape}")
    count = 0 if positions is None else len(positions)
    if count > 0:
        missing = [key for key in REQUIRED_FIELDS if key not in arrays]
        if missing:
            raise ValueError(f"group {group!r}: missing required fields {missing} for {count} particles")
    elif any(a.size for k, a in arrays.items() if not (k == "widths" and a.ndim == 0)):
        raise ValueError(
            f"group {group!r}: 'positions' is missing or empty but other fields hold values; "
            "give positions of shape (N, 3)"
        )

    values: dict[str, Any] = {}
    for key, array in arrays.items():
        field = FIELDS[key]
        where = f"group {group!r} field {key!r}"
        if key == "widths" and array.ndim == 0:
            values[key] = _constant_widths(group, count, array, length_scale)
            continue
        expected = (count, 3) if field.components == 3 else (count,)
        if array.shape != expected:
            raise ValueError(f"{where}: expected shape {expected}, got {array.shape}")
        if np.issubdtype(field.dtype, np.integer):
            if array.size and not np.issubdtype(array.dtype, np.integer):
                raise ValueError(f"{where}: expected integers, got dtype {array.dtype}")
            array = np.ascontiguousarray(array, dtype=field.dtype)
        else:
            array = np.ascontiguousarray(array, dtype=field.dtype)
            check_finite(array, where)
            if field.is_length and length_scale != 1:
                array = array * length_scale
        if key == "widths" and array.size and array.min() < 0:
            raise ValueError(f"{where}: widths are diameters and must be >= 0, got {array.min()}")
        values[key] = field.vt_array.FromNumpy(array)

    for key in REQUIRED_FIELDS:
        values.setdefault(key, FIELDS[key].vt_array(0))
    if "colors" not in values:
        values["colors"] = Vt.Vec3fArray(count, Gf.Vec3f(*(float(c) for c in color)))
    values["extent"] = UsdGeom.Points.ComputeExtent(values["positions"], values["widths"])
    return values


def _constant_widths(group: str, count: int, width: np.ndarray, length_scale: np.float32) -> Vt.FloatArray:
    value = float(width)
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"group {group!r}: width {value!r} must be a finite diameter >= 0")
    # Filled in C++: ~10x faster than going through numpy (0.3 ms per 1e6 values).
    return Vt.FloatArray(count, value * float(length_scale))


def set_stage_metadata(
    layer: Sdf.Layer, *, fps: float, start: float, end: float, up_axis: str, meters_per_unit: float
) -> None:
    """Author the stage metadata a DCC tool reads (not left to fallbacks)."""
    layer.defaultPrim = ROOT_PRIM
    layer.timeCodesPerSecond = fps
    layer.framesPerSecond = fps
    layer.startTimeCode = start
    layer.endTimeCode = end
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, float(meters_per_unit))
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, up_axis)


def declare_attribute(prim: Sdf.PrimSpec, field: Field) -> Sdf.AttributeSpec:
    """The attribute spec of ``field`` on ``prim``, made (with its interpolation) if missing."""
    spec = prim.attributes.get(field.attribute)
    if spec is None:
        spec = Sdf.AttributeSpec(prim, field.attribute, field.type_name)
        if field.interpolation is not None:
            spec.SetInfo(UsdGeom.Tokens.interpolation, field.interpolation)
    return spec


def child_prim(parent: Sdf.PrimSpec, name: str, specifier, type_name: str = "") -> Sdf.PrimSpec:
    """The child ``name`` of ``parent``, made if missing."""
    prim = parent.nameChildren.get(name)
    if prim is None:
        prim = Sdf.PrimSpec(parent, name, specifier, type_name)
    return prim


def define_mesh(
    parent: Sdf.PrimSpec, name: str, vertices: np.ndarray, faces: np.ndarray, matrix: Gf.Matrix4d | None
) -> None:
    """A static ``UsdGeom.Mesh`` child ``name`` of ``parent``: ``vertices`` (V, 3) float32 in stage
    units, ``faces`` (F, k) polygon vertex indices, an optional local transform (row-vector
    convention, as Gf has it). Values are defaults, not time samples."""
    with Sdf.ChangeBlock():
        mesh = Sdf.PrimSpec(parent, name, Sdf.SpecifierDef, "Mesh")
        vt_points = Vt.Vec3fArray.FromNumpy(vertices)

        def set_default(attribute, type_name, value, variability=Sdf.VariabilityVarying):
            Sdf.AttributeSpec(mesh, attribute, type_name, variability).default = value

        set_default("points", Sdf.ValueTypeNames.Point3fArray, vt_points)
        set_default(
            "faceVertexCounts",
            Sdf.ValueTypeNames.IntArray,
            Vt.IntArray.FromNumpy(np.full(len(faces), faces.shape[1], dtype=np.int32)),
        )
        set_default(
            "faceVertexIndices",
            Sdf.ValueTypeNames.IntArray,
            Vt.IntArray.FromNumpy(np.ascontiguousarray(faces, dtype=np.int32).ravel()),
        )
        set_default("extent", Sdf.ValueTypeNames.Float3Array, UsdGeom.PointBased.ComputeExtent(vt_points))
        # A simulation mesh is a polygon soup, not a subdivision cage.
        set_default(
            "subdivisionScheme", Sdf.ValueTypeNames.Token, UsdGeom.Tokens.none, Sdf.VariabilityUniform
        )
        if matrix is not None:
            set_default("xformOp:transform", Sdf.ValueTypeNames.Matrix4d, matrix)
            set_default(
                "xformOpOrder",
                Sdf.ValueTypeNames.TokenArray,
                Vt.TokenArray(["xformOp:transform"]),
                Sdf.VariabilityUniform,
            )


def field_of_attribute(name: str) -> str | None:
    """The group-dict key an attribute of a Points prim holds (``"extent"`` for the extent), or None
    for attributes the cache does not write."""
    return EXTENT.attribute if name == EXTENT.attribute else FIELD_BY_ATTRIBUTE.get(name)


def split_by_phase(
    fields: Mapping[str, Any],
    phase: Any,
    names: Mapping[int, str] | None = None,
) -> dict[str, dict[str, np.ndarray]]:
    """Split whole-simulation arrays into ``write_frame`` groups by particle phase.

    Args:
        fields: field name -> array over all particles (shape (P, ...)); a scalar (e.g. one width) is
            passed to every group as it is.
        phase: shape (P,), the phase per particle.
        names: phase value -> group name; phases not listed (e.g. inactive) are dropped.
            Default: fluid and solid, named by :attr:`Phase.label` (``"fluid"``, ``"solid"``).
    """
    if names is None:
        names = {p: p.label for p in (Phase.FLUID, Phase.SOLID)}
    phase = as_numpy(phase).reshape(-1)
    arrays = {key: as_numpy(value) for key, value in fields.items()}
    groups = {}
    for value, name in names.items():
        mask = phase == value
        groups[name] = {key: (a if a.ndim == 0 else a[mask]) for key, a in arrays.items()}
    return groups
