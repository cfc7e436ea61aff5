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
Every file is written whole or not at all (:func:`atomic_write`).
"""

from .base import Writer, atomic_path, atomic_write
from .checkpoint import CHECKPOINT_FILE, CheckpointWriter, load_checkpoint, resume
from .images import FrameRenderer
from .npz import STATE_ARRAYS, NpzFrameWriter
from .ply import PlyWriter
from .registry import WRITERS, WriterKind, writers_for
from .usd import UsdCacheWriter
from .usd_frames import UsdFrameWriter
from .usd_reader import read_usd_frames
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
    "load_checkpoint",
    "read_usd_frames",
    "resume",
    "split_by_phase",
    "writers_for",
]
