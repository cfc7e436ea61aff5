"""warp_erosion: point clouds eroded by an SPH fluid, on NVIDIA Warp (CPU and CUDA).

The names a notebook needs::

    import warp_erosion as we

    scene = we.load_scene("dam_break")          # a TOML path, a built-in name, or a dict
    sim = we.Simulation(scene, device="auto")   # CUDA when present, else CPU
    sim.run(seconds=0.5)
    x = sim.positions()                          # NumPy, metres

Units are SI throughout: metres, seconds, kilograms, pascals.

Importing the package quietens Warp: its start-up banner and module-load lines are log records
at INFO, so Warp's log level is raised to WARNING unless it was changed before the import or
``WARP_EROSION_VERBOSE`` is set (``python -m warp_erosion.run --verbose`` shows them too).
"""

import os as _os

import warp as _wp

if _wp.config.log_level == _wp.LOG_INFO and not _os.environ.get("WARP_EROSION_VERBOSE"):
    _wp.config.log_level = _wp.LOG_WARNING

from .config import (
    DomainConfig,
    FluidBlock,
    FluidConfig,
    OutputConfig,
    RenderConfig,
    SceneConfig,
    SceneError,
    SimulationConfig,
    SolidConfig,
    load_scene_config,
)
from .errors import InputError
from .mesh import BUILTIN_MESHES, MeshError, TriangleMesh, load_mesh
from .model import FLUID, INACTIVE, SOLID, ParticleSet, ParticleState, Phase
from .neighbours import NeighbourGrid
from .output import (
    CheckpointWriter,
    FrameRenderer,
    NpzFrameWriter,
    PlyWriter,
    UsdCacheWriter,
    UsdFrameWriter,
    Writer,
    read_usd_frames,
    writers_for,
)
from .render import Camera, Image, Light, RenderSettings, color_by, render_splats, save_png
from .sampling import (
    SurfaceSamples,
    VolumeSamples,
    sample_surface,
    sample_volume,
    write_ply,
)
from .scene import Scene, load_scene
from .solver import MassBudget, Simulation, SimulationBlowUp

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "CheckpointWriter",
    "FrameRenderer",
    "NpzFrameWriter",
    "PlyWriter",
    "UsdFrameWriter",
    "Writer",
    "writers_for",
    "Image",
    "Light",
    "MassBudget",
    "RenderConfig",
    "RenderSettings",
    "SolidConfig",
    "color_by",
    "render_splats",
    "save_png",
    "BUILTIN_MESHES",
    "FLUID",
    "InputError",
    "Phase",
    "INACTIVE",
    "SOLID",
    "DomainConfig",
    "FluidBlock",
    "FluidConfig",
    "MeshError",
    "OutputConfig",
    "ParticleSet",
    "ParticleState",
    "Scene",
    "SceneConfig",
    "SceneError",
    "NeighbourGrid",
    "Simulation",
    "SimulationBlowUp",
    "SimulationConfig",
    "SurfaceSamples",
    "TriangleMesh",
    "UsdCacheWriter",
    "VolumeSamples",
    "load_mesh",
    "load_scene",
    "load_scene_config",
    "read_usd_frames",
    "sample_surface",
    "sample_volume",
    "write_ply",
]
