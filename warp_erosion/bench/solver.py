"""The ``solver``, ``passes`` and ``paper`` rows: our solver on the standard configuration at
several sizes (from its lattice start and after a developed flow), where a step's time goes pass by
pass, and the seed paper's Table 1 cases next to the paper's frame rates."""

from __future__ import annotations

import logging

import warp as wp

from ..errors import InputError
from ..scene import load_scene
from ..solver import Simulation, SimulationBlowUp
from .table import BenchRow
from .timing import Timing, blow_up_row, fixed_step, free_memory, simulation_runner, solver_row, time_runners

__all__ = [
    "DEVELOPED_TIME",
    "LARGE_SIZES",
    "PAPER_TABLE_1",
    "bench_paper",
    "bench_passes",
    "bench_solver",
    "count_label",
    "paper_scene",
    "standard_scene",
]

LARGE_SIZES = (16_000_000, 100_000_000)
"""The CUDA bench's large rows (without ``--quick``), each from its lattice and after
:data:`DEVELOPED_TIME` of flow, with the default neighbour lists and without (``list_capacity``
0: 120 B a particle where the lists make it 280 B, fluid-only): issue 17's sizes. A size the device cannot
hold is a row saying so."""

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
# Scenes
# ------------------------------------------------------------------------------------------------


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
        "simulation": fixed_step(dt),
        "domain": {"lower": [0.0, 0.0, 0.0], "upper": [2.0 * side] * 3, "walls": "box"},
        "fluid": {
            "spacing": spacing,
            "smoothing_ratio": 2.0,
            "eos": "ideal_gas",
            "stiffness": 10.0,
            "block": [{"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": [side] * 3}],
        },
    }


def count_label(count: int) -> str:
    """1e4, 2e6, 1.6e7: a particle count as it reads in a case name."""
    mantissa, exponent = f"{count:.2g}".split("e") if "e" in f"{count:.2g}" else (f"{count}", "0")
    return f"{mantissa}e{int(exponent)}"


# ------------------------------------------------------------------------------------------------
# Rows
# ------------------------------------------------------------------------------------------------


def _time_simulation(
    scene_dict: dict, device: str, steps: int, repeats: int, warmup: int, settle: float = 0.0, **options
) -> Timing:
    """ms per step of the scene, median of ``repeats`` batches of ``steps`` (after ``settle``
    seconds of simulated flow, see :func:`~warp_erosion.bench.timing.simulation_runner`);
    ``options`` go to the :class:`Simulation`."""
    runner = simulation_runner(scene_dict, device, steps, warmup, settle=settle, **options)
    timing = time_runners([runner], device, repeats)[0]
    del runner
    free_memory()
    return timing


def bench_solver(
    device: str,
    sizes: tuple[int, ...] = (10**4, 10**5, 10**6),
    steps: int = 5,
    repeats: int = 5,
    warmup: int = 2,
    developed: tuple[int, ...] = (),
    without_lists: tuple[int, ...] = (),
) -> list[BenchRow]:
    """Our solver on :func:`standard_scene` at each size in ``sizes``, from its lattice start and,
    for the sizes in ``developed``, again after :data:`DEVELOPED_TIME` of flow; the sizes in
    ``without_lists`` once more with no neighbour lists (``list_capacity`` 0). A size refused for
    the device's memory, or that fails to allocate, is a row saying so."""
    wp.init()
    rows = []
    for count in sizes:
        for lists in (None, 0) if count in without_lists else (None,):
            for settle in (0.0, DEVELOPED_TIME) if count in developed else (0.0,):
                case = f"standard {count_label(count)}" + (f", after {settle:g} s of flow" if settle else "")
                case += ", no lists" if lists == 0 else ""
                try:
                    t = _time_simulation(
                        standard_scene(count), device, steps, repeats, warmup, settle, list_capacity=lists
                    )
                except SimulationBlowUp as exc:
                    rows.append(blow_up_row("solver", case, exc))
                    continue
                except (InputError, MemoryError, RuntimeError) as exc:  # too large for the device
                    free_memory()
                    rows.append(blow_up_row("solver", case, str(exc).splitlines()[0][:120]))
                    break
                start = "from the lattice" if not settle else "the dam break under way"
                rows.append(solver_row("solver", case, t, f"Tait c 20 m/s, smoothing_ratio 2; {start}"))
    return rows


def bench_passes(device: str, count: int, steps: int = 5, settle: float = 0.0) -> list[BenchRow]:
    """Where a step's time goes: each pass of the standard scene timed alone
    (:meth:`Simulation.profile_passes`; the device is synchronised around every pass, so the
    rows add up to more than a normal step on CUDA, where launches overlap). With ``settle`` > 0
    after that much simulated time of the dam break (whole frames), the developed flow."""
    free_memory()
    sim = Simulation(load_scene(standard_scene(count)), device=device)
    sim.advance_steps(2)  # compile and warm up
    while sim.time < settle:
        sim.advance_frame()
    per_pass = sim.profile_passes(steps)
    total = sum(per_pass.values())
    when = f", after {settle:g} s of flow" if settle else ""
    rows = [
        BenchRow(
            "passes", name + when, sim.particle_count, ms, notes=f"{100 * ms / total:.0f}% of the passes' sum"
        )
        for name, ms in per_pass.items()
    ]
    del sim
    free_memory()
    return rows


def bench_paper(device: str, steps: int = 5, repeats: int = 5, warmup: int = 2) -> list[BenchRow]:
    """The seed paper's Table 1 cases on :func:`paper_scene`; ``ratio`` = our steps/s ÷ paper FPS."""
    wp.init()
    rows = []
    for count, fps, h, dt in PAPER_TABLE_1:
        case = f"Table 1, {count // 1024}k, h 1/{round(1 / h)}"
        try:
            t = _time_simulation(paper_scene(count, h, dt), device, steps, repeats, warmup)
        except SimulationBlowUp as exc:
            rows.append(blow_up_row("paper", case, exc))
            continue
        steps_per_s = 1e3 / t.ms
        rows.append(
            solver_row(
                "paper",
                case,
                t,
                f"{steps_per_s:.3g} steps/s vs paper {fps:g} FPS (i7-6700HQ, 4 cores); "
                f"cube {_cube_side(count)}³ for {count}",
                ratio=steps_per_s / fps,
            )
        )
    return rows
