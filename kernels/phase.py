"""Particle phases shared by every kernel.

All particles of a simulation live in one set of arrays; the phase says what each one is.
Erosion turns a ``SOLID`` particle into a ``FLUID`` one in place, so array sizes never
change while the live fluid/solid counts do.
"""

import warp as wp

FLUID = wp.constant(0)
"""A fluid particle: moved by the SPH forces and the integrator."""
SOLID = wp.constant(1)
"""A solid sample (surface or volume sample of a mesh): static boundary particle for the fluid."""
INACTIVE = wp.constant(2)
"""A slot that takes part in nothing (e.g. a particle that left the domain)."""
