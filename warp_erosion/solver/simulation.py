"""The time loop: a scene's pass pipeline stepped on any Warp device.

``Simulation`` builds the :class:`~warp_erosion.kernels.model.Model` and the
:class:`~warp_erosion.model.features.Features` of a scene once, and runs the stages of the pass
registry (:mod:`warp_erosion.passes`): "setup" once; per frame "frame start", the steps, "frame
end"; "check" every ``check_interval`` steps. Only the passes a scene enables launch, and only
their kernels compile. :meth:`Simulation.plan` reads the same registry (``--plan``).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

from ..config import SceneError
from ..device import resolve_device
from ..model import FLUID, INACTIVE, SOLID, ParticleState
from ..model.features import Features
from ..model.model import build_model
from ..passes import Pass, Workspace, default_list_capacity, plan, registry, stage_passes
from ..passes.dfsph import report_frame
from ..passes.frame import check_results, fluid_in_solids
from ..scene import Scene
from . import checkpoint as _checkpoint
from .blowup import SimulationBlowUp, blow_up
from .timestep import DFSPH_STEP_GROWTH, StepLimits, sound_speed, step_limits

log = logging.getLogger(__name__)

__all__ = ["MassBudget", "Simulation", "SimulationBlowUp", "default_list_capacity"]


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
    initial_solid: float = 0.0
    """The solid mass the scene started with [kg]."""
    initial: float = 0.0
    """All the mass the scene started with [kg]."""
    emitted: float = 0.0
    """Mass the emitters brought in [kg]; ``emitted_count`` particles."""
    sunk: float = 0.0
    """Mass the sinks took out [kg]; ``sunk_count`` particles."""
    emitted_count: int = 0
    sunk_count: int = 0
    dropped_count: int = 0
    """Lattice sites an emitter accepted but found no free slot for ([simulation].capacity)."""

    @property
    def total(self) -> float:
        return self.fluid + self.solid

    @property
    def eroded_fraction(self) -> float:
        """Fraction of the initial solid mass eroded (1 − intact / initial; 0 without solids)."""
        if self.initial_solid <= 0.0:
            return 0.0
        return max(0.0, 1.0 - self.intact / self.initial_solid)


class Simulation:
    """An SPH simulation of a :class:`~warp_erosion.scene.Scene` on a Warp device.

    Args:
        scene: what to simulate.
        device: ``"cpu"``, ``"cuda"``, ``"cuda:N"`` or ``"auto"`` (CUDA when present).
        cell_ratio: edge of the neighbour grid's cells over h. Any value gives the same
            neighbours; smaller cells trim the candidates a query tests at the price of more
            rows per query. Default: the faster where measured (docs/performance.md), h/2 on
            CUDA and h on the CPU.
        list_capacity: neighbours the density pass lists per particle for the force pass
            (4 bytes each); a particle with more is searched for again. 0 lists none. Default:
            :func:`default_list_capacity` of the scene's smoothing ratio (40 at h = 2 spacings).
        strict: refuse a fixed time step above the stability bound instead of warning
            (default: the scene's ``[simulation].strict``). A run option: the scene, and so a
            checkpoint's fingerprint, is the same either way.

    Attributes:
        state: the :class:`~warp_erosion.model.state.ParticleState` (device arrays).
        time: simulated time [s]. ``step_count``: steps taken. ``frame``: frames completed.
        dt: the current time step [s]; ``steps_per_frame`` of them make one output frame.
            With ``[simulation].time_step = "auto"`` both are chosen anew each frame from the
            stability limits at the current maximum speed and acceleration.
        dt_bound, dt_limit: the stable step [s] and the name of the limit that sets it.
        launch_counts: launches per pass name since creation (a ``Counter``).
        max_speed, max_acceleration: fluid maxima [m/s], [m/s²] at the last check.
    """

    check_interval = 10
    """Steps between stability checks within a frame (each frame ends with one too)."""
    erosion_interval = 4
    """Steps between applications of the erosion law (each over the time since the last):
    erosion is slow next to a time step (a sample wears away over tens of milliseconds at
    least), and the erosion pass costs about a force pass in a finely sampled solid. Each frame
    starts a new interval and ends with the rest applied, so every frame erodes over exactly
    its duration, on the plain and the graph path alike. 1 applies it every step."""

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
        self.config = cfg = scene.config
        self.device = wp.get_device(resolve_device(device))
        self.strict = cfg.simulation.strict if strict is None else bool(strict)
        fluid = cfg.fluid
        self.smoothing_length = fluid.smoothing_length
        features = Features.of(scene)
        self.sound_speed = sound_speed(fluid.eos, fluid.sound_speed, fluid.stiffness)
        self.model = build_model(scene, self.sound_speed, self.device)
        """The :class:`~warp_erosion.kernels.model.Model` struct the kernels read."""
        if list_capacity is None:
            list_capacity = default_list_capacity(fluid.smoothing_ratio)
        cell_size = (cell_ratio or (0.5 if self.device.is_cuda else 1.0)) * self.smoothing_length
        self.workspace = Workspace(
            scene, self.model, features, self.device, cell_size=cell_size, list_capacity=list_capacity
        )
        ws = self.workspace
        self.state: ParticleState = ws.state
        self.particle_count = ws.particle_count
        self.neighbours = ws.neighbours
        """The neighbour grid (cells of ``cell_ratio`` × h), rebuilt every step."""
        self.grid = ws.grid
        self.list_capacity = ws.list_capacity
        self.time = 0.0
        self.step_count = 0
        self.frame = 0
        self.frame_dt = 1.0 / cfg.simulation.fps
        self.detached_count = 0
        self.warned_limits: set[str] = set()
        """Step limits already warned about (a checkpoint keeps them: no repeated warning)."""
        v0 = np.linalg.norm(scene.particles.velocities, axis=1)
        self.max_speed = float(v0.max(initial=0.0))
        self.max_acceleration = float(np.linalg.norm(cfg.simulation.gravity))
        self._choose_time_step(initial=True)
        self.reorder = True
        """Gather the particle arrays into cell order at the start of every frame."""
        host_driven = features.emitters or features.sinks or features.moving  # decided per step on the host
        self.use_graph = self.device.is_cuda and wp.is_mempool_enabled(self.device) and not host_driven
        """Replay each frame's steps (and its reordering) as captured CUDA graphs (CUDA only; not
        with emitters, sinks or moving solids, whose launches the host decides each step; DFSPH's
        solves need conditional graph nodes, CUDA 12.4+)."""
        if features.dfsph and self.use_graph and not wp.is_conditional_graph_supported():
            self.use_graph = False
        self.solver_stats: dict | None = None
        """DFSPH: iterations and residuals of the last frame's solves (passes.dfsph.read_stats)."""
        self._graphs: dict[tuple, tuple] = {}
        self._stage_passes: dict[tuple, tuple] = {}  # each stage's passes, read from the registry once
        self._erosion_pending = 0
        for spec in registry().values():
            if spec.prepare is not None and spec.enabled(self.features):
                spec.prepare(ws)
        if self.particle_count:
            self._run_stage("setup")

    # ---------------------------------------------------------------------------------------
    # The pipeline
    # ---------------------------------------------------------------------------------------

    @property
    def features(self) -> Features:
        """What the scene switches on (the workspace's: the passes read the same)."""
        return self.workspace.features

    @property
    def launch_counts(self) -> Counter:
        """Launches per pass name since creation."""
        return self.workspace.launch_counts

    def _switch(self, name: str) -> bool:
        """The time loop's own switches over the registry's passes."""
        return self.reorder if name == "reorder" else True

    def plan(self) -> list[Pass]:
        """Every pass of every stage, whether this scene runs it, and why (or why not)."""
        return plan(self, self._switch)

    def _run_stage(self, stage: str, dt: float = 0.0) -> None:
        ws = self.workspace
        ws.stage, ws.dt = stage, dt
        key = (stage, self.features, self.reorder)  # what decides which passes launch
        if key not in self._stage_passes:
            self._stage_passes[key] = stage_passes(stage, self.features, self._switch)
        for spec, condition in self._stage_passes[key]:
            if condition is None or condition(ws):
                spec.launch(ws)

    def _step_kernels(self, dt: float, erosion_dt: float = 0.0) -> None:
        """The launches of one Velocity Verlet step (paper §3); with ``erosion_dt`` > 0 it
        ends with the erosion law applied over that much time."""
        self.workspace.erosion_dt = erosion_dt
        self.workspace.time = self.time
        self._run_stage("step", dt)

    def _captured(self, key: tuple, record: Callable[[], None]) -> None:
        """Run ``record()``'s launches as a CUDA graph, captured on first use under ``key``."""
        ws = self.workspace
        if key not in self._graphs:
            before = Counter(ws.launch_counts)
            with wp.ScopedCapture(device=self.device) as capture:
                record()
            counts = ws.launch_counts - before
            ws.launch_counts.subtract(counts)  # capturing ran nothing
            ws.launch_counts += Counter()  # drop zero entries
            self._graphs[key] = (capture.graph, counts)
        graph, counts = self._graphs[key]
        wp.capture_launch(graph)
        ws.launch_counts.update(counts)

    def step(self) -> None:
        """Advance one Velocity Verlet step of ``dt`` seconds (paper §3)."""
        erosion_dt = 0.0
        if self.features.erosion:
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
        block = self.erosion_interval if self.features.erosion else 1
        if self.features.erosion and (self._erosion_pending != 0 or count < block or block == 1):
            for _ in range(count):  # no whole interval to replay: the plain path
                self.step()
            return

        def record() -> None:
            for k in range(block):
                erosion_dt = block * self.dt if self.features.erosion and k == block - 1 else 0.0
                self._step_kernels(self.dt, erosion_dt)

        for _ in range(count // block):
            self._captured(("steps", self.dt, block), record)
            self.step_count += block
            self.time += block * self.dt
        for _ in range(count % block):
            self.step()

    def reorder_particles(self) -> None:
        """The "frame start" stage: gather every particle array into the neighbour grid's cell
        order, then rebuild the grid. Neighbours in space become neighbours in memory, so the
        neighbour loops read close addresses; ids travel with their particles. The data is copied
        back into the same arrays, so captured graphs stay valid."""
        if self.particle_count == 0:
            return
        if self.use_graph:
            self._captured(("frame start",), lambda: self._run_stage("frame start"))
        else:
            self._run_stage("frame start")

    def _frame_end(self) -> None:
        """The "frame end" stage: the rest of the erosion interval applied, used-up samples
        detached (boundary volumes and densities recomputed if any did), exposure updated."""
        ws = self.workspace
        ws.erosion_dt = self._erosion_pending * self.dt if self.particle_count else 0.0
        self._erosion_pending = 0
        ws.detached = 0
        ws.time = self.time
        ws.clock = (self.frame, self.step_count)
        if self.particle_count:
            self._run_stage("frame end")
        self.detached_count += ws.detached

    def _advance(self, count: int) -> None:
        if self.reorder:
            self.reorder_particles()
        if self.use_graph and self.particle_count:
            self._replay_steps(count)
        else:
            for _ in range(count):
                self.step()

    def advance_steps(self, count: int) -> None:
        """Advance ``count`` steps of the current dt the way frames do (cell-order gather first,
        CUDA graph replay where enabled), then apply pending erosion and check stability. Frame
        bookkeeping and detachment are not touched: for benchmarks and scripted stepping."""
        self._advance(count)
        if self.features.erosion and self._erosion_pending and self.particle_count:
            ws = self.workspace
            ws.stage, ws.erosion_dt = "frame end", self._erosion_pending * self.dt
            registry()["erosion_flush"].launch(ws)
        self._erosion_pending = 0
        self.check_stability()

    def advance_frame(self) -> None:
        """Advance one output frame (``steps_per_frame`` steps), run the frame's end (erosion,
        detachment) and check stability. With an adaptive time step, dt is chosen first."""
        if self.frame > 0:
            self._choose_time_step()
        self._advance(self.steps_per_frame)
        self.frame += 1
        self.time = self.frame * self.frame_dt  # no drift from summing dt
        self._frame_end()
        self.check_stability()
        if self.features.dfsph and self.particle_count:
            report_frame(self)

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
        self._run_stage("check")
        wp.synchronize_device(self.device)  # both results in one wait
        non_finite, speed, accel = check_results(self.workspace)
        limit = self.config.simulation.max_speed
        if non_finite == 0 and speed <= limit:
            self.max_speed, self.max_acceleration = speed, accel
            return
        raise blow_up(
            self.state.numpy(("positions", "velocities", "accelerations", "density", "phase", "ids")),
            non_finite,
            limit,
            step=self.step_count,
            time=self.time,
            dt=self.dt,
            dt_bound=self.dt_bound,
            fluid_in_solids=fluid_in_solids(self.workspace),
            dt_limit=self.dt_limit,
            adaptive=self.features.adaptive,
        )

    def profile_passes(self, steps: int = 10) -> dict[str, float]:
        """Milliseconds per step spent in each pass over ``steps`` plain steps, each pass timed
        alone (the device is synchronised around it, so the sum exceeds a normal step's time,
        most on CUDA where launches overlap). For finding where a step's time goes."""
        ws = self.workspace
        ws.pass_seconds = Counter()
        try:
            for _ in range(steps):
                self.step()
            return {k: 1e3 * v / steps for k, v in sorted(ws.pass_seconds.items(), key=lambda kv: -kv[1])}
        finally:
            ws.pass_seconds = None

    # ---------------------------------------------------------------------------------------
    # The time step
    # ---------------------------------------------------------------------------------------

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
            solver=fluid.solver,
            viscosity_model=fluid.viscosity_model,
        )
        bound, limit_name = self.limits.bound(sim.cfl)
        self.dt_bound, self.dt_limit = bound, limit_name
        if self.features.adaptive:
            target = bound
        else:
            target = float(sim.time_step)
            # DFSPH steps at the bound instead: its solves' first-order density prediction fails
            # above it without a blow-up to stop the run (docs/stability.md).
            clamp = fluid.solver == "dfsph"
            if target > bound * (1 + 1e-9) and limit_name not in self.warned_limits:
                msg = (
                    f"[simulation].time_step = {target:g} s exceeds the stable bound "
                    f"{bound:.3g} s set by the {limit_name} limit"
                    + ("" if initial else f" at t = {self.time:.4g} s")
                )
                if self.strict:
                    source = "[simulation].strict = true" if sim.strict else "strict run: --strict"
                    raise SceneError(f"{msg} ({source})")
                tail = "DFSPH steps at the bound instead" if clamp else "the run may blow up"
                log.warning("%s; %s", msg, tail)
                self.warned_limits.add(limit_name)
            if clamp:
                target = min(target, bound)
        steps = math.ceil(self.frame_dt / target - 1e-9)
        if fluid.solver == "dfsph" and not initial:  # the step grows gradually (timestep.py)
            n = self.steps_per_frame
            steps = max(steps, min(n - 1, math.ceil(n / DFSPH_STEP_GROWTH - 1e-9)))
        self.steps_per_frame = max(1, steps)
        self.dt = self.frame_dt / self.steps_per_frame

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
        object_id = self.state.numpy(("object_id",))["object_id"]
        for k, obj in enumerate(self.scene.solids):
            spacing[object_id == k] = obj.config.spacing or self.config.fluid.spacing
        return spacing

    def mass_budget(self) -> MassBudget:
        """Fluid and solid mass [kg] now (see :class:`MassBudget`)."""
        h = self.state.numpy(("mass", "phase", "remaining"))
        p = self.scene.particles
        m = h["mass"].astype(np.float64)
        fluid = h["phase"] == FLUID
        solid = h["phase"] == SOLID
        sources = self.workspace.sources.budget() if self.workspace.sources is not None else {}
        return MassBudget(
            **sources,
            initial=float(p.mass[p.phase != INACTIVE].astype(np.float64).sum()),
            fluid=float(m[fluid].sum()),
            solid=float(m[solid].sum()),
            intact=float((m * np.clip(h["remaining"], 0.0, 1.0))[solid].sum()),
            detached=self.detached_count,
            initial_solid=float(p.mass[p.phase == SOLID].astype(np.float64).sum()),
        )

    def surface_meshes(self, kinds: Sequence[str] | None = None) -> dict:
        """Surface meshes of the current state (warp_erosion/surface/, docs/surface.md): name
        ("fluid", each solid's name) → :class:`~warp_erosion.surface.SurfaceMesh` (``vertices``,
        ``faces``, ``normals`` as NumPy, ``to_trimesh()``). ``kinds``: "fluid" and/or "solid"
        (default the scene's ``[output].surface_meshes``, or both). The frame-end pass's meshes
        when the scene asks for them, else made now."""
        from ..surface.frame import meshes_of

        return meshes_of(self, kinds)

    # ---------------------------------------------------------------------------------------
    # Checkpoints (solver/checkpoint.py)
    # ---------------------------------------------------------------------------------------

    def config_fingerprint(self) -> str:
        """A digest of the scene configuration; a checkpoint only resumes the same scene."""
        return _checkpoint.fingerprint(self.config)

    def state_digest(self) -> str:
        """SHA-256 (hex) of the particle state and counters (equal: the same run, bit for bit)."""
        return _checkpoint.state_digest(self)

    def checkpoint(self) -> dict[str, np.ndarray]:
        """Everything needed to continue this run exactly: all particle arrays and counters."""
        return _checkpoint.capture(self)

    def restore(self, data) -> None:
        """Continue from :meth:`checkpoint` data (a dict or an opened ``.npz``) of the same scene.

        The continued run equals an uninterrupted one: the neighbour grid is rebuilt at the
        restored positions, which is where the interrupted run had built it.
        """
        _checkpoint.apply(self, data)
        self._graphs.clear()
        if self.particle_count:
            self.workspace.stage = "setup"
            registry()["neighbour_grid"].launch(self.workspace)

    def render(self, *, width: int | None = None, height: int | None = None, camera=None, **options):
        """The current state as a point-splat :class:`~warp_erosion.render.Image` (shows itself in
        a notebook; ``.save(path)`` writes a PNG), with the scene's ``[render]`` camera, lights and
        colouring unless given: ``width``/``height`` resize the scene's camera, ``camera`` replaces
        it; ``color_by`` ("phase", "density", "speed", "erosion"), ``surface_splats``, ``lights``."""
        from ..render.frame import render_state, scene_camera

        camera = camera or scene_camera(self.config, width, height)
        return render_state(self, camera=camera, **options)

    def __repr__(self) -> str:
        return (
            f"Simulation({self.scene.name!r}, {self.particle_count} particles, "
            f"device={self.device}, dt={self.dt:.3g} s, t={self.time:.4g} s)"
        )
