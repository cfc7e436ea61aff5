"""One benchmark table for warp_erosion (issue 8): every row measured in one run, on one device.

Run ``python -m warp_erosion.bench [--device cpu|cuda|auto] [--quick] [--full]
[--only solver,peer,paper,sampling,render,usd] [--markdown docs/performance.md]``.

Groups of rows:

- ``peer``: NVIDIA Warp's own ``warp.examples.core.example_sph`` (its ``Example`` class, imported,
  on its own configuration: 62,499 particles, h = 0.8, dt = 0.008, an 80³ box) next to our solver
  on a scene that reproduces it (:func:`example_scene`), then both with the example's lattice at
  spacing h/2 (~33 neighbours inside the fluid, ~27 on average with its surface). ``ratio`` is
  our ms/step over the example's (< 1: ours is faster). What differs between the two is listed
  in :data:`PEER_DIFFERENCES`. Each timed frame of the example restarts from its initial state,
  restored outside the timed span: at h/2 its lattice blows apart (measured on an H100: 4 m/s
  after one substep, 50 m/s after 40; 27 neighbours fall to 19 within 40 substeps and to 0.3
  within 200), so peer batches are 10 substeps on CUDA (2, or 5 without ``--quick``, on CPU)
  rather than its 40. Ours steps on: it stays near its start.
- ``solver``: our solver on the standard configuration (:func:`standard_scene`: a cube of fluid at
  one end of a walled box, smoothing_ratio 2, ~33 neighbours inside the fluid) at 1e4, 1e5, 1e6
  particles (on CPU 1e6 only with ``--full``); on CUDA also the largest count that fits, found by
  doubling from 1e6 until allocation fails (capped at :data:`LARGEST_CAP`; skipped with
  ``--quick``).
- ``paper``: the seed paper's Table 1 (§5.1) cases, a cube of fluid at the paper's h and dt
  (:data:`PAPER_TABLE_1`), as steps per second next to the paper's FPS on a 4-core i7-6700HQ.
  ``ratio`` is our steps/s over the paper's FPS, taking one paper frame as one step.
- ``sampling``, ``usd``, ``render``: rows of :mod:`warp_erosion.bench_sampling`,
  :mod:`warp_erosion.bench_usd` and :mod:`warp_erosion.bench_render` at modest sizes, each module
  imported on its own so that a missing or unfinished one skips its rows (the reason is printed).

Timing: ``time.perf_counter()`` around a batch of steps, with ``wp.synchronize_device`` before and
after, after warm-up steps (kernel compile and module load, first grid allocation, the first
stability check); each row is the median over ``repeats`` batches. Our solver is timed through
:meth:`Simulation.step` only, so the table measures whatever ``Simulation`` does (graph capture,
particle sorting, its every-10-steps stability check) without reaching into it.

Memory per particle: on a CUDA device with a memory pool, the growth of
``wp.get_mempool_used_mem_current`` from before the solver is built to after its first steps, over the
particle count ("pool": every device allocation, neighbour grids included). Elsewhere the bytes of
the ``wp.array`` attributes of the solver object, its state and its neighbour grid ("arrays"; the
example's ``wp.HashGrid`` is not counted).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import difflib
import gc
import importlib
import logging
import math
import os
import platform
import re
import shlex
import statistics
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import warp as wp

__all__ = [
    "GROUPS",
    "LARGEST_CAP",
    "PAPER_TABLE_1",
    "PEER_DIFFERENCES",
    "BenchRow",
    "bench_modules",
    "bench_paper",
    "bench_peer",
    "bench_solver",
    "example_scene",
    "format_table",
    "main",
    "paper_scene",
    "run_benchmarks",
    "standard_scene",
    "write_markdown",
]

GROUPS = ("solver", "passes", "peer", "paper", "sampling", "render", "usd")
LARGEST_CAP = 20_000_000
PEER_SCALED_H = 0.3
"""h of the large peer case: the example's n = 80·20·20/h³ is then 1.19 M particles."""
"""The doubling search for the largest solver that fits stops below this particle count."""

