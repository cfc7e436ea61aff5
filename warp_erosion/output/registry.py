"""Which writers a scene asks for: one table from the ``[output]`` / ``[render]`` keys to writers.

:func:`writers_for` is how the command line builds its outputs, and how a notebook gets the same
files::

    sim = we.Simulation(we.load_scene("dam_break"), device="cpu")
    sim.run(frames=10, writers=we.output.writers_for(sim, "out/dam_break"))

A new kind of output is a writer class and one :class:`WriterKind` entry here, which also says
which files in a run's folder are that writer's (:func:`run_files`): what a new run refuses to mix
with, what ``overwrite=True`` clears, and nothing else.
"""

from __future__ import annotations

import errno
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError
from .base import Writer, atomic_path, is_temporary
from .checkpoint import CHECKPOINT_FILE, CheckpointWriter
from .images import FrameRenderer
from .npz import NpzFrameWriter
from .ply import PlyWriter
from .surfaces import SurfaceFileWriter
from .usd_frames import UsdFrameWriter

if TYPE_CHECKING:
    from ..config import SceneConfig
    from ..solver import Simulation

__all__ = ["WRITERS", "WriterKind", "prepare_run_directory", "run_files", "writers_for"]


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
    owns: Callable[[SceneConfig, Path], list[Path]]
    """``owns(config, directory)``: the files in ``directory`` that this kind writes, as a run of
    ``config`` would name them, whether this run asks for the kind or an earlier one did (those
    that exist; temporaries of an interrupted write included)."""
    folders: Callable[[SceneConfig, Path], list[Path]] = lambda c, d: []
    """Folders that only this kind's files live in (removed by an overwrite once empty)."""


def _animation(config: SceneConfig, directory: Path) -> Path | None:
    return directory / config.render.animation if config.render.animation else None


def _matching(folder: Path, pattern: str) -> list[Path]:
    """Files in ``folder`` whose whole name matches ``pattern``, or is an interrupted atomic
    write of one."""
    if not folder.is_dir():
        return []
    name = re.compile(pattern)
    return sorted(
        p for p in folder.iterdir() if p.is_file() and (name.fullmatch(p.name) or is_temporary(p.name))
    )


def _usd_folder(config: SceneConfig, directory: Path) -> list[Path]:
    # The USD writer keeps its frame layers in <stem>_frames/ beside the root (output/usd.py).
    return [directory / f"{Path(config.output.usd).stem}_frames"] if config.output.usd else []


def _usd_files(config: SceneConfig, directory: Path) -> list[Path]:
    if not config.output.usd:
        return []
    root = directory / config.output.usd
    stem = re.escape(root.stem)
    layers = [
        p
        for folder in _usd_folder(config, directory)
        for p in _matching(folder, rf"({stem}\..+|manifest\.usda)")
    ]
    return ([root] if root.is_file() else []) + layers


def _image_files(config: SceneConfig, directory: Path) -> list[Path]:
    gif = _animation(config, directory)
    sheet = directory / "renders" / config.render.contact_sheet if config.render.contact_sheet else None
    extra = [p for p in (gif, sheet) if p is not None and p.is_file()]
    return _matching(directory / "renders", r"frame_\d{5,}\.png") + extra


def _surface_files(config: SceneConfig, directory: Path) -> list[Path]:
    return _matching(directory / "surfaces", r".+_\d{5,}\.(obj|ply)")


def _ply_files(config: SceneConfig, directory: Path) -> list[Path]:
    return [p for p in (directory / f"{solid.label}.ply" for solid in config.solid) if p.is_file()]


