"""The full particle state of each frame as NumPy ``.npz`` files (``frames/frame_NNNNN.npz``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .base import atomic_write, check_finite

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
    them back with ``np.load``. Every array is checked to be finite before anything is written
    (:func:`~warp_erosion.output.base.check_finite`).

    ``compress=True`` writes deflated archives (``np.savez_compressed``): the same arrays, read
    back the same way. Measured on the default scene after 2 frames (12,402 particles, 2-core
    development CPU): 896 kB → 247 kB a frame (3.6× smaller), written in 24 ms instead of 3 ms,
    which is why it is not the default.
    """

    def __init__(self, directory: str | Path, *, resume: bool = False, compress: bool = False):
        self.directory = Path(directory)
        self.resume = resume
        self.compress = bool(compress)
        self.files: list[Path] = []

    def path(self, frame: int) -> Path:
        """The file of ``frame``."""
        return self.directory / f"frame_{frame:05d}.npz"

    def start(self, sim: Simulation) -> None:
        if not self.resume:  # a resumed run's frame is on disk already
            self.write(sim)

    def write(self, sim: Simulation) -> Path:
        data = sim.state.numpy(STATE_ARRAYS)
        check_finite(sim, data, f"frame {sim.frame}")
        save = np.savez_compressed if self.compress else np.savez
        path = atomic_write(self.path(sim.frame), lambda f: save(f, time=sim.time, frame=sim.frame, **data))
        self.files.append(path)
        return path

    def close(self) -> None:
        pass
