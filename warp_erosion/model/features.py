"""What a scene switches on, decided in one place: the pass registry enables passes and the
kernel factories compile terms in from these flags, and nothing else reads the config for them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .state import SOLID


@dataclass(frozen=True)
class Features:
    """The features of one scene (see :meth:`of`)."""

    solids: bool
    """Some particle is a solid sample: boundary volumes, solid terms in the force kernel."""
    erosion: bool
    """Some ``[[solid]]`` erodes (erosion_rate > 0): the erosion law, detachment, exposure."""
    viscosity: bool
    """μ > 0, or solids (their friction is a viscosity against the wall)."""
    artificial_viscosity: bool
    """Monaghan α > 0."""
    surface_tension: bool
    """σ > 0: the colour-field pass, and Verlet's velocity update as a pass of its own."""
    xsph: bool
    """XSPH ε > 0."""
    walls: str
    """``[domain].walls``: "box", "floor" or "none" (ghosts and projection compiled in)."""
    eos: str
    """"tait" or "ideal_gas"."""
    clamp_negative_pressure: bool
    adaptive: bool
    """``[simulation].time_step = "auto"``: dt chosen anew each frame."""
    periodic: tuple[bool, bool, bool] = (False, False, False)
    """``[domain].periodic`` as (x, y, z) flags: periodic images in every neighbour loop,
    positions wrapped in the position kernel, no wall on those axes (all compiled in)."""
    log_law: bool = False
    """``[erosion].shear_model = "log_law"`` with erosion on: the wall function compiled into the
    erosion kernel."""
    config: object = field(default=None, compare=False, repr=False)
    """The scene configuration, for a pass whose switch is one config value of its own."""

    @property
    def has_walls(self) -> bool:
        return self.walls != "none"

    @property
    def is_periodic(self) -> bool:
        return any(self.periodic)

    @classmethod
    def of(cls, scene) -> Features:
        cfg = scene.config
        fluid = cfg.fluid
        solids = bool(np.any(scene.particles.phase == SOLID))
        return cls(
            solids=solids,
            erosion=any(obj.erodible for obj in scene.solids),
            viscosity=fluid.viscosity > 0.0 or solids,
            artificial_viscosity=fluid.artificial_viscosity > 0.0,
            surface_tension=fluid.surface_tension > 0.0,
            xsph=fluid.xsph > 0.0,
            walls=cfg.domain.walls,
            eos=fluid.eos,
            clamp_negative_pressure=fluid.clamp_negative_pressure,
            adaptive=cfg.simulation.time_step == "auto",
            periodic=tuple(a in cfg.domain.periodic for a in "xyz"),
            log_law=cfg.erosion.shear_model == "log_law" and any(obj.erodible for obj in scene.solids),
            config=cfg,
        )
