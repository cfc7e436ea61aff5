"""Particle phases: one enum for the host, the kernels and the writers.

All particles of a simulation live in one set of arrays; the phase says what each one is.
Erosion turns a ``SOLID`` particle into a ``FLUID`` one in place, so array sizes never
change while the live fluid/solid counts do.
"""

import enum

import warp as wp


class Phase(enum.IntEnum):
    """What a particle is (stored as int32 in ``ParticleState.phase``)."""

    FLUID = 0
    """A fluid particle: moved by the SPH forces and the integrator."""
    SOLID = 1
    """A solid sample (surface or volume sample of a mesh): static boundary particle for the fluid."""
    INACTIVE = 2
    """A slot that takes part in nothing (e.g. a particle that left the domain)."""

    @property
    def label(self) -> str:
        """Lower-case name, as the writers spell it (USD prim names, reports)."""
        return self.name.lower()


FLUID = wp.constant(int(Phase.FLUID))
SOLID = wp.constant(int(Phase.SOLID))
INACTIVE = wp.constant(int(Phase.INACTIVE))
