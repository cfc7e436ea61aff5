"""Each solid's samples as a PLY point cloud with normals (``<solid name>.ply``), once per run."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..model import SOLID
from ..sampling import write_ply
from .base import atomic_path, check_finite

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["PlyWriter"]


class PlyWriter:
    """Writes ``<directory>/<solid name>.ply`` for every ``[[solid]]`` at :meth:`start`: the
    samples a run begins with, for inspecting the sampling in a point-cloud viewer.

    Nothing is written per frame. A resumed run keeps the files of the run it continues (the
    restored state is no longer the initial one).
    """

    def __init__(self, directory: str | Path, *, resume: bool = False):
        self.directory = Path(directory)
        self.resume = resume
        self.files: list[Path] = []

    def start(self, sim: Simulation) -> None:
        if self.resume:
            return
        st = sim.state.numpy(("positions", "normals", "object_id", "phase", "ids"))
        check_finite(sim, st, "the PLY point clouds")
        for k, obj in enumerate(sim.scene.solids):  # by object id: the particle order may change
            part = (st["object_id"] == k) & (st["phase"] == SOLID)
            path = self.directory / f"{obj.name}.ply"
            with atomic_path(path) as tmp:
                write_ply(tmp, st["positions"][part], st["normals"][part])
            self.files.append(path)

    def write(self, sim: Simulation) -> None:
        pass

    def close(self) -> None:
        pass
