"""The scene schema: one dataclass per TOML table, each field a :func:`param` with its doc and limits.

This module is the one declaration of what a scene may say. Every field carries its documentation,
unit and limits in ``metadata``, so the converter (:mod:`.convert`) checks exactly these limits and
the scene-file reference (``python -m warp_erosion.docs``) is generated from them and cannot drift.
The checks that need more than one field (a box's corners, names across solids, the quantities the
solver derives) live in :mod:`.checks`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..mesh import TriangleMesh

__all__ = [
    "MAX_IMAGE_SIDE",
    "DomainConfig",
    "EmitterConfig",
    "FluidBlock",
    "FluidConfig",
    "KeyframeConfig",
    "MotionConfig",
    "OutputConfig",
    "RenderConfig",
    "SceneConfig",
    "SimulationConfig",
    "SinkConfig",
    "SolidConfig",
    "Vec3",
    "param",
]

Vec3 = tuple[float, float, float]


def param(
    default: Any = dataclasses.MISSING,
    doc: str = "",
    unit: str = "",
    *,
    gt=None,
    ge=None,
    le=None,
    factory=None,
    file_name: Literal["", "optional", "required"] = "",
    path: bool = False,
) -> Any:
    """A config field with its documentation, unit and numeric limits (``gt``, ``ge``, ``le``).

    ``file_name``: the string becomes a file or prim name inside the output folder, so it must be
    a plain name (:func:`.checks.check_file_name`); ``"optional"`` allows "" (none, or a default),
    ``"required"`` does not. ``path``: a ``pathlib.Path`` is accepted for it."""
    meta = {"doc": doc, "unit": unit, "gt": gt, "ge": ge, "le": le, "file_name": file_name, "path": path}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


MAX_IMAGE_SIDE = 16384
"""Most pixels along either side of a rendered image."""


@dataclass
class SimulationConfig:
    """``[simulation]``: time stepping and global forces."""

    frames: int = param(60, "Number of output frames to simulate.", "", gt=0)
    fps: float = param(30.0, "Output frames per second of simulated time.", "1/s", gt=0)
    time_step: float | Literal["auto"] = param(
        "auto",
        'Integration time step, or "auto" for the largest step the stability limits allow '
        "(`cfl` times the acoustic limit, and the force, viscous and surface-tension limits; "
        "docs/physics.md §11). A fixed step is rounded down so that a whole number of steps fits "
        "in one frame.",
        "s",
        gt=0,
    )
    cfl: float = param(0.4, "Safety factor applied to the stability limits.", "", gt=0, le=1.0)
    gravity: Vec3 = param((0.0, -9.81, 0.0), "Gravitational acceleration (Y is up).", "m/s²")
    max_speed: float = param(
        100.0, "A fluid particle faster than this stops the run as a blow-up.", "m/s", gt=0
    )
    strict: bool = param(
        False, "Refuse (rather than warn about) a fixed time step above the stability bound."
    )
    capacity: int = param(
        0,
        "Particle slots the solver allocates, the scene's particles included; the slots beyond them "
        "start inactive and `[[emitter]]`s fill them (sinks hand slots back). 0: the scene's particles "
        "plus what the emitters can emit over `frames` (docs/rivers.md). Checked against the device's "
        "memory when the scene loads; an emitter that finds no free slot warns and emits less.",
        "",
        ge=0,
    )


@dataclass
class DomainConfig:
    """``[domain]``: the simulation box and its walls."""

    lower: Vec3 = param((0.0, 0.0, 0.0), "Lower corner of the domain box.", "m")
    upper: Vec3 = param((1.0, 1.0, 1.0), "Upper corner of the domain box.", "m")
    walls: Literal["box", "floor", "none"] = param(
        "box",
        "Which walls confine the fluid: all six faces of the box, only the floor "
        "(y = lower.y), or none (no wall kernel is launched).",
    )
    restitution: float = param(
        0.2, "Fraction of the normal velocity kept when a particle hits a wall.", "", ge=0, le=1
    )
    no_slip: Literal["none", "floor", "all"] = param(
        "none",
        "Walls whose ghosts carry the reversed tangential velocity too (no slip: the viscosity "
        'acts as wall friction): "floor" (y = lower.y), "all" walls, or "none" (free slip).',
    )
    periodic: list[Literal["x", "y", "z"]] = param(
        doc='Axes along which the box repeats (e.g. ["x", "z"]): a particle leaving through one '
        "face comes back through the opposite one, and the neighbour search sees the periodic "
        "images (docs/physics.md §15). No wall stands on a periodic axis, whatever `walls` says; "
        "the box must be at least 2 h long along it. Empty: a bounded box (nothing periodic is "
        "compiled).",
        factory=list,
    )


@dataclass
class FluidBlock:
    """``[[fluid.block]]``: a region filled with fluid particles on a cubic lattice."""

    shape: Literal["box", "sphere", "mesh"] = param(
        "box", 'Shape of the region; "mesh" fills a closed mesh (the paper\'s Fig. 6).'
    )
    lower: Vec3 | None = param(None, 'Lower corner (shape = "box").', "m")
    upper: Vec3 | None = param(None, 'Upper corner (shape = "box").', "m")
    center: Vec3 | None = param(None, 'Centre (shape = "sphere").', "m")
    radius: float | None = param(None, 'Radius (shape = "sphere").', "m", gt=0)
    mesh: str | TriangleMesh = param(
        "",
        'Built-in mesh name or mesh file (shape = "mesh"); a relative path is resolved against the '
        "scene file's folder. From Python also a TriangleMesh or trimesh.Trimesh.",
        path=True,
    )
    scale: float | Vec3 = param(1.0, 'Scale of the mesh (shape = "mesh").')
    rotation: Vec3 = param((0.0, 0.0, 0.0), 'Euler XYZ rotation of the mesh (shape = "mesh").', "degrees")
    translation: Vec3 = param((0.0, 0.0, 0.0), 'Translation of the mesh (shape = "mesh").', "m")
    velocity: Vec3 = param((0.0, 0.0, 0.0), "Initial velocity of every particle in the block.", "m/s")


@dataclass
class FluidConfig:
    """``[fluid]``: the fluid material (one per scene) and where it starts."""

    rest_density: float = param(1000.0, "Rest density ρ0.", "kg/m³", ge=1e-3, le=1e6)
    spacing: float = param(0.02, "Initial particle spacing of the fluid lattice.", "m", gt=0, le=100.0)
    smoothing_ratio: float = param(
        2.0,
        "Support radius h of the SPH kernels divided by the particle spacing (1.2–4 is the "
        "useful range: ~5 to ~270 neighbours).",
        "",
        ge=0.5,
        le=8.0,
    )
    viscosity: float = param(0.05, "Dynamic viscosity μ (water: 1e-3).", "Pa·s", ge=0)
    viscosity_model: Literal["muller2003", "morris"] = param(
        "muller2003",
        "Laplacian of the viscous force (fluid pairs, wall ghosts and solid friction alike): the "
        'paper\'s "muller2003" viscosity kernel ∇²W_visc (Müller et al. 2003), or "morris", '
        "-2 r·∇W/(r² + 0.01 ℓ²) of the cubic B-spline (Morris et al. 1997, Monaghan 2005), which "
        "keeps its accuracy where the particles shear past each other (docs/physics.md §15) and "
        "takes a shorter viscous step, h²/(48 ν) instead of h²/(30 ν).",
    )
    artificial_viscosity: float = param(
        0.05,
        "Monaghan (1992) artificial viscosity α, scaled by the sound speed; damps the acoustic "
        "noise of weakly compressible SPH (0 compiles it out).",
        "",
        ge=0,
    )
    surface_tension: float = param(
        0.0, "Surface-tension coefficient σ; 0 launches no surface-tension kernel.", "N/m", ge=0
    )
    surface_threshold: float = param(
        0.5,
        "Colour-field gradient |n|·h below which a particle counts as interior and gets no "
        "surface tension (the paper's threshold, made dimensionless by h).",
        "",
        ge=0,
    )
    surface_tension_model: Literal["akinci2013", "muller2003"] = param(
        "akinci2013",
        'Surface-tension force when σ > 0: "akinci2013", cohesion + curvature terms between '
        "pairs (Akinci, Akinci & Teschner 2013), which conserve momentum; or the paper's "
        '"muller2003" colour-field force (Müller et al. 2003), which does not '
        "(docs/physics.md §12).",
    )
    adhesion: float = param(
        0.0,
        'Work of adhesion W_a = σ(1 + cos θ) between the fluid and solid samples, for "akinci2013" '
        "(its adhesion term, Akinci et al. 2013 eq. 6–7); 0 compiles the term out.",
        "N/m",
        ge=0,
    )
    gradient_correction: Literal["none", "bonet_lok"] = param(
        "none",
        'Kernel-gradient correction of the pressure force: "bonet_lok" renormalises ∇W by the '
        "inverse of Σ_j V_j ∇W_ij ⊗ (x_j - x_i) (Bonet & Lok 1999), exact for linear pressure "
        "fields but not pairwise antisymmetric (docs/physics.md §5).",
    )
    eos: Literal["tait", "ideal_gas"] = param(
        "tait",
        'Equation of state: "tait" p = B((ρ/ρ0)^7 - 1), B = ρ0 c²/7 (Becker & Teschner 2007), '
        'or the paper\'s "ideal_gas" p = k(ρ - ρ0) - p0.',
    )
    sound_speed: float = param(
        20.0,
        "Numerical speed of sound c of the Tait EOS (c ≥ 10 v_max gives ~1% compression).",
        "m/s",
        gt=0,
    )
    stiffness: float = param(400.0, "Gas constant k of the ideal-gas EOS.", "m²/s²", gt=0)
    rest_pressure: float = param(0.0, "Rest pressure p0 of the ideal-gas EOS.", "Pa")
    xsph: float = param(
        0.0,
        "XSPH velocity smoothing ε (Monaghan 1989): particles move with v + ε Σ m_j/ρ̄ (v_j - v_i) W; "
        "0.01–0.5 calms water-like fluids.",
        "",
        ge=0,
        le=1,
    )
    clamp_negative_pressure: bool = param(
        True, "Clamp p ≥ 0 against tensile instability (particle clumping at free surfaces)."
    )
    solver: Literal["wcsph", "dfsph"] = param(
        "wcsph",
        'Pressure solver: "wcsph", weakly compressible SPH with the equation of state `eos` and a '
        'step bound by the sound speed; "dfsph", divergence-free SPH (Bender & Koschier 2017), '
        "an incompressible solver with the cubic B-spline kernel whose step is bound by CFL (a "
        "particle moves at most cfl × h/4 a step), viscosity and forces only (no acoustic limit; "
        "`eos`, `sound_speed`, `stiffness` and `artificial_viscosity` then unused).",
    )
    density_error: float = param(
        0.00085,
        'DFSPH (`solver = "dfsph"`): the constant-density solve iterates until the average '
        "predicted compression mean(max(ρ*/ρ0 - 1, 0)) is at most this and no particle's is "
        "above 10 times this. The default, 0.085%, keeps the realised average density error "
        "below 0.1%: the solve's mean runs over every particle with a full neighbourhood, the "
        "near-surface layers at little compression included, and on the hydrostatic column the "
        "mean below them read 11% above it (docs/accuracy.md).",
        "",
        gt=0,
        le=0.5,
    )
    divergence_error: float = param(
        0.001,
        "DFSPH: the divergence-free solve iterates until the average density change over one "
        "step, mean(max(Dρ/Dt, 0)) Δt/ρ0, is at most this (the paper's 0.1% scaled by the step).",
        "",
        gt=0,
        le=0.5,
    )
    max_density_iterations: int = param(
        100,
        "DFSPH: most Jacobi iterations of the constant-density solve per step (a frame that hits "
        "it is logged with a warning).",
        "",
        ge=1,
        le=10000,
    )
    max_divergence_iterations: int = param(
        100,
        "DFSPH: most Jacobi iterations of the divergence-free solve per step (warned like "
        "`max_density_iterations`).",
        "",
        ge=1,
        le=10000,
    )
    block: list[FluidBlock] = param(
        doc="Regions filled with fluid at the start (`[[fluid.block]]` tables).", factory=list
    )

    @property
    def smoothing_length(self) -> float:
        """Support radius h [m] of every SPH kernel."""
        return self.smoothing_ratio * self.spacing


@dataclass
class KeyframeConfig:
    """``[[solid.motion.keyframes]]``: one pose of a moving solid (linear in translation, spherical
    linear in rotation between keyframes; held before the first and after the last)."""

    time: float = param(0.0, "Time of the pose.", "s", ge=0)
    translation: Vec3 = param((0.0, 0.0, 0.0), "Displacement from the placed mesh.", "m")
    rotation: Vec3 = param(
        (0.0, 0.0, 0.0), "Euler XYZ rotation about the motion's `center`, from the placed mesh.", "degrees"
    )


@dataclass
class MotionConfig:
    """``[solid.motion]``: a prescribed rigid motion of a solid, applied on top of its placement."""

    type: Literal["none", "translate", "rotate", "keyframes"] = param(
        "none",
        '"none": static; "translate": at `velocity`; "rotate": about `axis` through `center` at '
        '`angular_velocity`; "keyframes": through `keyframes`. Anything but "none" launches the motion '
        "kernel every step (and no CUDA graphs are captured).",
    )
    velocity: Vec3 = param((0.0, 0.0, 0.0), 'Translation velocity (type = "translate").', "m/s")
    axis: Vec3 = param((0.0, 0.0, 1.0), 'Rotation axis (type = "rotate"; normalised).')
    center: Vec3 | None = param(
        None,
        'Pivot of the rotation (types "rotate", "keyframes"; default: the mesh\'s bounding-box centre).',
        "m",
    )
    angular_velocity: float = param(
        0.0, 'Angular velocity about `axis`, right-handed (type = "rotate").', "rad/s"
    )
    keyframes: list[KeyframeConfig] = param(
        doc='Poses in increasing time (type = "keyframes", at least one).', factory=list
    )


@dataclass
class EmitterConfig:
    """``[[emitter]]``: where fluid enters the domain, on the lattice of ``[fluid].spacing``."""

    shape: Literal["rectangle", "disc", "box"] = param(
        "rectangle",
        '"rectangle" or "disc": a face emitting layers of particles along `velocity` (its normal); '
        '"box": a region refilled up to `level`. Any emitter launches the emission kernels (and no '
        "CUDA graphs are captured).",
    )
    center: Vec3 | None = param(None, 'Centre of the emitting face (shapes "rectangle", "disc").', "m")
    size: tuple[float, float] | None = param(
        None,
        'Width and height of the rectangle (shape = "rectangle"): along u = normalize(Y × n) (X × n '
        "where the normal n is along Y) and n × u.",
        "m",
    )
    radius: float | None = param(None, 'Radius of the disc (shape = "disc").', "m", gt=0)
    lower: Vec3 | None = param(None, 'Lower corner (shape = "box").', "m")
    upper: Vec3 | None = param(None, 'Upper corner (shape = "box").', "m")
    level: float | None = param(
        None, 'Height (y) the box is refilled to (shape = "box"; default: its upper y).', "m"
    )
    velocity: Vec3 = param(
        (0.0, 0.0, 0.0),
        "Velocity of the emitted particles; a face emits along it (non-zero), a box may be at rest.",
        "m/s",
    )
    rate: float = param(
        0.0,
        "Mass flow of a face [kg/s]: layers are emitted every max(spacing/|v|, layer mass/rate) "
        "seconds. 0: the full flow ρ0 |v| × (lattice sites × spacing²).",
        "kg/s",
        ge=0,
    )
    clearance: float = param(
        0.9,
        "A site is skipped while a particle (fluid or solid) lies closer than this many fluid spacings: "
        "0.5 is the least allowed; below ~0.9 a site squeezed between particles compresses the fluid "
        "hard (the Tait pressure of ρ ≈ 1.3 ρ0 at c = 20 m/s throws particles at tens of m/s).",
        "spacings",
        ge=0.5,
        le=4.0,
    )
    start: float = param(0.0, "Time the emitter starts.", "s", ge=0)
    end: float | None = param(None, "Time the emitter stops (default: never).", "s", gt=0)


@dataclass
class SinkConfig:
    """``[[sink]]``: where fluid leaves: a fluid particle inside is retired to an inactive slot."""

    shape: Literal["box", "half_space"] = param(
        "box", '"box": between `lower` and `upper`; "half_space": beyond `point` along `normal`.'
    )
    lower: Vec3 | None = param(None, 'Lower corner (shape = "box").', "m")
    upper: Vec3 | None = param(None, 'Upper corner (shape = "box").', "m")
    point: Vec3 | None = param(None, 'A point on the plane (shape = "half_space").', "m")
    normal: Vec3 | None = param(
        None, 'Normal of the plane, pointing into the sink (shape = "half_space").', ""
    )


@dataclass
class SolidConfig:
    """``[[solid]]``: an object sampled into solid particles, optionally erodible."""

    mesh: str | TriangleMesh = param(
        "",
        "Built-in mesh name (bunny, sphere, box, torus, cylinder, cone) or a mesh file (OBJ, STL, PLY, GLB, "
        "USD; `file.usd:/prim/path` picks one prim); a relative path is resolved against the scene "
        "file's folder, as DCC scene formats resolve asset paths. From Python also a TriangleMesh or "
        "trimesh.Trimesh.",
        path=True,
    )
    name: str = param(
        "",
        "Name of the object in outputs, file and prim names included (default: the mesh's file name "
        "without its suffix); a plain name of at most 100 printable characters.",
        file_name="optional",
    )
    scale: float | Vec3 = param(1.0, "Uniform or per-axis scale, applied first.", "")
    rotation: Vec3 = param((0.0, 0.0, 0.0), "Euler XYZ rotation, applied after scaling.", "degrees")
    translation: Vec3 = param((0.0, 0.0, 0.0), "Translation, applied last.", "m")
    sampling: Literal["volume", "surface"] = param(
        "volume",
        '"volume": a lattice filling the closed mesh (non-manifold edges are fine), so erosion can dig in; '
        '"surface": one layer of area-weighted surface samples.',
    )
    spacing: float | None = param(None, "Sample spacing (default: [fluid].spacing).", "m", gt=0)
    erosion_rate: float = param(
        0.0,
        "k of the excess-shear-stress law d(remaining)/dt = -k (τ - τ_c): the fraction of a "
        "sample removed per second per pascal of excess stress. 0 makes the object hard and "
        "launches no erosion kernel.",
        "1/(Pa·s)",
        ge=0,
    )
    critical_stress: float = param(
        0.05, "τ_c: shear stress below which the fluid does not erode the object.", "Pa", ge=0
    )
    hardening: float = param(
        0.0, "Increase of τ_c with depth below the mesh surface (harder inside).", "Pa/m", ge=0
    )
    seed: int = param(0, "Seed of the surface sampler.", "", ge=0)
    motion: MotionConfig = param(doc="Prescribed motion (`[solid.motion]`).", factory=MotionConfig)

    @property
    def label(self) -> str:
        """Name of the object in outputs: ``name``, else the mesh's file name without its suffix."""
        source = self.mesh.name if isinstance(self.mesh, TriangleMesh) else str(self.mesh)
        return self.name or Path(source.split(":")[0]).stem or "solid"


