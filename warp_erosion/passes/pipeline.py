"""The order of every pass: a stage runs, in this order, the passes that name it.

    setup        move_solids, neighbour_grid, boundary_volume, gather, density_pressure,
                 gradient_correction, fluid_forces, surface_normals, surface_tension, exposure
    frame start  reorder, neighbour_grid
    step         sinks, emit, move_solids, xsph, integrate_positions (walls, periodic fused),
                 neighbour_grid, gather, density_pressure, gradient_correction, fluid_forces,
                 surface_normals, surface_tension, integrate_velocities, erosion
    frame end    erosion_flush, detach, boundary_volume, gather, density_pressure, exposure,
                 fluid_in_solids, emission_report, surface_meshes
    check        stability_check

The WCSPH passes (integrate_positions, density_pressure, fluid_forces, integrate_velocities)
run with ``[fluid] solver = "wcsph"``; with "dfsph" the DFSPH passes (dfsph.py) run instead:
step: xsph, dfsph_advect (walls fused), neighbour_grid, gather, dfsph_density,
dfsph_divergence, dfsph_forces, surface_tension, dfsph_pressure, erosion.
"""

from .dfsph import DFSPH_ADVECT, DFSPH_DENSITY, DFSPH_DIVERGENCE, DFSPH_FORCES, DFSPH_PRESSURE
from .erosion import DETACH, EROSION, EROSION_FLUSH, EXPOSURE
from .fidelity import GRADIENT_CORRECTION, SURFACE_NORMALS
from .frame import FLUID_IN_SOLIDS, REORDER, STABILITY_CHECK
from .sources import EMISSION_REPORT, EMIT, MOVE_SOLIDS, SINKS
from .sph import (
    BOUNDARY_VOLUME,
    DENSITY_PRESSURE,
    FLUID_FORCES,
    GATHER,
    INTEGRATE_POSITIONS,
    INTEGRATE_VELOCITIES,
    NEIGHBOUR_GRID,
    PERIODIC,
    SURFACE_TENSION,
    WALLS,
    XSPH,
)
from .surface import SURFACE_MESHES

PIPELINE = (
    REORDER,
    SINKS,
    EMIT,
    MOVE_SOLIDS,
    XSPH,
    INTEGRATE_POSITIONS,
    DFSPH_ADVECT,
    WALLS,
    PERIODIC,
    NEIGHBOUR_GRID,
    EROSION_FLUSH,
    DETACH,
    BOUNDARY_VOLUME,
    GATHER,
    DENSITY_PRESSURE,
    GRADIENT_CORRECTION,
    DFSPH_DENSITY,
    DFSPH_DIVERGENCE,
    FLUID_FORCES,
    DFSPH_FORCES,
    SURFACE_NORMALS,
    SURFACE_TENSION,
    DFSPH_PRESSURE,
    INTEGRATE_VELOCITIES,
    EROSION,
    EXPOSURE,
    FLUID_IN_SOLIDS,
    EMISSION_REPORT,
    SURFACE_MESHES,
    STABILITY_CHECK,
)
