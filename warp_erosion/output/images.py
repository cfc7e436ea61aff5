"""Point-splat renders of each frame (``renders/frame_NNNNN.png``) and an optional animated GIF."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..model import FLUID, SOLID
from .base import atomic_write

if TYPE_CHECKING:
    from ..solver import Simulation

__all__ = ["FrameRenderer"]


class FrameRenderer:
    """Renders each frame as point splats (:mod:`warp_erosion.render`) to ``<directory>/*.png``,
    and, given ``animation`` (a ``.gif`` path), all of them as one animated GIF at the end.

    The camera, lights and colours come from the scene's ``[render]``. Building one builds the
    splat renderer; :func:`~warp_erosion.output.writers_for` builds one only when ``[render]``
    asks for images, so a scene without image output never compiles a splat kernel.
    """

    def __init__(
        self,
        directory: str | Path,
        sim: Simulation,
        *,
        animation: str | Path | None = None,
        resume: bool = False,
    ):
        from .. import render

        self._render = render
        self.directory = Path(directory)
        self.resume = resume
        self.files: list[Path] = []
        self._frames: list[np.ndarray] = []
        self._animation = Path(animation) if animation else None
        cfg = sim.config
        rc = cfg.render
        lower, upper = np.asarray(cfg.domain.lower), np.asarray(cfg.domain.upper)
        centre = 0.5 * (lower + upper)
        size = float(np.linalg.norm(upper - lower))
        target = np.asarray(rc.target if rc.target is not None else centre)
        eye = np.asarray(rc.eye if rc.eye is not None else centre + size * np.array([0.15, 0.55, 1.1]))
        self.camera = render.Camera(
            eye=tuple(eye), target=tuple(target), fov_y=rc.fov, width=rc.width, height=rc.height
        )
        self.lights = [render.Light(direction=tuple(rc.light))]
        self._renderer = render.SplatRenderer(sim.device)
        self._fps = cfg.simulation.fps

    def start(self, sim: Simulation) -> None:
        if not self.resume:
            self.write(sim)

    def write(self, sim: Simulation) -> Path:
        r = self._render
        cfg = sim.config
        st = sim.state.numpy(("positions", "velocities", "normals", "density", "phase", "mass", "remaining"))
        spacing = sim.sample_spacing()
        live = (st["phase"] == FLUID) | (st["phase"] == SOLID)
        x, phase = st["positions"][live], st["phase"][live]
        volumes = np.where(st["phase"] == FLUID, st["mass"] / np.maximum(st["density"], 1e-9), spacing**3)[
            live
        ]
        fluid_normals, facing = r.estimate_fluid_normals(
            x, sim.smoothing_length, phase=phase, volumes=volumes, device=sim.device
        )
        normals = np.where((phase == SOLID)[:, None], st["normals"][live], fluid_normals)
        # Splats of about the particle spacing overlap their neighbours, closing the surface.
        radii = 0.75 * spacing[live]
        rc = cfg.render
        if rc.color_by == "phase":
            colors = r.color_by(phase, "phase")
        elif rc.color_by == "density":
            colors = r.color_by(st["density"][live], "viridis")
        elif rc.color_by == "speed":
            colors = r.color_by(np.linalg.norm(st["velocities"][live], axis=1), "water")
        else:  # erosion: solids by the fraction of their material gone, fluid by phase
            colors = r.color_by(phase, "phase")
            solid = phase == SOLID
            eroded = 1.0 - np.clip(st["remaining"][live][solid], 0.0, 1.0)
            colors[solid] = r.color_by(eroded, "erosion", vmin=0.0, vmax=1.0)
        facing = facing & (phase == FLUID)
        if rc.surface_splats:
            fluid = phase == FLUID
            extra_x, extra_n, source = r.fluid_surface_splats(
                x[fluid],
                normals[fluid],
                sim.smoothing_length,
                cfg.fluid.spacing,
                volumes=volumes[fluid],
                per_particle=rc.surface_splats,
                device=sim.device,
            )
            x = np.concatenate([x, extra_x])
            normals = np.concatenate([normals, extra_n])
            radii = np.concatenate([radii, np.full(len(extra_x), 0.5 * cfg.fluid.spacing, np.float32)])
            colors = np.concatenate([colors, colors[fluid][source]])
            facing = np.concatenate([facing, np.zeros(len(extra_x), bool)])
        image, _ = self._renderer.render(x, normals, radii, colors, self.camera, self.lights, facing=facing)
        frame = r.Image(image.numpy())
        path = atomic_write(self.directory / f"frame_{sim.frame:05d}.png", lambda f: f.write(frame.to_png()))
        self.files.append(path)
        if self._animation is not None:
            self._frames.append(frame.to_uint8())  # 8-bit: a quarter of the float frame
        return path

    def close(self) -> None:
        if self._animation is not None and self._frames:
            self._render.save_animation(self._animation, self._frames, fps=self._fps)
            self.files.append(self._animation)
            self._frames = []  # close() may be called again
