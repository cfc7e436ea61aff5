"""Checkpoints: the state after each finished frame, and resuming a run from it.

``checkpoint.npz`` holds :meth:`Simulation.checkpoint` (every persistent particle array and the
counters), so a run continued with :func:`resume` gives the same result, bit for bit, as one that
was never stopped. The :class:`CheckpointWriter` goes last among a run's writers: the checkpoint
then never claims a frame whose other files are not on disk yet.
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from .base import atomic_write, check_finite

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["CHECKPOINT_FILE", "CheckpointWriter", "load_checkpoint", "resume"]

CHECKPOINT_FILE = "checkpoint.npz"
"""The checkpoint's name in a run's output directory."""

_START_OVER = "delete it or run without --resume to start over"
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # an .npz is a zip of .npy files (the second: an empty one)


class CheckpointWriter:
    """Saves :meth:`Simulation.checkpoint` to ``path`` after every frame (and, for a fresh run,
    before the first), replacing the previous one whole; a state with a non-finite value is
    refused (:func:`~warp_erosion.output.base.check_finite`), so the last checkpoint on disk is
    always one worth resuming."""

    def __init__(self, path: str | Path, *, resume: bool = False):
        self.path = Path(path)
        self.resume = resume
        self.files: list[Path] = [self.path]

    def start(self, sim: Simulation) -> None:
        if not self.resume:  # the checkpoint being resumed from already says this
            self.write(sim)

    def write(self, sim: Simulation) -> Path:
        data = sim.checkpoint()
        check_finite(sim, data, f"the checkpoint of frame {sim.frame}")
        return atomic_write(self.path, lambda f: np.savez(f, **data))

    def close(self) -> None:
        pass


def load_checkpoint(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of a checkpoint file, read whole.

    Raises:
        InputError: the file is missing, empty, truncated, not an ``.npz`` archive, holds pickled
            objects (never unpickled) or no ``fingerprint`` (not a warp_erosion checkpoint).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no checkpoint to resume from; run without --resume")
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the checkpoint ({exc.strerror})") from None
    if not head:
        raise InputError(f"{path}: the checkpoint is empty (an interrupted copy?); {_START_OVER}")
    if head not in _ZIP_MAGIC:  # checked here, so nothing else ever reaches np.load's pickle path
        raise InputError(f"{path}: not a checkpoint (not an .npz archive); {_START_OVER}")
    try:
        with np.load(path, allow_pickle=False) as archive:
            data = {name: np.asarray(archive[name]) for name in archive.files}
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise InputError(f"{path}: unreadable checkpoint ({exc}); {_START_OVER}") from None
    if "fingerprint" not in data:
        raise InputError(f"{path}: not a warp_erosion checkpoint (no 'fingerprint'); {_START_OVER}")
    return data


def resume(sim: Simulation, directory: str | Path) -> Path:
    """Restore ``sim`` from ``<directory>/checkpoint.npz``, the checkpoint an earlier run of the
    same scene left there, and return its path. Build the run's writers afterwards with
    ``resume=True`` (:func:`~warp_erosion.output.writers_for` does) so they continue its files.

    Every array is checked against the one this scene's own checkpoint would hold before
    anything is restored, so a bad file leaves ``sim`` as it was.

    Raises:
        InputError: no checkpoint, an unreadable one, or one of another scene (one line each).
    """
    path = Path(directory) / CHECKPOINT_FILE
    data = load_checkpoint(path)
    if str(data["fingerprint"]) == sim.config_fingerprint():  # else restore names the other scene
        for name, expected in sim.checkpoint().items():
            _check_array(path, name, data.get(name), expected)
    sim.restore(data)
    return path


def _check_array(path: Path, name: str, value: np.ndarray | None, expected: np.ndarray) -> None:
    """``value`` read from the checkpoint can stand in for ``expected``: same dtype kind and rank,
    and, for numbers, the same shape (strings, such as the warned limits, vary in length)."""
    if value is None:
        raise InputError(f"{path}: incomplete checkpoint, no {name!r}; {_START_OVER}")
    if value.dtype.kind != expected.dtype.kind or value.ndim != expected.ndim:
        raise InputError(
            f"{path}: {name!r} is {value.dtype} of shape {value.shape}, expected {expected.dtype} "
            f"of shape {expected.shape}; {_START_OVER}"
        )
    if expected.dtype.kind not in "US" and (value.shape != expected.shape or value.dtype != expected.dtype):
        raise InputError(
            f"{path}: {name!r} is {value.dtype} of shape {value.shape}, this scene needs "
            f"{expected.dtype} of shape {expected.shape}; {_START_OVER}"
        )
