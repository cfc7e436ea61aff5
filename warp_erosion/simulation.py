"""The SPH simulation: a step pipeline assembled from the scene, on any Warp device.

``Simulation.step()`` is the paper's Velocity Verlet step (§3) written as a list of passes.
Only the passes a scene needs are assembled: no surface tension → no surface-tension kernel,
no walls → no wall kernel, no solids → no boundary-volume kernel and no solid terms compiled
into the density and force kernels. :meth:`Simulation.plan` lists every pass with the reason
it runs or is left out (``python -m warp_erosion.run scene.toml --plan``).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import warp as wp

from .config import SceneError
from .kernels import boundary as k_boundary  # noqa: I001  (kernels import warp lazily-compiled modules)
from .kernels import density as k_density
from .kernels import diagnostics as k_diagnostics
from .kernels import forces as k_forces
from .kernels import integrate as k_integrate
from .scene import Scene
from .state import FLUID, SOLID, ParticleState
from .timestep import StepLimits, sound_speed, step_limits

log = logging.getLogger(__name__)

__all__ = ["Pass", "Simulation", "SimulationBlowUp", "resolve_device"]


class SimulationBlowUp(RuntimeError):
    """The simulation became invalid (non-finite values or runaway speed).

    Attributes: ``step``, ``time`` [s], ``particle`` (its id), ``quantity`` (what went wrong).
    """

    def __init__(self, message: str, *, step: int, time: float, particle: int, quantity: str):
        super().__init__(message)
        self.step = step
        self.time = time
        self.particle = particle
        self.quantity = quantity


@dataclass(frozen=True)
class Pass:
    """One pass of the pipeline: ``stage`` is "setup", "step" or "check"."""

    name: str
    stage: str
    kernel: str
    enabled: bool
    reason: str


def resolve_device(device: str | None) -> str:
    """``"auto"``/None → ``"cuda"`` when a CUDA device is present, else ``"cpu"``."""
    if device in (None, "auto"):
        return "cuda" if wp.is_cuda_available() else "cpu"
    if device == "cuda" or device.startswith("cuda:"):
        if not wp.is_cuda_available():
            raise SceneError(f"device {device!r}: no CUDA device is available here; use cpu or auto")
        return device
    if device == "cpu":
        return device
    raise SceneError(f"device {device!r}: expected cpu, cuda, cuda:N or auto")


def _grid_dims(lower, upper, h: float, count: int) -> tuple[int, int, int]:
    # Cells of size h over the domain, capped so that the hash table stays ~O(particles).
    cap = max(8, min(128, int(round(2.0 * count ** (1.0 / 3.0))) + 1))
    return tuple(int(min(cap, max(1, math.ceil((hi - lo) / h)))) for lo, hi in zip(lower, upper, strict=True))


class Simulation:
    """An SPH simulation of a :class:`~warp_erosion.scene.Scene` on a Warp device.

    Args:
        scene: what to simulate.
        device: ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or ``"auto"`` (CUDA when present).

    Attributes:
        state: the :class:`~warp_erosion.state.ParticleState` (device arrays).
        time: simulated time [s]. ``step_count``: steps taken. ``frame``: frames completed.
        dt: the time step [s]; ``steps_per_frame`` of them make one output frame.
        launch_counts: kernel launches per pass name since creation (a ``Counter``).
    """

    def __init__(self, scene: Scene, device: str | None = "auto"):
        self.scene = scene
        self.config = scene.config
        self.device = wp.get_device(resolve_device(device))
        cfg = self.config
        fluid = cfg.fluid
        self.smoothing_length = fluid.smoothing_length
        self.state = ParticleState(scene.particles, self.device)
        self.particle_count = self.state.particle_count
        self.has_solids = bool(np.any(scene.particles.phase == SOLID))
        self.has_viscosity = fluid.viscosity > 0.0 or self.has_solids
        self.has_surface_tension = fluid.surface_tension > 0.0
        self.has_walls = cfg.domain.walls != "none"
        self.gravity = wp.vec3(*cfg.simulation.gravity)
        if fluid.eos == "tait":
            c = fluid.sound_speed
            self._eos_a, self._eos_b = fluid.rest_density * c * c / 7.0, 0.0
        else:
            self._eos_a, self._eos_b = fluid.stiffness, fluid.rest_pressure
        self.sound_speed = sound_speed(fluid.eos, fluid.sound_speed, fluid.stiffness)
        self.boundary_viscosity = fluid.viscosity
        self.time = 0.0
        self.step_count = 0
        self.frame = 0
        self.frame_dt = 1.0 / cfg.simulation.fps
        self.launch_counts: Counter[str] = Counter()
        self.check_interval = 10
        self._choose_time_step()
        self.grid = wp.HashGrid(
            *_grid_dims(cfg.domain.lower, cfg.domain.upper, self.smoothing_length, self.particle_count),
            device=self.device,
        )
        self._density_kernel = k_density.density_pressure_kernel(
            fluid.eos, fluid.clamp_negative_pressure, self.has_solids, cfg.domain.walls
        )
        self._forces_kernel = k_forces.fluid_forces_kernel(
            self.has_viscosity, self.has_solids, cfg.domain.walls, fluid.artificial_viscosity > 0.0
        )
        self._lower = wp.vec3(*cfg.domain.lower)
        self._upper = wp.vec3(*cfg.domain.upper)
        self._walls_kernel = (
            k_boundary.collide_walls_kernel(cfg.domain.walls == "floor") if self.has_walls else None
        )
        self._speed = wp.zeros(1, dtype=float, device=self.device)
        self._non_finite = wp.zeros(1, dtype=wp.int32, device=self.device)
        self._initialise()

    # ---------------------------------------------------------------------------------------
    # Assembly
    # ---------------------------------------------------------------------------------------

    def plan(self) -> list[Pass]:
        """Every pass the pipeline knows, whether this scene runs it, and why."""
        f = self.config.fluid
        walls = self.config.domain.walls
        return [
            Pass(
                "boundary_volume",
                "setup",
                "compute_boundary_mass",
                self.has_solids,
                "solid samples present: Akinci boundary volumes"
                if self.has_solids
                else "no solid samples in the scene",
            ),
            Pass(
                "integrate_positions",
                "step",
                "integrate_positions",
                True,
                "Velocity Verlet: x' = x + v dt + a dt²/2",
            ),
            Pass(
                "walls",
                "step",
                "collide_walls",
                self.has_walls,
                f'[domain].walls = "{walls}": wall density/pressure in the density and force '
                f"kernels, projection with restitution {self.config.domain.restitution}"
                if self.has_walls
                else '[domain].walls = "none"',
            ),
            Pass(
                "neighbour_grid",
                "step",
                "HashGrid.build",
                True,
                f"hash grid, cell size h = {self.smoothing_length:g} m",
            ),
            Pass(
                "density_pressure",
                "step",
                "compute_density_pressure",
                True,
                f"poly6 density, {f.eos} EOS"
                + (", p clamped ≥ 0" if f.clamp_negative_pressure else "")
                + (", with solid boundary mass" if self.has_solids else ""),
            ),
            Pass(
                "fluid_forces",
                "step",
                "compute_fluid_forces",
                True,
                "pressure (spiky) + gravity"
                + (
                    f" + viscosity μ = {f.viscosity:g} Pa·s"
                    if self.has_viscosity
                    else " (viscosity compiled out: [fluid].viscosity = 0)"
                )
                + (" + solid pressure/friction" if self.has_solids else ""),
            ),
            Pass(
                "surface_tension",
                "step",
                "add_surface_tension",
                self.has_surface_tension,
                f"colour field, σ = {f.surface_tension:g} N/m"
                if self.has_surface_tension
                else "[fluid].surface_tension = 0",
            ),
            Pass(
                "integrate_velocities",
                "step",
                "integrate_velocities",
                True,
                "Velocity Verlet: v' = v + (a + a') dt/2",
            ),
            Pass(
                "stability_check",
                "check",
                "check_fluid_state",
                True,
                f"every {self.check_interval} steps and each frame: NaN/Inf, "
                f"speed > {self.config.simulation.max_speed:g} m/s",
            ),
        ]

    def _choose_time_step(self) -> None:
        sim = self.config.simulation
        fluid = self.config.fluid
        lower, upper = np.asarray(self.config.domain.lower), np.asarray(self.config.domain.upper)
        g = float(np.linalg.norm(sim.gravity))
        height = float(np.max(upper - lower))
        v0 = float(np.max(np.linalg.norm(self.scene.particles.velocities, axis=1), initial=0.0))
        v_est = max(v0, math.sqrt(2.0 * g * height))
        self.limits: StepLimits = step_limits(
            smoothing_length=self.smoothing_length,
            sound_speed=self.sound_speed,
            max_speed=v_est,
            max_acceleration=g,
            viscosity=fluid.viscosity,
            rest_density=fluid.rest_density,
            surface_tension=fluid.surface_tension,
        )
        bound, limit_name = self.limits.bound(sim.cfl)
        self.dt_bound, self.dt_limit = bound, limit_name
        if sim.time_step == "auto":
            target = bound
        else:
            target = float(sim.time_step)
            if target > bound * (1 + 1e-9):
                msg = (
                    f"[simulation].time_step = {target:g} s exceeds the stable bound "
                    f"{bound:.3g} s set by the {limit_name} limit"
                )
                if sim.strict:
                    raise SceneError(msg + " ([simulation].strict = true)")
                log.warning("%s; the run may blow up", msg)
        self.steps_per_frame = max(1, math.ceil(self.frame_dt / target - 1e-9))
        self.dt = self.frame_dt / self.steps_per_frame

    # ---------------------------------------------------------------------------------------
    # Passes
    # ---------------------------------------------------------------------------------------

    def _launch(self, name: str, kernel, inputs: list, dim: int | None = None) -> None:
        self.launch_counts[name] += 1
        wp.launch(kernel, dim=self.particle_count if dim is None else dim, inputs=inputs, device=self.device)

    def _build_grid(self) -> None:
        self.launch_counts["neighbour_grid"] += 1
        self.grid.build(self.state.positions, self.smoothing_length)

    def _compute_boundary_volume(self) -> None:
        if not self.has_solids:
            return
        s = self.state
        self._launch(
            "boundary_volume",
            k_boundary.compute_boundary_mass,
            [
                self.grid.id,
                self.smoothing_length,
                self.config.fluid.rest_density,
                s.positions,
                s.phase,
                s.boundary_mass,
            ],
        )

    def _compute_density_pressure(self) -> None:
        s = self.state
        self._launch(
            "density_pressure",
            self._density_kernel,
            [
                self.grid.id,
                self.smoothing_length,
                self.config.fluid.rest_density,
                self._eos_a,
                self._eos_b,
                s.mass,
                s.boundary_mass,
                self._lower,
                self._upper,
                s.positions,
                s.phase,
                s.density,
                s.pressure,
            ],
        )

    def _compute_accelerations(self, out: wp.array, dt: float) -> None:
        s = self.state
        f = self.config.fluid
        self._launch(
            "fluid_forces",
            self._forces_kernel,
            [
                self.grid.id,
                self.smoothing_length,
                f.rest_density,
                f.viscosity,
                f.artificial_viscosity,
                self.sound_speed,
                self.boundary_viscosity,
                self.gravity,
                dt,
                s.mass,
                s.boundary_mass,
                self._lower,
                self._upper,
                s.positions,
                s.velocities,
                s.accelerations,
                s.phase,
                s.density,
                s.pressure,
                out,
            ],
        )
        if self.has_surface_tension:
            self._launch(
                "surface_tension",
                k_forces.add_surface_tension,
                [
                    self.grid.id,
                    self.smoothing_length,
                    f.surface_tension,
                    f.surface_threshold / self.smoothing_length,
                    s.mass,
                    s.positions,
                    s.phase,
                    s.density,
                    out,
                ],
            )

    def _collide_walls(self) -> None:
        if self._walls_kernel is None:
            return
        d = self.config.domain
        s = self.state
        self._launch(
            "walls",
            self._walls_kernel,
            [wp.vec3(*d.lower), wp.vec3(*d.upper), d.restitution, s.phase, s.positions, s.velocities],
        )

    def _initialise(self) -> None:
        # a at t = 0, so that the first Verlet step has its a·dt²/2 term.
        if self.particle_count == 0:
            return
        self._build_grid()
        self._compute_boundary_volume()
        self._compute_density_pressure()
        self._compute_accelerations(self.state.accelerations, 0.0)

    # ---------------------------------------------------------------------------------------
    # Stepping
    # ---------------------------------------------------------------------------------------

    def step(self) -> None:
        """Advance one Velocity Verlet step of ``dt`` seconds (paper §3)."""
        if self.particle_count:
            s = self.state
            dt = self.dt
            self._launch(
                "integrate_positions",
                k_integrate.integrate_positions,
                [dt, s.phase, s.velocities, s.accelerations, s.positions],
            )
            self._collide_walls()
            self._build_grid()
            self._compute_density_pressure()
            self._compute_accelerations(s.accelerations_new, dt)
            self._launch(
                "integrate_velocities",
                k_integrate.integrate_velocities,
                [dt, s.phase, s.accelerations_new, s.velocities, s.accelerations],
            )
        self.step_count += 1
        self.time += self.dt
        if self.step_count % self.check_interval == 0:
            self.check_stability()

    def advance_frame(self) -> None:
        """Advance one output frame (``steps_per_frame`` steps), then check stability."""
        for _ in range(self.steps_per_frame):
            self.step()
        self.frame += 1
        self.time = self.frame * self.frame_dt  # no drift from summing dt
        self.check_stability()

    def run(
        self,
        frames: int | None = None,
        seconds: float | None = None,
        on_frame: Callable[[Simulation], None] | None = None,
    ) -> None:
        """Advance ``frames`` frames (default: the scene's ``[simulation].frames``) or
        ``seconds`` of simulated time (rounded up to whole frames); ``on_frame(sim)`` is called
        after each completed, checked frame."""
        if frames is not None and seconds is not None:
            raise ValueError("run(): give frames or seconds, not both")
        if seconds is not None:
            if not seconds > 0:
                raise ValueError(f"run(seconds={seconds!r}): expected a positive duration")
            frames = math.ceil(seconds / self.frame_dt - 1e-9)
        if frames is None:
            frames = self.config.simulation.frames
        if isinstance(frames, bool) or not isinstance(frames, int) or frames < 0:
            raise ValueError(f"run(frames={frames!r}): expected a non-negative integer")
        for _ in range(frames):
            self.advance_frame()
            if on_frame is not None:
                on_frame(self)

    def check_stability(self) -> None:
        """Raise :class:`SimulationBlowUp` if any fluid value is non-finite or too fast."""
        if self.particle_count == 0:
            return
        s = self.state
        self._speed.zero_()
        self._non_finite.zero_()
        self._launch(
            "stability_check",
            k_diagnostics.check_fluid_state,
            [s.phase, s.positions, s.velocities, s.density, self._speed, self._non_finite],
        )
        non_finite = int(self._non_finite.numpy()[0])
        speed = float(self._speed.numpy()[0])
        limit = self.config.simulation.max_speed
        self.max_speed = speed
        if non_finite == 0 and speed <= limit:
            return
        h = s.numpy(("positions", "velocities", "density", "phase", "ids"))
        fluid = h["phase"] == FLUID
        if non_finite:
            for name in ("velocities", "positions", "density"):
                a = h[name].reshape(len(fluid), -1)
                bad = fluid & ~np.all(np.isfinite(a), axis=1)
                if bad.any():
                    i = int(np.argmax(bad))
                    quantity = "non-finite " + {"velocities": "velocity", "positions": "position"}.get(
                        name, name
                    )
                    detail = f"{non_finite} fluid particles have non-finite values"
                    break
        else:
            speeds = np.where(fluid, np.linalg.norm(h["velocities"], axis=1), -1.0)
            i = int(np.argmax(speeds))
            quantity = "speed"
            detail = f"speed {speeds[i]:.4g} m/s exceeds [simulation].max_speed = {limit:g} m/s"
        pid = int(h["ids"][i])
        where = np.round(h["positions"][i].astype(np.float64), 4).tolist()
        raise SimulationBlowUp(
            f"simulation blew up at step {self.step_count} (t = {self.time:.5g} s): particle "
            f"{pid} ({quantity}, at {where}); {detail}. Try a smaller [simulation].time_step "
            f"(now {self.dt:.3g} s; stable bound {self.dt_bound:.3g} s), or more viscosity.",
            step=self.step_count,
            time=self.time,
            particle=pid,
            quantity=quantity,
        )

    # ---------------------------------------------------------------------------------------
    # Reading the state
    # ---------------------------------------------------------------------------------------

    def _select(self, name: str, phase: int | None) -> np.ndarray:
        values = getattr(self.state, name).numpy()
        if phase is None:
            return values
        return values[self.state.phase.numpy() == phase]

    def positions(self, phase: int | None = FLUID) -> np.ndarray:
        """Positions [m], (N, 3) float32, of the particles in ``phase`` (None: all)."""
        return self._select("positions", phase)

    def velocities(self, phase: int | None = FLUID) -> np.ndarray:
        """Velocities [m/s], (N, 3) float32."""
        return self._select("velocities", phase)

    def density(self, phase: int | None = FLUID) -> np.ndarray:
        """SPH density [kg/m³], (N,) float32 (fluid only)."""
        return self._select("density", phase)

    def pressure(self, phase: int | None = FLUID) -> np.ndarray:
        """Pressure [Pa], (N,) float32 (fluid only)."""
        return self._select("pressure", phase)

    def __repr__(self) -> str:
        return (
            f"Simulation({self.scene.name!r}, {self.particle_count} particles, "
            f"device={self.device}, dt={self.dt:.3g} s, t={self.time:.4g} s)"
        )
