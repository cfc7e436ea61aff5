"""How a particle group maps onto a ``UsdGeom.Points`` prim: one table for the writer and the reader.

:class:`~warp_erosion.output.usd.UsdCacheWriter` converts each field of a group dict with the entry
of :data:`FIELDS` named after it, and :func:`~warp_erosion.output.usd_reader.read_usd_frames`
turns the attributes back with the same entries, so a field added here is written and read alike.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from pxr import Sdf, Vt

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
FIELDS: dict[str, Field] = {
    # key: Field(attribute, type_name, vt_array, dtype, components, interpolation, is_length)
    "positions": Field("points", _T.Point3fArray, Vt.Vec3fArray, np.float32, 3, None, True),
    "velocities": Field("velocities", _T.Vector3fArray, Vt.Vec3fArray, np.float32, 3, None, True),
    "ids": Field("ids", _T.Int64Array, Vt.Int64Array, np.int64, 1, None, False),
    "widths": Field("widths", _T.FloatArray, Vt.FloatArray, np.float32, 1, "vertex", True),
    "normals": Field("normals", _T.Normal3fArray, Vt.Vec3fArray, np.float32, 3, "vertex", False),
    "density": Field("primvars:density", _T.FloatArray, Vt.FloatArray, np.float32, 1, "vertex", False),
    "pressure": Field("primvars:pressure", _T.FloatArray, Vt.FloatArray, np.float32, 1, "vertex", False),
    "phase": Field("primvars:phase", _T.IntArray, Vt.IntArray, np.int32, 1, "vertex", False),
    "colors": Field("primvars:displayColor", _T.Color3fArray, Vt.Vec3fArray, np.float32, 3, "vertex", False),
}
REQUIRED_FIELDS = ("positions", "velocities", "ids", "widths")
"""Fields every non-empty group must bring (the rest are optional)."""
EXTENT = Field("extent", _T.Float3Array, Vt.Vec3fArray, np.float32, 3, None, True)
"""Computed by the writer from the points and widths, never given."""
FIELD_BY_ATTRIBUTE = {f.attribute: name for name, f in FIELDS.items()}


def as_numpy(value: Any) -> np.ndarray:
    """``value`` as a NumPy array: warp arrays (and torch tensors) expose ``.numpy()``, and a CUDA
    warp array cannot go through ``np.asarray``."""
    if not isinstance(value, np.ndarray) and hasattr(value, "numpy"):
        value = value.numpy()
    return np.asarray(value)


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
