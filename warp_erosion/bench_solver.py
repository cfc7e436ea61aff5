"""Benchmarks of our solver (:mod:`warp_erosion.bench`'s ``solver``, ``passes`` and ``paper``
rows) and the measuring they share with the peer rows (:mod:`warp_erosion.bench_peer`): timed
batches of :meth:`Simulation.advance_steps` after warm-up, medians over interleaved repeats, memory
per particle from the CUDA memory pool or the solver's arrays."""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import logging
import math
import statistics
import time
from collections.abc import Callable, Iterator

import numpy as np
import warp as wp

from .bench import BenchRow, _notes

__all__ = [
    "DEVELOPED_TIME",
    "LARGEST_CAP",
    "PAPER_TABLE_1",
    "bench_paper",
    "bench_passes",
    "bench_solver",
    "paper_scene",
    "standard_scene",
]

LARGEST_CAP = 20_000_000
"""The doubling search for the largest solver that fits stops below this particle count."""

DEVELOPED_TIME = 0.25
"""Simulated seconds of the standard scene's dam break before its 'after … of flow' rows are
timed. The lattice start is a best case for the neighbour loops: every query meets the same
geometry and, under gravity alone, no pair moves relative to another, so data-dependent branches
(a candidate in or out of h, the artificial viscosity's approach test) are predictable. Measured
on the CPU at 10⁵ particles: the density and force passes took 40 and 39 ms at step 2, 95 and
73 ms at step 400 (docs/physics.md §13)."""

PAPER_TABLE_1 = (
    # (particles, approximate FPS, h [m], dt [s]) as printed in the seed paper's Table 1 (§5.1).
    (2**13, 30.0, 1.0 / 16.0, 0.0001),
    (2**14, 12.0, 1.0 / 16.0, 0.002),
    (2**15, 6.0, 1.0 / 20.0, 0.002),
)

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------------------
# Measuring
# ------------------------------------------------------------------------------------------------


def _timed(run: Callable[[], None], device, reset: Callable[[], None] | None = None) -> float:
    """Wall time [s] of ``run()``, the device synchronised before and after; ``reset()``, if
    given, runs first, outside the timed span."""
    if reset is not None:
        reset()
    wp.synchronize_device(device)
    start = time.perf_counter()
    run()
    wp.synchronize_device(device)
    return time.perf_counter() - start


def _uses_pool(device) -> bool:
    device = wp.get_device(device)
    return device.is_cuda and wp.is_mempool_enabled(device)


def _pool_bytes(device) -> int:
    wp.synchronize_device(device)
    return int(wp.get_mempool_used_mem_current(device)) if _uses_pool(device) else 0


def _memory_per_particle(device, pool_before: int, objects, count: int) -> tuple[float, str]:
    """Bytes per particle: memory-pool growth since ``pool_before`` on CUDA, else array bytes."""
    if count <= 0:
        return math.nan, ""
    if _uses_pool(device):
        return (_pool_bytes(device) - pool_before) / count, "pool"
    seen, total = set(), 0
    for obj in objects:
        for value in vars(obj).values():
            if isinstance(value, wp.array) and value.ptr is not None and value.ptr not in seen:
                seen.add(value.ptr)
                total += value.capacity
    return total / count, "arrays"


def _mean_neighbours(positions: wp.array, radius: float, device) -> float:
    """Mean number of other points within ``radius`` of each point (a diagnostic, not timed)."""
    from .kernels import neighbours as k_neighbours
    from .neighbours import NeighbourGrid

    n = positions.shape[0]
    grid = NeighbourGrid.around(positions.numpy(), radius, device)
    counts = wp.zeros(n, dtype=wp.int32, device=device)
    wp.launch(
        k_neighbours.count_neighbours, dim=n, inputs=[grid.grid, radius, positions, counts], device=device
    )
    return float(np.mean(counts.numpy())) - 1.0