PAPER_TABLE_1 = (
    # (particles, approximate FPS, h [m], dt [s]) as printed in the seed paper's Table 1 (§5.1).
    (2**13, 30.0, 1.0 / 16.0, 0.0001),
    (2**14, 12.0, 1.0 / 16.0, 0.002),
    (2**15, 6.0, 1.0 / 20.0, 0.002),
)

PEER_DIFFERENCES = (
    "Integrator: the example's symplectic Euler (kick, drift and a bounds pass: 3 launches) against "
    "our Velocity Verlet, whose position update, wall projection and cell keys are one launch and "
    "whose velocity update runs inside the force kernel.",
    "Spacing: the example's lattice spacing is its h (0.8), jittered by 0.001 h, so its neighbours "
    "sit on the rim of the kernel; ours uses smoothing_ratio 1 for that row (spacing = h = 0.8, no "
    "jitter). The h/2 rows use spacing 0.4 with the same h = 0.8 (our smoothing_ratio 2).",
    "Mass and rest density: the example's m = 0.01 h³ with rest density 1 starts its fluid at "
    "ρ ≈ 0.016 (0.08 at h/2), so its pressure k(ρ - ρ0) is ≈ -20 everywhere; ours sets "
    "m = ρ0 / Σ W, so ρ = ρ0 = 1 at the start.",
    "Pressure force: the example's (p_i + p_j) / (2 ρ_j) with the opposite sign (PHYSICS.md §2); "
    "ours the symmetric p_i/ρ_i² + p_j/ρ_j². Same EOS form (ideal gas, k = 20, p0 = 0), same "
    "viscosity μ = 0.025 (Müller), same gravity -0.1 m/s², no surface tension, no artificial "
    "viscosity (compiled out in ours), no pressure clamp.",
    "Boundaries: the example clamps x, z and the floor (no ceiling) and multiplies the normal "
    "velocity by -0.95; ours has all six walls of the 80³ box with restitution 0.95, plus mirrored "
    "wall particles in the density and force kernels.",
    "Blocks: the example's lattice starts on the walls (x = 0) with 62,499 of its 25×100×25 sites "
    "filled; ours fills the block 20×80×20 (10×40×10 at h/2) whole, half a spacing off the walls: "
    "62,500 particles. Its lattice points sit on hash-cell boundaries (x = k h, jittered by 0.001 h), "
    "so cells hold 0 to 8 particles instead of 1, which costs the neighbour loops of either solver "
    "time; the rows 'ours, …, example_sph's positions' start our solver from the example's exact "
    "initial positions (with our particle mass), so that their ratio compares the solvers, not the "
    "lattice placement.",
    "Neighbour grid: the example's wp.HashGrid of 25³ cells of size h aliases its 80-high column 4 "
    "times (2 at h/2); ours is a dense grid over the 80³ box, sorted by cell each step, its cells h/2 "
    "on CUDA and h on the CPU, coarsened to at most 32 cells per particle (0.78 ≈ h on CUDA here).",
    "Checks: ours reads back a NaN/speed check after every batch of steps (once per frame on CUDA, "
    "every 10 steps on the CPU: a device-to-host copy and a wait), and gathers the particle arrays "
    "into cell order before it; the example does neither.",
    "Timing: each of the example's timed frames restarts from its initial positions and "
    "velocities (its h/2 lattice blows apart within tens of substeps: its wrong-signed pressure "
    "repels); ours steps on, as a user would run it. `a→b neighbours` in the notes is the mean "
    "neighbour count at the start and at the end of the timed steps.",
    "The h/2 example is a subclass that re-lays the example's 62,499 particles with its own "
    "initialize_particles kernel at spacing h/2 after construction: its constructor computes n and "
    "allocates from h in one go, so no attribute can be set before its arrays are built.",
    "The scaled h/2 case (CUDA, or --full): the h/2 example with h = 0.3 instead of 0.8, so that its "
    "n = 80·20·20/h³ is 1.19 M particles (issue 8 quotes it at that size); its constructor assigns "
    "h = 0.8 itself, so a subclass property keeps 0.3, and n, mass, dt and its grid follow from h "
    "as the example's own note intends. Ours: the same scene at spacing 0.15, h 0.3.",
)

