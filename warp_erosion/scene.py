"""Scenes: a validated configuration plus the particles it starts with.

Build one from a TOML file (:func:`load_scene`), a dict, or in code::

    scene = load_scene("scenes/dam_break.toml")
    cfg = SceneConfig(fluid=FluidConfig(block=[FluidBlock(lower=(0, 0, 0), upper=(.2, .4, .1))]))
    scene = Scene(cfg)
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from .config import (
    FluidBlock,
    FluidConfig,
    SceneConfig,
    SceneError,
    SolidConfig,
    _fmt,
    load_scene_config,
    validate_config,
)
from .kernels import neighbours as k_neighbours
from .kernels import solids as k_solids
from .mesh import MeshError, TriangleMesh, load_mesh
from .model import FLUID, SOLID, ParticleSet
from .neighbours import NeighbourGrid
from .sampling import sample_surface, sample_volume

log = logging.getLogger(__name__)


def _scene_dir() -> Path:
    # Installed as the package warp_erosion.scenes (pip install . and pip install -e . alike).
    from importlib.resources import files

    return Path(str(files("warp_erosion.scenes")))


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


MAX_PARTICLES = 20_000_000
"""Most particles (or solid samples) one block or object may produce: 1.6e7 particles ran on an
H100 at ~185 B each; beyond this a scene is refused before anything is allocated."""


def _check_count(count: float, where: str, what: str) -> None:
    if not count <= MAX_PARTICLES:  # also catches inf and NaN
        raise SceneError(
            f"{where}: {what} would give ~{count:.3g} particles, more than the limit of "
            f"{MAX_PARTICLES:.3g}; use a larger spacing or a smaller region"
        )


def _load_placed_mesh(spec, where: str) -> TriangleMesh:
    try:
        return load_mesh(spec.mesh, scale=spec.scale, rotation=spec.rotation, translation=spec.translation)
    except (MeshError, ValueError, OverflowError) as exc:
        raise SceneError(f"{where}.mesh = {_fmt(spec.mesh)}: {exc}") from None
    except OSError as exc:
        raise SceneError(f"{where}.mesh = {_fmt(spec.mesh[:200])}: {exc.strerror or exc}") from None


def lattice_in_block(block: FluidBlock, spacing: float, device=None, where: str = "") -> np.ndarray:
    """Points of a cubic lattice of ``spacing`` filling the block, half a spacing from its faces
    for a box, centred on the centre for a sphere. Shape (N, 3), float64."""
    if block.shape == "mesh":
        mesh = _load_placed_mesh(block, where)
        extent = np.ptp(mesh.bounds, axis=0)
        _check_count(float(np.prod(np.ceil(extent / spacing) + 1)), where, "filling the mesh")
        try:
            return sample_volume(mesh, spacing, device=device).points.astype(np.float64)
        except (MeshError, ValueError) as exc:
            raise SceneError(f"{where}.mesh = {_fmt(block.mesh)}: {exc}") from None
    if block.shape == "box":
        lower = np.asarray(block.lower, np.float64)
        upper = np.asarray(block.upper, np.float64)
        with np.errstate(all="ignore"):
            estimate = np.floor((upper - lower) / spacing + 1e-6)
        _check_count(float(np.prod(np.maximum(estimate, 0.0))), where, "the box")
        counts = np.maximum(estimate.astype(int), 0)
        axes = [lower[a] + (np.arange(counts[a]) + 0.5) * spacing for a in range(3)]
        grid = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.ravel() for g in grid], axis=1)
    center = np.asarray(block.center, np.float64)
    _check_count(4.19 * (block.radius / spacing) ** 3, where, "the sphere")
    n = int(math.floor(block.radius / spacing))
    k = np.arange(-n, n + 1) * spacing
    grid = np.stack([g.ravel() for g in np.meshgrid(k, k, k, indexing="ij")], axis=1)
    inside = np.sum(grid * grid, axis=1) <= block.radius**2 + 1e-12
    return grid[inside] + center


def _clear_of_walls(pts: np.ndarray, config: SceneConfig, where: str) -> np.ndarray:
    """Drop particles closer than half a spacing to a wall.

    A wall mirrors each particle (ghost particles, kernels/boundary.py); one closer than half a
    spacing meets its own ghost nearer than any lattice neighbour, reads a spurious density and
    is blown off the wall (measured: a mesh-filled bunny sitting 6 mm above the floor sprayed
    its bottom layer across the box). Box blocks start exactly half a spacing in and keep all.
    """
    walls = config.domain.walls
    if walls == "none" or len(pts) == 0:
        return pts
    gap = 0.5 * config.fluid.spacing * (1.0 - 1e-6)
    lower, upper = np.asarray(config.domain.lower), np.asarray(config.domain.upper)
    if walls == "floor":
        near = pts[:, 1] - lower[1] < gap
    else:
        near = np.any((pts - lower < gap) | (upper - pts < gap), axis=1)
    if near.any():
        log.info("%s: dropped %d particles closer than half a spacing to a wall", where, int(near.sum()))
    return pts[~near]


def fluid_particles(config: SceneConfig, device=None) -> ParticleSet:
    """The fluid particles of every ``[[fluid.block]]``, checked to lie inside the domain."""
    fluid = config.fluid
    lower = np.asarray(config.domain.lower)
    upper = np.asarray(config.domain.upper)
    parts = []
    for k, block in enumerate(fluid.block):
        where = f"[fluid.block][{k}]"
        pts = lattice_in_block(block, fluid.spacing, device, where)
        if len(pts) == 0:
            if block.shape == "sphere":
                size = f"radius {block.radius} m"
            elif block.shape == "box":
                size = f"size {list(np.subtract(block.upper, block.lower))} m"
            else:
                size = f"mesh {block.mesh!r} at scale {block.scale}"
            raise SceneError(
                f"{where}: the {block.shape} ({size}) holds no particle at [fluid].spacing = "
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
        pts = _clear_of_walls(pts, config, where)
        n = len(pts)
        mass = fluid_particle_mass(fluid)
        parts.append(ParticleSet(pts, np.tile(block.velocity, (n, 1)), np.full(n, mass), np.full(n, FLUID)))
    return ParticleSet.concatenate(parts)


@dataclass
class SolidObject:
    """One ``[[solid]]`` object after sampling.

    Attributes:
        name: its label in outputs. ``config``: its :class:`SolidConfig`.
        mesh: the placed :class:`TriangleMesh` (world coordinates, metres).
        first, count: its samples are particles ``first … first + count - 1`` of the scene.
        sample_volume: [m³] volume each sample stands for; ``sample_mass`` [kg] the mass it
            carries into the fluid when it erodes.
    """

    name: str
    config: SolidConfig
    mesh: TriangleMesh
    first: int
    count: int
    sample_volume: float
    sample_mass: float

    @property
    def erodible(self) -> bool:
        return self.config.erosion_rate > 0.0


def _solid_samples(
    solid: SolidConfig, where: str, fluid: FluidConfig, fluid_mass: float, device
) -> tuple[TriangleMesh, np.ndarray, np.ndarray, np.ndarray, float]:
    """Place, load and sample one solid: (mesh, points, normals, depth, sample volume)."""
    mesh = _load_placed_mesh(solid, where)
    spacing = solid.spacing or fluid.spacing
    with np.errstate(all="ignore"):
        if solid.sampling == "volume":
            estimate = float(np.prod(np.ceil(np.ptp(mesh.bounds, axis=0) / spacing) + 1))
        else:
            estimate = mesh.area / spacing**2
    _check_count(estimate, where, f"sampling its {solid.sampling} at spacing {spacing:g} m")
    try:
        if solid.sampling == "volume":
            samples = sample_volume(mesh, spacing, device=device)
            points = samples.points
            volume = spacing**3
        else:
            surface = sample_surface(mesh, spacing=spacing, seed=solid.seed, device=device)
            points = surface.points
            volume = mesh.area / max(1, len(points)) * spacing
    except (MeshError, ValueError) as exc:
        raise SceneError(f"{where}: cannot sample {solid.sampling} of {_fmt(solid.mesh)}: {exc}") from None
    if len(points) == 0:
        raise SceneError(
            f"{where}: sampling the {solid.sampling} of {_fmt(solid.mesh)} at spacing "
            f"{spacing} m gave no sample; use a smaller spacing or a larger scale"
        )
    wmesh = wp.Mesh(
        points=wp.array(mesh.vertices.astype(np.float32), dtype=wp.vec3, device=device),
        indices=wp.array(mesh.faces.reshape(-1), dtype=wp.int32, device=device),
    )
    pts = wp.array(np.asarray(points, np.float32), dtype=wp.vec3, device=device)
    depth = wp.zeros(len(points), dtype=float, device=device)
    normals = wp.zeros(len(points), dtype=wp.vec3, device=device)
    wp.launch(
        k_solids.closest_surface,
        len(points),
        [wmesh.id, pts, float(2.0 * mesh.bounding_box_diagonal + spacing), depth, normals],
        device=device,
    )
    return mesh, np.asarray(points), normals.numpy(), depth.numpy(), volume


def _remove_fluid_in_solids(
    fluid: ParticleSet, solids: list[SolidObject], solid_points: np.ndarray, spacing: float, device
) -> ParticleSet:
    """Drop fluid particles inside a solid mesh or closer than 0.9 spacing to a solid sample."""
    if len(fluid) == 0 or len(solid_points) == 0:
        return fluid
    x = wp.array(fluid.positions, dtype=wp.vec3, device=device)
    keep = np.ones(len(fluid), bool)
    flag = wp.zeros(len(fluid), dtype=wp.int32, device=device)
    for obj in solids:
        wmesh = wp.Mesh(
            points=wp.array(obj.mesh.vertices.astype(np.float32), dtype=wp.vec3, device=device),
            indices=wp.array(obj.mesh.faces.reshape(-1), dtype=wp.int32, device=device),
            support_winding_number=True,
        )
        wp.launch(
            k_solids.flag_inside_mesh,
            len(fluid),
            [wmesh.id, x, float(2.0 * obj.mesh.bounding_box_diagonal), flag],
            device=device,
        )
        keep &= flag.numpy() == 0
    radius = 0.9 * spacing
    grid = NeighbourGrid.around(solid_points, radius, device)
    others = wp.array(solid_points.astype(np.float32), dtype=wp.vec3, device=device)
    wp.launch(k_neighbours.mark_near, len(fluid), [grid.grid, radius, others, x, flag], device=device)
    keep &= flag.numpy() == 0
    if not keep.all():
        log.info("removed %d fluid particles that overlapped solids", int((~keep).sum()))
    return fluid.select(keep)


def solid_particles(
    config: SceneConfig, fluid_mass: float, first: int, device=None
) -> tuple[ParticleSet, list[SolidObject]]:
    """Sample every ``[[solid]]`` into solid particles (numbered from ``first``)."""
    device = wp.get_device(device)
    lower = np.asarray(config.domain.lower)
    upper = np.asarray(config.domain.upper)
    parts, objects = [], []
    for k, solid in enumerate(config.solid):
        where = f"[solid][{k}]"
        mesh, points, normals, depth, volume = _solid_samples(solid, where, config.fluid, fluid_mass, device)
        if config.domain.walls != "none":
            outside = np.any((points < lower) | (points > upper), axis=1)
            if outside.any():
                raise SceneError(
                    f"{where}: {int(outside.sum())} of its {len(points)} samples lie outside the "
                    f"domain (the placed mesh spans {np.round(mesh.bounds, 3).tolist()}); adjust "
                    f"its scale/translation or enlarge [domain]"
                )
        n = len(points)
        # A sample stands for `volume` of material; eroded, it is as much fluid.
        mass = fluid_mass * volume / config.fluid.spacing**3
        objects.append(SolidObject(solid.label, solid, mesh, first, n, volume, mass))
        first += n
        parts.append(
            ParticleSet(
                points,
                np.zeros((n, 3)),
                np.full(n, mass),
                np.full(n, SOLID),
                normals=normals,
                object_id=np.full(n, k),
                critical_stress=solid.critical_stress + solid.hardening * depth,
                depth=depth,
            )
        )
    return ParticleSet.concatenate(parts), objects


class Scene:
    """A scene ready to simulate: its configuration and its initial particles.

    Attributes:
        config: the validated :class:`~warp_erosion.config.SceneConfig`.
        particles: initial :class:`~warp_erosion.state.ParticleSet` (fluid first, then solids).
        source: the file it came from, if any.
    """

    def __init__(self, config: SceneConfig, source: Path | None = None, device=None):
        # A config built in code gets the checks a scene file gets (no-op for a loaded one).
        config = validate_config(config)
        self.config = config
        self.source = source
        fluid = fluid_particles(config, device)
        self.fluid_mass = fluid_particle_mass(config.fluid)
        solids, self.solids = solid_particles(config, self.fluid_mass, 0, device)
        fluid = _remove_fluid_in_solids(fluid, self.solids, solids.positions, config.fluid.spacing, device)
        if len(fluid) == 0:
            raise SceneError(
                "[fluid.block]: the scene holds no fluid particle (the blocks lie inside the solids)"
            )
        for obj in self.solids:  # fluid first, then solids
            obj.first += len(fluid)
        self.particles = ParticleSet.concatenate([fluid, solids])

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
