"""The SPH simulation: a step pipeline assembled from the scene, on any Warp device.

``Simulation.step()`` is the paper's Velocity Verlet step (§3) written as a list of passes.
Only the passes a scene needs are assembled: no surface tension → no surface-tension kernel,
no walls → no wall projection or ghost images compiled in, no solids → no boundary-volume kernel
and no solid terms compiled into the force kernel (the density kernel reads each neighbour's lent
mass, which is Ψ_b for a solid sample), no erodible object → no erosion kernel.
:meth:`Simulation.plan` lists every pass with the reason it runs or is left out
(``python -m warp_erosion.run scene.toml --plan``).
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..config import SceneError
from ..device import resolve_device
from ..kernels import boundary as k_boundary
from ..kernels import density as k_density
from ..kernels import diagnostics as k_diagnostics
from ..kernels import erosion as k_erosion
from ..kernels import forces as k_forces
from ..kernels import integrate as k_integrate
from ..kernels import reorder as k_reorder
from ..model.state import FLUID, SOLID, ParticleState
from ..neighbours import NeighbourGrid
from ..plan import Pass, pipeline_plan
from ..scene import Scene
from .blowup import SimulationBlowUp, blow_up
from .timestep import StepLimits, sound_speed, step_limits

log = logging.getLogger(__name__)

__all__ = ["MassBudget", "Simulation", "SimulationBlowUp"]


@dataclass(frozen=True)
class MassBudget:
    """Where the mass is [kg], summed in float64 from the float32 particle masses.

    ``fluid``: fluid particles (eroded samples included once detached). ``solid``: samples
    still attached, each with its whole mass. ``intact``: the solid mass not yet eroded
    (Σ remaining·m); ``solid - intact`` is loosened material that leaves with its sample when
    the sample detaches. ``fluid + solid`` is conserved exactly through detachment.
    """

    fluid: float
    solid: float
    intact: float
    detached: int

    @property
    def total(self) -> float:
        return self.fluid + self.solid


def _particle_arrays(state: ParticleState, copy: bool = False) -> k_reorder.ParticleArrays:
    """The persistent arrays of ``state`` in one struct (with ``copy``: new arrays like them)."""
    arrays = k_reorder.ParticleArrays()
    for name in ParticleState.PERSISTENT:
        array = getattr(state, name)
        setattr(arrays, name, wp.empty_like(array) if copy else array)
    return arrays


def default_list_capacity(smoothing_ratio: float) -> int:
    """Neighbour-list entries per particle: 1.5 × the lattice sites within h of a particle,
    (4/3)π (h/spacing)³ (about 34 at h = 2 spacings: capacity 56), rounded up to a multiple of 8,
    at least 32. A fluid compressed or crowded by solid samples beyond that is searched again."""
    sites = 4.0 / 3.0 * math.pi * float(smoothing_ratio) ** 3
    return max(32, 8 * math.ceil(1.5 * sites / 8.0))


class Simulation:
    """An SPH simulation of a :class:`~warp_erosion.scene.Scene` on a Warp device.

    Args:
        scene: what to simulate.
        device: ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or ``"auto"`` (CUDA when present).
        cell_ratio: edge of the neighbour grid's cells over h. Any value gives the same
            neighbours; smaller cells trim the candidates a query tests (the rows of cells are
            cut to the query sphere) at the price of more rows per query. Default: the
            faster where measured (docs/performance.md), h/2 on CUDA and h on the CPU.
        list_capacity: neighbours the density pass lists per particle for the force pass
            (4 bytes each); a particle with more is searched for again. 0 lists none. Default:
            :func:`default_list_capacity` of the scene's smoothing ratio (56 at h = 2 spacings).

    Attributes:
        state: the :class:`~warp_erosion.state.ParticleState` (device arrays).
        time: simulated time [s]. ``step_count``: steps taken. ``frame``: frames completed.
        dt: the current time step [s]; ``steps_per_frame`` of them make one output frame.
            With ``[simulation].time_step = "auto"`` both are chosen anew each frame from the
            stability limits at the current maximum speed and acceleration.
        dt_bound, dt_limit: the stable step [s] and the name of the limit that sets it.
        launch_counts: kernel launches per pass name since creation (a ``Counter``).
        max_speed, max_acceleration: fluid maxima [m/s], [m/s²] at the last check.
    """

    def __init__(
        self,
        scene: Scene,
        device: str | None = "auto",
        *,
        cell_ratio: float | None = None,
        list_capacity: int | None = None,
        strict: bool | None = None,
    ):
        self.scene = scene
        self.strict = scene.config.simulation.strict if strict is None else bool(strict)
        """Refuse a fixed time step above the stability bound instead of warning (default: the
        scene's ``[simulation].strict``). A run option: the scene, and so the checkpoint
        fingerprint, is the same either way."""
        self.config = scene.config
        self.device = wp.get_device(resolve_device(device))
        cfg = self.config
        fluid = cfg.fluid
        self.smoothing_length = fluid.smoothing_length
        self.state = ParticleState(scene.particles, self.device)
        self.particle_count = self.state.particle_count
        self.has_solids = bool(np.any(scene.particles.phase == SOLID))
        self.has_erosion = any(obj.erodible for obj in scene.solids)
        self.has_viscosity = fluid.viscosity > 0.0 or self.has_solids
        self.has_artificial_viscosity = fluid.artificial_viscosity > 0.0
        self.has_surface_tension = fluid.surface_tension > 0.0
        self.has_xsph = fluid.xsph > 0.0
        self.has_walls = cfg.domain.walls != "none"
        self.adaptive = cfg.simulation.time_step == "auto"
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
        self._pass_seconds: Counter[str] | None = None  # set while profile_passes() runs
        self.check_interval = 10
        self.detached_count = 0
        self._warned_limits: set[str] = set()
        self._lower = wp.vec3(*cfg.domain.lower)
        self._upper = wp.vec3(*cfg.domain.upper)
        self.neighbours = NeighbourGrid(
            cfg.domain.lower,
            cfg.domain.upper,
            (cell_ratio or (0.5 if self.device.is_cuda else 1.0)) * self.smoothing_length,
            self.particle_count,
            self.device,
        )
        """The neighbour grid (cells of ``cell_ratio`` × h), rebuilt every step."""
        self.grid = self.neighbours.grid
        self._density_kernel = k_density.density_pressure_kernel(
            fluid.eos, fluid.clamp_negative_pressure, cfg.domain.walls
        )
        self._forces_kernel = k_forces.fluid_forces_kernel(
            self.has_viscosity, self.has_solids, cfg.domain.walls, self.has_artificial_viscosity
        )
        self._positions_kernel = k_integrate.integrate_positions_kernel(self.has_xsph, cfg.domain.walls)
        rates = [obj.config.erosion_rate for obj in scene.solids] or [0.0]
        self._erosion_rate = wp.array(np.asarray(rates, np.float32), dtype=float, device=self.device)
        akinci = [int(obj.config.sampling == "surface") for obj in scene.solids] or [0]
        self._akinci = wp.array(np.asarray(akinci, np.int32), dtype=wp.int32, device=self.device)
        self._extremes = wp.zeros(2, dtype=float, device=self.device)
        self._non_finite = wp.zeros(1, dtype=wp.int32, device=self.device)
        pinned = self.device.is_cuda
        self._extremes_host = wp.zeros(2, dtype=float, device="cpu", pinned=pinned)
        self._non_finite_host = wp.zeros(1, dtype=wp.int32, device="cpu", pinned=pinned)
        self._detached = wp.zeros(1, dtype=wp.int32, device=self.device)
        v0 = np.linalg.norm(scene.particles.velocities, axis=1)
        self.max_speed = float(v0.max(initial=0.0))
        self.max_acceleration = float(np.linalg.norm(cfg.simulation.gravity))
        self._choose_time_step(initial=True)
        self.reorder = True
        """Gather the particle arrays into cell order at the start of every frame."""
        self.use_graph = self.device.is_cuda and wp.is_mempool_enabled(self.device)
        """Replay each frame's steps as a captured CUDA graph (CUDA only)."""
        self._graph = None
        self._graph_dt = None
        self._reorder_graph = None
        self._reorder_counts: Counter[str] = Counter()
        self._graph_block = 1
        self.erosion_interval = 4
        """Steps between applications of the erosion law (each over the time since the last):
        erosion is slow next to a time step (a sample wears away over tens of milliseconds at
        least), and the erosion pass costs about a force pass in a finely sampled solid. Each
        frame starts a new interval and ends with the rest applied, so every frame erodes over
        exactly its duration, on the plain and the graph path alike. 1 applies it every step."""
        self._erosion_pending = 0
        self._graph_counts: Counter[str] = Counter()
        n = self.particle_count
        # The density and force loops' inputs, packed in the grid's slot order each step.
        self._points = wp.zeros(n, dtype=wp.vec4, device=self.device)
        self._motion = wp.zeros(n, dtype=wp.vec4, device=self.device)
        self._terms = wp.zeros(n, dtype=wp.vec2, device=self.device)
        if list_capacity is None:
            list_capacity = default_list_capacity(fluid.smoothing_ratio)
        self.list_capacity = max(0, int(list_capacity))
        self._neighbour_list = wp.zeros(self.list_capacity * n, dtype=wp.int32, device=self.device)
        self._neighbour_count = wp.zeros(n, dtype=wp.int32, device=self.device)
        # The persistent arrays, and a second set that reordering gathers into and copies back.
        self._arrays = _particle_arrays(self.state)
        self._arrays_sorted = _particle_arrays(self.state, copy=True)
        self._initialise()

    # ---------------------------------------------------------------------------------------
    # Assembly
    # ---------------------------------------------------------------------------------------

    def plan(self) -> list[Pass]:
        """Every pass the pipeline knows, whether this scene runs it, and why."""
        return pipeline_plan(self)

    def _choose_time_step(self, initial: bool = False) -> None:
        sim = self.config.simulation
        fluid = self.config.fluid
        v_est = self.max_speed
        if initial:
            # Before anything moves, assume the fastest fall the domain allows.
            extent = np.subtract(self.config.domain.upper, self.config.domain.lower)
            g = float(np.linalg.norm(sim.gravity))
            v_est = max(v_est, math.sqrt(2.0 * g * float(np.max(extent))))
        self.limits: StepLimits = step_limits(
            smoothing_length=self.smoothing_length,
            sound_speed=self.sound_speed,
            max_speed=v_est,
            max_acceleration=self.max_acceleration,
            viscosity=fluid.viscosity,
            rest_density=fluid.rest_density,
            surface_tension=fluid.surface_tension,
        )
        bound, limit_name = self.limits.bound(sim.cfl)
        self.dt_bound, self.dt_limit = bound, limit_name
        if self.adaptive:
            target = bound
        else:
            target = float(sim.time_step)
            if target > bound * (1 + 1e-9) and limit_name not in self._warned_limits:
                msg = (
                    f"[simulation].time_step = {target:g} s exceeds the stable bound "
                    f"{bound:.3g} s set by the {limit_name} limit"
                    + ("" if initial else f" at t = {self.time:.4g} s")
                )
                if self.strict:
                    source = "[simulation].strict = true" if sim.strict else "strict run: --strict"
                    raise SceneError(f"{msg} ({source})")
                log.warning("%s; the run may blow up", msg)
                self._warned_limits.add(limit_name)
        self.steps_per_frame = max(1, math.ceil(self.frame_dt / target - 1e-9))
        self.dt = self.frame_dt / self.steps_per_frame

    # ---------------------------------------------------------------------------------------
    # Passes
    # ---------------------------------------------------------------------------------------

    def _launch(self, name: str, kernel, inputs: list, dim: int | None = None, block_dim: int = 0) -> None:
        """Launch over ``dim`` threads (default: one per particle); with ``block_dim`` > 0 as a
        tiled launch over enough blocks of that size to cover them."""
        self.launch_counts[name] += 1
        start = self._profile_start()
        n = self.particle_count if dim is None else dim
        if block_dim > 0:
            blocks = (n + block_dim - 1) // block_dim
            wp.launch_tiled(kernel, dim=[blocks], inputs=inputs, block_dim=block_dim, device=self.device)
        else:
            wp.launch(kernel, dim=n, inputs=inputs, device=self.device)
        self._profile_stop(name, start)

    def _build_grid(self, assigned: bool = False) -> None:
        """Sort the particles into the neighbour grid's cells; ``assigned``: the Verlet
        position kernel has assigned the cells already."""
        self.launch_counts["neighbour_grid"] += 1
        start = self._profile_start()
        if assigned:
            self.neighbours.sort(self.particle_count)
        else:
            self.neighbours.build(self.state.positions)
        self._profile_stop("neighbour_grid", start)

    def _gather(self, dt: float) -> None:
        s = self.state
        self._launch(
            "gather",
            k_density.gather_sorted_particles,
            [
                self.grid,
                dt,
                s.mass,
                s.boundary_mass,
                s.positions,
                s.velocities,
                s.accelerations,
                s.phase,
                self._points,
                self._motion,
            ],
        )

    def _profile_start(self) -> float | None:
        if self._pass_seconds is None:
            return None
        wp.synchronize_device(self.device)
        return time.perf_counter()

    def _profile_stop(self, name: str, start: float | None) -> None:
        if start is not None:
            wp.synchronize_device(self.device)
            self._pass_seconds[name] += time.perf_counter() - start

    def profile_passes(self, steps: int = 10) -> dict[str, float]:
        """Milliseconds per step spent in each pass over ``steps`` plain steps, each pass timed
        alone (the device is synchronised around it, so the sum exceeds a normal step's time,
        most on CUDA where launches overlap). For finding where a step's time goes."""
        self._pass_seconds = Counter()
        try:
            for _ in range(steps):
                self.step()
            return {k: 1e3 * v / steps for k, v in sorted(self._pass_seconds.items(), key=lambda kv: -kv[1])}
        finally:
            self._pass_seconds = None

    def _compute_boundary_volume(self) -> None:
        s = self.state
        self._launch(
            "boundary_volume",
            k_boundary.compute_boundary_mass,
            [
                self.grid,
                self.smoothing_length,
                self.config.fluid.rest_density,
                self._akinci,
                s.mass,
                s.positions,
                s.phase,
                s.object_id,
                s.boundary_mass,
            ],
        )

    def _compute_density_pressure(self) -> None:
        s = self.state
        self._launch(
            "density_pressure",
            self._density_kernel,
            [
                self.grid,
                self.smoothing_length,
                self.config.fluid.rest_density,
                self._eos_a,
                self._eos_b,
                self._lower,
                self._upper,
                self._points,
                self._motion,
                s.density,
                s.pressure,
                self._terms,
                self._neighbour_list,
                self._neighbour_count,
            ],
        )

    def _compute_accelerations(self, out: wp.array, integrate_dt: float = 0.0) -> None:
        """a' into ``out``; with ``integrate_dt`` the force kernel also applies Verlet's
        velocity update (``out`` then holds a and becomes a')."""
        s = self.state
        f = self.config.fluid
        self._launch(
            "fluid_forces",
            self._forces_kernel,
            [
                self.grid,
                self.smoothing_length,
                f.rest_density,
                f.viscosity,
                f.artificial_viscosity,
                self.sound_speed,
                self.boundary_viscosity,
                self.gravity,
                self._lower,
                self._upper,
                self._points,
                self._motion,
                self._terms,
                self._neighbour_list,
                self._neighbour_count,
                integrate_dt,
                s.velocities,
                out,
            ],
        )
        if self.has_surface_tension:
            self._launch(
                "surface_tension",
                k_forces.add_surface_tension,
                [
                    self.grid,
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

    def _erode(self, dt: float) -> None:
        s = self.state
        self._launch(
            "erosion",
            k_erosion.erode_solid_samples,
            [
                self.grid,
                self.smoothing_length,
                dt,
                self.config.fluid.viscosity,
                self._erosion_rate,
                s.critical_stress,
                s.mass,
                s.positions,
                s.velocities,
                s.phase,
                s.density,
                s.normals,
                s.object_id,
                s.exposed,
                s.remaining,
                s.shear_stress,
                s.fluid_velocity,
            ],
        )

    def _flush_erosion(self) -> None:
        """Apply the erosion of the steps since the last application (end of a frame)."""
        if self._erosion_pending and self.particle_count:
            self._erode(self._erosion_pending * self.dt)
        self._erosion_pending = 0

    def _mark_exposed(self) -> None:
        s = self.state
        self._launch(
            "exposure",
            k_erosion.mark_exposed_samples,
            [self.grid, self.smoothing_length, s.positions, s.phase, s.depth, s.exposed],
        )

    def _detach(self) -> int:
        """Turn used-up solid samples into fluid; returns how many detached."""
        s = self.state
        self._detached.zero_()
        self._launch(
            "detach",
            k_erosion.detach_eroded_samples,
            [s.remaining, s.fluid_velocity, s.phase, s.velocities, s.accelerations, self._detached],
        )
        count = int(self._detached.numpy()[0])
        if count:
            # The grid still holds the current positions; only phases changed.
            self.detached_count += count
            self._compute_boundary_volume()
            self._gather(0.0)
            self._compute_density_pressure()
        self._mark_exposed()
        return count

    def _initialise(self) -> None:
        # a at t = 0, so that the first Verlet step has its a·dt²/2 term.
        if self.particle_count == 0:
            return
        self._build_grid()
        if self.has_solids:
            self._compute_boundary_volume()
        if self.has_erosion:
            self._mark_exposed()
        self._gather(0.0)
        self._compute_density_pressure()
        self._compute_accelerations(self.state.accelerations)

    # ---------------------------------------------------------------------------------------
    # Stepping
    # ---------------------------------------------------------------------------------------

    def _step_kernels(self, dt: float, erosion_dt: float = 0.0) -> None:
        """The launches of one Velocity Verlet step (paper §3), in order; with ``erosion_dt``
        > 0 the step ends with the erosion law applied over that much time."""
        s = self.state
        if self.has_xsph:
            # The grid and densities are those of the current positions (end of last step).
            self._launch(
                "xsph",
                k_integrate.compute_xsph_velocity,
                [
                    self.grid,
                    self.smoothing_length,
                    self.config.fluid.xsph,
                    s.mass,
                    s.positions,
                    s.velocities,
                    s.phase,
                    s.density,
                    s.xsph_velocity,
                ],
            )
        # Positions, walls and the grid's cell keys in one pass, then the grid's sort.
        g = self.neighbours
        g.begin()
        self._launch(
            "integrate_positions",
            self._positions_kernel,
            [
                dt,
                self._lower,
                self._upper,
                self.config.domain.restitution,
                self.grid,
                s.phase,
                s.accelerations,
                s.xsph_velocity,
                s.positions,
                s.velocities,
                g.keys,
                g.ranks,
                g.cell_counts,
            ],
        )
        self._build_grid(assigned=True)
        self._gather(dt)
        self._compute_density_pressure()
        if self.has_surface_tension:
            # The surface-tension pass adds to a' before the velocities can be updated.
            self._compute_accelerations(s.accelerations_new)
            self._launch(
                "integrate_velocities",
                k_integrate.integrate_velocities,
                [dt, s.phase, s.accelerations_new, s.velocities, s.accelerations],
            )
        else:
            self._compute_accelerations(s.accelerations, integrate_dt=dt)
        if erosion_dt > 0.0:
            self._erode(erosion_dt)

    def step(self) -> None:
        """Advance one Velocity Verlet step of ``dt`` seconds (paper §3)."""
        erosion_dt = 0.0
        if self.has_erosion:
            self._erosion_pending += 1
            if self._erosion_pending >= self.erosion_interval:
                erosion_dt = self._erosion_pending * self.dt
                self._erosion_pending = 0
        if self.particle_count:
            self._step_kernels(self.dt, erosion_dt)
        self.step_count += 1
        self.time += self.dt
        if self.step_count % self.check_interval == 0:
            self.check_stability()

    def _replay_steps(self, count: int) -> None:
        """``count`` steps as replays of one captured CUDA graph (recaptured when dt changes).

        The stability check reads back to the host, which a graph cannot; with graphs it runs
        once per frame, and the NaN-safe kernels keep a particle that goes bad mid-frame from
        spreading, so the check still names it.
        """
        # With erosion a graph holds one erosion interval: its steps, the law applied at the end.
        block = self.erosion_interval if self.has_erosion else 1
        if self.has_erosion and (self._erosion_pending != 0 or count < block or block == 1):
            for _ in range(count):  # no whole interval to replay: the plain path
                self.step()
            return
        if self._graph is None or self._graph_dt != self.dt or self._graph_block != block:
            before = Counter(self.launch_counts)
            with wp.ScopedCapture(device=self.device) as capture:
                for k in range(block):
                    erosion_dt = block * self.dt if self.has_erosion and k == block - 1 else 0.0
                    self._step_kernels(self.dt, erosion_dt)
            self._graph, self._graph_dt, self._graph_block = capture.graph, self.dt, block
            self._graph_counts = self.launch_counts - before
            self.launch_counts = before  # capturing ran nothing
        for _ in range(count // block):
            wp.capture_launch(self._graph)
            self.launch_counts.update(self._graph_counts)
            self.step_count += block
            self.time += block * self.dt
        for _ in range(count % block):
            self.step()

    def reorder_particles(self) -> None:
        """Gather every particle array into the neighbour grid's cell order (then rebuild the grid).

        Neighbours in space become neighbours in memory, so the neighbour loops read close
        addresses. Ids travel with their particles; nothing else observes the order. The data
        is copied back into the same arrays, so captured graphs stay valid.
        """
        if self.particle_count == 0:
            return
        if self.use_graph:
            # Its ten launches are one graph launch on CUDA: the arrays never move.
            if self._reorder_graph is None:
                before = Counter(self.launch_counts)
                with wp.ScopedCapture(device=self.device) as capture:
                    self._reorder_launches()
                self._reorder_graph = capture.graph
                self._reorder_counts = self.launch_counts - before
                self.launch_counts = before  # capturing ran nothing
            wp.capture_launch(self._reorder_graph)
            self.launch_counts.update(self._reorder_counts)
        else:
            self._reorder_launches()

    def _reorder_launches(self) -> None:
        self.launch_counts["reorder"] += 1
        # The grid's order stays untouched until the rebuild below: the gather reads it directly.
        wp.launch(
            k_reorder.gather_particles,
            self.particle_count,
            [self.neighbours.order, self._arrays, self._arrays_sorted],
            device=self.device,
        )
        wp.launch(
            k_reorder.copy_particles,
            self.particle_count,
            [self._arrays_sorted, self._arrays],
            device=self.device,
        )
        self._build_grid()

    def advance_steps(self, count: int) -> None:
        """Advance ``count`` steps of the current dt the way frames do (cell-order gather
        first, CUDA graph replay where enabled), then check stability. Frame bookkeeping is not
        touched: this is for benchmarks and scripted stepping between frames."""
        if self.reorder:
            self.reorder_particles()
        if self.use_graph and self.particle_count:
            self._replay_steps(count)
        else:
            for _ in range(count):
                self.step()
        if self.has_erosion:
            self._flush_erosion()
        self.check_stability()

    def advance_frame(self) -> None:
        """Advance one output frame (``steps_per_frame`` steps), detach eroded samples, and
        check stability. With an adaptive time step, dt is chosen first from the current state."""
        if self.frame > 0:
            self._choose_time_step()
        if self.reorder:
            self.reorder_particles()
        if self.use_graph and self.particle_count:
            self._replay_steps(self.steps_per_frame)
        else:
            for _ in range(self.steps_per_frame):
                self.step()
        self.frame += 1
        self.time = self.frame * self.frame_dt  # no drift from summing dt
        if self.has_erosion:
            self._flush_erosion()
            self._detach()
        self.check_stability()

    def run(
        self,
        frames: int | None = None,
        seconds: float | None = None,
        on_frame: Callable[[Simulation], None] | None = None,
        writers: Sequence = (),
    ) -> None:
        """Advance ``frames`` frames (default: the scene's ``[simulation].frames``) or
        ``seconds`` of simulated time (rounded up to whole frames).

        ``writers`` (see :mod:`warp_erosion.output`) are driven in order: ``start(sim)`` before
        the first frame, ``write(sim)`` after each completed, checked frame, ``close()`` at the
        end, also when the run stops early (a blow-up, Ctrl-C). ``on_frame(sim)`` is called after
        the writers of each frame.
        """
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
        writers = list(writers)
        try:
            for w in writers:
                w.start(self)
            for _ in range(frames):
                self.advance_frame()
                for w in writers:
                    w.write(self)
                if on_frame is not None:
                    on_frame(self)
        finally:
            for w in writers:
                w.close()

    def check_stability(self) -> None:
        """Raise :class:`SimulationBlowUp` if any fluid value is non-finite or too fast;
        otherwise record ``max_speed`` and ``max_acceleration``."""
        if self.particle_count == 0:
            return
        s = self.state
        self._extremes.zero_()
        self._non_finite.zero_()
        self._launch(
            "stability_check",
            k_diagnostics.check_fluid_state,
            [
                self.particle_count,
                s.phase,
                s.positions,
                s.velocities,
                s.accelerations,
                s.density,
                self._extremes,
                self._non_finite,
            ],
            block_dim=k_diagnostics.check_block_dim(self.device),
        )
        # Both results in one wait: asynchronous copies into pinned host memory, then one sync.
        wp.copy(self._extremes_host, self._extremes)
        wp.copy(self._non_finite_host, self._non_finite)
        wp.synchronize_device(self.device)
        non_finite = int(self._non_finite_host.numpy()[0])
        speed, accel = (float(v) for v in self._extremes_host.numpy())
        limit = self.config.simulation.max_speed
        if non_finite == 0 and speed <= limit:
            self.max_speed, self.max_acceleration = speed, accel
            return
        raise blow_up(
            s.numpy(("positions", "velocities", "accelerations", "density", "phase", "ids")),
            non_finite,
            limit,
            step=self.step_count,
            time=self.time,
            dt=self.dt,
            dt_bound=self.dt_bound,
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

    def ids(self, phase: int | None = FLUID) -> np.ndarray:
        """Stable particle ids, (N,) int64."""
        return self._select("ids", phase)

    def sample_spacing(self) -> np.ndarray:
        """Spacing [m] of each particle's lattice: the fluid spacing, or its solid's."""
        spacing = np.full(self.particle_count, self.config.fluid.spacing, np.float32)
        object_id = self.state.object_id.numpy()
        for k, obj in enumerate(self.scene.solids):
            spacing[object_id == k] = obj.config.spacing or self.config.fluid.spacing
        return spacing

    def mass_budget(self) -> MassBudget:
        """Fluid and solid mass [kg] now (see :class:`MassBudget`)."""
        h = self.state.numpy(("mass", "phase", "remaining"))
        m = h["mass"].astype(np.float64)
        fluid = h["phase"] == FLUID
        solid = h["phase"] == SOLID
        return MassBudget(
            fluid=float(m[fluid].sum()),
            solid=float(m[solid].sum()),
            intact=float((m * np.clip(h["remaining"], 0.0, 1.0))[solid].sum()),
            detached=self.detached_count,
        )

    # ---------------------------------------------------------------------------------------
    # Checkpoints
    # ---------------------------------------------------------------------------------------

    _CHECKPOINT_ARRAYS = ParticleState.PERSISTENT
    _CHECKPOINT_SCALARS = (
        "time",
        "step_count",
        "frame",
        "dt",
        "steps_per_frame",
        "max_speed",
        "max_acceleration",
        "detached_count",
    )

    def config_fingerprint(self) -> str:
        """A digest of the scene configuration; a checkpoint only resumes the same scene."""
        import hashlib

        return hashlib.sha256(repr(self.config).encode()).hexdigest()[:16]

    def checkpoint(self) -> dict[str, np.ndarray]:
        """Everything needed to continue this run exactly: all particle arrays and counters."""
        data = self.state.numpy(self._CHECKPOINT_ARRAYS)
        for name in self._CHECKPOINT_SCALARS:
            data[name] = np.asarray(getattr(self, name))
        data["warned_limits"] = np.asarray(sorted(self._warned_limits), dtype=str)
        data["fingerprint"] = np.asarray(self.config_fingerprint())
        return data

    def restore(self, data) -> None:
        """Continue from :meth:`checkpoint` data (a dict or an opened ``.npz``) of the same scene.

        The result of the continued run equals that of an uninterrupted one: the neighbour grid is
        rebuilt at the restored positions, which is where the interrupted run had built it.
        """
        if str(data["fingerprint"]) != self.config_fingerprint():
            raise SceneError(
                "--resume: the checkpoint was written for a different scene "
                "configuration; run without --resume to start over"
            )
        for name in self._CHECKPOINT_ARRAYS:
            values = np.asarray(data[name])
            target = getattr(self.state, name)
            if values.shape[0] != target.shape[0]:
                raise SceneError(
                    f"--resume: checkpoint holds {values.shape[0]} particles, the scene {target.shape[0]}"
                )
            target.assign(values)
        for name in self._CHECKPOINT_SCALARS:
            kind = type(getattr(self, name))
            setattr(self, name, kind(np.asarray(data[name]).item()))
        self._warned_limits = {str(v) for v in np.asarray(data["warned_limits"]).reshape(-1)}
        self._graph = None
        if self.particle_count:
            self._build_grid()

    def __repr__(self) -> str:
        return (
            f"Simulation({self.scene.name!r}, {self.particle_count} particles, "
            f"device={self.device}, dt={self.dt:.3g} s, t={self.time:.4g} s)"
        )
