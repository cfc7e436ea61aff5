"""What a scene's pipeline runs: every pass with whether it is enabled and why
(:meth:`warp_erosion.Simulation.plan`, ``python -m warp_erosion.run scene.toml --plan``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .solver import Simulation

__all__ = ["Pass", "pipeline_plan"]


@dataclass(frozen=True)
class Pass:
    """One pass of the pipeline: ``stage`` is "setup", "step", "frame" or "check".

    ``fused``: the pass runs inside another pass's kernel (``kernel``), not as a launch of its own.
    """

    name: str
    stage: str
    kernel: str
    enabled: bool
    reason: str
    fused: bool = False


def pipeline_plan(sim: Simulation) -> list[Pass]:
    """The passes of ``sim``'s pipeline, in order, enabled or left out with the reason."""
    f = sim.config.fluid
    walls = sim.config.domain.walls
    erodible = [o.name for o in sim.scene.solids if o.erodible]
    dt_reason = (
        f"adaptive: limits re-evaluated each frame (now {sim.dt:.3g} s, {sim.dt_limit})"
        if sim.adaptive
        else f"fixed dt = {sim.dt:.3g} s"
    )
    return [
        Pass(
            "boundary_volume",
            "setup",
            "compute_boundary_mass",
            sim.has_solids,
            f"boundary mass of {sim.scene.solid_particle_count} solid samples (lattice mass for "
            "volume samples, Akinci volumes for surface samples)"
            if sim.has_solids
            else "no solid samples in the scene",
        ),
        Pass(
            "xsph",
            "step",
            "compute_xsph_velocity",
            sim.has_xsph,
            f"XSPH ε = {f.xsph:g}" if sim.has_xsph else "[fluid].xsph = 0",
        ),
        Pass(
            "integrate_positions",
            "step",
            "integrate_positions",
            True,
            f"Velocity Verlet: x' = x + v dt + a dt²/2; {dt_reason}",
        ),
        Pass(
            "walls",
            "step",
            "integrate_positions",
            sim.has_walls,
            f'[domain].walls = "{walls}": ghost particles in the density and force kernels, '
            f"projection with restitution {sim.config.domain.restitution} compiled into the "
            "position kernel"
            if sim.has_walls
            else '[domain].walls = "none": no ghosts, no projection compiled in',
            fused=True,
        ),
        Pass(
            "neighbour_grid",
            "step",
            "counting sort",
            True,
            sim.neighbours.describe() + ", every step (cells assigned in the position kernel)",
        ),
        Pass(
            "gather",
            "step",
            "gather_sorted_particles",
            True,
            "positions, lent masses, predicted velocities and phases packed in cell order",
        ),
        Pass(
            "density_pressure",
            "step",
            "compute_density_pressure",
            True,
            f"poly6 density, {f.eos} EOS"
            + (", p clamped ≥ 0" if f.clamp_negative_pressure else "")
            + (", with solid boundary mass" if sim.has_solids else ""),
        ),
        Pass(
            "fluid_forces",
            "step",
            "compute_fluid_forces",
            True,
            "pressure (spiky) + gravity"
            + (
                f" + viscosity μ = {f.viscosity:g} Pa·s"
                if sim.has_viscosity
                else " (viscosity compiled out: [fluid].viscosity = 0)"
            )
            + (
                f" + artificial viscosity α = {f.artificial_viscosity:g}"
                if sim.has_artificial_viscosity
                else ""
            )
            + (" + solid pressure/friction" if sim.has_solids else ""),
        ),
        Pass(
            "surface_tension",
            "step",
            "add_surface_tension",
            sim.has_surface_tension,
            f"colour field, σ = {f.surface_tension:g} N/m"
            if sim.has_surface_tension
            else "[fluid].surface_tension = 0",
        ),
        Pass(
            "integrate_velocities",
            "step",
            "integrate_velocities" if sim.has_surface_tension else "compute_fluid_forces",
            True,
            "Velocity Verlet: v' = v + (a + a') dt/2"
            + ("" if sim.has_surface_tension else ", in the force kernel (nothing adds to a' after it)"),
            fused=not sim.has_surface_tension,
        ),
        Pass(
            "erosion",
            "step",
            "erode_solid_samples",
            sim.has_erosion,
            f"excess shear stress on {', '.join(erodible)}, applied every {sim.erosion_interval} steps"
            if sim.has_erosion
            else ("no solids" if not sim.has_solids else "every [[solid]] has erosion_rate = 0"),
        ),
        Pass(
            "detach",
            "frame",
            "detach_eroded_samples",
            sim.has_erosion,
            "eroded samples become fluid; boundary volumes recomputed; samples the fluid can now reach marked exposed"
            if sim.has_erosion
            else "nothing erodes",
        ),
        Pass(
            "reorder",
            "frame",
            "gather_*",
            sim.reorder,
            "particle arrays gathered into the neighbour grid's cell order each frame"
            + ("; it and the steps replayed as CUDA graphs" if sim.use_graph else ""),
        ),
        Pass(
            "stability_check",
            "check",
            "check_fluid_state",
            True,
            f"every {sim.check_interval} steps and each frame: NaN/Inf, "
            f"speed > {sim.config.simulation.max_speed:g} m/s",
        ),
    ]
