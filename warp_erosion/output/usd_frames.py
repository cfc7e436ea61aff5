"""A simulation's frames as a USD point cache: the :class:`Writer` over :class:`UsdCacheWriter`.

What the stage holds, for a scene with solids ``bunny`` and ``rock``::

    /World/fluid       Points: fluid particles, primvars density, pressure, phase, origin_object
    /World/bunny       Points: the bunny's solid samples, primvars remaining, object_id, phase
    /World/rock        Points: the rock's
    /World/bunny_mesh  Mesh: the bunny's source mesh, for context (not time-sampled)
    /World/rock_mesh   Mesh (a moving solid's: with its pose per frame, xformOp:transform)
    /World/fluid_surface  Mesh, time-sampled: the fluid's surface, with [output].surface_meshes
    /World/bunny_surface  Mesh, time-sampled: the bunny's eroded surface (points, faces and
                          normals per frame; the topology changes from frame to frame)

Each solid is its own prim, named after its ``[[solid]].name`` (made a valid USD name), so a DCC
tool can shade, hide or simulate each object on its own; ``remaining`` (1 intact … 0 used up) shades
the erosion. An eroded sample moves from its object's prim to ``/World/fluid`` with the same
``ids`` entry and carries ``origin_object`` = its object's index (the ``object_id`` it had), -1
for fluid that was fluid from the start.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..model import FLUID, SOLID, Phase
from .base import check_finite
from .usd import UsdCacheWriter
from .usd_schema import DEFAULT_GROUP_COLORS

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["UsdFrameWriter", "object_prim_names"]

FLUID_PRIM = Phase.FLUID.label
"""Name of the fluid's Points prim (``/World/fluid``)."""
MESH_SUFFIX = "_mesh"
"""A solid's context mesh is ``/World/<its prim name><MESH_SUFFIX>``."""
SURFACE_SUFFIX = "_surface"
"""The surface mesh of a group (fluid, a solid) is ``/World/<its prim name><SURFACE_SUFFIX>``."""

_FLUID_FIELDS = ("positions", "velocities", "ids", "widths", "density", "pressure", "phase")
# Density and pressure are fluid-only quantities (0 on solids): the solids carry the erosion state.
_SOLID_FIELDS = ("positions", "velocities", "ids", "widths", "normals", "phase", "object_id", "remaining")
# What is copied from the particle state (widths come from the sample spacing).
_STATE = tuple(key for key in dict.fromkeys(_FLUID_FIELDS + _SOLID_FIELDS) if key != "widths")


class UsdFrameWriter:
    """Streams each frame of a :class:`~warp_erosion.Simulation` to a USD cache
    (:class:`UsdCacheWriter`): ``/World/fluid`` and one Points prim per solid object with stable
    ids, and the solids' source meshes for context (see the module notes).

    The cache opens here, not in :meth:`start`, so a bad path fails before anything runs; it
    starts at ``sim.frame``. ``layout`` defaults to the scene's ``[output].usd_layout``. With
    ``resume=True`` (build it after restoring the checkpoint) the cache already at ``path``, of
    either layout, is continued after ``sim.frame`` and later frames on disk are dropped.
    """

    def __init__(self, path: str | Path, sim: Simulation, *, resume: bool = False, layout: str | None = None):
        self.path = Path(path)
        self.resume = resume
        self.object_prims = object_prim_names([obj.name for obj in sim.scene.solids])
        """The Points prim name of each solid object, in ``object_id`` order."""
        solid_color = DEFAULT_GROUP_COLORS[Phase.SOLID.label]
        options = {
            "fps": sim.config.simulation.fps,
            "layout": layout or sim.config.output.usd_layout,
            "group_colors": dict.fromkeys(self.object_prims, solid_color),
        }
        if resume:
            self._cache = UsdCacheWriter(self.path, start_frame=0, resume_after=sim.frame, **options)
        else:
            self._cache = UsdCacheWriter(self.path, start_frame=sim.frame, **options)
        sources = sim.workspace.sources
        self._moving = [(k, name + MESH_SUFFIX) for k, name in enumerate(self.object_prims)]
        self._moving = [
            (k, mesh) for k, mesh in self._moving if sources is not None and k in dict(sources.motions)
        ]
        moving = dict(self._moving)
        for k, (name, obj) in enumerate(zip(self.object_prims, sim.scene.solids, strict=True)):
            transform = np.eye(4) if k in moving else None  # a moving solid's pose: per frame
            self._cache.add_mesh(name + MESH_SUFFIX, obj.mesh.vertices, obj.mesh.faces, transform=transform)

    @property
    def files(self) -> list[Path]:
        """Every file of the cache as it is on disk now (one, once a ``"single"`` cache is closed)."""
        return self._cache.files

    @property
    def layout(self) -> str:
        """``"single"`` or ``"clips"``."""
        return self._cache.layout

    def describe(self) -> str:
        """The run summary's line for this cache: its layout and frame count."""
        return self._cache.describe()

    def start(self, sim: Simulation) -> None:
        if not self.resume:
            self.write(sim)

    def write(self, sim: Simulation) -> Path:
        data = sim.state.numpy(_STATE)
        check_finite(sim, data, f"USD frame {sim.frame}")  # a blow-up report, as for the NPZ frames
        data["widths"] = sim.sample_spacing()  # one spacing: neighbouring points just touch
        phase, object_id = data["phase"], data["object_id"]
        fluid = phase == FLUID
        groups = {FLUID_PRIM: {key: data[key][fluid] for key in _FLUID_FIELDS}}
        groups[FLUID_PRIM]["origin_object"] = object_id[fluid]  # -1 unless an eroded sample
        solid = phase == SOLID
        for k, name in enumerate(self.object_prims):
            mine = solid & (object_id == k)
            groups[name] = {key: data[key][mine] for key in _SOLID_FIELDS}
        sources = sim.workspace.sources
        poses = {mesh: sources.pose(k, sim.time).matrix() for k, mesh in self._moving}
        self._cache.write_frame(sim.frame, groups, self._surfaces(sim), transforms=poses)
        return self.path

    def _surfaces(self, sim: Simulation) -> dict:
        """This frame's surface meshes by prim name (none unless [output].surface_meshes)."""
        if not sim.config.output.surface_meshes:
            return {}
        prims = self.object_prims
        return {
            (FLUID_PRIM if m.object_index < 0 else prims[m.object_index]) + SURFACE_SUFFIX: {
                "vertices": m.vertices,
                "faces": m.faces,
                "normals": m.normals,
            }
            for m in sim.surface_meshes().values()
        }

    def close(self) -> None:
        self._cache.close()


def object_prim_names(names: list[str]) -> list[str]:
    """A distinct valid USD prim name for each solid object's name: letters, digits and '_' kept,
    anything else made '_', a leading digit prefixed with '_'; a name taken already (by the fluid
    prim, an earlier object or one's ``_mesh`` prim) gets ``_1``, ``_2``, ... appended."""
    taken = {FLUID_PRIM, FLUID_PRIM + MESH_SUFFIX, FLUID_PRIM + SURFACE_SUFFIX}
    prims = []
    for name in names:
        clean = "".join(c if (c.isascii() and c.isalnum()) or c == "_" else "_" for c in name) or "solid"
        clean = clean if not clean[0].isdigit() else f"_{clean}"
        candidate, n = clean, 0
        while {candidate, candidate + MESH_SUFFIX, candidate + SURFACE_SUFFIX} & taken:
            n += 1
            candidate = f"{clean}_{n}"
        taken |= {candidate, candidate + MESH_SUFFIX, candidate + SURFACE_SUFFIX}
        prims.append(candidate)
    return prims
