"""The order of every pass: a stage runs, in this order, the passes that name it.

    setup        neighbour_grid, boundary_volume, gather, density_pressure, fluid_forces,
                 surface_tension, exposure
    frame start  reorder, neighbour_grid
    step         xsph, integrate_positions (walls, periodic fused), neighbour_grid, gather,
                 density_pressure, fluid_forces, surface_tension, integrate_velocities, erosion
    frame end    erosion_flush, detach, boundary_volume, gather, density_pressure, exposure,
                 fluid_in_solids
    check        stability_check
"""

from .erosion import DETACH, EROSION, EROSION_FLUSH, EXPOSURE
from .frame import FLUID_IN_SOLIDS, REORDER, STABILITY_CHECK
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

PIPELINE = (
    REORDER,
    XSPH,
    INTEGRATE_POSITIONS,
    WALLS,
    PERIODIC,
    NEIGHBOUR_GRID,
    EROSION_FLUSH,
    DETACH,
    BOUNDARY_VOLUME,
    GATHER,
    DENSITY_PRESSURE,
    FLUID_FORCES,
    SURFACE_TENSION,
    INTEGRATE_VELOCITIES,
    EROSION,
    EXPOSURE,
    FLUID_IN_SOLIDS,
    STABILITY_CHECK,
)
