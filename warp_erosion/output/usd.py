"""USD point caches of a simulation, streamed frame by frame for DCC tools.

One ``UsdGeom.Points`` prim per particle group (``/World/fluid``, ``/World/solid``, ...), time-sampled
once per frame: ``points``, ``velocities`` [stage units / s], ``widths`` (diameters), ``ids`` (int64,
stable per particle, so a reader can follow a particle while erosion moves it from the solid prim to the
fluid prim and the counts change), optional ``normals``, ``extent`` (computed, widths included),
``primvars:displayColor`` and the vertex primvars ``density`` [kg/m^3], ``pressure`` [Pa] and
``phase``. Static context meshes (``add_mesh``) sit beside the points under ``/World``.

Layout on disk
--------------
For ``out/cache.usdc``::

    out/cache.usdc                      root layer: metadata, prim and attribute declarations, clips
    out/cache_frames/cache.000000.usdc  one layer per frame, holding that frame's time samples
    out/cache_frames/cache.000001.usdc
    out/cache_frames/manifest.usda      clip manifest: which attributes the clips carry
    out/cache_frames/cache.static.usdc  context meshes (sublayer of the root), only if add_mesh is used

The root joins the frame layers with *template value clips* on ``/World`` (``templateAssetPath =
"./cache_frames/cache.######.usdc"``, stride 1), so it keeps one size (~1.4 kB) however long the run is.
After each frame the writer saves the frame layer, then rewrites the root with the new ``endTimeCode`` /
``templateEndTime``. Every file is written to a temporary name and moved into place with ``os.replace``
(atomic on POSIX and Windows), so at any instant the root on disk is a complete file that names only
complete frame layers: a run stopped by Ctrl-C, an exception or SIGKILL leaves a valid stage holding
every frame whose ``write_frame`` returned (and at most the one it was finishing, if its root was
already in place). Each frame layer also carries the stage metadata and is a valid stage on its own
(open one frame in usdview to debug it).
``usdcat --flatten cache.usdc`` (``Usd.Stage.Flatten``) turns the cache into a single layer of plain
time samples if a tool wants one.

Measured (2-core development machine, usd-core 26.11; ``python -m warp_erosion.bench.usd``; frames of
two groups with positions, velocities, ids and a scalar width, plus the extent and default colour the
writer adds; "all fields" adds normals, density, pressure, phase and colours; median over 10 frames)::

    format  points  fields  ms/frame  MB/frame
    usdc    1e5     basic        7.0      3.6    (36 B/point)
    usdc    1e5     all         11.8      5.1
    usda    1e5     basic       74.5     10.7    (~10x slower, 3x larger than usdc)
    usdc    1e6     basic    43 - 80     36.0    (spread over 6 runs: other jobs on the same cores,
    usdc    1e6     all      85 - 220    51.4     page faults of the fresh 12 MB buffers)

The per-frame work is the numpy -> ``Vt`` copies (``Vt.Vec3fArray.FromNumpy``, ~6 ms per 1e6 vec3;
``Vt`` arrays are read-only from Python, so there is no cheaper path), ``UsdGeom.Points.ComputeExtent``
(~4 ms per 1e6) and the crate write of the frame layer (~1.5 GB/s). The root rewrite costs 0.4 ms and
stays ~1.4 kB however many frames there are. 25 writers SIGKILLed at random moments all left a stage
that opens with a gap-free run of frames, the last one intact.

Alternatives measured and rejected:

- One growing ``.usda`` layer saved every frame: the whole text is rewritten each time, so a run costs
  O(frames^2) (at 1e5 points, 250 ms per frame after 5 frames, 400 ms after 10).
- One growing ``.usdc`` layer saved every frame: crate ``Save()`` appends in place (same inode, cost
  independent of the frame count), so it is not quadratic -- but it is not kill-safe: of 25 writers
  SIGKILLed at random moments, 14 left a file that no longer opens ("cannot create std::vector larger
  than max_size()"), losing every frame, not only the last.
- Explicit clip lists (``assetPaths``/``active``/``times``) instead of a template: the root grows by
  30-60 bytes per frame, and rebuilding it costs ~50 ms per frame at 10 000 frames.

Checkers: ``UsdUtils.ComplianceChecker`` is gone from usd-core 26.11; its successor ``UsdValidation``
(all registered validators) reports no errors or warnings on the root or on a frame layer. Its
dependency walker prints a Tf warning that the literal template path ``cache.######.usdc`` does not
resolve; ``UsdUtils.ComputeAllDependencies`` does expand the template and lists every frame layer with
nothing unresolved.

Notes for users
---------------
- Input lengths are metres (positions [m], velocities [m/s], widths [m]); they are divided by
  ``meters_per_unit`` when written and multiplied back by ``read_usd_frames``. Density and pressure are
  written as given (SI). Time codes are frames and ``timeCodesPerSecond = framesPerSecond = fps``, so
  ``velocities`` (units per *second*) drive motion blur correctly.
- ``up_axis`` only declares which axis of the data is up; the data are not rotated.
- Frames must be consecutive integers starting at ``start_frame`` (the template clips need one layer per
  time code).
- A group left out of a frame, or given with no particles, is written as valid empty arrays. An optional
  field left out of a frame has no value at that frame (clips do not hold values over from neighbours).
- Like any USD time samples, arrays of equal length are interpolated linearly between frames when a
  tool asks for a sub-frame time; when a frame swaps particles in and out without changing the count,
  such sub-frame values mix different particles. Use ``velocities`` for motion blur.
- ``displayColor`` is always per-vertex (a group colour repeated when none is given) so that its
  interpolation, which is metadata and cannot change per frame, stays valid whether or not later frames
  bring colours. This costs 12 bytes per point per frame.
- NaN or Inf anywhere in the input raises ``ValueError`` before anything is written.
"""

