"""Scenes: a validated configuration, the meshes it names, and the particles it starts with.

Build one from a TOML file (:func:`load_scene`), a dict, or in code::

    scene = load_scene("scenes/dam_break.toml")
    cfg = SceneConfig(fluid=FluidConfig(block=[FluidBlock(lower=(0, 0, 0), upper=(.2, .4, .1))]))
    scene = Scene(cfg)

This module is the schema side: it checks the configuration (:mod:`warp_erosion.config`) and loads and places
its meshes (``mesh.py``). Turning those into particles (the size and memory checks, sampling,
solid depths and normals, the overlap tests, masses) is the model's work, in
:mod:`warp_erosion.model.assembly`; the names of that module that callers of a scene use are
re-exported here.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from .config import (
    SceneConfig,
    SceneError,
    builtin_scene_path,
    format_value,
    load_scene_config,
    scene_path,
    validate_config,
)
from .mesh import MeshError, load_mesh
from .model import FLUID, SOLID
from .model.assembly import (
    PlacedMesh,
    SolidObject,
    assemble_particles,
    fluid_particle_mass,
    poly6_lattice_sum,
)
from .model.size import MAX_PARTICLES

__all__ = [
    "MACH_WARNING",
    "MAX_PARTICLES",
    "PlacedMesh",
    "Scene",
    "SolidObject",
    "builtin_scene_path",
    "flow_speed_warnings",
    "fluid_particle_mass",
    "load_scene",
    "poly6_lattice_sum",
]


log = logging.getLogger(__name__)

MACH_WARNING = 0.3
"""Flow speed, as a fraction of the sound speed c, above which loading a scene warns.

Weakly compressible SPH lets the density vary by about the Mach number squared (Monaghan 1994),
so it is run at Mach < ~0.1 (1% compression, Becker & Teschner 2007) and no faster than ~0.3
(~10%). Beyond that, pressure waves lag the flow: fluid driven faster than they can push back
compresses without bound and tunnels into solids (issue 15: 60 m/s into a slab at c = 20 m/s
left 484 of 1000 particles inside it)."""


def flow_speed_warnings(config: SceneConfig) -> list[str]:
    """Warnings for flows too fast for the scene's sound speed (above :data:`MACH_WARNING` × c):
    a block's initial speed, and the free-fall speed sqrt(2 g H) over the domain's height H
    along gravity, the fastest a fluid at rest can get by falling."""
    from .solver.timestep import sound_speed  # the solver's c: the Tait c, or sqrt(k)

    fluid, domain = config.fluid, config.domain
    if fluid.solver != "wcsph":  # an incompressible solver has no sound speed to outrun
        return []
    c = sound_speed(fluid.eos, fluid.sound_speed, fluid.stiffness)
    speeds = [
        (f"[fluid.block][{k}].velocity: the initial speed", math.sqrt(sum(v * v for v in b.velocity)))
        for k, b in enumerate(fluid.block)
    ]
    gravity = config.simulation.gravity
    g = math.sqrt(sum(v * v for v in gravity))
    if g > 0.0:
        extent = (hi - lo for lo, hi in zip(domain.lower, domain.upper, strict=True))
        height = sum(abs(gi) * e for gi, e in zip(gravity, extent, strict=True)) / g  # along gravity
        what = f"[simulation].gravity: a fall through the domain's height H = {height:.3g} m reaches sqrt(2 g H) ="
        speeds.append((what, math.sqrt(2.0 * g * height)))
    warnings = []
    for what, speed in speeds:
        if speed > MACH_WARNING * c:
            needed = speed / MACH_WARNING
            raise_key = (
                f"[fluid].sound_speed to ≥ {needed:.3g} m/s"
                if fluid.eos == "tait"
                else f"[fluid].stiffness (c = sqrt(stiffness)) to ≥ {needed * needed:.3g} m²/s²"
            )
            warnings.append(
                f"{what} {speed:.3g} m/s, Mach {speed / c:.2f} at the sound speed c = {c:.3g} m/s "
                f"(above {MACH_WARNING}): weakly compressible SPH needs Mach < ~0.1-0.3, or the fluid "
                f"compresses and tunnels into solids; raise {raise_key}"
            )
    return warnings


def _load_placed_mesh(spec, where: str) -> PlacedMesh:
    """Load the mesh of a ``[[fluid.block]]`` or ``[[solid]]`` and place it; a file that cannot
    be read or a placement that cannot be applied is a :class:`SceneError` naming ``where``."""
    try:
        mesh = load_mesh(spec.mesh, scale=spec.scale, rotation=spec.rotation, translation=spec.translation)
    except (MeshError, ValueError, OverflowError) as exc:
        raise SceneError(f"{where}.mesh = {format_value(spec.mesh)}: {exc}") from None
    except OSError as exc:
        raise SceneError(f"{where}.mesh = {format_value(spec.mesh)}: {exc.strerror or exc}") from None
    return PlacedMesh(mesh, format_value(spec.mesh))


def _load_meshes(config: SceneConfig) -> dict[str, PlacedMesh]:
    """Every mesh the scene names, under its TOML location, fluid blocks first, in file order."""
    meshes = {}
    for k, block in enumerate(config.fluid.block):
        if block.shape == "mesh":
            meshes[f"[fluid.block][{k}]"] = _load_placed_mesh(block, f"[fluid.block][{k}]")
    for k, solid in enumerate(config.solid):
        meshes[f"[solid][{k}]"] = _load_placed_mesh(solid, f"[solid][{k}]")
    return meshes


class Scene:
    """A scene ready to simulate: its configuration, its meshes and its initial particles.

    Attributes:
        config: the validated :class:`~warp_erosion.config.SceneConfig`.
        source: the file it came from, if any.
        meshes: the placed :class:`~warp_erosion.model.assembly.PlacedMesh` of every mesh block
            and solid, under its TOML location (``"[fluid.block][0]"``, ``"[solid][1]"``).
        particles: initial :class:`~warp_erosion.model.ParticleSet` (fluid first, then solids).
        solids: one :class:`~warp_erosion.model.assembly.SolidObject` per ``[[solid]]``.
        fluid_mass: [kg] the mass of one fluid particle.
    """

    def __init__(self, config: SceneConfig, source: Path | None = None, device=None):
        # A config built in code gets the checks a scene file gets (no-op for a loaded one).
        config = validate_config(config)
        for warning in flow_speed_warnings(config):
            log.warning("%s", warning)
        self.config = config
        self.source = source
        self.meshes = _load_meshes(config)
        assembled = assemble_particles(config, self.meshes, device)
        self.particles = assembled.particles
        self.solids = assembled.solids
        self.fluid_mass = assembled.fluid_mass

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def fluid_particle_count(self) -> int:
        return int(np.count_nonzero(self.particles.phase == FLUID))

    @property
    def solid_particle_count(self) -> int:
        return int(np.count_nonzero(self.particles.phase == SOLID))

    def __repr__(self) -> str:
        return f"Scene({self.name!r}, {len(self.particles)} particles)"


def load_scene(source: str | Path | dict, device=None) -> Scene:
    """Load a scene from a TOML path, a built-in scene name, or a parsed dict (see
    :func:`~warp_erosion.config.load_scene_config`: mesh paths in a file are relative to its
    folder, in a dict to the working directory). ``device`` runs the mesh sampling and is the
    device whose memory the scene must fit (default: Warp's default device)."""
    if isinstance(source, dict):
        return Scene(load_scene_config(source), device=device)
    path = scene_path(source)
    return Scene(load_scene_config(path), source=path, device=device)
