"""The full particle state of each frame as NumPy ``.npz`` files (``frames/frame_NNNNN.npz``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..model import FLUID, SOLID
from .base import atomic_write

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["STATE_ARRAYS", "NpzFrameWriter"]

STATE_ARRAYS = (
    "positions",
    "velocities",
    "density",
    "pressure",
    "mass",
    "phase",
    "ids",
    "normals",
    "object_id",
    "remaining",
    "shear_stress",
)
"""The particle arrays each frame file holds (all particles; select by ``phase``)."""


class NpzFrameWriter:
    """Writes the full particle state of each frame to ``<directory>/frame_NNNNN.npz``.

    The arrays are those of :data:`STATE_ARRAYS` plus ``time`` [s] and ``frame``; NumPy reads
    them back with ``np.load``. Values are checked to be finite before anything is written.
    """

    def __init__(self, directory: str | Path, *, resume: bool = False):
        self.directory = Path(directory)
        self.resume = resume
        self.files: list[Path] = []

    def path(self, frame: int) -> Path:
        """The file of ``frame``."""
        return self.directory / f"frame_{frame:05d}.npz"

    def start(self, sim: Simulation) -> None:
        if not self.resume:  # a resumed run's frame is on disk already
            self.write(sim)

    def write(self, sim: Simulation) -> Path:
        data = sim.state.numpy(STATE_ARRAYS)
        live = (data["phase"] == FLUID) | (data["phase"] == SOLID)
        for name in ("positions", "velocities", "density", "pressure"):
            if not np.all(np.isfinite(data[name][live])):
                raise ValueError(f"refusing to write frame {sim.frame}: non-finite {name}")
        path = atomic_write(
            self.path(sim.frame), lambda f: np.savez(f, time=sim.time, frame=sim.frame, **data)
        )
        self.files.append(path)
        return path

    def close(self) -> None:
        pass