@contextlib.contextmanager
def _scoped_timers_off() -> Iterator[None]:
    # Example.step() wraps each frame in wp.ScopedTimer("step"), which prints; its class switch
    # turns every ScopedTimer into a no-op (it does not synchronise either way).
    enabled = wp.ScopedTimer.enabled
    wp.ScopedTimer.enabled = False
    try:
        yield
    finally:
        wp.ScopedTimer.enabled = enabled


@contextlib.contextmanager
def _warnings_of(logger_name: str) -> Iterator[list[str]]:
    """Collect the warning messages logged under ``logger_name`` (e.g. a dt above its bound)."""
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


def _free() -> None:
    gc.collect()


# ------------------------------------------------------------------------------------------------
# Scenes
# ------------------------------------------------------------------------------------------------


def _fixed_step(dt: float) -> dict:
    # One step per frame, so the Simulation keeps dt exactly (it rounds dt to fit whole frames).
    return {"fps": 1.0 / dt, "time_step": dt}


def _cube_side(count: int) -> int:
    return max(1, round(count ** (1.0 / 3.0)))


def standard_scene(count: int, spacing: float = 0.02) -> dict:
    """The standard configuration: a cube of about ``count`` fluid particles (the nearest cube
    number) at one end of a walled box twice as long, library defaults otherwise (Tait EOS,
    smoothing_ratio 2, automatic dt)."""
    side = _cube_side(count) * spacing
    return {
        "name": f"standard_{count}",
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [2.0 * side, 1.5 * side, side], "walls": "box"},
        "fluid": {
            "spacing": spacing,
            "smoothing_ratio": 2.0,
            "block": [{"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": [side, side, side]}],
        },
    }


def paper_scene(count: int, smoothing_length: float, dt: float) -> dict:
    """A cube of about ``count`` particles (the nearest cube number) on the floor of a box twice its
    size, at the paper's h and dt, smoothing_ratio 2, with the paper's ideal-gas EOS at k = 10 m²/s²
    (c ≈ 3.2 m/s: stiff enough to hold the cube, soft enough for dt = 0.002 s to stay within our
    acoustic limit)."""
    spacing = smoothing_length / 2.0
    side = _cube_side(count) * spacing
    return {
        "name": f"paper_{count}",
        "simulation": _fixed_step(dt),
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [2.0 * side] * 3, "walls": "box"},
        "fluid": {
            "spacing": spacing,
            "smoothing_ratio": 2.0,
            "eos": "ideal_gas",
            "stiffness": 10.0,
            "block": [{"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": [side] * 3}],
        },
    }


# ------------------------------------------------------------------------------------------------
# Our solver
# ------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class _Timing:
    ms: float
    particles: int
    bytes_per_particle: float
    memory: str
    neighbours: tuple[float, float]
    """Mean neighbours per particle at the start and at the end of the timed steps."""
    dt: float
    warnings: list[str]


@dataclasses.dataclass
class _Runner:
    """A solver built and warmed up, ready for timed batches of ``steps`` steps."""

    batch: Callable[[], None]
    steps: int
    reset: Callable[[], None] | None
    finish: Callable[[], float]
    """Called once after the timed batches; returns the mean neighbour count then."""
    particles: int
    bytes_per_particle: float
    memory: str
    neighbours_start: float
    dt: float
    warnings: list[str]
    initial_positions: np.ndarray | None = None