from __future__ import annotations

import difflib
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pxr import Gf, Sdf, UsdGeom, Vt

from ..model import Phase
from .usd_schema import EXTENT, FIELDS, REQUIRED_FIELDS, ROOT_PRIM, Field, as_numpy

__all__ = ["UsdCacheWriter"]

FileFormat = Literal["usdc", "usda"]

_FRAME_DIGITS = 6
# Colours a group gets when a frame brings none (linear RGB). Unknown group names get grey.
_DEFAULT_GROUP_COLORS = {
    Phase.FLUID.label: (0.12, 0.40, 0.85),
    Phase.SOLID.label: (0.55, 0.40, 0.26),
    Phase.INACTIVE.label: (0.5, 0.5, 0.5),
}
_FALLBACK_COLOR = (0.6, 0.6, 0.6)


def _suggest(name: str, choices) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _check_finite(array: np.ndarray, where: str) -> None:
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


def _atomic_export(layer: Sdf.Layer, path: Path, file_format: FileFormat) -> None:
    """Write ``layer`` to ``path`` through a temporary file and ``os.replace``, never half a file."""
    tmp = path.with_name(f"{path.stem}.tmp{os.getpid()}{path.suffix}")
    args = {"format": file_format} if path.suffix == ".usd" else {}
    if not layer.Export(str(tmp), comment="", args=args):
        raise OSError(f"USD could not write {tmp}")
    os.replace(tmp, path)


def _set_stage_metadata(
    layer: Sdf.Layer, *, fps: float, start: float, end: float, up_axis: str, meters_per_unit: float
) -> None:
    layer.defaultPrim = ROOT_PRIM
    layer.timeCodesPerSecond = fps
    layer.framesPerSecond = fps
    layer.startTimeCode = start
    layer.endTimeCode = end
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, float(meters_per_unit))
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, up_axis)


def _declare_attribute(prim: Sdf.PrimSpec, field: Field) -> Sdf.AttributeSpec:
    spec = prim.attributes.get(field.attribute)
    if spec is None:
        spec = Sdf.AttributeSpec(prim, field.attribute, field.type_name)
        if field.interpolation is not None:
            spec.SetInfo(UsdGeom.Tokens.interpolation, field.interpolation)
    return spec


def _child_prim(parent: Sdf.PrimSpec, name: str, specifier, type_name: str = "") -> Sdf.PrimSpec:
    prim = parent.nameChildren.get(name)
    if prim is None:
        prim = Sdf.PrimSpec(parent, name, specifier, type_name)
    return prim