WRITERS: tuple[WriterKind, ...] = (
    WriterKind(
        "state",
        "[output].state",
        lambda c: c.output.state,
        lambda sim, d, r: NpzFrameWriter(d / "frames", resume=r, compress=sim.config.output.compress),
        lambda c, d: _matching(d / "frames", r"frame_\d{5,}\.npz"),
        lambda c, d: [d / "frames"],
    ),
    WriterKind(
        "usd",
        "[output].usd",
        lambda c: bool(c.output.usd),
        lambda sim, d, r: UsdFrameWriter(d / sim.config.output.usd, sim, resume=r),
        _usd_files,
        _usd_folder,
    ),
    WriterKind(
        "images",
        "[render].images",
        lambda c: c.render.images or bool(c.render.animation),
        lambda sim, d, r: FrameRenderer(d / "renders", sim, animation=_animation(sim.config, d), resume=r),
        _image_files,
        lambda c, d: [d / "renders"],
    ),
    WriterKind(
        "ply", "[output].ply", lambda c: c.output.ply, lambda sim, d, r: PlyWriter(d, resume=r), _ply_files
    ),
    WriterKind(
        "surfaces",
        "[output].surface_files",
        lambda c: bool(c.output.surface_files),
        lambda sim, d, r: SurfaceFileWriter(d / "surfaces", sim.config.output.surface_files, resume=r),
        _surface_files,
        lambda c, d: [d / "surfaces"],
    ),
    # Last: a checkpoint must never be ahead of the frame files it follows.
    WriterKind(
        "checkpoint",
        "checkpoint",
        lambda c: True,
        lambda sim, d, r: CheckpointWriter(d / CHECKPOINT_FILE, resume=r),
        lambda c, d: _matching(d, re.escape(CHECKPOINT_FILE)),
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


def run_files(config: SceneConfig, directory: str | Path) -> list[Path]:
    """The files in ``directory`` that a run of ``config`` owns, as they are on disk: frames,
    renders, the USD cache and its layers, PLY clouds, the GIF, the checkpoint, and temporaries
    of interrupted writes — whichever kinds wrote them. Nothing else in the folder is listed."""
    directory = Path(directory)
    return sorted({p for kind in WRITERS for p in kind.owns(config, directory)})


def prepare_run_directory(
    config: SceneConfig, directory: str | Path, *, resume: bool = False, overwrite: bool = False
) -> list[Path]:
    """Make ``directory`` ready for a run of ``config``, before anything is built or sampled:
    create it and check that it takes a file; then

    - ``resume``: remove the temporaries an interrupted write left (a kill mid-write);
    - ``overwrite``: remove the files an earlier run left (:func:`run_files`, and their folders
      once empty) and nothing else;
    - neither: refuse if an earlier run's files are there, rather than mix its frames with the
      new ones.

    Returns the files removed.

    Raises:
        InputError: the folder cannot be created or written (naming the path and the reason),
            or it holds an earlier run's files and neither ``resume`` nor ``overwrite`` is set.
    """
    if resume and overwrite:
        raise InputError("--resume and --overwrite: choose one (continue the run, or replace it)")
    directory = Path(directory)
    if resume and not directory.is_dir():
        return []  # nothing to clean; resuming refuses without a checkpoint
    _make_writable(directory)
    owned = run_files(config, directory)
    if resume:
        removed = [p for p in owned if is_temporary(p.name)]
    elif overwrite:
        removed = owned
    elif owned:
        raise InputError(
            f"{directory} holds the files of an earlier run ({_describe(directory, owned)}); pass "
            f"--overwrite to replace them, or --resume to continue that run"
        )
    else:
        removed = []
    for path in removed:
        path.unlink(missing_ok=True)
    if overwrite:
        for kind in WRITERS:
            for folder in kind.folders(config, directory):
                if folder.is_dir() and not any(folder.iterdir()):
                    folder.rmdir()
    return removed


def _make_writable(directory: Path) -> None:
    """Create ``directory`` (and its parents) and write and remove a probe file in it."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with atomic_path(directory / ".write-test"):
            raise _Probe
    except _Probe:
        return
    except (FileExistsError, NotADirectoryError):
        blocking = next(p for p in (directory, *directory.parents) if p.exists() and not p.is_dir())
        raise InputError(
            f"output folder {_shown(directory)}: {_shown(blocking)} is a file, not a folder"
        ) from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        reason = getattr(exc, "strerror", None) or str(exc)
        if isinstance(exc, OSError) and exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            reason += " (the folder is not writable)"
        where = getattr(exc, "filename", None)
        at = f" (at {_shown(where)})" if where and os.fspath(where) != os.fspath(directory) else ""
        raise InputError(
            f"output folder {_shown(directory)}: cannot create or write it{at}: {reason}"
        ) from None


class _Probe(Exception):
    """Ends the probe write without moving it into place (atomic_path then removes it)."""


def _shown(path: str | os.PathLike) -> str:
    text = os.fspath(path)
    return repr(text if len(text) <= 200 else text[:200] + "…")


def _describe(directory: Path, files: list[Path]) -> str:
    """``"checkpoint.npz, frames/ (20 files)"``: what a run folder holds, by top-level entry."""
    counts: dict[str, int] = {}
    for path in files:
        top = path.relative_to(directory).parts
        key = top[0] + ("/" if len(top) > 1 else "")
        counts[key] = counts.get(key, 0) + 1
    return ", ".join(f"{k} ({n} files)" if k.endswith("/") else k for k, n in sorted(counts.items()))
