"""How the benchmark measures a solver, shared by the solver, paper and peer rows: batches of steps
timed with the device synchronised around them, medians over interleaved repeats, memory per
particle, the mean neighbour count, and a :class:`Timing` turned into a :class:`BenchRow`.

Our solver is timed through :meth:`Simulation.advance_steps` only, so a row measures whatever the
simulation does (graph capture, particle sorting, its periodic stability check) without reaching
into it; memory is read from the CUDA pool or from the arrays the simulation object holds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import logging
import math
import statistics
import time
from collections.abc import Callable, Iterable, Iterator

import numpy as np
import warp as wp

from ..model import FLUID, ParticleSet
from ..model.size import distinct_bytes
from ..neighbours import NeighbourGrid
from ..scene import load_scene
from ..solver import Simulation
from .table import BenchRow, join_notes

__all__ = [
    "Runner",
    "Timing",
    "array_bytes",
    "blow_up_row",
    "fixed_step",
    "free_memory",
    "mean_neighbours",
    "memory_per_particle",
    "pool_bytes",
    "scoped_timers_off",
    "simulation_runner",
    "solver_row",
    "time_runners",
    "timed",
    "warnings_of",
]


def timed(run: Callable[[], None], device: wp.DeviceLike, reset: Callable[[], None] | None = None) -> float:
    """Wall time [s] of ``run()``, the device synchronised before and after (a launch returns
    before its kernel ends); ``reset()``, if given, runs first, outside the timed span."""
    if reset is not None:
        reset()
    wp.synchronize_device(device)
    start = time.perf_counter()
    run()
    wp.synchronize_device(device)
    return time.perf_counter() - start


def free_memory() -> None:
    """Collect the garbage of the previous row, so that its arrays do not count in the next."""
    gc.collect()


# ------------------------------------------------------------------------------------------------
# Memory
# ------------------------------------------------------------------------------------------------


def _uses_pool(device: wp.DeviceLike) -> bool:
    device = wp.get_device(device)
    return device.is_cuda and wp.is_mempool_enabled(device)


def pool_bytes(device: wp.DeviceLike) -> int:
    """Bytes in use in the device's CUDA memory pool (0 where there is none)."""
    wp.synchronize_device(device)
    return int(wp.get_mempool_used_mem_current(device)) if _uses_pool(device) else 0


def _is_ours(obj: object) -> bool:
    # warp_erosion's classes, and the Warp structs its kernels declare (the struct's class is in
    # the instance's MRO); a foreign object such as a wp.HashGrid or a Kernel is not entered.
    return any(getattr(c, "__module__", "").startswith("warp_erosion") for c in type(obj).__mro__)


def array_bytes(owners: Iterable[object]) -> int:
    """Bytes of the distinct Warp arrays that ``owners`` hold: their attributes, and what the
    objects of this package (and the Warp structs of its kernels) among them hold in turn, through
    lists, tuples and dicts. Reading attributes generically, by type, keeps the bench from naming
    a simulation's internals while still counting every array it owns. Views that share memory
    (typed views of one buffer, slices) count once: the total is that of the union of the
    arrays' byte ranges."""
    owners = list(owners)
    owner_ids = {id(owner) for owner in owners}
    seen_objects: set[int] = set()
    arrays: list[wp.array] = []
    stack = list(owners)
    while stack:
        obj = stack.pop()
        if id(obj) in seen_objects:
            continue
        seen_objects.add(id(obj))
        if isinstance(obj, wp.array):
            arrays.append(obj)
        elif isinstance(obj, dict):
            stack += obj.values()
        elif isinstance(obj, list | tuple):
            stack += obj
        elif (id(obj) in owner_ids or _is_ours(obj)) and hasattr(obj, "__dict__"):
            stack += vars(obj).values()
    return distinct_bytes(arrays)


def memory_per_particle(
    device: wp.DeviceLike, pool_before: int, owners: Iterable[object], count: int
) -> tuple[float, str]:
    """Bytes per particle and what they count: the memory pool's growth since ``pool_before`` on
    CUDA ("pool": every allocation), else the arrays ``owners`` hold ("arrays", see
    :func:`array_bytes`)."""
    if count <= 0:
        return math.nan, ""
    if _uses_pool(device):
        return (pool_bytes(device) - pool_before) / count, "pool"
    return array_bytes(owners) / count, "arrays"


def mean_neighbours(positions: wp.array, radius: float, device: wp.DeviceLike) -> float:
    """Mean number of other points within ``radius`` of each point (a diagnostic, not timed: it
    builds a grid of its own over the points)."""
    grid = NeighbourGrid.around(positions.numpy(), radius, device)
    counts = grid.count_within(positions, radius)
    return float(np.mean(counts.numpy())) - 1.0


# ------------------------------------------------------------------------------------------------
# Quieting what a timed run prints or logs
# ------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def scoped_timers_off() -> Iterator[None]:
    """Turn every ``wp.ScopedTimer`` into a no-op: ``example_sph``'s ``step()`` wraps each frame in
    one, which prints (it does not synchronise either way)."""
    enabled = wp.ScopedTimer.enabled
    wp.ScopedTimer.enabled = False
    try:
        yield
    finally:
        wp.ScopedTimer.enabled = enabled


@contextlib.contextmanager
def warnings_of(logger_name: str) -> Iterator[list[str]]:
    """Collect the warning messages logged under ``logger_name`` (e.g. a dt above its bound), so
    that a row can say it was warned."""
    messages: list[str] = []

    class _Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            messages.append(record.getMessage())

    handler = _Collect(logging.WARNING)
    logger = logging.getLogger(logger_name)
    logger.addHandler(handler)
    try:
        yield messages
    finally:
        logger.removeHandler(handler)


