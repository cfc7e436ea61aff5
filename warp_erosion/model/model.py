"""The :class:`~warp_erosion.kernels.model.Model` struct of a scene: every SPH constant and
per-object table the kernels read, computed once on the host (docs/physics.md §3–§12)."""

from __future__ import annotations

import numpy as np
import warp as wp

from ..kernels.model import Model


def eos_coefficients(fluid) -> tuple[float, float]:
    """(a, b) of the equation of state: Tait (B = ρ0 c²/7, 0), ideal gas (k, p0)."""
    if fluid.eos == "tait":
        c = fluid.sound_speed
        return fluid.rest_density * c * c / 7.0, 0.0
    return fluid.stiffness, fluid.rest_pressure


def build_model(scene, sound_speed: float, device) -> Model:
    """The model struct of ``scene`` on ``device``; ``sound_speed`` is the EOS's c (the
    artificial viscosity's and the acoustic step limit's)."""
    cfg = scene.config
    fluid = cfg.fluid
    m = Model()
    m.smoothing_length = fluid.smoothing_length
    m.rest_density = fluid.rest_density
    m.eos_a, m.eos_b = eos_coefficients(fluid)
    m.viscosity = fluid.viscosity
    m.boundary_viscosity = fluid.viscosity
    m.no_slip_beta_max = 2.0 * fluid.smoothing_ratio  # 2 h/s: docs/physics.md §9
    m.artificial_viscosity = fluid.artificial_viscosity
    m.sound_speed = sound_speed
    m.gravity = wp.vec3(*cfg.simulation.gravity)
    m.lower = wp.vec3(*cfg.domain.lower)
    m.upper = wp.vec3(*cfg.domain.upper)
    m.restitution = cfg.domain.restitution
    m.surface_tension = fluid.surface_tension
    m.normal_threshold = fluid.surface_threshold / fluid.smoothing_length
    m.xsph = fluid.xsph
    rates = [obj.config.erosion_rate for obj in scene.solids] or [0.0]
    m.erosion_rate = wp.array(np.asarray(rates, np.float32), dtype=float, device=device)
    akinci = [int(obj.config.sampling == "surface") for obj in scene.solids] or [0]
    m.akinci = wp.array(np.asarray(akinci, np.int32), dtype=wp.int32, device=device)
    return m
