"""USD point caches of a simulation, streamed frame by frame for DCC tools.

One ``UsdGeom.Points`` prim per particle group (``/World/fluid``, ``/World/bunny``, ...), time-sampled
once per frame: ``points``, ``velocities`` [stage units / s], ``widths`` (diameters), ``ids`` (int64,
stable per particle, so a reader can follow a particle while erosion moves it from a solid's prim to the
fluid prim and the counts change), optional ``normals``, ``extent`` (computed, widths included),
``primvars:displayColor`` and the vertex primvars of :data:`~warp_erosion.output.usd_schema.FIELDS`
(``density`` [kg/m^3], ``pressure`` [Pa], ``phase``, and the erosion state ``remaining``,
``object_id``, ``origin_object``). Static context meshes (``add_mesh``) sit beside the points under
``/World``.

Layouts
-------
Both layouts stream the same way while the run goes on. For ``out/cache.usdc``::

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
already in place). Each frame layer also carries the stage metadata and is a valid stage on its own.

``layout="clips"`` stops there: the cache is the root *and* its ``cache_frames/`` folder (copy both).
``layout="single"`` flattens the stage into one self-contained ``cache.usdc`` when the writer closes
(``Usd.Stage.Flatten``, moved over the root with ``os.replace``) and then removes ``cache_frames/``;
``close`` runs however the run ends (Ctrl-C, SIGTERM, an exception), so only a SIGKILL (or a crash of
the interpreter) leaves the streaming layout behind -- still a valid stage with every finished frame,
which ``resume_after`` continues and flattens at its end.

Why streaming, what it costs per frame, and what else was tried and measured: docs/usd.md.

Notes for users
---------------
- Input lengths are metres (positions [m], velocities [m/s], widths [m]); they are divided by
  ``meters_per_unit`` when written and multiplied back by ``read_usd_frames``. Time codes are frames and
  ``timeCodesPerSecond = framesPerSecond = fps``, so ``velocities`` drive motion blur correctly.
- ``up_axis`` only declares which axis of the data is up; the data are not rotated.
- Frames must be consecutive integers starting at ``start_frame`` (one clip layer per time code).
- A group left out of a frame, or given with no particles, is written as valid empty arrays. An optional
  field left out of a frame has no value at that frame (clips do not hold values over from neighbours).
- Arrays of equal length are interpolated linearly between frames when a tool asks for a sub-frame
  time; when a frame swaps particles in and out without changing the count, such sub-frame values mix
  different particles. Use ``velocities`` for motion blur.
- ``displayColor`` is always per-vertex (a group colour repeated when none is given), so that its
  interpolation, which is metadata and cannot change per frame, stays valid whatever later frames bring.
- NaN or Inf anywhere in the input raises ``ValueError`` before anything is written.
"""

from __future__ import annotations

import os
import re
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pxr import Gf, Sdf, Usd

from ..config import OutputConfig
from . import usd_mesh
from .usd_schema import (
    DEFAULT_GROUP_COLORS,
    EXTENT,
    FALLBACK_COLOR,
    FIELDS,
    ROOT_PRIM,
    as_numpy,
    check_finite,
    child_prim,
    declare_attribute,
    define_mesh,
    field_of_attribute,
    prepare_group,
    set_stage_metadata,
    suggest,
)
from .usd_xform import declare_in_manifest, prepare_transforms, write_transforms

__all__ = ["LAYOUTS", "UsdCacheWriter"]

FileFormat = Literal["usdc", "usda"]
LAYOUTS: tuple[str, ...] = typing.get_args(typing.get_type_hints(OutputConfig)["usd_layout"])
"""The layouts :class:`UsdCacheWriter` writes: the choices of ``[output].usd_layout``."""

_FRAME_DIGITS = 6


