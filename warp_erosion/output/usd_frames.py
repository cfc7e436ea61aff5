"""A simulation's frames as a USD point cache: the :class:`Writer` over :class:`UsdCacheWriter`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..model import SOLID, Phase
from .usd import UsdCacheWriter
from .usd_schema import split_by_phase

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["UsdFrameWriter"]

_FIELDS = ("positions", "velocities", "ids", "density", "pressure", "phase")


class UsdFrameWriter:
    """Streams each frame of a :class:`~warp_erosion.Simulation` to a USD cache
    (:class:`UsdCacheWriter`): ``/World/fluid`` and ``/World/solid`` points with stable ids, and
    the solids' source meshes for context.

    The cache opens here, not in :meth:`start`, so a bad path fails before anything runs; it
    starts at ``sim.frame``. With ``resume=True`` (build it after restoring the checkpoint) the
    cache already at ``path`` is continued after ``sim.frame`` and later frames on disk are
    dropped.
    """

    def __init__(self, path: str | Path, sim: Simulation, *, resume: bool = False):
        self.path = Path(path)
        self.resume = resume
        fps = sim.config.simulation.fps
        if resume:
            self._cache = UsdCacheWriter(self.path, fps=fps, start_frame=0, resume_after=sim.frame)
        else:
            self._cache = UsdCacheWriter(self.path, fps=fps, start_frame=sim.frame)
        for obj in sim.scene.solids:
            self._cache.add_mesh(_usd_name(obj.name), obj.mesh.vertices, obj.mesh.faces)
        self.files: list[Path] = [self.path]

    def start(self, sim: Simulation) -> None:
        if not self.resume:
            self.write(sim)

    def write(self, sim: Simulation) -> Path:
        data = sim.state.numpy((*_FIELDS, "normals"))
        fields = {k: data[k] for k in _FIELDS}
        fields["widths"] = sim.sample_spacing()  # one spacing: neighbouring points just touch
        groups = split_by_phase(fields, data["phase"])
        groups[Phase.SOLID.label]["normals"] = data["normals"][data["phase"] == SOLID]
        self._cache.write_frame(sim.frame, groups)
        return self.path

    def close(self) -> None:
        self._cache.close()


def _usd_name(name: str) -> str:
    """``name`` as a valid USD prim name (letters, digits, '_'; not starting with a digit)."""
    clean = "".join(c if c.isalnum() or c == "_" else "_" for c in name) or "solid"
    return clean if not clean[0].isdigit() else f"_{clean}"
