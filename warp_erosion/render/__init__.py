"""Headless point-splatting renderer: solid samples and fluid particles to an RGB image, CPU or CUDA.

Three passes of Botsch et al. 2005 (visibility with a depth offset ε, blending of the attributes of the
fragments within ε of the front, deferred Phong shading; docs/physics.md §14); the kernels and their
formulas are in :mod:`warp_erosion.kernels.splat`. Everything here is host side, one module per
concern:

- ``camera``: :class:`Camera`, :class:`Light`, :func:`default_lights`, :class:`RenderSettings`;
- ``splats``: :class:`SplatRenderer` (buffer reuse across frames), :func:`render_splats`,
  :func:`estimate_splat_radii`;
- ``fluid``: :func:`estimate_fluid_normals`, :func:`fluid_surface_splats` (colour field);
- ``colors``: :func:`color_by` and its maps;
- ``coverage``: :func:`raycast_mesh` and :func:`coverage_metrics`, the reference a frame is
  measured against;
- ``images``: :class:`Image` (notebook display), :func:`save_png`, :func:`save_animation`;
- ``arrays``: conversion of the inputs to device arrays, shared by the others.

Importing this package compiles and launches nothing; the splat kernels are built on the first frame
with at least one splat (a frame with none returns the background without touching the device).

Typical use::

    radii = estimate_splat_radii(points)
    camera = Camera.framing(points, direction=(0.3, 0.2, 1.0), width=640, height=480)
    image = render_splats(points, normals, radii, color_by(speed, "water"), camera)
    save_png("frame.png", image)
"""

# `name as name`: public module attributes that were never in __all__, kept importable.
from .camera import Camera, Light, RenderSettings, default_lights
from .camera import Vec3 as Vec3
from .colors import PHASE_COLORS as PHASE_COLORS
from .colors import color_by
from .coverage import coverage_metrics, raycast_mesh
from .fluid import estimate_fluid_normals, fluid_surface_splats
from .images import Image, save_animation, save_png
from .splats import DEFAULT_SPLAT_COLOR as DEFAULT_SPLAT_COLOR
from .splats import (
    SplatRenderer,
    estimate_splat_radii,
    render_splats,
    render_splats_with_weights,
)

__all__ = [
    "Camera",
    "Image",
    "Light",
    "RenderSettings",
    "SplatRenderer",
    "color_by",
    "coverage_metrics",
    "default_lights",
    "estimate_fluid_normals",
    "fluid_surface_splats",
    "estimate_splat_radii",
    "raycast_mesh",
    "render_splats",
    "render_splats_with_weights",
    "save_animation",
    "save_png",
]