# ------------------------------------------------------------------------------------------------
# Runners and their timings
# ------------------------------------------------------------------------------------------------


def fixed_step(dt: float) -> dict:
    """A scene's ``[simulation]`` keys for a fixed ``dt`` at one step per frame: the simulation
    then keeps dt exactly (it rounds dt to fit whole frames)."""
    return {"fps": 1.0 / dt, "time_step": dt}


@dataclasses.dataclass
class Timing:
    """What one runner measured."""

    ms: float
    """Median wall time of a step [ms]."""
    particles: int
    bytes_per_particle: float
    memory: str
    neighbours: tuple[float, float]
    """Mean neighbours per particle at the start and at the end of the timed steps."""
    dt: float
    warnings: list[str]


@dataclasses.dataclass
class Runner:
    """A solver built and warmed up, ready for timed batches of ``steps`` steps."""

    batch: Callable[[], None]
    steps: int
    reset: Callable[[], None] | None
    """Run before each batch, outside the timed span (None: the solver steps on)."""
    finish: Callable[[], float]
    """Called once after the timed batches; returns the mean neighbour count then."""
    particles: int
    bytes_per_particle: float
    memory: str
    neighbours_start: float
    dt: float
    warnings: list[str]
    initial_positions: np.ndarray | None = None


def time_runners(runners: list[Runner], device: wp.DeviceLike, repeats: int) -> list[Timing]:
    """ms per step of each runner, median of ``repeats`` batches. The batches are interleaved
    (each runner once per round), so a slow spell of a shared machine falls on all runners alike
    and their ratios keep."""
    seconds: list[list[float]] = [[] for _ in runners]
    with wp.ScopedDevice(device), scoped_timers_off():
        for _ in range(repeats):
            for k, runner in enumerate(runners):
                seconds[k].append(timed(runner.batch, device, runner.reset))
        return [
            Timing(
                1e3 * statistics.median(t) / r.steps,
                r.particles,
                r.bytes_per_particle,
                r.memory,
                (r.neighbours_start, r.finish()),
                r.dt,
                r.warnings,
            )
            for r, t in zip(runners, seconds, strict=True)
        ]


def _with_positions(particles: ParticleSet, positions: np.ndarray) -> ParticleSet:
    """Fluid particles at ``positions``, at rest, with the mass of the scene's own fluid particles."""
    n = len(positions)
    mass = float(particles.mass[particles.phase == FLUID][0])
    return ParticleSet(positions, np.zeros((n, 3)), np.full(n, mass), np.full(n, FLUID))


def simulation_runner(
    scene_dict: dict,
    device: str,
    steps: int,
    warmup: int,
    positions: np.ndarray | None = None,
    settle: float = 0.0,
    **options,
) -> Runner:
    """Our solver on the scene, warmed up; a batch is :meth:`Simulation.advance_steps` of ``steps``
    (the production path: cell-order gather, CUDA graph replay where available).
    ``positions`` replaces the scene's initial particles (same mass) when given; with ``settle``
    > 0 the scene first runs whole frames until that much simulated time has passed;
    ``options`` go to the :class:`Simulation` (``list_capacity``, say)."""
    free_memory()
    scene = load_scene(scene_dict)
    if positions is not None:
        scene.particles = _with_positions(scene.particles, positions)
    pool_before = pool_bytes(device)
    with warnings_of("warp_erosion") as warnings:
        sim = Simulation(scene, device=device, **options)
        sim.advance_steps(warmup)  # compiles, captures the graph, loads the check kernel
        while sim.time < settle:
            sim.advance_frame()  # frames choose dt from the state as the flow develops
    # The simulation owns every array of the run (state, neighbour grid, scratch).
    bytes_pp, memory = memory_per_particle(device, pool_before, (sim,), sim.particle_count)
    # After the memory reading: the count builds a grid of its own.
    neighbours_start = mean_neighbours(sim.state.positions, sim.smoothing_length, sim.device)

    def batch(sim=sim) -> None:
        # The way frames step: gathered into cell order, replayed as a CUDA graph on CUDA.
        sim.advance_steps(steps)

    def finish(sim=sim) -> float:
        sim.check_stability()
        return mean_neighbours(sim.state.positions, sim.smoothing_length, sim.device)

    return Runner(
        batch,
        steps,
        None,
        finish,
        sim.particle_count,
        bytes_pp,
        memory,
        neighbours_start,
        sim.dt,
        list(warnings),
    )


def _warning_note(warnings: list[str]) -> str:
    if not warnings:
        return ""
    first = warnings[0].split(";")[0]
    return f"warned: {first}" + (f" (+{len(warnings) - 1} more)" if len(warnings) > 1 else "")


def solver_row(group: str, case: str, t: Timing, notes: str, ratio: float = math.nan) -> BenchRow:
    """A timed solver as a row: its notes say dt, the neighbour counts and any warning."""
    return BenchRow(
        group,
        case,
        t.particles,
        t.ms,
        "step",
        ratio,
        t.bytes_per_particle,
        t.memory,
        join_notes(
            notes,
            f"dt {t.dt:.3g} s",
            f"{t.neighbours[0]:.1f}→{t.neighbours[1]:.1f} neighbours",
            _warning_note(t.warnings),
        ),
    )


def blow_up_row(group: str, case: str, exc: Exception) -> BenchRow:
    """The row of a case whose solver blew up: no timing, the reason in its notes."""
    return BenchRow(group, case, 0, math.nan, notes=f"failed: {exc}")