def _time_runners(runners: list[_Runner], device, repeats: int) -> list[_Timing]:
    """ms per step of each runner, median of ``repeats`` batches. The batches are interleaved
    (each runner once per round), so a slow spell of a shared machine falls on all runners alike
    and their ratios keep."""
    seconds: list[list[float]] = [[] for _ in runners]
    with wp.ScopedDevice(device), _scoped_timers_off():
        for _ in range(repeats):
            for k, runner in enumerate(runners):
                seconds[k].append(_timed(runner.batch, device, runner.reset))
        return [
            _Timing(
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


def _with_positions(particles, positions: np.ndarray):
    """Fluid particles at ``positions``, at rest, with the mass of the scene's own fluid particles."""
    from .model import FLUID, ParticleSet

    n = len(positions)
    mass = float(particles.mass[particles.phase == FLUID][0])
    return ParticleSet(positions, np.zeros((n, 3)), np.full(n, mass), np.full(n, FLUID))


def _simulation_runner(
    scene_dict: dict,
    device: str,
    steps: int,
    warmup: int,
    positions: np.ndarray | None = None,
    settle: float = 0.0,
) -> _Runner:
    """Our solver on the scene, warmed up; a batch is :meth:`Simulation.advance_steps` of ``steps``
    (the production path: cell-order gather, CUDA graph replay where available).
    ``positions`` replaces the scene's initial particles (same mass) when given; with ``settle``
    > 0 the scene first runs whole frames until that much simulated time has passed."""
    from .scene import load_scene
    from .solver import Simulation

    _free()
    scene = load_scene(scene_dict)
    if positions is not None:
        scene.particles = _with_positions(scene.particles, positions)
    pool_before = _pool_bytes(device)
    with _warnings_of("warp_erosion") as warnings:
        sim = Simulation(scene, device=device)
        sim.advance_steps(warmup)  # compiles, captures the graph, loads the check kernel
        while sim.time < settle:
            sim.advance_frame()  # frames choose dt from the state as the flow develops
    bytes_pp, memory = _memory_per_particle(
        device, pool_before, (sim, sim.state, sim.neighbours, sim._arrays_sorted), sim.particle_count
    )
    # After the memory reading: the count builds a grid of its own.
    neighbours_start = _mean_neighbours(sim.state.positions, sim.smoothing_length, sim.device)

    def batch(sim=sim) -> None:
        # The way frames step: gathered into cell order, replayed as a CUDA graph on CUDA.
        sim.advance_steps(steps)

    def finish(sim=sim) -> float:
        sim.check_stability()
        return _mean_neighbours(sim.state.positions, sim.smoothing_length, sim.device)

    return _Runner(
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


def _time_simulation(
    scene_dict: dict, device: str, steps: int, repeats: int, warmup: int, settle: float = 0.0
) -> _Timing:
    """ms per :meth:`Simulation.step` of the scene, median of ``repeats`` batches of ``steps``
    (after ``settle`` seconds of simulated flow, see :func:`_simulation_runner`)."""
    runner = _simulation_runner(scene_dict, device, steps, warmup, settle=settle)
    timing = _time_runners([runner], device, repeats)[0]
    del runner
    _free()
    return timing


def _count_label(count: int) -> str:
    """1e4, 2e6, 1.6e7: a particle count as it reads in a case name."""
    mantissa, exponent = f"{count:.2g}".split("e") if "e" in f"{count:.2g}" else (f"{count}", "0")
    return f"{mantissa}e{int(exponent)}"


def _warning_note(warnings: list[str]) -> str:
    if not warnings:
        return ""
    first = warnings[0].split(";")[0]
    return f"warned: {first}" + (f" (+{len(warnings) - 1} more)" if len(warnings) > 1 else "")


def _solver_row(group: str, case: str, t: _Timing, notes: str, ratio: float = math.nan) -> BenchRow:
    return BenchRow(
        group,
        case,
        t.particles,
        t.ms,
        "step",
        ratio,
        t.bytes_per_particle,
        t.memory,
        _notes(
            notes,
            f"dt {t.dt:.3g} s",
            f"{t.neighbours[0]:.1f}→{t.neighbours[1]:.1f} neighbours",
            _warning_note(t.warnings),
        ),
    )


def _blow_up_row(group: str, case: str, exc: Exception) -> BenchRow:
    return BenchRow(group, case, 0, math.nan, notes=f"failed: {exc}")


def bench_solver(
    device: str,
    sizes: tuple[int, ...] = (10**4, 10**5, 10**6),
    steps: int = 5,
    repeats: int = 5,
    warmup: int = 2,
    find_largest: bool = False,
    developed: tuple[int, ...] = (),
) -> list[BenchRow]:
    """Our solver on :func:`standard_scene` at each size in ``sizes``, from its lattice start and,
    for the sizes in ``developed``, again after :data:`DEVELOPED_TIME` of flow; with
    ``find_largest`` also the largest count that fits on the device, doubling from ``max(sizes)``
    until allocation fails or :data:`LARGEST_CAP` is reached."""
    wp.init()
    from .solver import SimulationBlowUp

    rows = []
    for count in sizes:
        for settle in (0.0, DEVELOPED_TIME) if count in developed else (0.0,):
            case = f"standard {_count_label(count)}" + (f", after {settle:g} s of flow" if settle else "")
            try:
                t = _time_simulation(standard_scene(count), device, steps, repeats, warmup, settle)
            except SimulationBlowUp as exc:
                rows.append(_blow_up_row("solver", case, exc))
                continue
            start = "from the lattice" if not settle else "the dam break under way"
            rows.append(_solver_row("solver", case, t, f"Tait c 20 m/s, smoothing_ratio 2; {start}"))
    if find_largest:
        largest, reason = _largest_that_fits(device, max(sizes))
        if largest > max(sizes):
            t = _time_simulation(standard_scene(largest), device, steps, repeats, warmup)
            rows.append(
                _solver_row(
                    "solver",
                    f"standard {_count_label(largest)}, largest ({reason})",
                    t,
                    f"doubling from {_count_label(max(sizes))}",
                )
            )
        else:
            log.warning("no size above %d fits (%s)", max(sizes), reason)
    return rows


def _largest_that_fits(device: str, start: int) -> tuple[int, str]:
    """Double ``start`` while a standard scene of that size builds and steps on ``device``."""
    from .scene import load_scene
    from .solver import Simulation

    largest, count = start, 2 * start
    while count <= LARGEST_CAP:
        _free()
        try:
            sim = Simulation(load_scene(standard_scene(count)), device=device)
            sim.step()
            wp.synchronize_device(device)
        except (RuntimeError, MemoryError) as exc:
            _free()
            return largest, f"{_count_label(count)} failed: {str(exc).splitlines()[0][:60]}"
        largest = sim.particle_count
        del sim
        count *= 2
    _free()
    return largest, f"cap {_count_label(LARGEST_CAP)} reached"


def bench_passes(device: str, count: int, steps: int = 5) -> list[BenchRow]:
    """Where a step's time goes: each pass of the standard scene timed alone
    (:meth:`Simulation.profile_passes`; the device is synchronised around every pass, so the
    rows add up to more than a normal step on CUDA, where launches overlap)."""
    from .scene import load_scene
    from .solver import Simulation

    _free()
    sim = Simulation(load_scene(standard_scene(count)), device=device)
    sim.advance_steps(2)  # compile and warm up
    per_pass = sim.profile_passes(steps)
    total = sum(per_pass.values())
    rows = [
        BenchRow("passes", name, sim.particle_count, ms, notes=f"{100 * ms / total:.0f}% of the passes' sum")
        for name, ms in per_pass.items()
    ]
    del sim
    _free()
    return rows


def bench_paper(device: str, steps: int = 5, repeats: int = 5, warmup: int = 2) -> list[BenchRow]:
    """The seed paper's Table 1 cases on :func:`paper_scene`; ``ratio`` = our steps/s ÷ paper FPS."""
    wp.init()
    from .solver import SimulationBlowUp

    rows = []
    for count, fps, h, dt in PAPER_TABLE_1:
        case = f"Table 1, {count // 1024}k, h 1/{round(1 / h)}"
        try:
            t = _time_simulation(paper_scene(count, h, dt), device, steps, repeats, warmup)
        except SimulationBlowUp as exc:
            rows.append(_blow_up_row("paper", case, exc))
            continue
        steps_per_s = 1e3 / t.ms
        rows.append(
            _solver_row(
                "paper",
                case,
                t,
                f"{steps_per_s:.3g} steps/s vs paper {fps:g} FPS (i7-6700HQ, 4 cores); "
                f"cube {_cube_side(count)}³ for {count}",
                ratio=steps_per_s / fps,
            )
        )
    return rows
