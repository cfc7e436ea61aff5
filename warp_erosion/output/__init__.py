"""What a run writes: one small :class:`Writer` protocol, the writers, and the table that picks them.

:meth:`Simulation.run` drives any list of writers (``start`` before the first frame, ``write``
after each, ``close`` at the end); :func:`writers_for` builds the ones a scene's ``[output]`` and
``[render]`` ask for, which is all the command line does::

    import warp_erosion as we

    sim = we.Simulation(we.load_scene("dam_break"), device="cpu")
    sim.run(frames=10, writers=we.output.writers_for(sim, "out/dam_break"))

    sim = we.Simulation(we.load_scene("dam_break"), device="cpu")    # later: continue it
    we.output.resume(sim, "out/dam_break")
    sim.run(frames=10, writers=we.output.writers_for(sim, "out/dam_break", resume=True))

The writers also work on their own (``sim.run(writers=[we.NpzFrameWriter("out/frames")])``).
Every file is written whole or not at all (:func:`atomic_write`), and never with a non-finite
value (:func:`check_finite`). :func:`prepare_run_directory` is what the command line does to a
run's folder first: create it, and refuse (or, with ``overwrite=True``, clear) the files of an
earlier run (:func:`run_files`) rather than mix them with the new ones.
"""

from .base import Writer, atomic_path, atomic_write, check_finite, is_temporary
from .checkpoint import CHECKPOINT_FILE, CheckpointWriter, load_checkpoint, resume
from .images import FrameRenderer
from .npz import STATE_ARRAYS, NpzFrameWriter
from .ply import PlyWriter
from .registry import WRITERS, WriterKind, prepare_run_directory, run_files, writers_for
from .usd import UsdCacheWriter
from .usd_frames import UsdFrameWriter
from .usd_reader import read_usd_frames, solid_groups
from .usd_schema import split_by_phase

__all__ = [
    "CHECKPOINT_FILE",
    "STATE_ARRAYS",
    "WRITERS",
    "CheckpointWriter",
    "FrameRenderer",
    "NpzFrameWriter",
    "PlyWriter",
    "UsdCacheWriter",
    "UsdFrameWriter",
    "Writer",
    "WriterKind",
    "atomic_path",
    "atomic_write",
    "check_finite",
    "is_temporary",
    "load_checkpoint",
    "prepare_run_directory",
    "read_usd_frames",
    "resume",
    "run_files",
    "solid_groups",
    "split_by_phase",
    "writers_for",
]
