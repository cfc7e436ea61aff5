"""Particle state: one set of device arrays holding fluid and solid particles alike.

Every particle has a phase (:data:`FLUID`, :data:`SOLID`, :data:`INACTIVE`). Erosion turns a
solid sample into a fluid particle in place, so the arrays keep their size while the live
counts per phase change; every later stage (USD, rendering) selects by phase.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import warp as wp

from ..kernels.fields import FIELDS, PERSISTENT, State
from ..kernels.phase import Phase

FLUID, SOLID, INACTIVE = Phase.FLUID, Phase.SOLID, Phase.INACTIVE
PHASE_NAMES = {p: p.label for p in Phase}


@dataclass
class ParticleSet:
    """Host-side (NumPy) description of particles, used to build a :class:`ParticleState`.

    Attributes:
        positions: [m], shape (N, 3), float32.
        velocities: [m/s], shape (N, 3), float32.
        mass: [kg], shape (N,). Fluid: particle mass. Solid: the mass the sample carries
            into the fluid when it detaches (its volume times the fluid rest density).
        phase: shape (N,), int32, one of FLUID, SOLID, INACTIVE.
        normals: surface normals of solid samples (unit), zero for fluid, shape (N, 3).
        object_id: index of the solid object a sample belongs to, -1 for fluid, shape (N,).
        critical_stress: [Pa] erosion threshold τ_c of each solid sample (0 for fluid).
        depth: [m] depth of each solid sample below its mesh's surface (0 for fluid).
    """

    positions: np.ndarray
    velocities: np.ndarray
    mass: np.ndarray
    phase: np.ndarray
    normals: np.ndarray = field(default=None)  # type: ignore[assignment]
    object_id: np.ndarray = field(default=None)  # type: ignore[assignment]
    critical_stress: np.ndarray = field(default=None)  # type: ignore[assignment]
    depth: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.positions)
        self.positions = np.asarray(self.positions, dtype=np.float32).reshape(n, 3)
        self.velocities = np.asarray(self.velocities, dtype=np.float32).reshape(n, 3)
        self.mass = np.asarray(self.mass, dtype=np.float32).reshape(n)
        self.phase = np.asarray(self.phase, dtype=np.int32).reshape(n)
        if self.normals is None:
            self.normals = np.zeros((n, 3), np.float32)
        self.normals = np.asarray(self.normals, dtype=np.float32).reshape(n, 3)
        if self.object_id is None:
            self.object_id = np.full(n, -1, np.int32)
        self.object_id = np.asarray(self.object_id, dtype=np.int32).reshape(n)
        if self.critical_stress is None:
            self.critical_stress = np.zeros(n, np.float32)
        self.critical_stress = np.asarray(self.critical_stress, dtype=np.float32).reshape(n)
        if self.depth is None:
            self.depth = np.zeros(n, np.float32)
        self.depth = np.asarray(self.depth, dtype=np.float32).reshape(n)

    def __len__(self) -> int:
        return len(self.positions)

    @staticmethod
    def concatenate(parts: list[ParticleSet]) -> ParticleSet:
        parts = [p for p in parts if len(p)]
        if not parts:
            return ParticleSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        return ParticleSet(*(np.concatenate([getattr(p, k) for p in parts]) for k in _PARTICLE_FIELDS))

    def select(self, mask: np.ndarray) -> ParticleSet:
        """The particles where ``mask`` (bool, shape (N,)) is true, every attribute kept."""
        return ParticleSet(*(getattr(self, k)[mask] for k in _PARTICLE_FIELDS))


_PARTICLE_FIELDS = tuple(f.name for f in fields(ParticleSet))
"""ParticleSet's attributes, in its constructor's order."""


class ParticleState:
    """Device arrays of all particles (``particle_count`` of them), one attribute per field of
    :data:`~warp_erosion.kernels.fields.FIELDS` (the one declaration: names, types, units and
    how each is filled are listed there).

    :attr:`struct` holds the same arrays as one :class:`~warp_erosion.kernels.fields.State`
    struct, the argument kernels take.
    """

    FIELDS = FIELDS
    PERSISTENT = PERSISTENT
    """Every per-particle array that carries state from one step to the next (the others are
    scratch rewritten each step): what a checkpoint saves and what reordering gathers."""
    ARRAYS = PERSISTENT
    """The arrays :meth:`numpy` copies by default."""

    def __init__(
        self,
        particles: ParticleSet,
        device: wp.context.Device | str | None = None,
        uses: frozenset[str] | None = None,
    ):
        """``uses``: the scene's uses of the conditional fields (``Field.needed_for``: the solid
        samples' own fields, the XSPH and velocity-update scratch); a field whose use is not
        among them is allocated empty. None: every field in full."""
        n = len(particles)
        self.device = wp.get_device(device)
        self.particle_count = n
        self.struct = State()
        self.absent: frozenset[str] = frozenset(
            f.name for f in FIELDS if f.needed_for and uses is not None and f.needed_for not in uses
        )
        """The fields allocated empty (length 0) for this scene."""
        self._absent_value = {f.name: f.absent for f in FIELDS}
        for f in FIELDS:
            if f.name in self.absent:
                array = wp.zeros(0, dtype=f.dtype, device=self.device)
            elif f.init == "particles":
                array = wp.array(getattr(particles, f.name), dtype=f.dtype, device=self.device)
            elif f.init == "ids":  # an inactive slot has none (-1) until an emitter fills it
                ids = np.where(particles.phase == INACTIVE, -1, np.arange(n, dtype=np.int64))
                array = wp.array(ids, dtype=f.dtype, device=self.device)
            elif f.init == "ones":
                array = wp.array(np.ones(n, np.float32), dtype=f.dtype, device=self.device)
            else:
                array = wp.zeros(n, dtype=f.dtype, device=self.device)
            setattr(self, f.name, array)
            setattr(self.struct, f.name, array)

    def numpy(self, names: tuple[str, ...] = ARRAYS) -> dict[str, np.ndarray]:
        """Copy the named arrays to the host. A persistent field allocated empty (a solid-only
        field in a scene without solid samples) reads as ``particle_count`` copies of its
        ``Field.absent`` value, which every particle of such a scene holds (a fluid particle's
        ``object_id`` -1, ``remaining`` 1, the rest 0): outputs and digests see the same arrays
        as when the field was allocated in full."""
        out = {}
        for k in names:
            values = getattr(self, k).numpy()
            if k in self.absent and k in self.PERSISTENT:
                shape = (self.particle_count, *values.shape[1:])
                values = np.full(shape, self._absent_value[k], dtype=values.dtype)
            out[k] = values
        return out

    def allocated(self, names: tuple[str, ...] = ARRAYS) -> tuple[str, ...]:
        """The fields of ``names`` this state allocates in full (not in :attr:`absent`)."""
        return tuple(k for k in names if k not in self.absent)

    def count(self, phase: int) -> int:
        """Number of particles currently in ``phase`` (a device → host copy)."""
        return int(np.count_nonzero(self.phase.numpy() == phase))
