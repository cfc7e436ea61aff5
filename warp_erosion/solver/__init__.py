"""The time loop: :class:`Simulation` steps a scene's pass pipeline on a Warp device."""

from .blowup import SimulationBlowUp
from .simulation import MassBudget, Simulation

__all__ = ["MassBudget", "Simulation", "SimulationBlowUp"]
