"""Frame output: every file is written whole or not at all.

Each frame goes to a temporary file in the same directory and is moved into place with
``os.replace`` (atomic on POSIX and Windows), so an interrupted run — Ctrl-C, a blow-up, a kill —
leaves only complete, readable files for the frames already done.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .model import FLUID, SOLID

STATE_ARRAYS = (
    "positions",
    "velocities",
    "density",
    "pressure",
    "mass",
    "phase",
    "ids",
    "normals",
    "object_id",
    "remaining",
    "shear_stress",
)


def atomic_write(path: Path, write) -> None:
    """Call ``write(file_object)`` on a temporary file, then move it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class NpzFrameWriter:
    """Writes the full particle state of each frame to ``<directory>/frame_NNNNN.npz``.

    The arrays are those of :data:`STATE_ARRAYS` plus ``time`` [s] and ``frame``; NumPy reads
    them back with ``np.load``. Values are checked to be finite before anything is written.
    """

    def __init__(self, directory: str | Path):
        self.directory = Path(directory)
        self.files: list[Path] = []

    def write(self, sim) -> Path:
        data = sim.state.numpy(STATE_ARRAYS)
        live = (data["phase"] == FLUID) | (data["phase"] == SOLID)
        for name in ("positions", "velocities", "density", "pressure"):
            if not np.all(np.isfinite(data[name][live])):
                raise ValueError(f"refusing to write frame {sim.frame}: non-finite {name}")
        path = self.directory / f"frame_{sim.frame:05d}.npz"
        atomic_write(path, lambda f: np.savez(f, time=sim.time, frame=sim.frame, **data))
        self.files.append(path)
        return path

    def close(self) -> None:
        pass


class UsdFrameWriter:
    """Streams each frame of a :class:`~warp_erosion.simulation.Simulation` to a USD cache
    (:class:`~warp_erosion.usd.UsdCacheWriter`): ``/World/fluid`` and ``/World/solid`` points
    with stable ids, and the solids' source meshes for context. Frame 0 is the initial state."""

    def __init__(self, path: str | Path, sim, resume: bool = False):
        from .usd import UsdCacheWriter

        self.path = Path(path)
        self.files: list[Path] = []
        cfg = sim.config
        if resume:
            self._writer = UsdCacheWriter(
                self.path, fps=cfg.simulation.fps, start_frame=0, resume_after=sim.frame
            )
        else:
            self._writer = UsdCacheWriter(self.path, fps=cfg.simulation.fps, start_frame=sim.frame)
        for obj in sim.scene.solids:
            self._writer.add_mesh(_usd_name(obj.name), obj.mesh.vertices, obj.mesh.faces)
        self.files.append(self.path)

    def write(self, sim) -> Path:
        from .usd import split_by_phase

        data = sim.state.numpy(("positions", "velocities", "ids", "normals", "density", "pressure", "phase"))
        fields = {k: data[k] for k in ("positions", "velocities", "ids", "density", "pressure", "phase")}
        fields["widths"] = sim.sample_spacing()  # one spacing: neighbouring points just touch
        groups = split_by_phase(fields, data["phase"])
        groups["solid"]["normals"] = data["normals"][data["phase"] == SOLID]
        self._writer.write_frame(sim.frame, groups)
        return self.path

    def close(self) -> None:
        self._writer.close()


def _usd_name(name: str) -> str:
    clean = "".join(c if c.isalnum() or c == "_" else "_" for c in name) or "solid"
    return clean if not clean[0].isdigit() else f"_{clean}"


class FrameRenderer:
    """Renders each frame as point splats (:mod:`warp_erosion.render`) to ``renders/*.png``,
    and optionally an animated GIF at the end. Created only when ``[render]`` asks for images,
    so a scene without image output never builds a splat kernel."""

    def __init__(self, directory: str | Path, sim, animation: str = ""):
        from . import render

        self._render = render
        self.directory = Path(directory)
        self.files: list[Path] = []
        self._frames: list[np.ndarray] = []
        self._animation = self.directory.parent / animation if animation else None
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

    def write(self, sim) -> Path:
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
        pixels = image.numpy()
        path = self.directory / f"frame_{sim.frame:05d}.png"
        self.directory.mkdir(parents=True, exist_ok=True)
        frame = r.Image(pixels)
        atomic_write(path, lambda f: f.write(frame.to_png()))
        self.files.append(path)
        if self._animation is not None:
            self._frames.append(frame.to_uint8())  # 8-bit: a quarter of the float frame
        return path

    def close(self) -> None:
        if self._animation is not None and self._frames:
            self._render.save_animation(self._animation, self._frames, fps=self._fps)
            self.files.append(self._animation)


def write_checkpoint(path: str | Path, sim) -> Path:
    """Save :meth:`Simulation.checkpoint` atomically (``--resume`` continues from it)."""
    data = sim.checkpoint()
    atomic_write(Path(path), lambda f: np.savez(f, **data))
    return Path(path)
