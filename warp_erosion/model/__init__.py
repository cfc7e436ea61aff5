"""What is simulated: the particle fields and phases, and the model built from a scene."""

from .state import FLUID, INACTIVE, PHASE_NAMES, SOLID, ParticleSet, ParticleState, Phase

__all__ = ["FLUID", "INACTIVE", "PHASE_NAMES", "SOLID", "ParticleSet", "ParticleState", "Phase"]
