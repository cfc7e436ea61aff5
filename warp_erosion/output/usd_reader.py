"""Reading a USD point cache back into NumPy: the inverse of :class:`UsdCacheWriter`, field by field
through the same table (:mod:`warp_erosion.output.usd_schema`)."""

from __future__ import annotations

import os

import numpy as np
from pxr import Sdf, Usd, UsdGeom

from .usd_mesh import is_surface, read_surface
from .usd_schema import FIELD_BY_ATTRIBUTE, FIELDS

__all__ = ["read_usd_frames", "solid_groups"]

Frames = dict[int | float, dict[str, dict[str, np.ndarray]]]


def read_usd_frames(path: str | os.PathLike) -> Frames:
    """Read every time-sampled ``UsdGeom.Points`` prim, and every time-sampled surface
    (``UsdGeom.Mesh``), of a stage back into numpy arrays.

    Works on both layouts of :class:`UsdCacheWriter` (value clips, or one flattened file) and on
    any other cache of Points prims.

    Returns:
        frame -> group (prim name: ``fluid`` and one per solid object for a simulation) -> field ->
        array, with the field names ``write_frame`` takes (``positions`` [m], ``velocities`` [m/s],
        ``widths`` [m], ``ids``, ``normals``, ``density``, ``pressure``, ``phase``, ``remaining``,
        ``object_id``, ``origin_object``, ``colors``). Lengths are converted to metres with the stage's
        metersPerUnit. A group without a value at a frame is left out of that frame; integral frame
        numbers are ints. A time-sampled Mesh prim (``fluid_surface``, ``<solid>_surface``) reads
        as ``vertices`` (V, 3) [m], ``faces`` (F, 3) and ``normals`` (:mod:`.usd_mesh`); static
        meshes (a solid's source mesh) have no time samples and are not read.
    """
    path = str(path)
    # A layer still in the registry (an earlier read) would be served stale: the writer replaces the
    # root file after every frame.
    layer = Sdf.Layer.Find(path)
    if layer is not None:
        layer.Reload(True)
    stage = Usd.Stage.Open(path)
    if stage is None:
        raise OSError(f"USD could not open {path!r}")
    meters = UsdGeom.GetStageMetersPerUnit(stage)
    top = stage.GetDefaultPrim() or stage.GetPseudoRoot()
    prims = [prim for prim in Usd.PrimRange(top) if prim.IsA(UsdGeom.Points)]
    surfaces = [p for p in Usd.PrimRange(top) if p.IsA(UsdGeom.Mesh) and is_surface(p)]
    sampled = {prim: set(prim.GetAttribute("points").GetTimeSamples()) for prim in prims + surfaces}
    times = sorted(set().union(*sampled.values()))

    frames: Frames = {}
    for time in times:
        key = int(time) if float(time).is_integer() else time
        frame = frames.setdefault(key, {})
        for prim in prims:
            group = {}
            for attribute in prim.GetAttributes():
                field = FIELD_BY_ATTRIBUTE.get(attribute.GetName())
                if field is None:
                    continue
                value = attribute.Get(time)
                if value is None:
                    continue
                spec = FIELDS[field]
                array = np.array(value, dtype=spec.dtype)
                array = array.reshape(-1, 3) if spec.components == 3 else array.reshape(-1)
                if spec.is_length and meters != 1.0:
                    array = array * np.float32(meters)
                group[field] = array
            if "positions" in group:
                frame[prim.GetName()] = group
        for prim in surfaces:
            if time in sampled[prim]:
                frame[prim.GetName()] = read_surface(prim, time, meters)
    return frames


def solid_groups(frame: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, np.ndarray]]:
    """The solid objects' groups of one frame of :func:`read_usd_frames`: those whose points carry
    ``object_id`` (a simulation's cache has one per ``[[solid]]``)."""
    return {name: group for name, group in frame.items() if "object_id" in group}
