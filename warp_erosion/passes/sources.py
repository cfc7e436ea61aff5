"""The passes of rivers: sinks, emitters and moving solids (kernels/sources.py, kernels/motion.py).

Each step starts, before the positions move, with the sinks retiring the fluid inside them,
the emitters that are due placing their layers, and the moving solids put at their pose at the
step's end (t + dt), so that density and forces see them where the fluid will be. The host
decides when an emitter is due (:class:`~warp_erosion.model.sources.EmitterSchedule`) and
computes each pose in float64; :class:`Sources` keeps that state, the device budget of emitted
and sunk mass, and what a checkpoint needs of it.
"""

from __future__ import annotations

import logging

import numpy as np
import warp as wp

from ..kernels import motion as k_motion
from ..kernels import sources as k_sources
from ..model.sources import EmitterSchedule, emitter_sites, rigid_transform
from ..model.state import INACTIVE
from .registry import PassSpec

log = logging.getLogger(__name__)

CHECKPOINT_KEYS = ("sources.layers", "sources.counts", "sources.masses", "sources.reported")
"""What a checkpoint holds of the sources' state (only for scenes with emitters, sinks or motion)."""


class Sources:
    """Host state and device buffers of a scene's emitters, sinks and moving solids."""

    def __init__(self, ws):
        cfg, device, n = ws.config, ws.device, ws.particle_count
        self.device = device
        fluid = cfg.fluid
        self.spacing = fluid.spacing
        self.mass = float(np.float32(ws.scene.fluid_mass))
        self.rest_density = fluid.rest_density
        self.id_base = n
        """Emitted particles get ids from the slot count on (never one of the scene's)."""
        self.counts = wp.zeros(k_sources.BUDGET_ENTRIES, dtype=wp.int64, device=device)
        self.masses = wp.zeros(k_sources.BUDGET_ENTRIES, dtype=wp.float64, device=device)
        self.reported = 0
        """Dropped sites already warned about."""
        self.schedules = [EmitterSchedule.of(e, fluid.spacing, self.mass) for e in cfg.emitter]
        self.sites = [
            wp.array(emitter_sites(e, fluid.spacing).astype(np.float32), dtype=wp.vec3, device=device)
            for e in cfg.emitter
        ]
        self.clearance = [e.clearance for e in cfg.emitter]
        self.layers = np.zeros(len(cfg.emitter), np.int64)
        """Layers each face has emitted (a box: refills)."""
        if cfg.emitter:
            self.flags = wp.zeros(n, dtype=wp.int32, device=device)
            self.free_rank = wp.zeros(n, dtype=wp.int32, device=device)
            self.free_list = wp.zeros(n, dtype=wp.int32, device=device)
            top = max(len(s) for s in self.sites)
            self.accept = wp.zeros(top, dtype=wp.int32, device=device)
            self.accept_rank = wp.zeros(top, dtype=wp.int32, device=device)
        kinds, a, b = [], [], []
        for s in cfg.sink:
            kinds.append(0 if s.shape == "box" else 1)
            a.append(s.lower if s.shape == "box" else s.point)
            b.append(s.upper if s.shape == "box" else s.normal)
        self.sink_kinds = wp.array(np.asarray(kinds, np.int32), dtype=wp.int32, device=device)
        self.sink_a = wp.array(np.asarray(a, np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
        self.sink_b = wp.array(np.asarray(b, np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
        self._motion_setup(ws)

    # -- moving solids ----------------------------------------------------------------------

    def _motion_setup(self, ws) -> None:
        scene = ws.scene
        self.motions = [(k, obj) for k, obj in enumerate(scene.solids) if obj.config.motion.type != "none"]
        if not self.motions:
            return
        p = scene.particles
        live = p.phase != INACTIVE  # the scene's particles: their ids are their indices
        self.rest_positions = wp.array(p.positions[live], dtype=wp.vec3, device=self.device)
        self.rest_normals = wp.array(p.normals[live], dtype=wp.vec3, device=self.device)
        self.pivots = [np.mean(obj.mesh.bounds, axis=0) for obj in scene.solids]
        count = max(1, len(scene.solids))
        poses = k_motion.Poses()
        moving = np.zeros(count, np.int32)
        moving[[k for k, _ in self.motions]] = 1
        poses.moving = wp.array(moving, dtype=wp.int32, device=self.device)
        for name, dtype in (("rotation", wp.mat33), ("offset", wp.vec3), ("velocity", wp.vec3)):
            setattr(poses, name, wp.zeros(count, dtype=dtype, device=self.device))
        poses.omega = wp.zeros(count, dtype=wp.vec3, device=self.device)
        poses.pivot = wp.zeros(count, dtype=wp.vec3, device=self.device)
        self.poses = poses
        self._host_pose = {
            name: np.zeros((count, 3, 3) if name == "rotation" else (count, 3), np.float32)
            for name in ("rotation", "offset", "velocity", "omega", "pivot")
        }

    def pose(self, k: int, time: float):
        """The float64 pose of solid k at ``time`` (:func:`~warp_erosion.model.sources.rigid_transform`)."""
        obj = dict(self.motions)[k]
        return rigid_transform(obj.config.motion, self.pivots[k], time)

    def upload_poses(self, time: float) -> None:
        host = self._host_pose
        for k, _ in self.motions:
            pose = self.pose(k, time)
            host["rotation"][k] = pose.rotation
            host["offset"][k] = pose.offset
            host["velocity"][k] = pose.velocity
            host["omega"][k] = pose.omega
            host["pivot"][k] = pose.pivot
        for name, values in host.items():
            getattr(self.poses, name).assign(values)

    # -- emission ---------------------------------------------------------------------------

    def due(self, time: float) -> bool:
        """Whether some emitter emits in the step starting at ``time``."""
        for sched, done in zip(self.schedules, self.layers, strict=True):
            if sched.interval == 0.0:
                if sched.active(time):
                    return True
            elif sched.layers_due(time) > done:
                return True
        return False

    def emit(self, ws) -> None:
        """Every due layer (or refill) of every emitter, in emitter order."""
        time = ws.time
        for k, sched in enumerate(self.schedules):
            if sched.interval == 0.0:
                if sched.active(time):
                    self._emit_layer(ws, k, np.zeros(3))
                    self.layers[k] += 1
                continue
            for layer in range(int(self.layers[k]), sched.layers_due(time)):
                due_at = sched.start + layer * sched.interval
                self._emit_layer(ws, k, sched.velocity * (time - due_at))
                self.layers[k] = layer + 1

    def _emit_layer(self, ws, k: int, shift: np.ndarray) -> None:
        state, device, n = ws.state, self.device, ws.particle_count
        sites = self.sites[k]
        count = len(sites)
        accept, rank = self.accept[:count], self.accept_rank[:count]
        shift = wp.vec3(*(float(v) for v in shift))
        velocity = wp.vec3(*(float(v) for v in self.schedules[k].velocity))
        wp.launch(k_sources.flag_inactive, n, [state.phase, self.flags], device=device)
        wp.utils.array_scan(self.flags, self.free_rank, inclusive=False)
        wp.launch(k_sources.list_free, n, [self.flags, self.free_rank, self.free_list], device=device)
        wp.launch(
            k_sources.test_sites,
            count,
            [ws.grid, state.struct, sites, shift, float(self.clearance[k] * self.spacing), accept],
            device=device,
        )
        wp.utils.array_scan(accept, rank, inclusive=False)
        wp.launch(
            k_sources.place_sites_kernel(ws.features.solids),
            count,
            [
                sites,
                shift,
                velocity,
                accept,
                rank,
                self.flags,
                self.free_rank,
                self.free_list,
                self.mass,
                float(self.rest_density),
                ws.model.gravity,
                wp.int64(self.id_base),
                self.counts,
                state.struct,
            ],
            device=device,
        )
        wp.launch(
            k_sources.count_emission,
            1,
            [accept, rank, self.flags, self.free_rank, self.mass, self.counts, self.masses],
            device=device,
        )

    def report(self, ws) -> None:
        """Warn (once per frame that dropped any) when emitters found no free slot."""
        dropped = int(self.counts.numpy()[k_sources.DROPPED])
        if dropped > self.reported:
            cap = ws.config.simulation.capacity or ws.particle_count
            log.warning(
                "[[emitter]]: no free particle slot for %d lattice sites by t = %.4g s (capacity %d "
                "slots, [simulation].capacity = %d): the emitters emit less than configured; raise "
                "[simulation].capacity or add a sink",
                dropped - self.reported,
                ws.time,
                ws.particle_count,
                cap if ws.config.simulation.capacity else 0,
            )
            self.reported = dropped

    # -- budget and checkpoints -------------------------------------------------------------

    def budget(self) -> dict:
        """Emitted and sunk particles and mass [kg] so far, and sites dropped for want of a slot."""
        counts, masses = self.counts.numpy(), self.masses.numpy()
        return {
            "emitted": float(masses[k_sources.EMITTED]),
            "sunk": float(masses[k_sources.SUNK]),
            "emitted_count": int(counts[k_sources.EMITTED]),
            "sunk_count": int(counts[k_sources.SUNK]),
            "dropped_count": int(counts[k_sources.DROPPED]),
        }

    def checkpoint(self) -> dict[str, np.ndarray]:
        return {
            "sources.layers": self.layers.copy(),
            "sources.counts": self.counts.numpy(),
            "sources.masses": self.masses.numpy(),
            "sources.reported": np.asarray(self.reported),
        }

    def apply(self, data) -> None:
        self.layers[:] = np.asarray(data["sources.layers"]).reshape(self.layers.shape)
        self.counts.assign(np.asarray(data["sources.counts"], np.int64))
        self.masses.assign(np.asarray(data["sources.masses"], np.float64))
        self.reported = int(np.asarray(data["sources.reported"]))


def sources_of(ws) -> Sources:
    """The workspace's :class:`Sources`, made on first use."""
    if ws.sources is None:
        ws.sources = Sources(ws)
    return ws.sources


def emission_due(ws) -> bool:
    return ws.sources is not None and ws.sources.due(ws.time)


def _sinks(ws) -> None:
    src = ws.sources
    ws.launch(
        "sinks",
        k_sources.retire_kernel(ws.features.solids),
        [src.sink_kinds, src.sink_a, src.sink_b, src.counts, src.masses, ws.state.struct],
    )


def _emit(ws) -> None:
    with ws.counted("emit"):
        ws.sources.emit(ws)


def _move_solids(ws) -> None:
    src = ws.sources
    src.upload_poses(ws.time + ws.dt)  # a step moves them to its end; set-up: to t
    ws.launch(
        "move_solids",
        k_motion.move_solid_samples,
        [src.poses, src.rest_positions, src.rest_normals, ws.state.struct],
    )


def _report(ws) -> None:
    with ws.counted("emission_report"):
        ws.sources.report(ws)


def _emit_reason(sim) -> str:
    parts = []
    for k, (e, sched) in enumerate(zip(sim.config.emitter, sim.workspace.sources.schedules, strict=True)):
        if sched.interval:
            rate = sched.sites * sim.workspace.sources.mass / sched.interval
            parts.append(
                f"[emitter][{k}] {e.shape}: {sched.sites} sites every {sched.interval:.3g} s "
                f"({sched.sites / sched.interval:.4g} particles/s, {rate:.4g} kg/s)"
            )
        else:
            parts.append(f"[emitter][{k}] box: {sched.sites} sites refilled every step")
    return "; ".join(parts) + " (sites within 0.5 spacing of a particle skipped); no CUDA graphs"


SINKS = PassSpec(
    "sinks",
    ("step",),
    "retire_in_sinks",
    lambda f: f.sinks,
    lambda sim: f"{len(sim.config.sink)} sink(s): fluid inside retired to inactive slots (mass budgeted)",
    _sinks,
    why_not=lambda sim: "no [[sink]]",
    prepare=sources_of,
)

EMIT = PassSpec(
    "emit",
    (("step", "emitting"),),
    "flag_inactive, test_sites, place_sites, count_emission",
    lambda f: f.emitters,
    _emit_reason,
    _emit,
    why_not=lambda sim: "no [[emitter]]",
    prepare=sources_of,
)

EMISSION_REPORT = PassSpec(
    "emission_report",
    ("frame end",),
    "(budget read-back)",
    lambda f: f.emitters,
    lambda sim: "warns when the emitters ran out of free slots ([simulation].capacity)",
    _report,
    why_not=lambda sim: "no [[emitter]]",
    prepare=sources_of,
)

MOVE_SOLIDS = PassSpec(
    "move_solids",
    ("setup", "step"),
    "move_solid_samples",
    lambda f: f.moving,
    lambda sim: (
        f"{len(sim.workspace.sources.motions)} moving solid(s): samples, velocities and normals at "
        "the pose of the step's end; friction and erosion relative to the moving wall; no CUDA graphs"
    ),
    _move_solids,
    why_not=lambda sim: "no [solid.motion]",
    prepare=sources_of,
)