# Sizes of the module benchmarks by mode.
_MODULE_SIZES = {
    "sampling": {"quick": (10**4,), "default": (10**4, 10**5)},
    "usd": {"quick": (10**4,), "default": (10**4, 10**5)},
    "render": {"quick": (10**4,), "default": (10**4, 10**5)},
}

log = logging.getLogger(__name__)


@dataclasses.dataclass
class BenchRow:
    """One row of the table; ``ms`` is per ``per`` (a solver step, a frame, a call)."""

    group: str
    case: str
    particles: int
    ms: float
    per: str = "step"
    ratio: float = math.nan
    bytes_per_particle: float = math.nan
    memory: str = ""
    """What ``bytes_per_particle`` counts: "pool", "arrays" or "disk"."""
    notes: str = ""

    @property
    def rate(self) -> float:
        """Particles × steps (or frames, calls) per second."""
        return self.particles / (self.ms * 1e-3) if self.ms > 0 and self.particles else math.nan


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


def example_scene(spacing: float, smoothing_length: float, block_upper) -> dict:
    """A scene dict reproducing ``example_sph``'s configuration as closely as our physics allows:
    its box, gravity, EOS constants, viscosity and dt, with a lattice of ``spacing`` filling
    ``[0, block_upper]`` and the given support radius (see :data:`PEER_DIFFERENCES`)."""
    return {
        "name": "example_sph_peer",
        "simulation": {**_fixed_step(0.01 * smoothing_length), "gravity": [0.0, -0.1, 0.0]},
        "domain": {
            "lower": [0.0, 0.0, 0.0],
            "upper": [80.0, 80.0, 80.0],
            "walls": "box",
            "restitution": 0.95,
        },
        "fluid": {
            "rest_density": 1.0,
            "spacing": spacing,
            "smoothing_ratio": smoothing_length / spacing,
            "viscosity": 0.025,
            "artificial_viscosity": 0.0,
            "eos": "ideal_gas",
            "stiffness": 20.0,
            "rest_pressure": 0.0,
            "clamp_negative_pressure": False,
            "block": [{"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": list(block_upper)}],
        },
    }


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
    from .state import FLUID, ParticleSet

    n = len(positions)
    mass = float(particles.mass[particles.phase == FLUID][0])
    return ParticleSet(positions, np.zeros((n, 3)), np.full(n, mass), np.full(n, FLUID))


def _simulation_runner(
    scene_dict: dict, device: str, steps: int, warmup: int, positions: np.ndarray | None = None
) -> _Runner:
    """Our solver on the scene, warmed up; a batch is :meth:`Simulation.advance_steps` of ``steps``
    (the production path: cell-order gather, CUDA graph replay where available).
    ``positions`` replaces the scene's initial particles (same mass) when given."""
    from .scene import load_scene
    from .simulation import Simulation

    _free()
    scene = load_scene(scene_dict)
    if positions is not None:
        scene.particles = _with_positions(scene.particles, positions)
    start = wp.array(scene.particles.positions, dtype=wp.vec3, device=device)
    neighbours_start = _mean_neighbours(start, scene.config.fluid.smoothing_length, device)
    del start
    pool_before = _pool_bytes(device)
    with _warnings_of("warp_erosion") as warnings:
        sim = Simulation(scene, device=device)
        sim.advance_steps(warmup)  # compiles, captures the graph, loads the check kernel
    bytes_pp, memory = _memory_per_particle(
        device, pool_before, (sim, sim.state, sim.neighbours, sim._arrays_sorted), sim.particle_count
    )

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


def _time_simulation(scene_dict: dict, device: str, steps: int, repeats: int, warmup: int) -> _Timing:
    """ms per :meth:`Simulation.step` of the scene, median of ``repeats`` batches of ``steps``."""
    runner = _simulation_runner(scene_dict, device, steps, warmup)
    timing = _time_runners([runner], device, repeats)[0]
    del runner
    _free()
    return timing


def _count_label(count: int) -> str:
    """1e4, 2e6, 1.6e7: a particle count as it reads in a case name."""
    mantissa, exponent = f"{count:.2g}".split("e") if "e" in f"{count:.2g}" else (f"{count}", "0")
    return f"{mantissa}e{int(exponent)}"


