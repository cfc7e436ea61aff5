"""Checkpoints: everything a :class:`~warp_erosion.solver.Simulation` needs to continue a run
exactly (the persistent particle fields and the time loop's counters), as NumPy arrays."""

from __future__ import annotations

import hashlib

import numpy as np

from ..config import SceneError
from ..model import ParticleState
from ..passes.sources import CHECKPOINT_KEYS

ARRAYS = ParticleState.PERSISTENT
SCALARS = (
    "time",
    "step_count",
    "frame",
    "dt",
    "steps_per_frame",
    "max_speed",
    "max_acceleration",
    "detached_count",
)


def fingerprint(config) -> str:
    """A digest of the scene configuration; a checkpoint only resumes the same scene."""
    return hashlib.sha256(repr(config).encode()).hexdigest()[:16]


def _carried(sim) -> dict[str, np.ndarray]:
    """The arrays passes carry from step to step (the workspace's ``carried``), by checkpoint key."""
    return {f"carried.{name}": array.numpy() for name, array in sim.workspace.carried.items()}


def state_digest(sim) -> str:
    """SHA-256 (hex) of every persistent particle field (and carried array) and the time loop's
    counters: equal digests mean the same state, bit for bit. A field the scene allocates empty
    is hashed as its host copy, every particle's ``Field.absent`` value, so the digest does not
    depend on which fields a scene allocates (the recorded digests held through the change)."""
    h = hashlib.sha256()
    state = sim.state.numpy(ARRAYS) | _carried(sim)
    for name in sorted(state):
        h.update(name.encode())
        h.update(np.ascontiguousarray(state[name]).tobytes())
    h.update(repr((sim.time, sim.step_count, sim.frame, sim.dt, sim.detached_count)).encode())
    sources = sim.workspace.sources
    if sources is not None:  # emitters, sinks, moving solids: their budget and schedule too
        for name, values in sorted(sources.checkpoint().items()):
            h.update(name.encode())
            h.update(np.ascontiguousarray(values).tobytes())
    return h.hexdigest()


def capture(sim) -> dict[str, np.ndarray]:
    """The checkpoint of ``sim``: every persistent field it allocates (a scene without solid
    samples has none of the solid-only ones, :data:`~warp_erosion.kernels.fields.SOLID_ONLY`,
    and saves none), the carried arrays, the counters and the sources' state."""
    data = sim.state.numpy(sim.state.allocated(ARRAYS)) | _carried(sim)
    for name in SCALARS:
        data[name] = np.asarray(getattr(sim, name))
    data["warned_limits"] = np.asarray(sorted(sim.warned_limits), dtype=str)
    data["fingerprint"] = np.asarray(sim.config_fingerprint())
    if sim.workspace.sources is not None:
        data.update(sim.workspace.sources.checkpoint())
    return data


def apply(sim, data) -> None:
    """Load ``data`` into ``sim`` (a SceneError, naming what does not fit, if it is not a
    checkpoint of this scene). A checkpoint written before the solid-only fields were left out
    of scenes without solid samples holds them in full: each must then hold its
    ``Field.absent`` value throughout (as every particle of such a scene does), and is not
    loaded."""
    if "fingerprint" not in data or str(data["fingerprint"]) != sim.config_fingerprint():
        raise SceneError(
            "--resume: the checkpoint was written for a different scene "
            "configuration; run without --resume to start over"
        )
    sources = sim.workspace.sources
    extra = CHECKPOINT_KEYS if sources is not None else ()
    carried = {f"carried.{name}": array for name, array in sim.workspace.carried.items()}
    state = sim.state
    needed = (*state.allocated(ARRAYS), *carried, *SCALARS, "warned_limits", *extra)
    missing = [k for k in needed if k not in data]
    if missing:
        raise SceneError(f"--resume: the checkpoint lacks {', '.join(missing)}; run without --resume")
    for name in ARRAYS:
        if name in state.absent:
            _check_absent(state, name, data)
            continue
        values = np.asarray(data[name])
        target = getattr(state, name)
        expected = (target.shape[0], *getattr(target.dtype, "_shape_", ()))
        if values.shape != expected:
            raise SceneError(
                f"--resume: checkpoint field {name} has shape {values.shape}, the scene needs {expected}"
            )
        target.assign(values)
    for key, target in carried.items():
        values = np.asarray(data[key])
        if values.shape != target.shape:
            raise SceneError(
                f"--resume: checkpoint field {key} has shape {values.shape}, the scene needs {target.shape}"
            )
        target.assign(values)
    for name in SCALARS:
        kind = type(getattr(sim, name))
        setattr(sim, name, kind(np.asarray(data[name]).item()))
    sim.warned_limits = {str(v) for v in np.asarray(data["warned_limits"]).reshape(-1)}
    if sources is not None:
        sources.apply(data)


def _check_absent(state, name: str, data) -> None:
    """A field ``state`` allocates empty, in a checkpoint that has it (an older one): it must
    hold the field's absent value for every particle, which is all this scene can hold."""
    if name not in data:
        return
    values = np.asarray(data[name])
    expected = state.numpy((name,))[name]
    if values.shape != expected.shape or not np.array_equal(values, expected):
        raise SceneError(
            f"--resume: checkpoint field {name} holds solid-sample values (shape {values.shape}), "
            "but this scene has no solid samples; run without --resume"
        )