def _atomic_export(layer: Sdf.Layer, path: Path, file_format: FileFormat) -> None:
    """Write ``layer`` to ``path`` through a temporary file and ``os.replace``, never half a file."""
    tmp = path.with_name(f"{path.stem}.tmp{os.getpid()}{path.suffix}")
    args = {"format": file_format} if path.suffix == ".usd" else {}
    if not layer.Export(str(tmp), comment="", args=args):
        raise OSError(f"USD could not write {tmp}")
    os.replace(tmp, path)


def _groups_of(layer: Sdf.Layer, type_names: tuple[str, ...]) -> dict[str, Sdf.PrimSpec]:
    """The group prims under ``/World`` of ``layer`` whose type is one of ``type_names``."""
    world = layer.GetPrimAtPath(f"/{ROOT_PRIM}")
    return {} if world is None else {p.name: p for p in world.nameChildren if p.typeName in type_names}


class UsdCacheWriter:
    """Stream particle groups to a USD stage, one layer per frame joined by value clips, optionally
    flattened into one file at the end (``layout="single"``; see the module notes).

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
        resume_after: continue the cache already at ``path`` (either layout) after this frame
            (``--resume``): frames up to it are kept, later ones dropped; ``next_frame`` is the one after.
        layout: ``"clips"`` (root plus frame layers, the default here) or ``"single"`` (flattened into
            one file by ``close``).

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
        layout: str = "clips",
    ) -> None:
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        by_suffix = {".usdc": "usdc", ".usda": "usda", ".usd": None}
        if suffix not in by_suffix:
            raise ValueError(
                f"USD cache path {str(path)!r} must end in .usdc, .usda or .usd{suggest(suffix, by_suffix)}"
            )
        if file_format is not None and file_format not in ("usdc", "usda"):
            raise ValueError(
                f"file_format={file_format!r}: expected 'usdc' or 'usda'{suggest(file_format, ('usdc', 'usda'))}"
            )
        if by_suffix[suffix] and file_format and file_format != by_suffix[suffix]:
            raise ValueError(
                f"file_format={file_format!r} contradicts the extension of {str(path)!r}; "
                f"use a .usd path to choose the format freely"
            )
        if layout not in LAYOUTS:
            raise ValueError(
                f"layout={layout!r}: expected one of {list(LAYOUTS)}{suggest(str(layout), LAYOUTS)}"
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
        self.layout = layout
        self.fps = float(fps)
        self.start_frame = int(start_frame)
        self.up_axis = up_axis
        self.meters_per_unit = float(meters_per_unit)
        self._length_scale = np.float32(1.0 / self.meters_per_unit)
        self._group_colors = {**DEFAULT_GROUP_COLORS, **(group_colors or {})}

        stem = self.path.stem
        self._ext = "." + self.file_format
        self.frames_dir = self.path.with_name(f"{stem}_frames")
        self._frame_prefix = f"{stem}."
        self._manifest_path = self.frames_dir / "manifest.usda"
        self._static_path = self.frames_dir / f"{stem}.static{self._ext}"
        self.frames_dir.mkdir(parents=True, exist_ok=True)

        self.frame_count = 0
        """Frames written so far (kept ones included, after a resume)."""
        self._closed = False
        self._flattened = False
        self._fields_per_group: dict[str, set[str]] = {}
        self._mesh_names: set[str] = set()
        self._moving: set[str] = set()  # meshes with time-sampled transforms
        self._surface_names: set[str] = set()
        """Time-sampled ``UsdGeom.Mesh`` prims (surfaces, :mod:`.usd_mesh`) written so far."""
        self._static_layer: Sdf.Layer | None = None
        self._manifest = Sdf.Layer.CreateAnonymous("manifest.usda")

        self._root = Sdf.Layer.CreateAnonymous("root" + self._ext)
        self._set_metadata(self._root, self.start_frame)
        self._root.documentation = "Particle cache written by warp_erosion.output.UsdCacheWriter"
        self._world = Sdf.PrimSpec(self._root.pseudoRoot, ROOT_PRIM, Sdf.SpecifierDef, "Xform")
        if resume_after is None:
            # The new, empty root goes first, so the old one never names frame layers that are gone.
            self._save_root()
            self._remove_files(self._frame_files() + self._temporaries())
        else:
            self._resume(int(resume_after))

    # ------------------------------------------------------------------ public API

    @property
    def next_frame(self) -> int:
        """The frame number ``write_frame`` expects next."""
        return self.start_frame + self.frame_count

    @property
    def files(self) -> list[Path]:
        """The files the cache consists of now: the root, and while it streams (or for ``"clips"``)
        the manifest, the mesh layer and one layer per frame."""
        if self._flattened:
            return [self.path]
        layers = [self._manifest_path, self._static_path]
        frames = [self._frame_path(f) for f in range(self.start_frame, self.next_frame)]
        return [self.path] + [p for p in layers if p.is_file()] + frames

    def describe(self) -> str:
        """One line for a run summary: which layout is on disk and how many frames it holds."""
        frames = f"{self.frame_count} frame{'s' * (self.frame_count != 1)}"
        if self._flattened:
            return f'{self.path.name}: one self-contained file, {frames} (usd_layout = "single")'
        if self.layout == "single":
            return (
                f"{self.path.name} + {self.frames_dir.name}/: {frames}, flattened into one file when "
                f'the run ends (usd_layout = "single")'
            )
        return (
            f"{self.path.name} + {self.frames_dir.name}/: {frames}, one layer per frame joined by "
            f'value clips (usd_layout = "clips"; copy both)'
        )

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
        check_finite(vertices, f"mesh {name!r} vertices")
        if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise ValueError(f"mesh {name!r}: face indices must lie in [0, {len(vertices)})")
        vertices = vertices * self._length_scale
        matrix = None
        if transform is not None:
            transform = np.asarray(as_numpy(transform), dtype=np.float64)
            if transform.shape != (4, 4):
                raise ValueError(f"mesh {name!r}: transform must be 4x4, got {transform.shape}")
            check_finite(transform, f"mesh {name!r} transform")
            transform = transform.copy()
            transform[:3, 3] *= self._length_scale
            # Gf matrices act on row vectors: the transpose of the column-vector convention.
            matrix = Gf.Matrix4d(*transform.T.ravel().tolist())

        if self._static_layer is None:
            self._static_layer = Sdf.Layer.CreateAnonymous("static" + self._ext)
            self._static_layer.defaultPrim = ROOT_PRIM
            Sdf.PrimSpec(self._static_layer.pseudoRoot, ROOT_PRIM, Sdf.SpecifierOver)
        layer = self._static_layer
        define_mesh(layer.GetPrimAtPath(f"/{ROOT_PRIM}"), name, vertices, faces, matrix)
        _atomic_export(layer, self._static_path, self.file_format)
        self._mesh_names.add(name)
        relative = f"./{self.frames_dir.name}/{self._static_path.name}"
        if relative not in self._root.subLayerPaths:
            self._root.subLayerPaths.append(relative)
        self._save_root()

    def write_frame(
        self,
        frame: int,
        groups: Mapping[str, Mapping[str, Any]],
        surfaces: Mapping[str, Mapping[str, Any]] | None = None,
        transforms: Mapping[str, Any] | None = None,
    ) -> None:
        """Write one frame and make it part of the stage on disk before returning.

        Args:
            frame: must equal ``next_frame`` (frames are consecutive).
            groups: group name -> fields. Fields: ``positions`` (N, 3) [m], ``velocities`` (N, 3) [m/s],
                ``ids`` (N,) int64, ``widths`` (N,) or scalar diameters [m] (these four are required when
                N > 0), and optional ``normals`` (N, 3), ``density`` (N,) [kg/m^3], ``pressure`` (N,) [Pa],
                ``phase``, ``object_id``, ``origin_object`` (N,) int, ``remaining`` (N,), ``colors``
                (N, 3). A group written before and missing here, or with N = 0, is written as empty arrays.
            surfaces: prim name -> a triangle mesh of this frame (``vertices`` (V, 3) [m], ``faces``
                (F, 3), optional ``normals`` (V, 3)), written as a time-sampled ``UsdGeom.Mesh``
                whose topology may change every frame (:mod:`.usd_mesh`); one written before and
                missing here is written empty.
            transforms: mesh name (``add_mesh``) -> 4×4 column-vector transform [m] at this frame, a
                time sample of the mesh's ``xformOp:transform`` (a moving solid; usd_xform.py).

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
                if name in self._mesh_names | self._surface_names:
                    raise ValueError(f"group name {name!r} is already used by a mesh")
        surfaces = dict(surfaces or {})
        for name in surfaces:
            if name not in self._surface_names:
                self._check_prim_name(name, "surface")
                if name in self._mesh_names or name in groups or name in self._fields_per_group:
                    raise ValueError(f"surface name {name!r} is already used by a mesh or a group")
        # Validate and convert everything before touching the disk.
        poses = prepare_transforms(transforms or {}, self._mesh_names, self._length_scale, frame)
        prepared = {name: self._prepare(name, fields) for name, fields in groups.items()}
        for name in self._fields_per_group:
            if name not in prepared:
                prepared[name] = self._prepare(name, {})
        meshes = {
            name: usd_mesh.prepare_surface(name, surfaces.get(name, {}), self._length_scale)
            for name in self._surface_names | set(surfaces)
        }

        # Fields per group including this frame's; committed only once the frame is on disk.
        fields_per_group = {
            name: self._fields_per_group.get(name, set()) | (set(values) - {EXTENT.attribute})
            for name, values in prepared.items()
        }
        new_declarations = any(
            keys != self._fields_per_group.get(name) for name, keys in fields_per_group.items()
        ) or not set(meshes) <= self._surface_names
        # An empty group gets every field it has ever had, so all its arrays agree (length 0).
        for name, values in prepared.items():
            if len(values["positions"]) == 0:
                for field in fields_per_group[name] - set(values):
                    values[field] = FIELDS[field].vt_array(0)

        layer = self._build_frame_layer(frame, prepared, meshes)
        write_transforms(layer.GetPrimAtPath(f"/{ROOT_PRIM}"), frame, poses)
        _atomic_export(layer, self._frame_path(frame), self.file_format)
        if set(poses) - self._moving:
            self._moving |= set(poses)
            declare_in_manifest(child_prim(self._manifest.pseudoRoot, ROOT_PRIM, Sdf.SpecifierOver), poses)
            new_declarations = True
        if new_declarations:
            self._fields_per_group.update(fields_per_group)
            self._surface_names |= set(meshes)
            self._declare_groups()
            _atomic_export(self._manifest, self._manifest_path, "usda")
        # From here on the in-memory root names only complete frame layers, so close() may save it
        # even if the next line is interrupted.
        self.frame_count += 1
        self._update_clips()
        self._save_root()

    def close(self) -> None:
        """Save the root layer a last time and, for ``layout="single"``, flatten the cache into it.
        Idempotent."""
        if self._closed:
            return
        self._save_root()
        self._closed = True
        if self.layout == "single":
            self._flatten()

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

    def _prepare(self, group: str, fields: Mapping[str, Any]) -> dict[str, Any]:
        color = self._group_colors.get(group, FALLBACK_COLOR)
        return prepare_group(group, fields, length_scale=self._length_scale, color=color)

    def _set_metadata(self, layer: Sdf.Layer, start: float, end: float | None = None) -> None:
        set_stage_metadata(
            layer,
            fps=self.fps,
            start=start,
            end=start if end is None else end,
            up_axis=self.up_axis,
            meters_per_unit=self.meters_per_unit,
        )

    def _frame_path(self, frame: int) -> Path:
        return self.frames_dir / f"{self._frame_prefix}{frame:0{_FRAME_DIGITS}d}{self._ext}"

    def _frame_files(self, after: int | None = None) -> list[Path]:
        """This cache's layers in ``frames_dir`` (frame, manifest and mesh layers), or with ``after``
        only the frame layers later than that frame. Only names this writer makes."""
        stem = re.escape(self.path.stem)
        if after is None:
            ours = re.compile(rf"({stem}\.(-?\d+|static)|manifest)\.\w+")
            return [p for p in self.frames_dir.iterdir() if p.is_file() and ours.fullmatch(p.name)]
        later = re.compile(rf"{stem}\.(-?\d+)\{self._ext}")
        return [
            p for p in self.frames_dir.iterdir() if (m := later.fullmatch(p.name)) and int(m.group(1)) > after
        ]

    def _temporaries(self) -> list[Path]:
        """What writes interrupted by a kill left, beside the root and in ``frames_dir``: ours,
        ``<name>.tmp<pid>.<ext>``, and USD's own of ours, ``<name>.tmp<pid>.<random>``."""
        stem = re.escape(self.path.stem)
        layer = re.compile(rf"({stem}\.(-?\d+|static)|manifest)\.tmp\d+\.\w+")
        root = re.compile(rf"{stem}\.tmp\d+\.\w+")
        return [
            p
            for folder, name in ((self.frames_dir, layer), (self.path.parent, root))
            for p in folder.iterdir()
            if p.is_file() and name.fullmatch(p.name)
        ]

    @staticmethod
    def _remove_files(files: list[Path]) -> None:
        for path in files:
            path.unlink(missing_ok=True)

    def _resume(self, last_kept: int) -> None:
        """Continue an existing cache after frame ``last_kept``. A streaming root keeps its frame
        layers up to there; a flattened file is first split into frame layers again (one pass over
        it). Then the new root, naming only kept frames, replaces the old one, and later frame
        layers (written after the checkpoint being resumed) go. Every file on disk stays a valid
        stage of at least the kept frames at every step."""
        if not self.path.is_file():
            raise FileNotFoundError(f"cannot resume USD cache {str(self.path)!r}: it does not exist")
        old = Sdf.Layer.OpenAsAnonymous(str(self.path))
        if old is None:
            raise ValueError(f"cannot resume USD cache {str(self.path)!r}: USD cannot open it")
        frames = range(self.start_frame, last_kept + 1)
        world = old.GetPrimAtPath(f"/{ROOT_PRIM}")
        if world is not None and world.HasInfo("clips"):
            missing = [f for f in frames if not self._frame_path(f).is_file()]
            manifest = (
                Sdf.Layer.OpenAsAnonymous(str(self._manifest_path)) if self._manifest_path.is_file() else None
            )
            groups = {} if manifest is None else _groups_of(manifest, ("",))
            self._surface_names = {name for name, prim in groups.items() if usd_mesh.is_surface(prim)}
            self._fields_per_group = {
                name: _fields_of(prim) for name, prim in groups.items() if name not in self._surface_names
            }
        else:
            missing = self._split_flat(old, frames)
        if not frames or missing:
            raise ValueError(
                f"cannot resume USD cache {str(self.path)!r} after frame {last_kept}: frames "
                f"{missing[:5] or [last_kept]} are missing"
            )
        del world, old  # release the old file before it is replaced
        self.frame_count = len(frames)
        self._declare_groups()
        _atomic_export(self._manifest, self._manifest_path, "usda")
        self._update_clips()
        self._save_root()
        self._remove_files(self._frame_files(after=last_kept) + self._temporaries())

    def _split_flat(self, flat: Sdf.Layer, frames: range) -> list[int]:
        """Write the frame layers of ``frames`` from the time samples of a flattened cache; returns
        the frames it lacks (then nothing is written)."""
        prims = _groups_of(flat, ("Points",))
        surfaces = {  # time-sampled meshes; a solid's static source mesh is not one
            n: p
            for n, p in _groups_of(flat, ("Mesh",)).items()
            if usd_mesh.is_surface(p) and flat.ListTimeSamplesForPath(p.path.AppendProperty("points"))
        }
        sampled = {
            prim.name: set(flat.ListTimeSamplesForPath(prim.path.AppendProperty("points")))
            for prim in (*prims.values(), *surfaces.values())
        }
        missing = [f for f in frames if not any(f in times for times in sampled.values())]
        if missing:
            return missing
        self._fields_per_group = {name: _fields_of(prim) for name, prim in prims.items()}
        self._surface_names = set(surfaces)
        for frame in frames:
            prepared = {}
            for name, prim in prims.items():
                if frame not in sampled[name]:
                    continue
                prepared[name] = {}
                for attribute in prim.attributes:
                    key = field_of_attribute(attribute.name)
                    value = flat.QueryTimeSample(attribute.path, frame) if key else None
                    if value is not None:
                        prepared[name][key] = value
            meshes = {name: usd_mesh.surface_samples(flat, prim, frame) for name, prim in surfaces.items()}
            _atomic_export(
                self._build_frame_layer(frame, prepared, meshes), self._frame_path(frame), self.file_format
            )
        return []

    def _flatten(self) -> None:
        """Replace the root with the whole stage flattened into one layer, then remove the frame
        layers. Until the ``os.replace`` the streaming root stays in place; after it, the file is
        self-contained, so a stop between the two steps loses nothing."""
        cached = Sdf.Layer.Find(str(self.path))
        if cached is not None:  # a stage opened on this path earlier would be served stale
            cached.Reload(True)
        stage = Usd.Stage.Open(str(self.path), Usd.Stage.LoadAll)
        if stage is None:
            raise OSError(f"USD could not open {str(self.path)!r} to flatten it")
        flat = stage.Flatten(False)
        del stage
        _atomic_export(flat, self.path, self.file_format)
        self._flattened = True
        self._remove_files(self._frame_files() + self._temporaries())
        try:
            self.frames_dir.rmdir()
        except OSError:  # a file that is not ours: leave the folder
            pass

    def _build_frame_layer(
        self, frame: int, prepared: dict[str, dict[str, Any]], meshes: dict | None = None
    ) -> Sdf.Layer:
        layer = Sdf.Layer.CreateAnonymous(f"frame{frame}{self._ext}")
        self._set_metadata(layer, frame)
        with Sdf.ChangeBlock():
            world = Sdf.PrimSpec(layer.pseudoRoot, ROOT_PRIM, Sdf.SpecifierDef, "Xform")
            for group, values in prepared.items():
                prim = Sdf.PrimSpec(world, group, Sdf.SpecifierDef, "Points")
                for key, value in values.items():
                    spec = declare_attribute(prim, EXTENT if key == EXTENT.attribute else FIELDS[key])
                    layer.SetTimeSample(spec.path, frame, value)
            for name, values in (meshes or {}).items():
                usd_mesh.write_samples(layer, world, name, values, frame)
        return layer

    def _declare_groups(self) -> None:
        """Declare every group's attributes in the root (types, interpolation) and in the manifest."""
        with Sdf.ChangeBlock():
            manifest_world = child_prim(self._manifest.pseudoRoot, ROOT_PRIM, Sdf.SpecifierOver)
            for group, keys in self._fields_per_group.items():
                fields = [EXTENT] + [FIELDS[key] for key in FIELDS if key in keys]
                prim = child_prim(self._world, group, Sdf.SpecifierDef, "Points")
                manifest_prim = child_prim(manifest_world, group, Sdf.SpecifierOver)
                for field in fields:
                    declare_attribute(prim, field)
                    declare_attribute(manifest_prim, field)
            for name in sorted(self._surface_names):
                usd_mesh.declare_surface(child_prim(self._world, name, Sdf.SpecifierDef, "Mesh"), root=True)
                usd_mesh.declare_surface(child_prim(manifest_world, name, Sdf.SpecifierOver), root=False)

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


def _fields_of(prim: Sdf.PrimSpec) -> set[str]:
    """The group-dict fields a prim's attributes hold (the extent aside)."""
    keys = {field_of_attribute(attribute.name) for attribute in prim.attributes}
    return {key for key in keys if key in FIELDS}
