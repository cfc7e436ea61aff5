"""The ``dfsph`` rows: wall time per simulated second of the standard dam break, each pressure
solver of :data:`~warp_erosion.solver.timestep.SOLVERS` side by side in one run, with the
density error it kept and (DFSPH) its iterations per step; then WCSPH again at the sound speed
that gives it DFSPH's mean compression (WCSPH's error ∝ (v/c)², so c' = c √(e_WCSPH / e_DFSPH)),
the comparison at equal density error."""

from __future__ import annotations

import math
import time

import numpy as np
import warp as wp

from ..config import load_scene_config
from ..scene import Scene
from ..solver import Simulation, SimulationBlowUp
from ..solver.timestep import SOLVERS
from .solver import count_label, standard_scene
from .table import BenchRow, join_notes
from .timing import blow_up_row, free_memory

__all__ = ["FLOW_FRAMES", "TIGHT_DENSITY_ERROR", "bench_dfsph"]

FLOW_FRAMES = 6
"""Frames (30 fps: 0.2 s of the dam break's collapse) timed after one untimed frame (compile,
first graph capture)."""

TIGHT_DENSITY_ERROR = 3e-4
"""A second DFSPH run at this ``[fluid].density_error`` (the default is 8.5e-4), with its own
matched WCSPH: WCSPH's cost grows as c ∝ 1/√error, DFSPH's with its iterations."""


def _compression(sim: Simulation) -> tuple[float, float]:
    rho = sim.density().astype(np.float64) / sim.config.fluid.rest_density
    excess = np.maximum(rho - 1.0, 0.0)
    return (float(excess.mean()), float(excess.max())) if excess.size else (0.0, 0.0)


def _run(count: int, solver: str, device: str, frames: int, fluid: dict | None = None) -> dict:
    data = standard_scene(count)
    data["fluid"]["solver"] = solver
    data["fluid"].update(fluid or {})
    sim = Simulation(Scene(load_scene_config(data), device=device), device=device)
    sim.advance_frame()  # compile and capture, untimed
    wp.synchronize_device(device)
    t0, steps0, start, cpu = sim.time, sim.step_count, time.perf_counter(), time.process_time()
    errors, iterations = [], []
    for _ in range(frames):
        sim.advance_frame()
        errors.append(_compression(sim))  # host read-back between frames, as a run's writers do
        if sim.solver_stats:
            iterations.append(
                (sim.solver_stats["density"]["iterations"], sim.solver_stats["divergence"]["iterations"])
            )
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    steps = max(1, sim.step_count - steps0)
    out = {
        "particles": sim.particle_count,
        "wall_per_second": wall / (sim.time - t0),
        "cpu_per_second": cpu / (sim.time - t0),
        "ms_per_step": 1e3 * wall / steps,
        "dt": (sim.time - t0) / steps,
        "mean_error": max(e[0] for e in errors),
        "max_error": max(e[1] for e in errors),
        "iterations": tuple(np.mean(iterations, axis=0)) if iterations else None,
        "graph": sim.use_graph,
        "sound_speed": sim.config.fluid.sound_speed,
    }
    del sim
    free_memory()
    return out


def bench_dfsph(device: str, sizes: tuple[int, ...], frames: int = FLOW_FRAMES) -> list[BenchRow]:
    """For each size, the standard dam break for ``frames`` frames: WCSPH at the scene's sound
    speed; then, for DFSPH at its default ``density_error`` and at :data:`TIGHT_DENSITY_ERROR`,
    the DFSPH run and WCSPH at the sound speed that matches its mean compression
    (c' = c √(e_WCSPH / e_DFSPH)). ``ms`` is wall time per simulated second; ``ratio`` reads
    "DFSPH takes this much less": the default WCSPH's over a DFSPH row's, a matched WCSPH row's
    own over its DFSPH row's."""
    rows: list[BenchRow] = []

    def measure(name: str, solver: str, keys: dict) -> dict | None:
        try:
            return _run(count, solver, device, frames, keys)
        except SimulationBlowUp as exc:
            rows.append(blow_up_row("dfsph", name, exc))
            return None

    for count in sizes:
        size = count_label(count)
        name = f"dam break {size}, {SOLVERS[0]}"
        first = measure(name, SOLVERS[0], {})
        if first:
            rows.append(_row(name, first, frames, 1.0))
        for keys in ({}, {"density_error": TIGHT_DENSITY_ERROR}):
            name = f"dam break {size}, dfsph" + (f", density_error {TIGHT_DENSITY_ERROR:g}" if keys else "")
            dfsph = measure(name, "dfsph", keys)
            if dfsph is None:
                continue
            base = first["wall_per_second"] if first else math.nan
            rows.append(_row(name, dfsph, frames, base / dfsph["wall_per_second"]))
            if not (first and dfsph["mean_error"] > 0):
                continue
            c = first["sound_speed"] * math.sqrt(first["mean_error"] / dfsph["mean_error"])
            name = f"dam break {size}, {SOLVERS[0]} at c = {c:.3g} m/s (the DFSPH row's error)"
            matched = measure(name, SOLVERS[0], {"sound_speed": c})
            if matched:
                rows.append(
                    _row(name, matched, frames, matched["wall_per_second"] / dfsph["wall_per_second"])
                )
    return rows


def _row(name: str, r: dict, frames: int, ratio: float) -> BenchRow:
    its = r["iterations"]
    return BenchRow(
        "dfsph",
        name,
        r["particles"],
        1e3 * r["wall_per_second"],
        "sim s",
        ratio,
        notes=join_notes(
            f"{frames} frames of 1/30 s",
            f"dt {r['dt']:.3g} s, {r['ms_per_step']:.3g} ms/step",
            f"CPU {r['cpu_per_second']:.3g} s per sim s",
            f"compression mean ≤ {100 * r['mean_error']:.2g}%, max {100 * r['max_error']:.2g}%",
            f"iterations/step density {its[0]:.1f}, divergence {its[1]:.1f}" if its else "",
            "CUDA graph" if r["graph"] else "",
        ),
    )