@dataclass
class ErosionConfig:
    """``[erosion]``: how the erosion law reads the wall shear stress (docs/physics.md §10)."""

    shear_model: Literal["laminar", "log_law"] = param(
        "laminar",
        'Wall shear stress τ of the excess-shear law: "laminar", μ du/dy from the near-wall '
        'velocity gradient; "log_law", ρ u*² with the friction velocity u* of the smooth-wall '
        "log law u/u* = ln(y u*/ν)/κ + B (κ = 0.41, B = 5.2; the laminar τ below y⁺ = 11), so "
        "that erosion_rate and critical_stress can take published values for real materials.",
    )


@dataclass
class OutputConfig:
    """``[output]``: what the run writes."""

    directory: str = param(
        "output", "Directory for every output file (relative to the working directory).", path=True
    )
    usd: str = param(
        "",
        'USD cache file name inside the output directory (e.g. "scene.usdc"; .usda for '
        "text, .usd either); empty writes none.",
        file_name="optional",
    )
    usd_layout: Literal["single", "clips"] = param(
        "single",
        'How the USD cache lies on disk: "single" is one self-contained file once the run ends '
        "(frame layers beside it while it runs, so a killed run keeps every finished frame); "
        '"clips" keeps the root plus one layer per frame in <name>_frames/, joined by value '
        "clips (no final flatten: for very long or large runs).",
    )
    state: bool = param(True, "Write the full particle state of each frame as NPZ (frames/).")
    compress: bool = param(
        False,
        "Compress the NPZ frames (zip deflate: the default scene's 0.9 MB frames become 0.25 MB, "
        "written in 24 ms instead of 3 ms).",
    )
    ply: bool = param(False, "Write each solid's initial samples as a PLY point cloud.")
    surface_meshes: list[Literal["fluid", "solid"]] = param(
        doc='Surface meshes to build at every frame (docs/surface.md): "fluid" (the smoothed colour '
        'field of the fluid particles) and/or "solid" (one mesh per solid object, its samples weighted '
        "by `remaining`, so it shrinks as it erodes). They go into the USD cache as time-sampled "
        "Mesh prims and to `surface_files`; empty builds none and compiles nothing of it.",
        factory=list,
    )
    surface_cell: float = param(
        0.5, "Marching-cubes cell edge over the particle spacing of the meshed set.", "", ge=0.05, le=4.0
    )
    surface_radius: float = param(
        2.0, "Support radius of the surface kernel over the particle spacing.", "", ge=0.5, le=8.0
    )
    surface_iso: float = param(
        0.6, "Level of the colour field (about 1 inside, 0 outside) that is the surface.", "", gt=0, le=1.0
    )
    surface_smoothing: int = param(
        0, "Taubin smoothing passes over each surface mesh (0: none).", "", ge=0, le=100
    )
    surface_files: Literal["", "obj", "ply"] = param(
        "",
        'Also write each surface mesh of each frame as a file in surfaces/ ("obj" or "ply", '
        "`<name>_<frame>.obj`); empty: none.",
    )


