"""Particle state: one set of device arrays holding fluid and solid particles alike.

Every particle has a phase (:data:`FLUID`, :data:`SOLID`, :data:`INACTIVE`). Erosion turns a
solid sample into a fluid particle in place, so the arrays keep their size while the live
counts per phase change; every later stage (USD, rendering) selects by phase.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import warp as wp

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
    """Device arrays of all particles (``particle_count`` of them).

    Attributes:
        positions: [m], vec3, shape [particle_count].
        velocities: [m/s], vec3.
        accelerations: [m/s²], vec3: a at the current positions (Velocity Verlet's ``a``).
        accelerations_new: [m/s²], vec3: scratch for ``a'`` at the new positions.
        density: [kg/m³], float32 (fluid particles only; 0 elsewhere).
        pressure: [Pa], float32 (fluid particles only).
        mass: [kg], float32 (see :class:`ParticleSet`).
        boundary_mass: [kg], float32: Akinci Ψ_b = ρ0 V_b of solid samples, 0 for fluid.
        phase: int32, see :data:`FLUID`, :data:`SOLID`, :data:`INACTIVE`.
        ids: int64, stable per particle for the whole run (USD ``ids``).
        normals: unit vec3, surface normals of solid samples.
        object_id: int32, solid object of each sample, -1 for fluid.
        critical_stress: [Pa], float32: erosion threshold τ_c of each solid sample.
        depth: [m], float32: depth of each solid sample below its mesh's surface.
        exposed: int32, 1 for solid samples the fluid can reach (within h of the surface, or
            uncovered by erosion): only those run the erosion law.
        remaining: float32 in [0, 1]: fraction of each solid sample not yet eroded (1 for fluid).
        shear_stress: [Pa], float32: last wall shear stress τ estimated at each solid sample.
        fluid_velocity: [m/s], vec3: Shepard-averaged fluid velocity at each solid sample, the
            velocity an eroded sample leaves with.
        xsph_velocity: [m/s], vec3: XSPH velocity correction (scratch).
    """

    def __init__(self, particles: ParticleSet, device: wp.context.Device | str | None = None):
        n = len(particles)
        self.device = wp.get_device(device)
        self.particle_count = n
        d = self.device
        self.positions = wp.array(particles.positions, dtype=wp.vec3, device=d)
        self.velocities = wp.array(particles.velocities, dtype=wp.vec3, device=d)
        self.accelerations = wp.zeros(n, dtype=wp.vec3, device=d)
        self.accelerations_new = wp.zeros(n, dtype=wp.vec3, device=d)
        self.density = wp.zeros(n, dtype=float, device=d)
        self.pressure = wp.zeros(n, dtype=float, device=d)
        self.mass = wp.array(particles.mass, dtype=float, device=d)
        self.boundary_mass = wp.zeros(n, dtype=float, device=d)
        self.phase = wp.array(particles.phase, dtype=wp.int32, device=d)
        self.ids = wp.array(np.arange(n, dtype=np.int64), dtype=wp.int64, device=d)
        self.normals = wp.array(particles.normals, dtype=wp.vec3, device=d)
        self.object_id = wp.array(particles.object_id, dtype=wp.int32, device=d)
        self.critical_stress = wp.array(particles.critical_stress, dtype=float, device=d)
        self.depth = wp.array(particles.depth, dtype=float, device=d)
        self.exposed = wp.zeros(n, dtype=wp.int32, device=d)
        self.remaining = wp.array(np.ones(n, np.float32), dtype=float, device=d)
        self.shear_stress = wp.zeros(n, dtype=float, device=d)
        self.fluid_velocity = wp.zeros(n, dtype=wp.vec3, device=d)
        self.xsph_velocity = wp.zeros(n, dtype=wp.vec3, device=d)

    PERSISTENT = (
        "positions",
        "velocities",
        "accelerations",
        "density",
        "pressure",
        "mass",
        "boundary_mass",
        "phase",
        "ids",
        "normals",
        "object_id",
        "critical_stress",
        "depth",
        "exposed",
        "remaining",
        "shear_stress",
        "fluid_velocity",
    )
    """Every per-particle array that carries state from one step to the next (the others,
    ``accelerations_new`` and ``xsph_velocity``, are scratch rewritten each step): what a
    checkpoint saves and what reordering gathers."""

    ARRAYS = PERSISTENT
    """The arrays :meth:`numpy` copies by default."""

    def numpy(self, names: tuple[str, ...] = ARRAYS) -> dict[str, np.ndarray]:
        """Copy the named arrays to the host."""
        return {k: getattr(self, k).numpy() for k in names}

    def count(self, phase: int) -> int:
        """Number of particles currently in ``phase`` (a device → host copy)."""
        return int(np.count_nonzero(self.phase.numpy() == phase))
