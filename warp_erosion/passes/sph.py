"""The SPH passes of a Velocity Verlet step (paper §3; docs/physics.md §3–§13)."""

from __future__ import annotations

from ..kernels import boundary as k_boundary
from ..kernels import density as k_density
from ..kernels import forces as k_forces
from ..kernels import integrate as k_integrate
from .fidelity import akinci, launch_akinci_tension
from .registry import PassSpec, verlet_in_force_kernel


def _always(features) -> bool:
    return True


def _wcsph(features) -> bool:
    return features.wcsph


def _not_wcsph(sim) -> str:
    return f'[fluid].solver = "{sim.config.fluid.solver}"'


def _neighbour_grid(ws) -> None:
    with ws.counted("neighbour_grid"):
        if ws.stage == "step":  # the position kernel has assigned the cells
            ws.neighbours.sort(ws.particle_count)
        else:
            ws.neighbours.build(ws.state.positions, phase=ws.state.phase)


def _xsph(ws) -> None:
    kernel = k_integrate.xsph_kernel(ws.features.periodic)
    ws.launch("xsph", kernel, [ws.model, ws.grid, ws.state.struct])


def _integrate_positions(ws) -> None:
    f, g = ws.features, ws.neighbours
    g.begin()
    kernel = k_integrate.integrate_positions_kernel(f.xsph, f.walls, f.periodic, f.parking)
    ws.launch(
        "integrate_positions",
        kernel,
        [ws.model, ws.grid, ws.dt, ws.state.struct, g.keys, g.ranks, g.cell_counts],
    )


def _gather(ws) -> None:
    # Predicted velocities within a WCSPH step only (DFSPH's solves start from v itself).
    dt = ws.dt if ws.stage == "step" and ws.features.wcsph else 0.0
    ws.launch("gather", k_density.gather_sorted_particles, [ws.grid, dt, ws.state.struct, ws.packed])


def _density_pressure(ws) -> None:
    f = ws.features
    kernel = k_density.density_pressure_kernel(
        f.eos, f.clamp_negative_pressure, f.walls, f.periodic, ws.split_walls
    )
    ws.launch("density_pressure", kernel, [ws.model, ws.grid, ws.packed, ws.state.struct])


def accelerations_out(ws):
    """Where a step's a' goes, and the dt of the force kernel's Verlet velocity update: the
    update is fused into the force kernel unless a pass adds to a' after it (then a' goes to
    ``accelerations_new`` and ``integrate_velocities`` ends the step). Outside a step: a."""
    s = ws.state
    if ws.stage != "step":
        return s.accelerations, 0.0
    if verlet_in_force_kernel(ws.features):
        return s.accelerations, ws.dt
    return s.accelerations_new, 0.0


def _fluid_forces(ws) -> None:
    f = ws.features
    kernel = k_forces.fluid_forces_kernel(
        f.viscosity,
        f.solids,
        f.walls,
        f.artificial_viscosity,
        f.gradient_correction,
        f.no_slip,
        f.moving,
        f.periodic,
        ws.split_walls,
        f.viscosity_model,
    )
    out, integrate_dt = accelerations_out(ws)
    ws.launch(
        "fluid_forces",
        kernel,
        [ws.model, ws.grid, ws.packed, integrate_dt, ws.state.velocities, out],
    )


def _surface_tension(ws) -> None:
    out, _ = accelerations_out(ws)
    if akinci(ws.features):
        launch_akinci_tension(ws, out)
        return
    ws.launch("surface_tension", k_forces.add_surface_tension, [ws.model, ws.grid, ws.state.struct, out])


def _integrate_velocities(ws) -> None:
    ws.launch("integrate_velocities", k_integrate.integrate_velocities, [ws.dt, ws.state.struct])


def _boundary_volume(ws) -> None:
    kernel = k_boundary.boundary_mass_kernel(ws.features.periodic)
    ws.launch("boundary_volume", kernel, [ws.model, ws.grid, ws.state.struct])


def _dt_reason(sim) -> str:
    if sim.features.adaptive:
        return f"adaptive: limits re-evaluated each frame (now {sim.dt:.3g} s, {sim.dt_limit})"
    return f"fixed dt = {sim.dt:.3g} s"


def _forces_reason(sim) -> str:
    f, fl = sim.features, sim.config.fluid
    text = "pressure (spiky) + gravity"
    if f.viscosity:
        text += f" + viscosity μ = {fl.viscosity:g} Pa·s"
        if f.viscosity_model == "morris":
            text += " (Morris 1997 Laplacian)"
    else:
        text += " (viscosity compiled out: [fluid].viscosity = 0)"
    if f.artificial_viscosity:
        text += f" + artificial viscosity α = {fl.artificial_viscosity:g}"
    if f.solids:
        text += " + solid pressure/friction"
    if f.gradient_correction:
        text += "; ∇W renormalised (Bonet & Lok 1999)"
    if f.no_slip != "none" and f.viscosity:
        text += f"; no-slip walls: {f.no_slip}"
    return text