@dataclass
class RenderConfig:
    """``[render]``: point-splat images of the fluid and the solids (none unless asked)."""

    images: bool = param(
        False, "Write a PNG of each rendered frame (renders/, see `every`); false compiles no splat kernel."
    )
    every: int = param(
        1,
        "Render frame 0 and every N-th frame after it (the multiples of N, so a resumed run draws "
        "the same frames); 1: every frame.",
        "frames",
        ge=1,
    )
    contact_sheet: str = param(
        "",
        "Also write the rendered frames side by side in one PNG in renders/ (a file name ending in "
        ".png; needs `images`), each labelled with its time; rewritten after each rendered frame, "
        "so a killed run leaves a sheet of the frames it finished. Empty: none.",
        file_name="optional",
    )
    contact_columns: int = param(
        4, "Frames per row of the contact sheet (filled row by row).", "", ge=1, le=64
    )
    animation: str = param(
        "",
        "Also write an animated GIF of the rendered frames (a file name ending in .gif; .mp4 where "
        "imageio is installed); empty: none.",
        file_name="optional",
    )
    width: int = param(640, "Image width.", "px", gt=0, le=MAX_IMAGE_SIDE)
    height: int = param(480, "Image height.", "px", gt=0, le=MAX_IMAGE_SIDE)
    eye: Vec3 | None = param(None, "Camera position (default: in front of and above the domain).", "m")
    target: Vec3 | None = param(None, "Point the camera looks at (default: the domain centre).", "m")
    fov: float = param(40.0, "Vertical field of view.", "degrees", gt=0, le=170)
    light: Vec3 = param((0.3, 0.8, 0.5), "Direction towards the light (world space).")
    surface_splats: int = param(
        0,
        "Extra splats per fluid surface particle, placed on the colour-field iso-surface so a "
        "coarse fluid renders closed (rendering only; never fed back). 0: none.",
        "",
        ge=0,
        le=16,
    )
    surfaces: bool = param(
        False,
        "Draw the surface meshes of [output].surface_meshes (splats at their vertices, on the "
        "mesh normals) instead of the particles they stand for.",
    )
    color_by: Literal["phase", "density", "speed", "erosion"] = param(
        "phase",
        'Colour of the splats: by phase (water/solid), by density, by speed, or "erosion" '
        "(solid samples from intact to used up, fluid by phase).",
    )


@dataclass
class SceneConfig:
    """A whole scene file."""

    name: str = param(
        "scene",
        "Name of the scene: the folder inside the output directory that the run writes to; a plain "
        "name of at most 100 printable characters.",
        file_name="required",
    )
    simulation: SimulationConfig = param(doc="Time stepping.", factory=SimulationConfig)
    domain: DomainConfig = param(doc="Domain box and walls.", factory=DomainConfig)
    fluid: FluidConfig = param(doc="Fluid material and initial blocks.", factory=FluidConfig)
    solid: list[SolidConfig] = param(doc="Solid objects (`[[solid]]` tables).", factory=list)
    emitter: list[EmitterConfig] = param(doc="Fluid sources (`[[emitter]]` tables).", factory=list)
    sink: list[SinkConfig] = param(doc="Fluid sinks (`[[sink]]` tables).", factory=list)
    erosion: ErosionConfig = param(doc="The erosion law's wall shear stress.", factory=ErosionConfig)
    output: OutputConfig = param(doc="Output files.", factory=OutputConfig)
    render: RenderConfig = param(doc="Rendered images.", factory=RenderConfig)
