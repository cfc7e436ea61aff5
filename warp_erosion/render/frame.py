"""A simulation's particles as one rendered frame: the splats (positions, normals, radii, colours)
of its fluid and solid particles as the scene's ``[render]`` asks, and the scene's camera.

Shared by :meth:`warp_erosion.Simulation.render` (a notebook's picture) and the image writer
(:class:`warp_erosion.output.FrameRenderer`), so that both draw the same picture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import FLUID, SOLID
from .camera import Camera, Light
from .colors import color_by as colour_map
from .fluid import estimate_fluid_normals, fluid_surface_splats
from .images import Image
from .splats import SplatRenderer

COLOURINGS = ("phase", "density", "speed", "erosion")
"""What ``color_by`` may name: the phases, fluid density, speed, or the solids' erosion."""


@dataclass
class Splats:
    """Everything a splat frame draws, host arrays of one length."""

    positions: np.ndarray
    normals: np.ndarray
    radii: np.ndarray
    colors: np.ndarray
    facing: np.ndarray


def scene_camera(config, width: int | None = None, height: int | None = None) -> Camera:
    """The camera of ``[render]`` (eye and target default to a view of the whole domain)."""
    rc = config.render
    lower, upper = np.asarray(config.domain.lower), np.asarray(config.domain.upper)
    centre = 0.5 * (lower + upper)
    size = float(np.linalg.norm(upper - lower))
    target = np.asarray(rc.target if rc.target is not None else centre)
    eye = np.asarray(rc.eye if rc.eye is not None else centre + size * np.array([0.15, 0.55, 1.1]))
    return Camera(
        eye=tuple(eye),
        target=tuple(target),
        fov_y=rc.fov,
        width=int(width or rc.width),
        height=int(height or rc.height),
    )


def scene_lights(config) -> list[Light]:
    return [Light(direction=tuple(config.render.light))]


def particle_splats(state: dict, sim, color_by: str, surface_splats: int) -> Splats:
    """The splats of the live particles in ``state`` (host arrays of positions, velocities,
    normals, density, phase, mass, remaining) of ``sim``: solids on their normals, the fluid on
    colour-field normals, radii of 0.75 × each particle's lattice spacing (neighbours overlap,
    closing the surface), ``surface_splats`` extra splats per fluid surface particle."""
    if color_by not in COLOURINGS:
        raise ValueError(f"color_by = {color_by!r}: expected one of {', '.join(COLOURINGS)}")
    spacing = sim.sample_spacing()
    live = (state["phase"] == FLUID) | (state["phase"] == SOLID)
    x, phase = state["positions"][live], state["phase"][live]
    volumes = np.where(
        state["phase"] == FLUID, state["mass"] / np.maximum(state["density"], 1e-9), spacing**3
    )[live]
    fluid_normals, facing = estimate_fluid_normals(
        x, sim.smoothing_length, phase=phase, volumes=volumes, device=sim.device
    )
    normals = np.where((phase == SOLID)[:, None], state["normals"][live], fluid_normals)
    radii = 0.75 * spacing[live]
    if color_by == "phase":
        colors = colour_map(phase, "phase")
    elif color_by == "density":
        colors = colour_map(state["density"][live], "viridis")
    elif color_by == "speed":
        colors = colour_map(np.linalg.norm(state["velocities"][live], axis=1), "water")
    else:  # erosion: solids by the fraction of their material gone, fluid by phase
        colors = colour_map(phase, "phase")
        solid = phase == SOLID
        eroded = 1.0 - np.clip(state["remaining"][live][solid], 0.0, 1.0)
        colors[solid] = colour_map(eroded, "erosion", vmin=0.0, vmax=1.0)
    facing = facing & (phase == FLUID)
    if surface_splats:
        fluid = phase == FLUID
        spacing_f = sim.config.fluid.spacing
        extra_x, extra_n, source = fluid_surface_splats(
            x[fluid],
            normals[fluid],
            sim.smoothing_length,
            spacing_f,
            volumes=volumes[fluid],
            per_particle=surface_splats,
            device=sim.device,
        )
        x = np.concatenate([x, extra_x])
        normals = np.concatenate([normals, extra_n])
        radii = np.concatenate([radii, np.full(len(extra_x), 0.5 * spacing_f, np.float32)])
        colors = np.concatenate([colors, colors[fluid][source]])
        facing = np.concatenate([facing, np.zeros(len(extra_x), bool)])
    return Splats(x, normals, radii, colors, facing)


def with_surface_meshes(splats: Splats, state: dict, sim, meshes: dict) -> Splats:
    """``splats`` with the particles of each meshed set replaced by splats at its mesh's
    vertices (radius one marching-cubes cell, normals the mesh's): the fluid by the "fluid" mesh
    in the fluid colour, each meshed solid object by its mesh in the solid colour."""
    live = (state["phase"] == FLUID) | (state["phase"] == SOLID)
    phase, object_id = state["phase"][live], state["object_id"][live]
    keep = np.ones(len(phase), bool)
    parts = []
    for mesh in meshes.values():
        if mesh.object_index < 0:
            keep &= phase != FLUID
            code = FLUID
        else:
            keep &= ~((phase == SOLID) & (object_id == mesh.object_index))
            code = SOLID
        n = len(mesh.vertices)
        colour = colour_map(np.full(n, code, np.int32), "phase")
        parts.append((mesh.vertices, mesh.normals, np.full(n, mesh.cell, np.float32), colour))
    return Splats(
        np.concatenate([splats.positions[keep]] + [p[0] for p in parts]),
        np.concatenate([splats.normals[keep]] + [p[1] for p in parts]),
        np.concatenate([splats.radii[keep]] + [p[2] for p in parts]),
        np.concatenate([splats.colors[keep]] + [p[3] for p in parts]),
        np.concatenate([splats.facing[keep]] + [np.zeros(len(p[0]), bool) for p in parts]),
    )


STATE_FIELDS = ("positions", "velocities", "normals", "density", "phase", "mass", "remaining", "object_id")
"""The particle fields :func:`particle_splats` reads."""


def render_state(
    sim,
    state: dict | None = None,
    *,
    renderer: SplatRenderer | None = None,
    camera: Camera | None = None,
    lights: list[Light] | None = None,
    color_by: str | None = None,
    surface_splats: int | None = None,
    surfaces: bool | None = None,
) -> Image:
    """One frame of ``sim`` (its current state, or ``state``: host arrays of :data:`STATE_FIELDS`)
    as an :class:`Image`, with the scene's ``[render]`` settings where an argument is None;
    ``surfaces``: draw the surface meshes (``sim.surface_meshes()``) instead of the particles
    they stand for (:func:`with_surface_meshes`)."""
    rc = sim.config.render
    if state is None:
        state = sim.state.numpy(STATE_FIELDS)
    meshes = rc.surfaces if surfaces is None else surfaces
    splats = particle_splats(
        state,
        sim,
        rc.color_by if color_by is None else color_by,
        # A surface mesh closes the fluid itself: no extra splats then.
        0 if meshes else rc.surface_splats if surface_splats is None else int(surface_splats),
    )
    if meshes:
        splats = with_surface_meshes(splats, state, sim, sim.surface_meshes())
    renderer = renderer or SplatRenderer(sim.device)
    image, _ = renderer.render(
        splats.positions,
        splats.normals,
        splats.radii,
        splats.colors,
        camera or scene_camera(sim.config),
        lights or scene_lights(sim.config),
        facing=splats.facing,
    )
    return Image(image.numpy())