def _tension_reason(sim) -> str:
    fl = sim.config.fluid
    if akinci(sim.features):
        text = f"Akinci 2013 cohesion + curvature, σ = {fl.surface_tension:g} N/m"
        if sim.features.adhesion:
            text += f", adhesion W_a = {fl.adhesion:g} N/m"
        return text
    return f"Müller 2003 colour field, σ = {fl.surface_tension:g} N/m"


def _density_reason(sim) -> str:
    fl = sim.config.fluid
    return (
        f"poly6 density, {fl.eos} EOS"
        + (", p clamped ≥ 0" if fl.clamp_negative_pressure else "")
        + (", with solid boundary mass" if sim.features.solids else "")
    )


NEIGHBOUR_GRID = PassSpec(
    "neighbour_grid",
    ("setup", "frame start", "step"),
    "counting sort",
    _always,
    lambda sim: sim.neighbours.describe() + " (in a step: cells assigned in the position kernel)",
    _neighbour_grid,
)


XSPH = PassSpec(
    "xsph",
    ("step",),
    "compute_xsph_velocity",
    lambda f: f.xsph,
    lambda sim: f"XSPH ε = {sim.config.fluid.xsph:g}",
    _xsph,
    why_not=lambda sim: "[fluid].xsph = 0",
)


INTEGRATE_POSITIONS = PassSpec(
    "integrate_positions",
    ("step",),
    "integrate_positions",
    _wcsph,
    lambda sim: f"Velocity Verlet: x' = x + v dt + a dt²/2; {_dt_reason(sim)}",
    _integrate_positions,
    why_not=_not_wcsph,
)


WALLS = PassSpec(
    "walls",
    ("step",),
    "integrate_positions",
    lambda f: f.has_walls,
    lambda sim: (
        f'[domain].walls = "{sim.features.walls}": ghost particles in the density and force '
        f"kernels, projection with restitution {sim.config.domain.restitution} compiled into "
        "the position kernel"
    ),
    None,
    why_not=lambda sim: '[domain].walls = "none": no ghosts, no projection compiled in',
    fused_into=lambda f: "integrate_positions" if f.wcsph else "dfsph_advect",
)


def _periodic_axes(sim) -> str:
    return ", ".join(f'"{a}"' for a in sim.config.domain.periodic)


PERIODIC = PassSpec(
    "periodic",
    ("step",),
    "integrate_positions",
    lambda f: f.is_periodic,
    lambda sim: (
        f"[domain].periodic = [{_periodic_axes(sim)}]: positions wrapped into the box in the position "
        "kernel; every neighbour loop sums the periodic images (the force pass searches the grid, "
        "not the density pass's lists); no wall on those axes"
    ),
    None,
    why_not=lambda sim: "[domain].periodic = []: a bounded box, no periodic image compiled in",
    fused_into=lambda f: "integrate_positions",
)


GATHER = PassSpec(
    "gather",
    ("setup", "step", ("frame end", "detached")),
    "gather_sorted_particles",
    _always,
    lambda sim: "positions, lent masses, predicted velocities and phases packed in cell order",
    _gather,
)


DENSITY_PRESSURE = PassSpec(
    "density_pressure",
    ("setup", "step", ("frame end", "detached")),
    "compute_density_pressure",
    _wcsph,
    _density_reason,
    _density_pressure,
    why_not=_not_wcsph,
)


FLUID_FORCES = PassSpec(
    "fluid_forces",
    ("setup", "step"),
    "compute_fluid_forces",
    _wcsph,
    _forces_reason,
    _fluid_forces,
    why_not=_not_wcsph,
)


SURFACE_TENSION = PassSpec(
    "surface_tension",
    ("setup", "step"),
    "add_surface_tension",
    lambda f: f.surface_tension,
    _tension_reason,
    _surface_tension,
    why_not=lambda sim: "[fluid].surface_tension = 0",
    adds_acceleration=True,
)


INTEGRATE_VELOCITIES = PassSpec(
    "integrate_velocities",
    ("step",),
    "integrate_velocities",
    _wcsph,
    lambda sim: (
        "Velocity Verlet: v' = v + (a + a') dt/2"
        + (
            ", in the force kernel (nothing adds to a' after it)"
            if verlet_in_force_kernel(sim.features)
            else ""
        )
    ),
    _integrate_velocities,
    fused_into=lambda f: "compute_fluid_forces" if verlet_in_force_kernel(f) else None,
    why_not=_not_wcsph,
)


BOUNDARY_VOLUME = PassSpec(
    "boundary_volume",
    ("setup", ("frame end", "detached")),
    "compute_boundary_mass",
    lambda f: f.solids,
    lambda sim: (
        f"boundary mass of {sim.scene.solid_particle_count} solid samples (lattice mass for "
        "volume samples, Akinci volumes for surface samples)"
    ),
    _boundary_volume,
    why_not=lambda sim: "no solid samples in the scene",
)