def _notes(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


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
) -> list[BenchRow]:
    """Our solver on :func:`standard_scene` at each size in ``sizes``; with ``find_largest`` also the
    largest count that fits on the device, doubling from ``max(sizes)`` until allocation fails or
    :data:`LARGEST_CAP` is reached."""
    wp.init()
    from .simulation import SimulationBlowUp

    rows = []
    for count in sizes:
        try:
            t = _time_simulation(standard_scene(count), device, steps, repeats, warmup)
        except SimulationBlowUp as exc:
            rows.append(_blow_up_row("solver", f"standard {_count_label(count)}", exc))
            continue
        rows.append(
            _solver_row("solver", f"standard {_count_label(count)}", t, "Tait c 20 m/s, smoothing_ratio 2")
        )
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
    from .simulation import Simulation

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
    from .simulation import Simulation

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
    from .simulation import SimulationBlowUp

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


# ------------------------------------------------------------------------------------------------
# NVIDIA Warp's example_sph
# ------------------------------------------------------------------------------------------------


def _example_classes():
    from warp.examples.core import example_sph

    class ExampleHalfSpacing(example_sph.Example):
        """The example with its particles re-laid at lattice spacing h/2 by its own kernel: the
        same particle count, h, dt and box, its block halved on every side."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            spacing = 0.5 * self.smoothing_length
            wp.launch(
                example_sph.initialize_particles,
                dim=self.n,
                inputs=[self.x, spacing, 0.5 * self.width, 0.5 * self.height, 0.5 * self.length],
            )

    class ExampleHalfSpacingScaled(ExampleHalfSpacing):
        """The h/2 example with h = :data:`PEER_SCALED_H` instead of its 0.8: the constructor
        derives n, mass, dt and its grid from h (the example's own note: "change this to adjust
        number of particles"), so its assignment of 0.8 is ignored here."""

        smoothing_length = property(lambda self: PEER_SCALED_H, lambda self, value: None)

    return example_sph.Example, ExampleHalfSpacing, ExampleHalfSpacingScaled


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


def _example_runner(example_cls, device: str, substeps: int) -> _Runner:
    """The example, warmed up; a batch is one ``step()`` (one frame) with
    ``sim_step_to_frame_ratio`` set to ``substeps``. Every batch starts from the example's initial
    positions and velocities (restored outside the timed span): its h/2 lattice blows apart within
    tens of substeps, which would time a thinning gas."""
    _free()
    pool_before = _pool_bytes(device)
    with wp.ScopedDevice(device), _scoped_timers_off():
        example = example_cls(stage_path=None)  # compiles/loads its module: not timed
        # copies: on the CPU, numpy() is a view of the device array itself
        x0, v0 = example.x.numpy().copy(), example.v.numpy().copy()

        def reset(x=example.x, v=example.v) -> None:
            x.assign(x0)
            v.assign(v0)

        example.sim_step_to_frame_ratio = 1
        example.step()  # warm-up: first hash-grid build and launch of every kernel
        bytes_pp, memory = _memory_per_particle(device, pool_before, (example,), example.n)
        example.sim_step_to_frame_ratio = substeps
        reset()
        neighbours_start = _mean_neighbours(example.x, example.smoothing_length, device)

    def finish(example=example) -> float:
        return _mean_neighbours(example.x, example.smoothing_length, device)

    return _Runner(
        example.step,
        substeps,
        reset,
        finish,
        example.n,
        bytes_pp,
        memory,
        neighbours_start,
        example.dt,
        [],
        x0,
    )


def bench_peer(
    device: str, substeps: int = 40, repeats: int = 5, warmup: int = 2, scaled: bool = False
) -> list[BenchRow]:
    """``example_sph`` on its own configuration and ours on the same, at lattice spacing h and h/2;
    ours twice: on our lattice filling the example's block, and from the example's own positions.
    With ``scaled`` also the h/2 case at h = :data:`PEER_SCALED_H` (1.19 M particles), the size
    at which issue 8 quotes the example."""
    wp.init()
    try:
        example, example_half, example_scaled = _example_classes()
    except ImportError as exc:
        print(f"peer: skipped, warp.examples.core.example_sph is not importable ({exc})")
        return []
    from .simulation import SimulationBlowUp

    h = 0.8  # the example's smoothing_length
    cases = [
        ("spacing h", example, h, h, (20.0, 80.0, 20.0)),
        ("spacing h/2", example_half, h, 0.5 * h, (10.0, 40.0, 10.0)),
    ]
    if scaled:
        label = f"spacing h/2, h {PEER_SCALED_H:g}"
        cases.append((label, example_scaled, PEER_SCALED_H, 0.5 * PEER_SCALED_H, (10.0, 40.0, 10.0)))
    rows = []
    for label, example_cls, h, spacing, block in cases:
        names = [
            f"warp example_sph, {label}",
            f"ours, {label}, our lattice",
            f"ours, {label}, example_sph's positions",
        ]
        scene = example_scene(spacing, h, block)
        try:
            theirs = _example_runner(example_cls, device, substeps)
            runners = [
                theirs,
                _simulation_runner(scene, device, substeps, warmup),
                _simulation_runner(scene, device, substeps, warmup, theirs.initial_positions),
            ]
            timings = _time_runners(runners, device, repeats)
        except SimulationBlowUp as exc:
            rows += [_blow_up_row("peer", name, exc) for name in names]
            continue
        finally:
            runners = theirs = None
            _free()
        notes = [f"symplectic Euler; step() with {substeps} substeps/frame (its own: 40)"]
        notes += [f"Velocity Verlet; smoothing_ratio {h / spacing:g}"] * 2
        for name, timing, note in zip(names, timings, notes, strict=True):
            rows.append(_solver_row("peer", name, timing, note, ratio=timing.ms / timings[0].ms))
    return rows


# ------------------------------------------------------------------------------------------------
# The other modules' benchmarks
# ------------------------------------------------------------------------------------------------


def _import_bench(name: str):
    """The module ``warp_erosion.bench_<name>``, or None (the reason printed) if it fails to import."""
    try:
        return importlib.import_module(f"warp_erosion.bench_{name}")
    except Exception as exc:  # a missing or unfinished module skips its rows, it does not stop the table
        print(f"{name}: skipped, warp_erosion.bench_{name} does not import ({type(exc).__name__}: {exc})")
        return None


def _sampling_rows(module, device: str, sizes, repeats: int) -> list[BenchRow]:
    rows = []
    for r in module.bench_sampling(device, sizes, repeats):
        case, _, detail = r["name"].partition(" (")
        rows.append(
            BenchRow(
                "sampling",
                case,
                int(r["samples"]),
                float(r["ms"]),
                "call",
                float(r["ratio_vs_trimesh"]),
                notes=_notes(
                    detail.replace("), ", "; ").rstrip(")"), f"on {r['device']}", "Stanford bunny surface"
                ),
            )
        )
    return rows


def _usd_rows(module, sizes, frames: int) -> list[BenchRow]:
    rows = []
    for r in module.bench_usd(sizes, frames, None):
        rows.append(
            BenchRow(
                "usd",
                f"UsdCacheWriter {r['name']}",
                int(r["points"]),
                float(r["ms_per_frame"]),
                "frame",
                bytes_per_particle=r["bytes_per_frame"] / r["points"],
                memory="disk",
                notes=f"host only; median of {frames} frames; fluid + solid groups",
            )
        )
    return rows


def _render_rows(module, device: str, sizes, width: int, height: int, repeats: int) -> list[BenchRow]:
    rows = []
    for r in module.bench_render(device, sizes, width, height, repeats):
        rows.append(
            BenchRow(
                "render",
                r["name"],
                int(r["splats"]),
                float(r["ms_per_frame"]),
                "frame",
                notes=f"{r.get('resolution', f'{width}x{height}')}; unit sphere of splats",
            )
        )
    return rows


def bench_modules(device: str, groups, quick: bool) -> list[BenchRow]:
    """Rows of the sampling, USD and render benchmark modules among ``groups``."""
    wp.init()
    mode = "quick" if quick else "default"
    repeats = 3 if quick else 5
    rows: list[BenchRow] = []
    for name in ("sampling", "usd", "render"):
        if name not in groups:
            continue
        module = _import_bench(name)
        if module is None:
            continue
        sizes = _MODULE_SIZES[name][mode]
        try:
            if name == "sampling":
                rows += _sampling_rows(module, device, sizes, repeats)
            elif name == "usd":
                rows += _usd_rows(module, sizes, 3 if quick else 5)
            else:
                width, height = (640, 360) if quick or not wp.get_device(device).is_cuda else (1920, 1080)
                rows += _render_rows(module, device, sizes, width, height, repeats)
        except Exception as exc:  # an unfinished module must not lose the rest of the table
            detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
            print(f"{name}: skipped, bench_{name} failed ({detail})")
    return rows


# ------------------------------------------------------------------------------------------------
# The table
# ------------------------------------------------------------------------------------------------


def run_benchmarks(device: str, groups=GROUPS, quick: bool = False, full: bool = False) -> list[BenchRow]:
    """Every row of the requested ``groups`` on ``device``, in the order of :data:`GROUPS`."""
    wp.init()
    is_cuda = wp.get_device(device).is_cuda
    repeats = 5  # also with --quick: a shared CPU's slow spells need a median of more than 3
    steps = (10 if quick else 40) if is_cuda else (2 if quick else 5)
    sizes = (10**4, 10**5, 10**6) if is_cuda or full else (10**4, 10**5)
    rows: list[BenchRow] = []
    for group in GROUPS:
        if group not in groups:
            continue
        if group == "solver":
            rows += bench_solver(device, sizes, steps, repeats, find_largest=is_cuda and not quick)
        elif group == "passes":
            rows += bench_passes(device, 10**6 if is_cuda else 10**5, steps)
        elif group == "peer":
            rows += bench_peer(device, 10 if is_cuda else steps, repeats, scaled=is_cuda or full)
        elif group == "paper":
            rows += bench_paper(device, steps, repeats)
    rows += bench_modules(device, groups, quick)
    return rows


_COLUMNS = ("group", "case", "particles", "ms", "per", "rate [1/s]", "ratio", "memory/particle", "notes")


def _fmt(value: float, spec: str) -> str:
    return "—" if value is None or not math.isfinite(value) else format(value, spec)


def _cells(row: BenchRow) -> list[str]:
    memory = (
        f"{row.bytes_per_particle:.0f} B ({row.memory})" if math.isfinite(row.bytes_per_particle) else "—"
    )
    ms = _fmt(row.ms, ".4g")
    return [
        row.group,
        row.case,
        str(row.particles) if row.particles else "—",
        ms,
        row.per,
        _fmt(row.rate, ".3g"),
        _fmt(row.ratio, ".2f"),
        memory,
        row.notes.replace("|", "/"),
    ]


def format_table(rows: list[BenchRow]) -> str:
    """A Markdown table, columns padded so that it also reads as plain text."""
    body = [list(_COLUMNS)] + [_cells(r) for r in rows]
    widths = [max(len(line[k]) for line in body) for k in range(len(_COLUMNS))]
    right = {2, 3, 5, 6, 7}

    def line(cells: list[str]) -> str:
        return (
            "| "
            + " | ".join(
                c.rjust(w) if k in right else c.ljust(w)
                for k, (c, w) in enumerate(zip(cells, widths, strict=True))
            )
            + " |"
        )

    rule = (
        "|"
        + "|".join(("-" * (w + 1) + ":") if k in right else "-" * (w + 2) for k, w in enumerate(widths))
        + "|"
    )
    return "\n".join([line(body[0]), rule] + [line(c) for c in body[1:]])


_PREAMBLE = """# Performance

Generated by `python -m warp_erosion.bench` (`warp_erosion/bench.py`); one section per device,
replaced when the benchmark runs again on that device. Every row of a section was measured in one run
on that device. `ms` is per `per` (a solver step, a rendered or written frame, a sampler call);
`rate` is particles × steps (or frames, calls) per second; `ratio` is our ms/step over NVIDIA Warp's
`example_sph` (peer rows, < 1: ours is faster), our steps/s over the paper's FPS (paper rows), or the
speed against trimesh (sampling rows). `memory/particle` counts the CUDA memory pool's growth
(pool), the solver's Warp arrays (arrays; ours with its neighbour grid, the example's without its
hash grid) or the bytes on disk (disk).
No number here is asserted by a test.
"""

_SECTION = re.compile(r"<!-- bench-section: (?P<key>.*?) -->\n.*?<!-- /bench-section -->\n?", re.S)


def _device_key(device) -> str:
    """The section key: ``wp.get_device(d).name``, with the processor model for a CPU (whose Warp
    name is just "CPU")."""
    device = wp.get_device(device)
    if device.is_cuda:
        return device.name
    model = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for text in Path("/proc/cpuinfo").read_text().splitlines():
            if text.startswith("model name"):
                model = text.split(":", 1)[1].strip()
                break
    return f"{device.name} ({model}, {os.cpu_count()} cores visible)"


def _section(key: str, device, table: str, command: str, groups) -> str:
    device = wp.get_device(device)
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"<!-- bench-section: {key} -->",
        f"## {key}",
        "",
        f"- device: `{device.alias}`, {device.name}",
        f"- date: {now}; Warp {wp.__version__}; Python {platform.python_version()}",
        f"- command: `{command}`",
        "",
        table,
        "",
    ]
    if "peer" in groups:
        lines += ["What differs between `example_sph` and our scene for it:", ""]
        lines += [f"- {text}" for text in PEER_DIFFERENCES]
        lines.append("")
    lines.append("<!-- /bench-section -->")
    return "\n".join(lines) + "\n"


