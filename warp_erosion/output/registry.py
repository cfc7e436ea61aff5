"""Which writers a scene asks for: one table from the ``[output]`` / ``[render]`` keys to writers.

:func:`writers_for` is how the command line builds its outputs, and how a notebook gets the same
files::

    sim = we.Simulation(we.load_scene("dam_break"), device="cpu")
    sim.run(frames=10, writers=we.output.writers_for(sim, "out/dam_break"))

A new kind of output is a writer class and one :class:`WriterKind` entry here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError
from .base import Writer
from .checkpoint import CHECKPOINT_FILE, CheckpointWriter
from .images import FrameRenderer
from .npz import NpzFrameWriter
from .ply import PlyWriter
from .usd_frames import UsdFrameWriter

if TYPE_CHECKING:
    from ..config import SceneConfig
    from ..solver import Simulation

__all__ = ["WRITERS", "WriterKind", "writers_for"]


@dataclass(frozen=True)
class WriterKind:
    """One kind of output: when a scene asks for it and how to build its writer."""

    name: str
    """Short name (``"usd"``)."""
    key: str
    """The scene key that asks for it, as errors name it (``"[output].usd"``)."""
    enabled: Callable[[SceneConfig], bool]
    """Whether a scene's configuration asks for this output."""
    build: Callable[[Simulation, Path, bool], Writer]
    """``build(sim, directory, resume)``: the writer, its files inside ``directory``."""


def _animation(config: SceneConfig, directory: Path) -> Path | None:
    return directory / config.render.animation if config.render.animation else None


WRITERS: tuple[WriterKind, ...] = (
    WriterKind(
        "state",
        "[output].state",
        lambda c: c.output.state,
        lambda sim, d, r: NpzFrameWriter(d / "frames", resume=r),
    ),
    WriterKind(
        "usd",
        "[output].usd",
        lambda c: bool(c.output.usd),
        lambda sim, d, r: UsdFrameWriter(d / sim.config.output.usd, sim, resume=r),
    ),
    WriterKind(
        "images",
        "[render].images",
        lambda c: c.render.images or bool(c.render.animation),
        lambda sim, d, r: FrameRenderer(d / "renders", sim, animation=_animation(sim.config, d), resume=r),
    ),
    WriterKind("ply", "[output].ply", lambda c: c.output.ply, lambda sim, d, r: PlyWriter(d, resume=r)),
    # Last: a checkpoint must never be ahead of the frame files it follows.
    WriterKind(
        "checkpoint",
        "checkpoint",
        lambda c: True,
        lambda sim, d, r: CheckpointWriter(d / CHECKPOINT_FILE, resume=r),
    ),
)
"""Every kind of output, in the order :meth:`Simulation.run` drives them."""


def writers_for(sim: Simulation, directory: str | Path, *, resume: bool = False) -> list[Writer]:
    """Every writer that ``sim``'s scene asks for (``[output]``, ``[render]``), in the order of
    :data:`WRITERS`, writing into ``directory`` (the command line uses
    ``<[output].directory>/<scene name>``).

    ``resume=True`` continues the files of an interrupted run there; call it after
    :func:`~warp_erosion.output.resume` restored ``sim`` from that run's checkpoint.

    Raises:
        InputError: a writer cannot start there (for example a USD path without a USD extension,
            or no USD cache to continue), named by its scene key.
    """
    directory = Path(directory)
    writers: list[Writer] = []
    try:
        for kind in WRITERS:
            if kind.enabled(sim.config):
                writers.append(_build(kind, sim, directory, resume))
    except BaseException:
        for w in writers:
            w.close()
        raise
    return writers


def _build(kind: WriterKind, sim: Simulation, directory: Path, resume: bool) -> Writer:
    try:
        return kind.build(sim, directory, resume)
    except InputError:
        raise
    except (OSError, ValueError) as exc:
        raise InputError(f"{kind.key}: {exc}") from None