class UsdCacheWriter:
    """Stream particle groups to a USD stage, one layer per frame joined by value clips.

    Args:
        path: root layer, ``.usdc``, ``.usda`` or ``.usd``. Frame layers go to ``<stem>_frames/`` beside
            it; an earlier cache at this path is replaced (its layers there are removed).
        fps: frames per second; written as both ``timeCodesPerSecond`` and ``framesPerSecond``.
        start_frame: time code of the first frame; ``write_frame`` then takes consecutive frames.
        up_axis: ``"Y"`` or ``"Z"``, the data's up axis (the data are not rotated).
        meters_per_unit: stage unit; input lengths in metres are divided by it.
        file_format: ``"usdc"`` (crate, default) or ``"usda"`` (text, ~10x slower and larger). Taken
            from the extension of ``path`` unless it is ``.usd``.
        group_colors: displayColor per group name for frames that bring no ``colors``.
        resume_after: continue the cache already at ``path`` after this frame (``--resume``):
            frames up to it are kept, later ones dropped; ``next_frame`` is the one after it.

    Use as a context manager (or call ``close()``); every finished frame is on disk as soon as
    ``write_frame`` returns, whatever happens afterwards.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        fps: float,
        start_frame: int = 0,
        up_axis: Literal["Y", "Z"] = "Y",
        meters_per_unit: float = 1.0,
        file_format: FileFormat | None = None,
        group_colors: Mapping[str, tuple[float, float, float]] | None = None,
        resume_after: int | None = None,
    ) -> None:
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        by_suffix = {".usdc": "usdc", ".usda": "usda", ".usd": None}
        if suffix not in by_suffix:
            raise ValueError(
                f"USD cache path {str(path)!r} must end in .usdc, .usda or .usd{_suggest(suffix, by_suffix)}"
            )
        if file_format is not None and file_format not in ("usdc", "usda"):
            raise ValueError(
                f"file_format={file_format!r}: expected 'usdc' or 'usda'"
                f"{_suggest(file_format, ('usdc', 'usda'))}"
            )
        if by_suffix[suffix] and file_format and file_format != by_suffix[suffix]:
            raise ValueError(
                f"file_format={file_format!r} contradicts the extension of {str(path)!r}; "
                f"use a .usd path to choose the format freely"
            )
        self.file_format: FileFormat = file_format or by_suffix[suffix] or "usdc"
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps={fps!r}: expected a positive number of frames per second")
        if up_axis not in ("Y", "Z"):
            raise ValueError(f"up_axis={up_axis!r}: expected 'Y' or 'Z'")
        if not (np.isfinite(meters_per_unit) and meters_per_unit > 0):
            raise ValueError(f"meters_per_unit={meters_per_unit!r}: expected a positive length in metres")
        if int(start_frame) != start_frame:
            raise ValueError(f"start_frame={start_frame!r}: expected an integer frame number")
        self.fps = float(fps)
        self.start_frame = int(start_frame)
        self.up_axis = up_axis
        self.meters_per_unit = float(meters_per_unit)
        self._length_scale = np.float32(1.0 / self.meters_per_unit)
        self._group_colors = {**_DEFAULT_GROUP_COLORS, **(group_colors or {})}

        stem = self.path.stem
        self._ext = "." + self.file_format
        self.frames_dir = self.path.with_name(f"{stem}_frames")
        self._frame_prefix = f"{stem}."
        self._manifest_path = self.frames_dir / "manifest.usda"
        self._static_path = self.frames_dir / f"{stem}.static{self._ext}"
        self.frames_dir.mkdir(parents=True, exist_ok=True)

        self.frame_count = 0
        """Frames written so far."""
        self._closed = False
        self._fields_per_group: dict[str, set[str]] = {}
        self._mesh_names: set[str] = set()
        self._static_layer: Sdf.Layer | None = None
        self._manifest = Sdf.Layer.CreateAnonymous("manifest.usda")

        self._root = Sdf.Layer.CreateAnonymous("root" + self._ext)
        _set_stage_metadata(
            self._root,
            fps=self.fps,
            start=self.start_frame,
            end=self.start_frame,
            up_axis=self.up_axis,
            meters_per_unit=self.meters_per_unit,
        )
        self._root.documentation = "Particle cache written by warp_erosion.output.UsdCacheWriter"
        self._world = Sdf.PrimSpec(self._root.pseudoRoot, ROOT_PRIM, Sdf.SpecifierDef, "Xform")
        if resume_after is None:
            # The new, empty root goes first, so the old one never names frame layers that are gone.
            self._save_root()
            self._remove_stale_files()
        else:
            self._resume(int(resume_after))

    # ------------------------------------------------------------------ public API

    @property
    def next_frame(self) -> int:
        """The frame number ``write_frame`` expects next."""
        return self.start_frame + self.frame_count

    def add_mesh(
        self,
        name: str,
        vertices: np.ndarray,
        faces: np.ndarray,
        *,
        transform: np.ndarray | None = None,
    ) -> None:
        """Add a static ``UsdGeom.Mesh`` at ``/World/<name>`` for context (terrain, container, obstacle).

        Args:
            name: prim name, a valid USD identifier not used by a particle group.
            vertices: shape (V, 3), positions [m].
            faces: shape (F, k) vertex indices of polygons with k corners (k = 3 for triangles).
            transform: optional 4x4 matrix acting on column vectors (translation in the last column,
                as in numpy, warp and trimesh), translation in metres.
        """
        self._check_open()
        self._check_prim_name(name, "mesh")
        if name in self._fields_per_group or name in self._mesh_names:
            raise ValueError(f"mesh name {name!r} is already used by a particle group or a mesh")
        vertices = np.ascontiguousarray(as_numpy(vertices), dtype=np.float32)
        faces = as_numpy(faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"mesh {name!r}: vertices must have shape (V, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] < 3 or not np.issubdtype(faces.dtype, np.integer):
            raise ValueError(f"mesh {name!r}: faces must be integers of shape (F, k>=3), got {faces.shape}")
        _check_finite(vertices, f"mesh {name!r} vertices")
        if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise ValueError(f"mesh {name!r}: face indices must lie in [0, {len(vertices)})")
        vertices = vertices * self._length_scale
        matrix = None
        if transform is not None:
            transform = np.asarray(as_numpy(transform), dtype=np.float64)
            if transform.shape != (4, 4):
                raise ValueError(f"mesh {name!r}: transform must be 4x4, got {transform.shape}")
            _check_finite(transform, f"mesh {name!r} transform")
            transform = transform.copy()
            transform[:3, 3] *= self._length_scale
            # Gf matrices act on row vectors: the transpose of the column-vector convention.
            matrix = Gf.Matrix4d(*transform.T.ravel().tolist())

        if self._static_layer is None:
            self._static_layer = Sdf.Layer.CreateAnonymous("static" + self._ext)
            self._static_layer.defaultPrim = ROOT_PRIM
            Sdf.PrimSpec(self._static_layer.pseudoRoot, ROOT_PRIM, Sdf.SpecifierOver)
        layer = self._static_layer
        with Sdf.ChangeBlock():
            mesh = Sdf.PrimSpec(layer.GetPrimAtPath(f"/{ROOT_PRIM}"), name, Sdf.SpecifierDef, "Mesh")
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
                "subdivisionScheme",
                Sdf.ValueTypeNames.Token,
                UsdGeom.Tokens.none,
                Sdf.VariabilityUniform,
            )
            if matrix is not None:
                set_default("xformOp:transform", Sdf.ValueTypeNames.Matrix4d, matrix)
                set_default(
                    "xformOpOrder",
                    Sdf.ValueTypeNames.TokenArray,
                    Vt.TokenArray(["xformOp:transform"]),
                    Sdf.VariabilityUniform,
                )
        _atomic_export(layer, self._static_path, self.file_format)
        self._mesh_names.add(name)
        relative = f"./{self.frames_dir.name}/{self._static_path.name}"
        if relative not in self._root.subLayerPaths:
            self._root.subLayerPaths.append(relative)
        self._save_root()

    def write_frame(self, frame: int, groups: Mapping[str, Mapping[str, Any]]) -> None:
        """Write one frame and make it part of the stage on disk before returning.

        Args:
            frame: must equal ``next_frame`` (frames are consecutive).
            groups: group name -> fields. Fields: ``positions`` (N, 3) [m], ``velocities`` (N, 3) [m/s],
                ``ids`` (N,) int64, ``widths`` (N,) or scalar diameters [m] (these four are required when
                N > 0), and optional ``normals`` (N, 3), ``density`` (N,) [kg/m^3], ``pressure`` (N,) [Pa],
                ``phase`` (N,) int, ``colors`` (N, 3). A group written before and missing here, or with
                N = 0, is written as empty arrays.

        Raises:
            ValueError: wrong frame number, unknown field, bad shape, or NaN/Inf anywhere; nothing of
                this frame is written then and the same frame may be written again.
        """
        self._check_open()
        if frame != self.next_frame:
            raise ValueError(
                f"write_frame(frame={frame!r}): expected frame {self.next_frame}; frames must be "
                f"consecutive from start_frame={self.start_frame} (one clip layer per time code)"
            )
        frame = int(frame)
        for name in groups:
            if name not in self._fields_per_group:
                self._check_prim_name(name, "group")
                if name in self._mesh_names:
                    raise ValueError(f"group name {name!r} is already used by a mesh")
        # Validate and convert everything before touching the disk.
        prepared = {name: self._prepare_group(name, fields) for name, fields in groups.items()}
        for name in self._fields_per_group:
            if name not in prepared:
                prepared[name] = self._prepare_group(name, {})

        # Fields per group including this frame's; committed only once the frame is on disk.
        fields_per_group = {
            name: self._fields_per_group.get(name, set()) | set(values) for name, values in prepared.items()
        }
        new_declarations = any(
            keys != self._fields_per_group.get(name) for name, keys in fields_per_group.items()
        )
        # An empty group gets every field it has ever had, so all its arrays agree (length 0).
        for name, values in prepared.items():
            if len(values["positions"]) == 0:
                for field in fields_per_group[name] - set(values):
                    values[field] = FIELDS[field].vt_array(0)

        frame_layer = self._build_frame_layer(frame, prepared)
        _atomic_export(frame_layer, self._frame_path(frame), self.file_format)
        if new_declarations:
            self._fields_per_group.update(fields_per_group)
            self._declare_groups()
            _atomic_export(self._manifest, self._manifest_path, "usda")
        # From here on the in-memory root names only complete frame layers, so close() may save it
        # even if the next line is interrupted.
        self.frame_count += 1
        self._update_clips()
        self._save_root()

    def close(self) -> None:
        """Save the root layer a last time. Idempotent."""
        if self._closed:
            return
        self._save_root()
        self._closed = True

    def __enter__(self) -> UsdCacheWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    # ------------------------------------------------------------------ internals

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"UsdCacheWriter for {str(self.path)!r} is closed")

    @staticmethod
    def _check_prim_name(name: str, what: str) -> None:
        if not isinstance(name, str) or not Sdf.Path.IsValidIdentifier(name):
            raise ValueError(
                f"{what} name {name!r} is not a valid USD prim name "
                "(letters, digits and '_', not starting with a digit)"
            )

    def _frame_path(self, frame: int) -> Path:
        return self.frames_dir / f"{self._frame_prefix}{frame:0{_FRAME_DIGITS}d}{self._ext}"

    def _resume(self, last_kept: int) -> None:
        """Continue an existing cache after frame ``last_kept``: its frame layers up to there stay,
        later ones (written after the checkpoint being resumed) go; the old root stays on disk,
        valid, until the next frame replaces it."""
        if not self.path.is_file():
            raise FileNotFoundError(f"cannot resume USD cache {str(self.path)!r}: it does not exist")
        kept = last_kept - self.start_frame + 1
        missing = [f for f in range(self.start_frame, last_kept + 1) if not self._frame_path(f).is_file()]
        if kept < 0 or missing:
            raise ValueError(
                f"cannot resume USD cache {str(self.path)!r} after frame {last_kept}: frame layers "
                f"{missing[:5]} are missing"
            )
        later = re.compile(rf"{re.escape(self.path.stem)}\.(\d+)\{self._ext}")
        for entry in self.frames_dir.iterdir():
            match = later.fullmatch(entry.name)
            if match and int(match.group(1)) > last_kept:
                entry.unlink()
        self.frame_count = kept

    def _remove_stale_files(self) -> None:
        """Remove what an earlier run with this path left: its frame, manifest and mesh layers and the
        temporaries of an interrupted write (ours, ``*.tmp<pid>.<ext>``, and USD's, ``*.<random>``).
        Only names this writer makes are touched."""
        stem = re.escape(self.path.stem)
        ours = re.compile(rf"({stem}\.(-?\d+|static)|manifest)(\.tmp\d+)?\.\w+")
        for entry in self.frames_dir.iterdir():
            if entry.is_file() and ours.fullmatch(entry.name):
                entry.unlink()
        root_temporary = re.compile(rf"{stem}\.tmp\d+\.\w+")
        for entry in self.path.parent.iterdir():
            if entry.is_file() and root_temporary.fullmatch(entry.name):
                entry.unlink()

    def _prepare_group(self, group: str, fields: Mapping[str, Any]) -> dict[str, Any]:
        """Check one group's arrays and convert them to ``Vt`` arrays in stage units."""
        unknown = [key for key in fields if key not in FIELDS]
        if unknown:
            key = unknown[0]
            raise ValueError(
                f"group {group!r}: unknown field {key!r}{_suggest(key, FIELDS)}; "
                f"expected some of {sorted(FIELDS)}"
            )
        arrays = {key: as_numpy(value) for key, value in fields.items()}
        positions = arrays.get("positions")
        if positions is not None and (positions.ndim != 2 or positions.shape[1] != 3):
            raise ValueError(
                f"group {group!r} field 'positions': expected shape (N, 3), got {positions.shape}"
            )
        count = 0 if positions is None else len(positions)
        if count > 0:
            missing = [key for key in REQUIRED_FIELDS if key not in arrays]
            if missing:
                raise ValueError(f"group {group!r}: missing required fields {missing} for {count} particles")
        elif count == 0 and any(a.size for k, a in arrays.items() if not (k == "widths" and a.ndim == 0)):
            raise ValueError(
                f"group {group!r}: 'positions' is missing or empty but other fields hold values; "
                "give positions of shape (N, 3)"
            )

        values: dict[str, Any] = {}
        for key, array in arrays.items():
            field = FIELDS[key]
            where = f"group {group!r} field {key!r}"
            if key == "widths" and array.ndim == 0:
                values[key] = self._constant_widths(group, count, array)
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
                _check_finite(array, where)
                if field.is_length and self._length_scale != 1:
                    array = array * self._length_scale
            if key == "widths" and array.size and array.min() < 0:
                raise ValueError(f"{where}: widths are diameters and must be >= 0, got {array.min()}")
            values[key] = field.vt_array.FromNumpy(array)

        for key in REQUIRED_FIELDS:
            values.setdefault(key, FIELDS[key].vt_array(0))
        if "colors" not in values:
            values["colors"] = self._default_color_array(group, count)
        values["extent"] = UsdGeom.Points.ComputeExtent(values["positions"], values["widths"])
        return values

    def _constant_widths(self, group: str, count: int, width: np.ndarray) -> Vt.FloatArray:
        value = float(width)
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"group {group!r}: width {value!r} must be a finite diameter >= 0")
        # Filled in C++: ~10x faster than going through numpy (0.3 ms per 1e6 values).
        return Vt.FloatArray(count, value * float(self._length_scale))

    def _default_color_array(self, group: str, count: int) -> Vt.Vec3fArray:
        color = self._group_colors.get(group, _FALLBACK_COLOR)
        return Vt.Vec3fArray(count, Gf.Vec3f(*(float(c) for c in color)))

    def _build_frame_layer(self, frame: int, prepared: dict[str, dict[str, Any]]) -> Sdf.Layer:
        layer = Sdf.Layer.CreateAnonymous(f"frame{frame}{self._ext}")
        _set_stage_metadata(
            layer,
            fps=self.fps,
            start=frame,
            end=frame,
            up_axis=self.up_axis,
            meters_per_unit=self.meters_per_unit,
        )
        with Sdf.ChangeBlock():
            world = Sdf.PrimSpec(layer.pseudoRoot, ROOT_PRIM, Sdf.SpecifierDef, "Xform")
            for group, values in prepared.items():
                prim = Sdf.PrimSpec(world, group, Sdf.SpecifierDef, "Points")
                for key, value in values.items():
                    spec = _declare_attribute(prim, EXTENT if key == "extent" else FIELDS[key])
                    layer.SetTimeSample(spec.path, frame, value)
        return layer

    def _declare_groups(self) -> None:
        """Declare every group's attributes in the root (types, interpolation) and in the manifest."""
        with Sdf.ChangeBlock():
            manifest_world = _child_prim(self._manifest.pseudoRoot, ROOT_PRIM, Sdf.SpecifierOver)
            for group, keys in self._fields_per_group.items():
                fields = [EXTENT] + [FIELDS[key] for key in FIELDS if key in keys]
                prim = _child_prim(self._world, group, Sdf.SpecifierDef, "Points")
                manifest_prim = _child_prim(manifest_world, group, Sdf.SpecifierOver)
                for field in fields:
                    _declare_attribute(prim, field)
                    _declare_attribute(manifest_prim, field)

    def _update_clips(self) -> None:
        last = self.next_frame - 1
        self._root.endTimeCode = last
        template = f"./{self.frames_dir.name}/{self._frame_prefix}{'#' * _FRAME_DIGITS}{self._ext}"
        self._world.SetInfo(
            "clips",
            {
                "default": {
                    "primPath": f"/{ROOT_PRIM}",
                    "templateAssetPath": template,
                    "templateStartTime": float(self.start_frame),
                    "templateEndTime": float(last),
                    "templateStride": 1.0,
                    "manifestAssetPath": Sdf.AssetPath(
                        f"./{self.frames_dir.name}/{self._manifest_path.name}"
                    ),
                }
            },
        )

    def _save_root(self) -> None:
        _atomic_export(self._root, self.path, self.file_format)
