"""What every writer is, and how every file gets onto the disk: whole or not at all.

A writer is any object with ``files``, ``start(sim)``, ``write(sim)`` and ``close()``;
:meth:`Simulation.run` calls ``start`` before the first frame, ``write`` after each finished and
checked frame, and ``close`` at the end, also when the run stops early. Each file goes to a
temporary name in its own directory and is moved into place with ``os.replace`` (atomic on POSIX
and Windows), so an interrupted run — Ctrl-C, a blow-up, a kill — leaves only complete, readable
files for the frames already done.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["Writer", "atomic_path", "atomic_write"]


@runtime_checkable
class Writer(Protocol):
    """One kind of output of a run, driven by :meth:`Simulation.run`.

    A writer made with ``resume=True`` continues files that an interrupted run left (the
    simulation was restored from its checkpoint): ``start`` then writes nothing for the
    restored frame, whose files are already on disk.
    """

    files: list[Path]
    """Files this writer has written (or keeps up to date) in this run."""

    def start(self, sim: Simulation) -> None:
        """Before the first frame: write the state at ``sim.frame`` (the initial state)."""

    def write(self, sim: Simulation) -> None:
        """After each frame: write the state at ``sim.frame``."""

    def close(self) -> None:
        """At the end of the run, however it ended; safe to call more than once."""


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; moved onto ``path`` when the block ends
    normally, removed when it raises. For writers that want a file name, not a file object."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], object]) -> Path:
    """Call ``write(file_object)`` on a temporary file, then move it to ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        write(f)
    return Path(path)
