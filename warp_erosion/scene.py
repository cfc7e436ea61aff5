"""Scenes: a validated configuration plus the particles it starts with.

Build one from a TOML file (:func:`load_scene`), a dict, or in code::

    scene = load_scene("scenes/dam_break.toml")
    cfg = SceneConfig(fluid=FluidConfig(block=[FluidBlock(lower=(0, 0, 0), upper=(.2, .4, .1))]))
    scene = Scene(cfg)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .config import FluidBlock, FluidConfig, SceneConfig, SceneError, load_scene_config
from .state import FLUID, ParticleSet

SCENE_DIR = Path(__file__).resolve().parent.parent / "scenes"


def poly6_lattice_sum(spacing: float, h: float) -> float:
    """Σ_j W_poly6(|x_j|) over an infinite cubic lattice of ``spacing``, origin included, in
    float64. ``spacing³`` times this is the lattice's Σ V W, which should be ≈ 1."""
    n = int(math.ceil(h / spacing))
    k = np.arange(-n, n + 1, dtype=np.float64) * spacing
    gx, gy, gz = np.meshgrid(k, k, k, indexing="ij")
    r2 = (gx * gx + gy * gy + gz * gz).ravel()
    r2 = r2[r2 < h * h]
    return float(np.sum(315.0 / (64.0 * math.pi * h**9) * (h * h - r2) ** 3))


def fluid_particle_mass(fluid: FluidConfig) -> float:
    """Mass [kg] of one fluid particle: the mass that makes an interior lattice particle's SPH
    density exactly ρ0, ``m = ρ0 / Σ_j W(r_j)``. The lattice sum Σ V W is 1.062, 0.949, 1.010,
    1.002 at h/spacing = 1.2, 1.5, 2, 3; using ρ0·spacing³ instead would start the fluid off its
    rest density by that much, so a fluid at rest would compress or expand (PHYSICS.md §4)."""
    return fluid.rest_density / poly6_lattice_sum(fluid.spacing, fluid.smoothing_length)


def lattice_in_block(block: FluidBlock, spacing: float) -> np.ndarray:
    """Points of a cubic lattice of ``spacing`` filling the block, half a spacing from its faces
    for a box, centred on the centre for a sphere. Shape (N, 3), float64."""
    if block.shape == "box":
        lower = np.asarray(block.lower, np.float64)
        upper = np.asarray(block.upper, np.float64)
        counts = np.maximum(np.floor((upper - lower) / spacing + 1e-6).astype(int), 0)
        axes = [lower[a] + (np.arange(counts[a]) + 0.5) * spacing for a in range(3)]
        grid = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.ravel() for g in grid], axis=1)
    center = np.asarray(block.center, np.float64)
    n = int(math.floor(block.radius / spacing))
    k = np.arange(-n, n + 1) * spacing
    grid = np.stack([g.ravel() for g in np.meshgrid(k, k, k, indexing="ij")], axis=1)
    inside = np.sum(grid * grid, axis=1) <= block.radius**2 + 1e-12
    return grid[inside] + center


def fluid_particles(config: SceneConfig) -> ParticleSet:
    """The fluid particles of every ``[[fluid.block]]``, checked to lie inside the domain."""
    fluid = config.fluid
    mass = fluid_particle_mass(fluid)
    lower = np.asarray(config.domain.lower)
    upper = np.asarray(config.domain.upper)
    parts = []
    for k, block in enumerate(fluid.block):
        pts = lattice_in_block(block, fluid.spacing)
        where = f"[fluid.block][{k}]"
        if len(pts) == 0:
            size = (
                f"radius {block.radius}"
                if block.shape == "sphere"
                else f"size {list(np.subtract(block.upper, block.lower))}"
            )
            raise SceneError(
                f"{where}: the {block.shape} ({size} m) holds no particle at [fluid].spacing = "
                f"{fluid.spacing} m; make it larger or the spacing smaller"
            )
        outside = np.any((pts < lower) | (pts > upper), axis=1)
        if config.domain.walls != "none" and outside.any():
            bad = pts[np.argmax(outside)]
            raise SceneError(
                f"{where}: {int(outside.sum())} of its {len(pts)} particles lie outside the domain "
                f"[{list(config.domain.lower)}, {list(config.domain.upper)}] (e.g. at "
                f"{np.round(bad, 4).tolist()}); move the block or enlarge [domain]"
            )
        n = len(pts)
        parts.append(ParticleSet(pts, np.tile(block.velocity, (n, 1)), np.full(n, mass), np.full(n, FLUID)))
    return ParticleSet.concatenate(parts)


class Scene:
    """A scene ready to simulate: its configuration and its initial particles.

    Attributes:
        config: the validated :class:`~warp_erosion.config.SceneConfig`.
        particles: initial :class:`~warp_erosion.state.ParticleSet` (fluid first, then solids).
        source: the file it came from, if any.
    """

    def __init__(self, config: SceneConfig, source: Path | None = None):
        self.config = config
        self.source = source
        self.particles = fluid_particles(config)
        if not np.any(self.particles.phase == FLUID):
            raise SceneError("[fluid.block]: the scene holds no fluid particle")

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def fluid_particle_count(self) -> int:
        return int(np.count_nonzero(self.particles.phase == FLUID))

    def __repr__(self) -> str:
        return f"Scene({self.name!r}, {len(self.particles)} particles)"


def builtin_scene_path(name: str) -> Path:
    """Path of a scene shipped in ``scenes/`` by name (``"drop"`` → scenes/drop.toml)."""
    path = SCENE_DIR / f"{name}.toml"
    if not path.is_file():
        names = sorted(p.stem for p in SCENE_DIR.glob("*.toml"))
        raise SceneError(f"no built-in scene {name!r}; built-in scenes: {', '.join(names)}")
    return path


def load_scene(source: str | Path | dict) -> Scene:
    """Load a scene from a TOML path, a built-in scene name, or a parsed dict."""
    if isinstance(source, dict):
        return Scene(load_scene_config(source))
    path = Path(source)
    if not path.suffix and not path.exists():
        path = builtin_scene_path(str(source))
    return Scene(load_scene_config(path), source=path)
