"""What every writer is, and how every file gets onto the disk: whole, finite, or not at all.

A writer is any object with ``files``, ``start(sim)``, ``write(sim)`` and ``close()``;
:meth:`Simulation.run` calls ``start`` before the first frame, ``write`` after each finished and
checked frame, and ``close`` at the end, also when the run stops early. Each file goes to a
temporary name in its own directory and is moved into place with ``os.replace`` (atomic on POSIX
and Windows), so an interrupted run — Ctrl-C, a blow-up, a kill — leaves only complete, readable
files for the frames already done. A kill during a write can leave the temporary behind; its name
(:func:`is_temporary`) tells a resumed run which files it may remove.

The stability check watches the fluid's motion only; before a writer writes, :func:`check_finite`
checks every array it writes, so no NaN or infinity (a solid's ``remaining`` after an overflowing
erosion rate, say) ever reaches a file.
"""

from __future__ import annotations

import os
import re
import secrets
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ..model import FLUID, SOLID

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["Writer", "atomic_path", "atomic_write", "check_finite", "is_temporary"]

_TEMPORARY = re.compile(r"\..+\.[0-9a-f]{8}\.tmp")
"""Our temporaries: ``.<final name>.<8 hex digits>.tmp`` beside the final file."""
_USD_TEMPORARY = re.compile(r".+\.tmp\d+\.usd[ac]?")
"""The USD writer's temporaries (``<stem>.tmp<pid>.<usd suffix>``, output/usd.py)."""


def is_temporary(name: str) -> bool:
    """Whether a file name is that of an interrupted atomic write: ours (``.<name>.<hex>.tmp``)
    or the USD writer's (``<stem>.tmp<pid>.usdc``). Nothing else has such a name in a run's
    folder, so a resumed run may delete these and only these."""
    return bool(_TEMPORARY.fullmatch(name) or _USD_TEMPORARY.fullmatch(name))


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
    normally, removed when it raises. For writers that want a file name, not a file object.

    The temporary is created with mode 0o666 less the umask, as ``open()`` creates files
    (``tempfile.mkstemp`` would make it, and so the final file, private to the owner)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:  # 1 in 4 × 10⁹: draw another name
            continue
    os.close(fd)
    try:
        yield tmp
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


def check_finite(sim: Simulation, arrays: Mapping[str, np.ndarray], what: str) -> None:
    """Refuse to write ``what`` if any floating-point array of ``arrays`` holds a NaN or an
    infinity at a live (fluid or solid) particle: raises
    :class:`~warp_erosion.solver.SimulationBlowUp` naming the field, how many particles and the
    first of them. Per-particle arrays are those with the particle count as first dimension;
    other float arrays (scalars such as ``time``) are checked whole.

    Inactive slots are left out: they take part in nothing, and nothing reads them.
    """
    from ..solver.blowup import SimulationBlowUp

    n = sim.particle_count
    phase = arrays["phase"] if "phase" in arrays else sim.state.phase.numpy()
    live = (phase == FLUID) | (phase == SOLID)
    for name, values in arrays.items():
        values = np.asarray(values)
        if values.dtype.kind not in "fc":
            continue
        per_particle = values.ndim >= 1 and values.shape[0] == n
        bad = ~np.isfinite(values.reshape(n, -1) if per_particle else values.reshape(-1))
        if per_particle:
            bad = bad.any(axis=1) & live
        if not bad.any():
            continue
        if not per_particle:
            raise SimulationBlowUp(
                f"refusing to write {what}: {name} is not finite",
                step=sim.step_count,
                time=sim.time,
                particle=-1,
                quantity=f"non-finite {name}",
            )
        i = int(np.argmax(bad))
        ids = arrays["ids"] if "ids" in arrays else sim.state.ids.numpy()
        positions = arrays["positions"] if "positions" in arrays else sim.state.positions.numpy()
        kind = "fluid" if phase[i] == FLUID else "solid"
        where = np.round(np.asarray(positions[i], np.float64), 4).tolist()
        raise SimulationBlowUp(
            f"refusing to write {what}: non-finite {name} at {int(bad.sum())} particles (first: "
            f"{kind} particle {int(ids[i])} at {where}, {name} = {values.reshape(n, -1)[i].tolist()}); "
            f"a scene value may be too large for float32",
            step=sim.step_count,
            time=sim.time,
            particle=int(ids[i]),
            quantity=f"non-finite {name}",
        )
