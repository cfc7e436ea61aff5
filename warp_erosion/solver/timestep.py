"""Time-step limits of weakly compressible SPH (docs/physics.md §11).

Each limit is a bound on dt; the step is the minimum times a safety (CFL) factor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class StepLimits:
    """Stability bounds [s] on the time step; ``inf`` where a term is absent."""

    acoustic: float
    """``h / (c + v_max)`` (times CFL): a pressure wave may not cross a kernel in one step."""
    force: float
    """``0.25 sqrt(h / |a|_max)``: a particle may not move h/4-ish under its acceleration."""
    viscous: float
    """``0.125 h² / ν`` with ν = μ/ρ0: explicit diffusion limit."""
    surface_tension: float
    """``sqrt(ρ0 h³ / (2π σ))``: capillary-wave limit."""

    def bound(self, cfl: float) -> tuple[float, str]:
        """The stable step ``cfl × acoustic`` or the tightest other limit, with its name."""
        terms = {
            "acoustic": cfl * self.acoustic,
            "force": self.force,
            "viscous": self.viscous,
            "surface_tension": self.surface_tension,
        }
        name = min(terms, key=terms.get)
        return terms[name], name


def sound_speed(eos: str, sound_speed: float, stiffness: float) -> float:
    """Numerical sound speed c [m/s]: the Tait c, or sqrt(dp/dρ) = sqrt(k) for the ideal gas."""
    return sound_speed if eos == "tait" else math.sqrt(stiffness)


def step_limits(
    *,
    smoothing_length: float,
    sound_speed: float,
    max_speed: float,
    max_acceleration: float,
    viscosity: float,
    rest_density: float,
    surface_tension: float,
) -> StepLimits:
    h = smoothing_length
    inf = math.inf
    nu = viscosity / rest_density
    return StepLimits(
        acoustic=h / (sound_speed + max_speed),
        force=0.25 * math.sqrt(h / max_acceleration) if max_acceleration > 0 else inf,
        viscous=0.125 * h * h / nu if nu > 0 else inf,
        surface_tension=(
            math.sqrt(rest_density * h**3 / (2 * math.pi * surface_tension)) if surface_tension > 0 else inf
        ),
    )
