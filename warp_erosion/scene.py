"""Scenes: a validated configuration, the meshes it names, and the particles it starts with.

Build one from a TOML file (:func:`load_scene`), a dict, or in code::

    scene = load_scene("scenes/dam_break.toml")
    cfg = SceneConfig(fluid=FluidConfig(block=[FluidBlock(lower=(0, 0, 0), upper=(.2, .4, .1))]))
    scene = Scene(cfg)

This module is the schema side: it checks the configuration (``config.py``) and loads and places
its meshes (``mesh.py``). Turning those into particles (sampling, solid depths and normals, the
overlap tests, masses) is the model's work, in :mod:`warp_erosion.model.assembly`; the names of
that module that callers of a scene use are re-exported here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import SceneConfig, SceneError, _fmt, load_scene_config, validate_config
from .mesh import MeshError, load_mesh
from .model import FLUID, SOLID
from .model.assembly import (
    MAX_PARTICLES,
    PlacedMesh,
    SolidObject,
    assemble_particles,
    fluid_particle_mass,
    poly6_lattice_sum,
)

__all__ = [
    "MAX_PARTICLES",
    "PlacedMesh",
    "Scene",
    "SolidObject",
    "builtin_scene_path",
    "fluid_particle_mass",
    "load_scene",
    "poly6_lattice_sum",
]


def _scene_dir() -> Path:
    # Installed as the package warp_erosion.scenes (pip install . and pip install -e . alike).
    from importlib.resources import files

    return Path(str(files("warp_erosion.scenes")))


def _load_placed_mesh(spec, where: str) -> PlacedMesh:
    """Load the mesh of a ``[[fluid.block]]`` or ``[[solid]]`` and place it; a file that cannot
    be read or a placement that cannot be applied is a :class:`SceneError` naming ``where``."""
    try:
        mesh = load_mesh(spec.mesh, scale=spec.scale, rotation=spec.rotation, translation=spec.translation)
    except (MeshError, ValueError, OverflowError) as exc:
        raise SceneError(f"{where}.mesh = {_fmt(spec.mesh)}: {exc}") from None
    except OSError as exc:
        raise SceneError(f"{where}.mesh = {_fmt(spec.mesh[:200])}: {exc.strerror or exc}") from None
    return PlacedMesh(mesh, _fmt(spec.mesh))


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


def builtin_scene_path(name: str) -> Path:
    """Path of a scene shipped in ``scenes/`` by name (``"drop"`` → scenes/drop.toml)."""
    scene_dir = _scene_dir()
    path = scene_dir / f"{name}.toml"
    if not path.is_file():
        names = sorted(p.stem for p in scene_dir.glob("*.toml"))
        raise SceneError(f"no built-in scene {name!r}; built-in scenes: {', '.join(names)}")
    return path


def load_scene(source: str | Path | dict, device=None) -> Scene:
    """Load a scene from a TOML path, a built-in scene name, or a parsed dict. ``device`` runs
    the mesh sampling (default: Warp's default device)."""
    if isinstance(source, dict):
        return Scene(load_scene_config(source), device=device)
    path = Path(source)
    if not path.suffix and not path.exists():
        path = builtin_scene_path(str(source))
    return Scene(load_scene_config(path), source=path, device=device)