def write_markdown(path: str | Path, table: str, device, command: str, groups=GROUPS) -> None:
    """Write ``table`` as this device's section of ``path``, keeping the other devices' sections
    (and replacing an earlier section for the same device)."""
    path = Path(path)
    key = _device_key(device)
    text = path.read_text(encoding="utf-8") if path.is_file() else _PREAMBLE
    new = _section(key, device, table, command, groups)
    sections = {m["key"]: m.group(0) for m in _SECTION.finditer(text)}
    preamble = _SECTION.sub("", text).rstrip() + "\n"
    sections[key] = new
    out = preamble + "".join("\n" + (s if s.endswith("\n") else s + "\n") for s in sections.values())
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(out, encoding="utf-8")


# ------------------------------------------------------------------------------------------------
# Command line
# ------------------------------------------------------------------------------------------------


def _parse_groups(text: str) -> tuple[str, ...]:
    names = tuple(g.strip() for g in text.split(",") if g.strip())
    for name in names:
        if name not in GROUPS:
            close = difflib.get_close_matches(name, GROUPS, n=1)
            hint = f' (did you mean "{close[0]}"?)' if close else ""
            raise argparse.ArgumentTypeError(f"unknown group {name!r}{hint}; groups: {','.join(GROUPS)}")
    return names


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m warp_erosion.bench",
        description="One benchmark table for warp_erosion, every row measured now on one device.",
    )
    p.add_argument("--device", default="auto", help="cpu, cuda, cuda:N or auto (CUDA when present)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="fewer steps per timed batch, smaller module sizes, no largest-size search",
    )
    p.add_argument("--full", action="store_true", help="on CPU, also the 1e6-particle solver row")
    p.add_argument(
        "--only",
        type=_parse_groups,
        default=GROUPS,
        help=f"comma-separated groups (default: {','.join(GROUPS)})",
    )
    p.add_argument("--markdown", metavar="PATH", help="also write the table as this device's section of PATH")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    logging.getLogger("warp").setLevel(logging.WARNING)
    wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
    from .config import SceneError
    from .simulation import resolve_device

    try:
        device = resolve_device(args.device)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    wp.init()
    dev = wp.get_device(device)
    print(f"device {dev.alias} ({dev.name}), Warp {wp.__version__}; groups: {','.join(args.only)}")
    rows = run_benchmarks(device, args.only, quick=args.quick, full=args.full)
    table = format_table(rows)
    print(table)
    if args.markdown:
        command = "python -m warp_erosion.bench " + " ".join(shlex.quote(a) for a in argv)
        write_markdown(args.markdown, table, device, command.strip(), args.only)
        print(f"wrote the {_device_key(device)} section of {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
