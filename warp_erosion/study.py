"""Accuracy and stability studies: error against wall time, and what stiff or extreme scenes do.

    python -m warp_erosion.study accuracy [--device cpu|cuda|auto] [--quick] [--docs DIR]
    python -m warp_erosion.study stability [--device cpu|cuda|auto] [--quick] [--docs DIR]

``accuracy`` runs three validation cases (../shared/design/PHYSICS.md §4) over a grid of settings
and times each run:

- **dam break** (Martin & Moyce 1952): the surge front Z = x_front/a against T = t sqrt(2g/a),
  compared at every measured T of both series (MAE, RMSE and max error of Z);
- **hydrostatic column**: a column relaxed to rest in a box; L2 relative error of the pressure
  against ρ0 g (H - y), max |ρ/ρ0 - 1| and the drift of the column height (its volume);
- **surface sampling**: total-variation distance between the per-triangle sample fractions and
  the area fractions of the bunny, against the sample count, beside its expected value for an
  ideal area-weighted sampler.

It computes the Pareto front (wall time, error) of each case, writes Markdown tables and a log-log
plot (``docs/images/accuracy_<device>.png``, needs matplotlib: ``pip install warp_erosion[study]``)
into ``docs/accuracy.md``. ``stability`` runs :data:`STABILITY_CASES` and writes
``docs/stability.md``. Each report keeps one section per device, so a run on ``cuda`` replaces the
CUDA section and leaves the CPU one. A full run writes into ``./docs`` unless ``--docs`` says
elsewhere; ``--quick`` (fewer, coarser settings) writes only where ``--docs`` is given.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import datetime
import json
import logging
import math
import os
import platform
import re
import sys
import time
import tomllib
import typing
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

from .config import SceneConfig, SceneError, load_scene_config
from .scene import Scene, builtin_scene_path, poly6_lattice_sum
from .simulation import Simulation, SimulationBlowUp, resolve_device
from .state import FLUID

__all__ = [
    "ALLOWED_OUTCOMES",
    "NOT_AVAILABLE",
    "STABILITY_CASES",
    "AccuracyPlan",
    "StabilityCase",
    "accuracy_findings",
    "accuracy_markdown",
    "accuracy_study",
    "add_pareto_flags",
    "add_self_convergence",
    "binomial_mean_absolute_deviation",
    "compare_front",
    "dam_break_scene",
    "expected_tv_distance",
    "find_reference_data",
    "has_config_key",
    "hydrostatic_scene",
    "internal_energy",
    "load_martin_moyce",
    "main",
    "pareto_front",
    "plot_accuracy",
    "run_dam_break",
    "run_hydrostatic",
    "run_sampling",
    "run_stability_case",
    "spiky_gradient_moment",
    "stability_markdown",
    "stability_study",
    "surge_front",
    "write_report",
]

STABLE = "stable"
STOPPED = "stopped with a clear message"
CLAMPED = "clamped dt"
NOT_AVAILABLE = "not available"
ENERGY_GAIN_NOTE = 0.01
"""A stability case whose energy rises more than this fraction above E0 gets a note."""
ALLOWED_OUTCOMES = (STABLE, STOPPED, CLAMPED)
"""The outcomes a stability case may end in; "not available" only where a feature is missing."""

FRONT_PERCENTILE = 99.5
"""The surge front is this percentile of x over the bottom layer (see :func:`surge_front`)."""
FRONT_LAYER_SPACINGS = 2.0
"""Bottom layer: particles less than this many spacings above the floor."""
FRONT_FPS = 120.0
"""Output rate of the dam-break runs: the front is read every 1/120 s (ΔT ≈ 0.08)."""
HYDROSTATIC_FPS = 500.0
"""Output rate of the hydrostatic runs: the relaxation damps velocities once per frame."""
RELAX_TIME_CONSTANT = 0.02
"""τ [s] of the kinetic damping v ← v exp(-Δt/τ) during a hydrostatic column's relaxation."""
HYDROSTATIC_SNAPSHOT_INTERVAL = 0.02
"""[s] between the snapshots, over the second half of the free run, that the measures average."""


# --------------------------------------------------------------------------------------------
# Reference data and metrics
# --------------------------------------------------------------------------------------------


def find_reference_data(name: str = "martin_moyce_1952.csv") -> Path | None:
    """The reference data file ``name``: in ``$WARP_EROSION_DATA``, ``<repo>/../shared/data``,
    ``<repo>/shared/data`` or ``./shared/data``, whichever holds it first; None if none does."""
    repo = Path(__file__).resolve().parent.parent
    candidates = [
        *([Path(os.environ["WARP_EROSION_DATA"])] if os.environ.get("WARP_EROSION_DATA") else []),
        repo.parent / "shared" / "data",
        repo / "shared" / "data",
        Path.cwd() / "shared" / "data",
    ]
    for folder in candidates:
        if (folder / name).is_file():
            return folder / name
    return None


def load_martin_moyce(path: str | Path | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Martin & Moyce (1952) surge-front data: ``{series: (T, Z)}``, float64, sorted by T.

    The CSV has columns ``series,T,Z`` after ``#`` comment lines; T = t sqrt(2g/a), Z = z/a.
    """
    path = find_reference_data() if path is None else Path(path)
    if path is None or not path.is_file():
        raise FileNotFoundError(
            "martin_moyce_1952.csv not found; set WARP_EROSION_DATA to the folder that holds it "
            "(the project keeps it in shared/data)"
        )
    rows: dict[str, list[tuple[float, float]]] = {}
    lines = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln and not ln.startswith("#")]
    header = [h.strip() for h in lines[0].split(",")]
    if header != ["series", "T", "Z"]:
        raise ValueError(f"{path}: expected the header series,T,Z, got {lines[0]!r}")
    for line in lines[1:]:
        series, t, z = (c.strip() for c in line.split(","))
        rows.setdefault(series, []).append((float(t), float(z)))
    out = {}
    for series, pts in rows.items():
        a = np.array(sorted(pts))
        out[series] = (a[:, 0], a[:, 1])
    return out


def surge_front(
    positions: np.ndarray,
    spacing: float,
    floor: float = 0.0,
    back_wall: float = 0.0,
    percentile: float = FRONT_PERCENTILE,
) -> float:
    """Surge-front position [m] from the back wall: the ``percentile`` of x over the particles
    of the bottom layer (less than :data:`FRONT_LAYER_SPACINGS` spacings above the floor).

    Why not the largest x: one particle thrown ahead of the surge (a splash, or a particle
    squeezed out at a wall) sets the maximum and makes it jump from frame to frame, while Martin
    & Moyce read the toe of the surge on the floor. The bottom layer leaves out drops flying
    above the floor; the 99.5th percentile leaves out a few stragglers but moves with the toe, since
    the front column holds several particles across the tank's depth. NaN if the layer is empty.
    """
    x = np.asarray(positions, dtype=np.float64)
    bottom = x[x[:, 1] - floor < FRONT_LAYER_SPACINGS * spacing]
    if len(bottom) == 0:
        return math.nan
    return float(np.percentile(bottom[:, 0], percentile) - back_wall)


def compare_front(
    t_sim: np.ndarray,
    z_sim: np.ndarray,
    reference: dict[str, tuple[np.ndarray, np.ndarray]],
    z_limit: float = math.inf,
) -> dict[str, float]:
    """Errors of a simulated front Z(T) at every measured T it covers.

    The simulated front is interpolated linearly at each measured T within its time range and
    while below ``z_limit`` (the front is then still clear of the far wall). Returns ``mae``,
    ``rmse``, ``max`` (of |Z_sim - Z_ref|), ``bias`` (mean signed Z_sim - Z_ref) and ``points``.
    """
    errors = []
    for t_ref, z_ref in reference.values():
        inside = (t_ref >= t_sim[0]) & (t_ref <= t_sim[-1])
        z_at = np.interp(t_ref[inside], t_sim, z_sim)
        ok = np.isfinite(z_at) & (z_at < z_limit)
        errors.append(z_at[ok] - z_ref[inside][ok])
    e = np.concatenate(errors) if errors else np.zeros(0)
    if len(e) == 0:
        return {"mae": math.nan, "rmse": math.nan, "max": math.nan, "bias": math.nan, "points": 0}
    return {
        "mae": float(np.mean(np.abs(e))),
        "rmse": float(np.sqrt(np.mean(e * e))),
        "max": float(np.max(np.abs(e))),
        "bias": float(np.mean(e)),
        "points": len(e),
    }


def pareto_front(costs: Iterable[float], errors: Iterable[float]) -> np.ndarray:
    """Mask of the Pareto-optimal points: no other point has both cost ≤ and error ≤, with
    one of them strictly smaller. Non-finite points are never optimal."""
    c = np.asarray(list(costs), dtype=np.float64)
    e = np.asarray(list(errors), dtype=np.float64)
    ok = np.isfinite(c) & np.isfinite(e)
    optimal = np.zeros(len(c), dtype=bool)
    for i in np.flatnonzero(ok):
        dominated = ok & (c <= c[i]) & (e <= e[i]) & ((c < c[i]) | (e < e[i]))
        optimal[i] = not dominated.any()
    return optimal


def binomial_mean_absolute_deviation(n: int, p: np.ndarray) -> np.ndarray:
    """E|X - np| for X ~ Binomial(n, p), per entry of ``p`` (de Moivre's closed form,
    ``2 m C(n, m) p^m (1-p)^(n-m+1)`` with m = floor(np) + 1), in log space."""
    p = np.asarray(p, dtype=np.float64)
    out = np.zeros_like(p)
    lg_n1 = math.lgamma(n + 1)
    for k, pk in enumerate(p):
        if pk <= 0.0 or pk >= 1.0:
            continue
        m = math.floor(n * pk) + 1
        if m > n:
            continue
        log_term = (
            lg_n1
            - math.lgamma(m + 1)
            - math.lgamma(n - m + 1)
            + m * math.log(pk)
            + (n - m + 1) * math.log1p(-pk)
        )
        out[k] = 2.0 * m * math.exp(log_term)
    return out


def expected_tv_distance(probabilities: np.ndarray, count: int) -> float:
    """Expected total-variation distance between the histogram of ``count`` independent draws
    from ``probabilities`` (normalised) and the probabilities themselves: ½ Σ E|n_k/N - p_k|."""
    p = np.asarray(probabilities, dtype=np.float64)
    p = p / p.sum()
    return float(0.5 * binomial_mean_absolute_deviation(count, p).sum() / count)


def spiky_gradient_moment(smoothing_ratio: float) -> float:
    """Σ_j V_j (x_j - x_i)_x ∂W_spiky/∂x_i over an infinite cubic lattice with the calibrated
    particle volume V = 1/Σ W_poly6 (as :func:`~warp_erosion.scene.fluid_particle_mass`).

    An exact gradient gives 1. Below 1 the discrete pressure gradient of a linear pressure field
    is weaker than the field's gradient by this factor, so a column at rest needs a pressure
    1/moment times the hydrostatic one to carry its weight.
    """
    h = float(smoothing_ratio)
    n = int(math.ceil(h))
    k = np.arange(-n, n + 1, dtype=np.float64)
    g = np.stack(np.meshgrid(k, k, k, indexing="ij"), axis=-1).reshape(-1, 3)
    r = np.linalg.norm(g, axis=1)
    near = (r > 0.0) & (r < h)
    volume = 1.0 / poly6_lattice_sum(1.0, h)
    magnitude = 45.0 / (math.pi * h**6) * (h - r[near]) ** 2  # ∇_i W = +|∇W| (x_j - x_i)/r
    return float(volume * np.sum(g[near, 0] ** 2 / r[near] * magnitude))


def internal_energy(density: np.ndarray, config: SceneConfig) -> np.ndarray:
    """Specific compressive internal energy e(ρ) = ∫ p/ρ² dρ [J/kg] of the scene's EOS, from the
    zero-pressure density ρz up; 0 below ρz. Below ρz the pressure is clamped to 0
    (``clamp_negative_pressure``) or tensile, and free-surface particles sit there only because
    their kernels are truncated: counting that as stored energy would swamp the estimate.

    Tait: e = (B/ρ0) ((q⁶ - 1)/6 + 1/q - 1), q = ρ/ρ0. Ideal gas: e = k (ln(ρ/ρz) + ρz/ρ - 1),
    ρz = ρ0 + p0/k.
    """
    f = config.fluid
    rho = np.asarray(density, dtype=np.float64)
    if f.eos == "tait":
        rho_zero = f.rest_density
        b = f.rest_density * f.sound_speed**2 / 7.0
        q = rho / f.rest_density
        e = b / f.rest_density * ((q**6 - 1.0) / 6.0 + 1.0 / q - 1.0)
    else:
        k = f.stiffness
        rho_zero = f.rest_density + f.rest_pressure / k
        e = k * (np.log(rho / rho_zero) + rho_zero / rho - 1.0)
    return np.where(rho > rho_zero, e, 0.0)


def _fluid_energy(sim: Simulation) -> tuple[float, float, float]:
    """(kinetic, gravitational potential above the domain floor, compressive internal) [J]."""
    phase = sim.state.phase.numpy()
    m = sim.state.mass.numpy()[phase == FLUID].astype(np.float64)
    x = sim.positions().astype(np.float64)
    v = sim.velocities().astype(np.float64)
    g = np.asarray(sim.config.simulation.gravity, dtype=np.float64)
    lower = np.asarray(sim.config.domain.lower, dtype=np.float64)
    kinetic = 0.5 * float(np.sum(m * np.sum(v * v, axis=1)))
    potential = float(np.sum(m * ((x - lower) @ -g)))
    internal = float(np.sum(m * internal_energy(sim.density(), sim.config)))
    return kinetic, potential, internal


# --------------------------------------------------------------------------------------------
# Scenes
# --------------------------------------------------------------------------------------------


def _deep_merge(base: dict, overrides: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def has_config_key(dotted: str) -> bool:
    """Whether this build's scene schema has the key ``"section.key"`` (or the table ``"section"``)."""
    cls: Any = SceneConfig
    for part in dotted.split("."):
        if not dataclasses.is_dataclass(cls):
            return False
        hints = typing.get_type_hints(cls)
        if part not in hints:
            return False
        cls = hints[part]
        if typing.get_origin(cls) is list:
            (cls,) = typing.get_args(cls)
    return True


def _whole_layers(length: float, spacing: float) -> float:
    """``length`` rounded to a whole number (≥ 1) of lattice layers of ``spacing``."""
    return max(1, round(length / spacing)) * spacing


def dam_break_scene(
    spacing: float | None = None,
    cfl: float | None = None,
    eos: str = "tait",
    *,
    time_step: float | str | None = None,
) -> dict:
    """scenes/dam_break.toml with the given overrides, output at :data:`FRONT_FPS`.

    The column and the tank depth are rounded to whole lattice layers of the spacing, so that
    the column keeps its 1 : 2 shape and fills the depth at every spacing (at 0.014 m the
    scene's 0.2 × 0.4 m column would hold a 0.196 × 0.392 m lattice: 4% less water, a slower
    surge, and an error that looks smaller for the wrong reason). Spacings that divide 0.2 m
    (0.02, 0.0133, 0.01, 0.00667) leave the column as the scene has it.
    ``eos = "ideal_gas"`` takes the stiffness k = c² of the scene's Tait sound speed c, the same
    linearised sound speed; both EOS then have the same acoustic time-step bound.
    """
    with open(builtin_scene_path("dam_break"), "rb") as fh:
        data = tomllib.load(fh)
    s = float(data["fluid"]["spacing"] if spacing is None else spacing)
    block = data["fluid"]["block"][0]
    lower, upper = block["lower"], block["upper"]
    size = [_whole_layers(hi - lo, s) for lo, hi in zip(lower, upper, strict=True)]
    depth = _whole_layers(data["domain"]["upper"][2] - data["domain"]["lower"][2], s)
    size[2] = depth
    block_upper = [lo + d for lo, d in zip(lower, size, strict=True)]
    domain_upper = [*data["domain"]["upper"][:2], data["domain"]["lower"][2] + depth]
    fluid: dict[str, Any] = {"eos": eos, "spacing": s, "block": [block | {"upper": block_upper}]}
    if eos == "ideal_gas":
        fluid["stiffness"] = float(data["fluid"].get("sound_speed", 20.0)) ** 2
    simulation: dict[str, Any] = {"fps": FRONT_FPS}
    if cfl is not None:
        simulation["cfl"] = cfl
    if time_step is not None:
        simulation["time_step"] = time_step
    return _deep_merge(data, {"simulation": simulation, "fluid": fluid, "domain": {"upper": domain_upper}})


def hydrostatic_scene(
    spacing: float,
    cfl: float = 0.4,
    eos: str = "tait",
    *,
    width: float = 0.1,
    height: float = 0.3,
    depth: float = 0.06,
    sound_speed: float = 25.0,
) -> dict:
    """A column ``width × height × depth`` [m] (each rounded to whole lattice layers) filling
    the bottom of a closed box 1.3 × as tall, water-like (μ = 0.01 Pa·s as the dam break),
    Tait with c or ideal gas with k = c²."""
    width, height, depth = (_whole_layers(v, spacing) for v in (width, height, depth))
    return {
        "name": "hydrostatic_column",
        "simulation": {"fps": HYDROSTATIC_FPS, "cfl": cfl},
        "domain": {
            "lower": [0.0, 0.0, 0.0],
            "upper": [width, 1.3 * height, depth],
            "walls": "box",
            "restitution": 0.0,
        },
        "fluid": {
            "spacing": spacing,
            "viscosity": 0.01,
            "eos": eos,
            "sound_speed": sound_speed,
            "stiffness": sound_speed**2,
            "block": [{"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": [width, height, depth]}],
        },
    }


def _simulation(scene: dict, device: str) -> Simulation:
    return Simulation(Scene(load_scene_config(scene)), device=device)


def _sync(device: str) -> None:
    wp.synchronize_device(device)


def _warm_up(device: str, eos_choices: Iterable[str]) -> None:
    """Compile/load every kernel the timed runs use, on a coarse copy of each scene."""
    for eos in eos_choices:
        for scene in (dam_break_scene(0.04, 0.5, eos), hydrostatic_scene(0.04, 0.5, eos)):
            sim = _simulation(scene, device)
            sim.advance_frame()
    _sync(device)


# --------------------------------------------------------------------------------------------
# Accuracy runs
# --------------------------------------------------------------------------------------------


def _dt_mode(sim: Simulation) -> str:
    return "adaptive" if getattr(sim, "adaptive", False) else "fixed"


def run_dam_break(
    spacing: float | None = None,
    cfl: float | None = None,
    eos: str = "tait",
    *,
    device: str = "cpu",
    t_end: float = 3.4,
    reference: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> dict:
    """One dam-break run up to dimensionless time ``t_end``, its front errors and wall time.

    Wall time covers the stepping and the per-frame front read-back, not the scene set-up or the
    kernel compile. A blow-up ends the run; its row carries the message and NaN errors.
    """
    reference = load_martin_moyce() if reference is None else reference
    scene = dam_break_scene(spacing, cfl, eos)
    sim = _simulation(scene, device)
    cfg = sim.config
    block = cfg.fluid.block[0]
    a = block.upper[0] - block.lower[0]
    g = float(np.linalg.norm(cfg.simulation.gravity))
    t_scale = math.sqrt(2.0 * g / a)
    s = cfg.fluid.spacing
    floor, back = cfg.domain.lower[1], cfg.domain.lower[0]
    z_limit = (cfg.domain.upper[0] - back - 2.0 * s) / a
    frames = math.ceil(t_end / t_scale * cfg.simulation.fps - 1e-9)
    x0 = sim.positions()
    t_sim, z_front, z_max = [0.0], [surge_front(x0, s, floor, back) / a], [float(x0[:, 0].max() - back) / a]
    dts, status = [sim.dt], "ok"
    _sync(device)
    start = time.perf_counter()
    try:
        for _ in range(frames):
            sim.advance_frame()
            x = sim.positions()
            t_sim.append(sim.time * t_scale)
            z_front.append(surge_front(x, s, floor, back) / a)
            z_max.append(float(x[:, 0].max() - back) / a)
            dts.append(sim.dt)
    except SimulationBlowUp as exc:
        status = f"blew up at step {exc.step}"
    _sync(device)
    wall = time.perf_counter() - start
    t_arr = np.asarray(t_sim)
    errors = compare_front(t_arr, np.asarray(z_front), reference, z_limit)
    errors_max = compare_front(t_arr, np.asarray(z_max), reference, z_limit)
    if status != "ok":
        errors = {k: (math.nan if k != "points" else v) for k, v in errors.items()}
        errors_max = {k: (math.nan if k != "points" else v) for k, v in errors_max.items()}
    return {
        "case": "dam_break",
        "eos": eos,
        "spacing": s,
        "cfl": cfg.simulation.cfl,
        "particles": sim.particle_count,
        "dt": float(np.mean(dts)),
        "dt_mode": _dt_mode(sim),
        "dt_limit": sim.dt_limit,
        "steps": sim.step_count,
        "wall_s": wall,
        "error": errors["mae"],
        "mae": errors["mae"],
        "rmse": errors["rmse"],
        "max_error": errors["max"],
        "bias": errors["bias"],
        "points": errors["points"],
        "mae_max_x": errors_max["mae"],
        "z_limit": z_limit,
        "status": status,
        "T": t_arr.tolist(),
        "Z": z_front,
    }


def _top_layer_height(y: np.ndarray, count: int, spacing: float) -> float:
    """Free-surface height: mean y of the ``count`` highest particles plus half a spacing (the
    lattice's top layer sits half a spacing below the block's top)."""
    return float(np.mean(np.sort(y)[-count:]) + 0.5 * spacing)


def run_hydrostatic(
    spacing: float,
    cfl: float = 0.4,
    eos: str = "tait",
    *,
    device: str = "cpu",
    relax_time: float = 0.4,
    free_time: float = 0.6,
    height: float = 0.3,
    sound_speed: float = 25.0,
) -> dict:
    """A hydrostatic column: relax, run free, then measure against p = ρ0 g (H - y).

    The lattice starts at rest density everywhere, not in hydrostatic balance: it falls, and its
    lowest acoustic mode (period 4H/c) is damped only by the artificial viscosity, over ~10 s.
    So the run first relaxes the column for ``relax_time`` with kinetic damping
    v ← v exp(-Δt/τ), τ = :data:`RELAX_TIME_CONSTANT` (dynamic relaxation), then runs
    ``free_time`` undamped: an equilibrium of the scheme stays put. The measures are taken
    every :data:`HYDROSTATIC_SNAPSHOT_INTERVAL` over the second half of the free run, since the
    column keeps ringing at a few cm/s and one snapshot is noisy.

    Measured over interior particles (y < H - h, clear of the free surface, whose kernel is
    truncated): ``error`` = L2 relative error ||p - p_ref|| / ||p_ref|| of the particle
    pressures with H the settled surface height (mean over snapshots); ``profile_error`` the
    same for layer means (one spacing thick); ``density_error`` max |ρ/ρ0 - 1| (max over
    snapshots); ``height_drift`` (H - H0)/H0 at the end, the volume drift (the box fixes the
    cross-section); ``v_max`` the largest speed seen in the snapshots.
    """
    scene = hydrostatic_scene(spacing, cfl, eos, height=height, sound_speed=sound_speed)
    sim = _simulation(scene, device)
    cfg = sim.config
    x0 = sim.positions()
    top_count = int(np.count_nonzero(np.isclose(x0[:, 1], x0[:, 1].max())))
    h0 = _top_layer_height(x0[:, 1], top_count, spacing)
    relax_frames = round(relax_time * cfg.simulation.fps)
    free_frames = round(free_time * cfg.simulation.fps)
    every = max(1, round(HYDROSTATIC_SNAPSHOT_INTERVAL * cfg.simulation.fps))
    status = "ok"
    dts, snapshots = [], []
    _sync(device)
    start = time.perf_counter()
    try:
        for frame in range(relax_frames + free_frames):
            sim.advance_frame()
            dts.append(sim.dt)
            if frame < relax_frames:
                v = sim.state.velocities.numpy()
                v *= math.exp(-sim.frame_dt / RELAX_TIME_CONSTANT)
                sim.state.velocities.assign(v)
            elif (
                frame >= relax_frames + free_frames // 2
                and (relax_frames + free_frames - 1 - frame) % every == 0
            ):
                snapshots.append(_hydrostatic_errors(sim, top_count, spacing))
    except SimulationBlowUp as exc:
        status = f"blew up at step {exc.step}"
    _sync(device)
    wall = time.perf_counter() - start
    row = {
        "case": "hydrostatic",
        "eos": eos,
        "spacing": spacing,
        "cfl": cfg.simulation.cfl,
        "particles": sim.particle_count,
        "dt": float(np.mean(dts)) if dts else sim.dt,
        "dt_mode": _dt_mode(sim),
        "dt_limit": sim.dt_limit,
        "steps": sim.step_count,
        "wall_s": wall,
        "status": status,
        "snapshots": len(snapshots),
    }
    keys = ("error", "profile_error", "pressure_ratio", "density_error", "height_drift", "v_max")
    if status != "ok" or not snapshots:
        return row | dict.fromkeys(keys, math.nan)
    table = {k: np.array([snap[k] for snap in snapshots]) for k in keys}
    return row | {
        "error": float(table["error"].mean()),
        "profile_error": float(table["profile_error"].mean()),
        "pressure_ratio": float(table["pressure_ratio"].mean()),
        "density_error": float(table["density_error"].max()),
        "height_drift": float(table["height_drift"][-1] / h0 - 1.0),
        "v_max": float(table["v_max"].max()),
    }


def _hydrostatic_errors(sim: Simulation, top_count: int, spacing: float) -> dict[str, float]:
    """One snapshot's measures of :func:`run_hydrostatic` (``height_drift`` holds the height)."""
    rho0 = sim.config.fluid.rest_density
    g = float(np.linalg.norm(sim.config.simulation.gravity))
    x, p, rho = sim.positions().astype(np.float64), sim.pressure(), sim.density()
    y = x[:, 1]
    surface = _top_layer_height(y, top_count, spacing)
    interior = y < surface - sim.smoothing_length
    p_ref = rho0 * g * (surface - y)
    pi, ri = p[interior], p_ref[interior]
    layer = np.floor(y[interior] / spacing).astype(int)
    means = np.array([[pi[layer == k].mean(), ri[layer == k].mean()] for k in np.unique(layer)])
    return {
        "error": float(np.linalg.norm(pi - ri) / np.linalg.norm(ri)),
        "profile_error": float(np.linalg.norm(means[:, 0] - means[:, 1]) / np.linalg.norm(means[:, 1])),
        "pressure_ratio": float(pi.sum() / ri.sum()),
        "density_error": float(np.max(np.abs(rho[interior] / rho0 - 1.0))),
        "height_drift": surface,
        "v_max": float(np.linalg.norm(sim.velocities(), axis=1).max()),
    }


def run_sampling(
    count: int, method: str = "random", *, device: str = "cpu", repeats: int = 3, mesh_name: str = "bunny"
) -> dict:
    """Surface samples of the bunny: total-variation distance between per-triangle sample
    fractions and area fractions, its expectation for independent area-weighted draws, and the
    median wall time of :func:`~warp_erosion.sampling.sample_surface` (prebuilt sampler, NumPy out)."""
    from .mesh import load_mesh
    from .sampling import SurfaceSampler, sample_surface

    mesh = load_mesh(mesh_name)
    sampler = SurfaceSampler(mesh, device)
    p = mesh.face_areas / mesh.face_areas.sum()
    sample_surface(sampler, min(count, 1000), seed=0, method=method, device=device)  # warm-up
    times, tvs = [], []
    for seed in range(1, repeats + 1):
        _sync(device)
        start = time.perf_counter()
        samples = sample_surface(sampler, count, seed=seed, method=method, device=device)
        _sync(device)
        times.append(time.perf_counter() - start)
        counts = np.bincount(samples.triangles, minlength=mesh.face_count) / count
        tvs.append(0.5 * float(np.abs(counts - p).sum()))
    expected = expected_tv_distance(p, count)
    tv = float(np.mean(tvs))
    return {
        "case": "sampling",
        "method": method,
        "count": count,
        "triangles": mesh.face_count,
        "wall_s": float(np.median(times)),
        "error": tv,
        "expected": expected,
        "ratio": tv / expected,
    }


@dataclass(frozen=True)
class AccuracyPlan:
    """Which settings :func:`accuracy_study` runs."""

    eos: tuple[str, ...] = ("tait", "ideal_gas")
    dam_spacings: tuple[float, ...] = (0.02, 0.2 / 15, 0.01)
    dam_cfls: tuple[float, ...] = (0.25, 0.5, 1.0)
    dam_extra: tuple[tuple[float, float], ...] = ((0.01, 0.4), (0.2 / 30, 0.5), (0.2 / 30, 1.0))
    """(spacing, cfl) runs beyond the grid: scenes/dam_break.toml as it is (0.01 m, cfl 0.4),
    and the finest spacing without its costliest cfl."""
    dam_t_end: float = 3.4
    hydro_spacings: tuple[float, ...] = (0.02, 0.2 / 15, 0.01)
    hydro_cfls: tuple[float, ...] = (0.25, 0.5, 1.0)
    hydro_relax: float = 0.4
    hydro_free: float = 0.6
    sample_counts: tuple[int, ...] = (10**3, 10**4, 10**5, 10**6, 10**7)
    blue_noise_counts: tuple[int, ...] = (10**3, 10**4, 10**5)

    @staticmethod
    def quick() -> AccuracyPlan:
        return AccuracyPlan(
            dam_spacings=(0.02, 0.2 / 15),
            dam_cfls=(0.5, 1.0),
            dam_extra=(),
            dam_t_end=2.5,
            hydro_spacings=(0.02,),
            hydro_cfls=(0.5, 1.0),
            hydro_relax=0.2,
            hydro_free=0.3,
            sample_counts=(10**3, 10**4, 10**5),
            blue_noise_counts=(10**3, 10**4),
        )


def accuracy_study(
    device: str = "cpu", plan: AccuracyPlan | None = None, progress: Callable[[str], None] = print
) -> dict[str, list[dict]]:
    """Run every setting of ``plan`` on ``device``; rows per case, each with a ``pareto`` flag."""
    plan = AccuracyPlan() if plan is None else plan
    reference = load_martin_moyce()
    _warm_up(device, plan.eos)
    results: dict[str, list[dict]] = {"dam_break": [], "hydrostatic": [], "sampling": []}
    dam_runs = [(s, c) for s in plan.dam_spacings for c in plan.dam_cfls] + list(plan.dam_extra)
    for eos in plan.eos:
        for spacing, cfl in dam_runs:
            row = run_dam_break(spacing, cfl, eos, device=device, t_end=plan.dam_t_end, reference=reference)
            results["dam_break"].append(row)
            progress(
                f"dam_break   {eos:9s} spacing {spacing:<6.3g} cfl {cfl:<5g} {row['wall_s']:7.2f} s  "
                f"MAE {row['mae']:.3f}  {row['status']}"
            )
    for eos in plan.eos:
        for spacing in plan.hydro_spacings:
            for cfl in plan.hydro_cfls:
                row = run_hydrostatic(
                    spacing, cfl, eos, device=device, relax_time=plan.hydro_relax, free_time=plan.hydro_free
                )
                results["hydrostatic"].append(row)
                progress(
                    f"hydrostatic {eos:9s} spacing {spacing:<6.3g} cfl {cfl:<5g} {row['wall_s']:7.2f} s  "
                    f"p L2 {row['error']:.3f}  max|ρ/ρ0-1| {row['density_error']:.4f}  {row['status']}"
                )
    for method, counts in (("random", plan.sample_counts), ("blue_noise", plan.blue_noise_counts)):
        for count in counts:
            row = run_sampling(count, method, device=device)
            results["sampling"].append(row)
            progress(
                f"sampling    {method:10s} N {count:<9d} {row['wall_s'] * 1e3:9.2f} ms  TV {row['error']:.4f}"
            )
    add_pareto_flags(results)
    return results


def add_self_convergence(rows: list[dict]) -> None:
    """Add ``self_error`` to dam-break rows: the mean |Z - Z_ref| over the frames, against the
    run of the same EOS with the finest spacing (then the smallest cfl), flagged ``reference``.

    The error against the experiment does not fall with resolution here (the inviscid surge
    runs ahead of Martin & Moyce's, more so as numerical dissipation shrinks), so this is the
    measure of the numerical error that a finer spacing or a smaller step buys down.
    """
    for eos in {r["eos"] for r in rows}:
        runs = [r for r in rows if r["eos"] == eos and r["status"] == "ok"]
        if not runs:
            continue
        ref = min(runs, key=lambda r: (r["spacing"], r["cfl"]))
        t_ref, z_ref = np.asarray(ref["T"]), np.asarray(ref["Z"])
        for r in runs:
            t, z = np.asarray(r["T"]), np.asarray(r["Z"])
            keep = (t_ref <= t[-1]) & (z_ref < _z_limit(ref)) & (t_ref > 0.0)
            z_at = np.interp(t_ref[keep], t, z)
            ok = np.isfinite(z_at) & (z_at < _z_limit(r))
            diff = np.abs(z_at[ok] - z_ref[keep][ok])
            r["self_error"] = float(diff.mean()) if len(diff) else math.nan
            r["reference"] = r is ref
    for r in rows:
        r.setdefault("self_error", math.nan)
        r.setdefault("reference", False)


def _z_limit(row: dict) -> float:
    """Z at which a dam-break row's front comes within 2 spacings of the far wall."""
    if "z_limit" in row:
        return row["z_limit"]
    scene = dam_break_scene(row["spacing"])
    block = scene["fluid"]["block"][0]
    a = block["upper"][0] - block["lower"][0]
    return (scene["domain"]["upper"][0] - scene["domain"]["lower"][0] - 2.0 * row["spacing"]) / a


def add_pareto_flags(results: dict[str, list[dict]]) -> None:
    """Flag each row ``pareto`` (on the front of wall time and ``error`` of its case); dam-break
    rows also get ``pareto_self`` on the front of wall time and ``self_error``, reference
    runs left out (their self error is 0 by construction)."""
    add_self_convergence(results["dam_break"])
    for rows in results.values():
        mask = pareto_front([r["wall_s"] for r in rows], [r["error"] for r in rows])
        for row, optimal in zip(rows, mask, strict=True):
            row["pareto"] = bool(optimal)
    dam = results["dam_break"]
    mask = pareto_front(
        [r["wall_s"] for r in dam], [math.nan if r["reference"] else r["self_error"] for r in dam]
    )
    for row, optimal in zip(dam, mask, strict=True):
        row["pareto_self"] = bool(optimal)


# --------------------------------------------------------------------------------------------
# Stability cases
# --------------------------------------------------------------------------------------------

_STABILITY_BASE: dict = {
    "name": "stability",
    "simulation": {"fps": 30.0},
    "domain": {"lower": [0.0, 0.0, 0.0], "upper": [0.4, 0.4, 0.08], "walls": "box", "restitution": 0.2},
    "fluid": {
        "spacing": 0.02,
        "viscosity": 0.01,
        "eos": "tait",
        "sound_speed": 25.0,
        "block": [{"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": [0.12, 0.24, 0.08]}],
    },
}
"""A small dam break: 6 × 12 × 4 = 288 particles in a 0.4 m box."""


@dataclass(frozen=True)
class StabilityCase:
    """A stiff or extreme variant of the small dam break :data:`_STABILITY_BASE`."""

    name: str
    overrides: dict
    frames: int = 6
    cheap: bool = True
    """Cheap cases (a second or two of CPU) also run in tests/test_study.py."""
    requires: tuple[str, ...] = ()
    """Scene keys (``"section.key"``) the case needs; without them it reports "not available"."""

    def scene(self) -> dict:
        return _deep_merge(_STABILITY_BASE, self.overrides)


def _blocks(*blocks: dict) -> dict:
    return {"fluid": {"block": list(blocks)}}


_COLUMN = {"shape": "box", "lower": [0.0, 0.0, 0.0], "upper": [0.12, 0.24, 0.08]}

STABILITY_CASES: tuple[StabilityCase, ...] = (
    StabilityCase("baseline: small dam break (Tait c = 25 m/s)", {}),
    StabilityCase(
        "very stiff Tait: c × 100 = 2500 m/s", {"fluid": {"sound_speed": 2500.0}}, frames=1, cheap=False
    ),
    StabilityCase(
        "very stiff ideal gas: k × 100 = 62 500 m²/s²",
        {"fluid": {"eos": "ideal_gas", "stiffness": 62500.0}},
        frames=3,
    ),
    StabilityCase(
        "very stiff Tait (c × 100) at the soft EOS's fixed dt = 5.6e-4 s",
        {"fluid": {"sound_speed": 2500.0}, "simulation": {"time_step": 5.6e-4}},
        frames=2,
    ),
    StabilityCase("water viscosity μ = 1e-3 Pa·s", {"fluid": {"viscosity": 1e-3}}),
    StabilityCase(
        "water viscosity μ = 1e-3 Pa·s, no artificial viscosity",
        {"fluid": {"viscosity": 1e-3, "artificial_viscosity": 0.0}},
    ),
    StabilityCase(
        "water viscosity, no artificial viscosity, XSPH ε = 0.5",
        {"fluid": {"viscosity": 1e-3, "artificial_viscosity": 0.0, "xsph": 0.5}},
        requires=("fluid.xsph",),
    ),
    StabilityCase(
        "paper's soft ideal gas k = 400, μ = 1e-3, no artificial viscosity",
        {"fluid": {"eos": "ideal_gas", "stiffness": 400.0, "viscosity": 1e-3, "artificial_viscosity": 0.0}},
    ),
    StabilityCase("fixed dt = 1.1e-3 s, twice the bound", {"simulation": {"time_step": 1.1e-3}}),
    StabilityCase("fixed dt = 0.01 s, far above the bound", {"simulation": {"time_step": 0.01}}),
    StabilityCase(
        "fixed dt = 0.01 s, far above the bound, strict",
        {"simulation": {"time_step": 0.01, "strict": True}},
    ),
    StabilityCase("coincident particles: two identical blocks", _blocks(_COLUMN, _COLUMN)),
    StabilityCase(
        "impact on the floor at 20 m/s",
        _blocks(
            {"shape": "box", "lower": [0.14, 0.02, 0.0], "upper": [0.26, 0.14, 0.08], "velocity": [0, -20, 0]}
        ),
        frames=3,
    ),
    StabilityCase(
        "impact at 150 m/s, above [simulation].max_speed = 100 m/s",
        _blocks(
            {
                "shape": "box",
                "lower": [0.14, 0.02, 0.0],
                "upper": [0.26, 0.14, 0.08],
                "velocity": [0, -150, 0],
            }
        ),
        frames=1,
    ),
    StabilityCase("few neighbours: h/spacing = 1.2", {"fluid": {"smoothing_ratio": 1.2}}),
    StabilityCase("h/spacing = 1.5", {"fluid": {"smoothing_ratio": 1.5}}),
    StabilityCase("h/spacing = 3", {"fluid": {"smoothing_ratio": 3.0}}, cheap=False),
    StabilityCase("many neighbours: h/spacing = 4", {"fluid": {"smoothing_ratio": 4.0}}, cheap=False),
    StabilityCase("no pressure clamp (tensile instability)", {"fluid": {"clamp_negative_pressure": False}}),
    StabilityCase("surface tension of water σ = 0.0728 N/m", {"fluid": {"surface_tension": 0.0728}}),
    StabilityCase(
        "single particle falling onto the floor",
        _blocks({"shape": "box", "lower": [0.19, 0.19, 0.03], "upper": [0.21, 0.21, 0.05]}),
        frames=12,
    ),
    StabilityCase("empty fluid (no block)", _blocks()),
    StabilityCase(
        "empty fluid with a solid sphere",
        {
            "fluid": {"block": []},
            "solid": [{"mesh": "sphere", "scale": 0.05, "translation": [0.2, 0.08, 0.04]}],
        },
        requires=("solid",),
    ),
)
"""The cases of ``python -m warp_erosion.study stability``."""


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


_KEY_PATTERN = re.compile(r"\[[a-z_.]+\](\[\d+\])?(\.[a-z_]+)?")


def _clear_blow_up(exc: SimulationBlowUp) -> bool:
    """A blow-up message is clear when it names the step, the time and the particle."""
    msg = str(exc)
    return f"step {exc.step}" in msg and "t =" in msg and f"particle {exc.particle}" in msg


def _state_finite(sim: Simulation) -> bool:
    return all(
        bool(np.all(np.isfinite(a)))
        for a in (sim.positions(), sim.velocities(), sim.density(), sim.pressure())
    )


def run_stability_case(case: StabilityCase, device: str = "cpu") -> dict:
    """Run one case and classify it: exactly one of :data:`ALLOWED_OUTCOMES`, "not available"
    (a feature the case needs is missing), or a failing outcome ("unclear stop: ...",
    "NaN in memory", "error: ...") that the report shows as it is.

    Also measured, over the frames run: ``density_error`` = max (ρ/ρ0 - 1), the largest
    compression (the rarefaction of free-surface particles is kernel truncation, not error);
    ``energy_change`` = (E_end - E_0)/E_0 and ``energy_gain`` = max_t (E_t - E_0)/E_0 of
    E = kinetic + gravitational potential + compressive internal energy (:func:`internal_energy`).
    """
    row: dict[str, Any] = {
        "case": case.name,
        "outcome": "",
        "frames": 0,
        "particles": 0,
        "dt": math.nan,
        "dt_bound": math.nan,
        "density_error": math.nan,
        "energy_change": math.nan,
        "energy_gain": math.nan,
        "finite": None,
        "steps": 0,
        "dt_mode": "",
        "dt_min": math.nan,
        "dt_max": math.nan,
        "wall_s": 0.0,
        "message": "",
    }
    missing = [k for k in case.requires if not has_config_key(k)]
    if missing:
        row["outcome"] = NOT_AVAILABLE
        row["message"] = "this build's scene schema has no " + ", ".join(f"`{k}`" for k in missing)
        return row
    records = _Records()
    logger = logging.getLogger("warp_erosion")
    saved = logger.level, logger.propagate
    logger.setLevel(logging.WARNING)
    logger.propagate = False  # the warnings go into the report, not onto the terminal
    logger.addHandler(records)
    sim = None
    dts: list[float] = []
    start = time.perf_counter()
    try:
        scene = case.scene()
        requested = scene.get("simulation", {}).get("time_step", "auto")
        sim = _simulation(scene, device)
        row.update(particles=sim.particle_count, dt=sim.dt, dt_bound=sim.dt_bound)
        rho0 = sim.config.fluid.rest_density
        e0 = sum(_fluid_energy(sim))
        scale = max(abs(e0), 1e-12)
        compression, gain = float(np.max(sim.density() / rho0 - 1.0, initial=0.0)), 0.0
        energy = e0
        for _ in range(case.frames):
            dts.append(sim.dt)
            sim.advance_frame()
            row["frames"] += 1
            compression = max(compression, float(np.max(sim.density() / rho0 - 1.0, initial=0.0)))
            energy = sum(_fluid_energy(sim))
            gain = max(gain, (energy - e0) / scale)
        row.update(density_error=compression, energy_change=(energy - e0) / scale, energy_gain=gain)
        row["finite"] = _state_finite(sim)
        clamped = isinstance(requested, float) and min(dts, default=sim.dt) < frame_rounded(
            requested, sim.frame_dt
        ) * (1 - 1e-6)
        warned = [m for m in records.messages if "time_step" in m or "bound" in m]
        if not row["finite"]:
            row["outcome"] = "NaN in memory"
        elif clamped or warned:
            row["outcome"] = CLAMPED
            row["message"] = f"dt reduced to {min(dts):.3g} s" if clamped else f"dt kept at {sim.dt:.3g} s"
        else:
            row["outcome"] = STABLE
    except SimulationBlowUp as exc:
        row["outcome"] = STOPPED if _clear_blow_up(exc) else f"unclear stop: {exc}"
        row["message"] = str(exc)
        row["finite"] = None if sim is None else _state_finite(sim)
    except SceneError as exc:
        row["outcome"] = STOPPED if _KEY_PATTERN.search(str(exc)) else f"unclear stop: {exc}"
        row["message"] = str(exc)
    except Exception as exc:  # a crash is a finding of the study, reported as it is
        row["outcome"] = f"error: {type(exc).__name__}"
        row["message"] = str(exc)
        if sim is not None:
            row["finite"] = _state_finite(sim)
    finally:
        logger.removeHandler(records)
        logger.setLevel(saved[0])
        logger.propagate = saved[1]
        row["wall_s"] = time.perf_counter() - start
    if sim is not None:
        row["steps"] = sim.step_count
        row["dt_mode"] = _dt_mode(sim)
        if dts:
            row["dt_min"], row["dt_max"] = min(dts), max(dts)
    if math.isfinite(row["energy_gain"]) and row["energy_gain"] > ENERGY_GAIN_NOTE:
        note = (
            f"energy rose {row['energy_gain']:.1%} above E0, though viscosity and walls only "
            "dissipate: an instability that the speed check does not stop"
        )
        row["message"] = "; ".join(x for x in [row["message"], note] if x)
    if records.messages:
        row["warnings"] = list(records.messages)
        row["message"] = "; ".join(
            x for x in [row["message"], "warned: " + " / ".join(records.messages)] if x
        )
    return row


def frame_rounded(time_step: float, frame_dt: float) -> float:
    """The step a fixed ``time_step`` becomes once a whole number of steps fill one frame."""
    return frame_dt / max(1, math.ceil(frame_dt / time_step - 1e-9))


def stability_study(
    device: str = "cpu", cheap_only: bool = False, progress: Callable[[str], None] = print
) -> list[dict]:
    """Run :data:`STABILITY_CASES` (only the cheap ones if asked) on ``device``."""
    run_stability_case(STABILITY_CASES[0], device)  # warm-up: kernel compile/load is not timed
    rows = []
    for case in STABILITY_CASES:
        if cheap_only and not case.cheap:
            continue
        row = run_stability_case(case, device)
        rows.append(row)
        progress(f"{row['outcome']:30s} {row['wall_s']:6.2f} s  {case.name}")
    return rows


# --------------------------------------------------------------------------------------------
# Reports
# --------------------------------------------------------------------------------------------


def device_description(device: str) -> str:
    """Human name of a Warp device: the CPU model and core count, or the GPU's name."""
    dev = wp.get_device(device)
    if dev.is_cuda:
        return f"{dev.name} ({dev.alias})"
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"CPU: {model}, {os.cpu_count()} logical cores (Warp runs each launch on one thread)"


def _fmt(value: Any, spec: str = ".3g") -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        if math.isnan(value):
            return "—"
        return format(value, spec)
    return str(value)


def _table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table; a "|" inside a cell (|ΔZ|, a message) is escaped."""

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|").replace("\n", " ") for c in cells) + " |"

    return "\n".join([line(header), "|" + "|".join("---" for _ in header) + "|", *map(line, rows)])


def _setting(row: dict) -> str:
    if row["case"] == "sampling":
        return f"{row['method']}, N = {row['count']:.0e}"
    return f"{row['eos']}, spacing {row['spacing']:.3g} m, cfl {row['cfl']:g}"


def run_metadata(device: str, command: str) -> dict[str, str]:
    """What a report section says about its run: device label and name, date, command."""
    return {
        "label": _device_label(device),
        "device": device_description(device),
        "date": datetime.date.today().isoformat(),
        "command": command,
        "warp": wp.config.version,
    }


def accuracy_markdown(results: dict[str, list[dict]], meta: dict[str, str]) -> str:
    """The device section of docs/accuracy.md for ``results`` of the run ``meta``."""
    label = meta["label"]
    out = [
        f"## {_heading(meta)}",
        "",
        f"Generated {meta['date']} by `{meta['command']}` (Warp {meta['warp']}).",
        "Wall times on a shared machine; each run is timed once (sampling: median of 3).",
        "",
        f"![error against wall time on {label}](images/accuracy_{label}.png)",
        "",
        "### What the numbers say",
        "",
        *accuracy_findings(results),
        "",
    ]
    dam = results["dam_break"]
    out += [
        "### Dam break (Martin & Moyce 1952)",
        "",
        _table(
            [
                "EOS",
                "spacing [m]",
                "particles",
                "cfl",
                "dt [s]",
                "steps",
                "wall [s]",
                "MAE Z",
                "RMSE Z",
                "max |ΔZ|",
                "bias",
                "points",
                "MAE Z (max x)",
                "Pareto",
                "mean |Z - Z_finest|",
                "Pareto (numerical)",
            ],
            [
                [
                    r["eos"],
                    f"{r['spacing']:.3g}",
                    str(r["particles"]),
                    f"{r['cfl']:g}",
                    _fmt(r["dt"]),
                    str(r["steps"]),
                    _fmt(r["wall_s"], ".2f"),
                    _fmt(r["mae"]) if r["status"] == "ok" else r["status"],
                    _fmt(r["rmse"]),
                    _fmt(r["max_error"]),
                    _fmt(r["bias"], "+.3f"),
                    str(r["points"]),
                    _fmt(r["mae_max_x"]),
                    "✓" if r["pareto"] else "",
                    "reference" if r.get("reference") else _fmt(r.get("self_error")),
                    "✓" if r.get("pareto_self") else "",
                ]
                for r in dam
            ],
        ),
        "",
        "**Against the experiment.** " + _pareto_sentence(dam, "MAE Z"),
        "",
        "**Against the finest run of the same EOS (numerical error).** "
        + _pareto_sentence(dam, "mean |Z - Z_finest|", "self_error", "pareto_self"),
        "",
    ]
    hydro = results["hydrostatic"]
    moment = ", ".join(
        f"{spiky_gradient_moment(q):.3f} at h/spacing = {q:g}" for q in (1.2, 1.5, 2.0, 3.0, 4.0)
    )
    out += [
        "### Hydrostatic column",
        "",
        _table(
            [
                "EOS",
                "spacing [m]",
                "particles",
                "cfl",
                "dt [s]",
                "steps",
                "wall [s]",
                "p L2 (particles)",
                "p L2 (layer means)",
                "p / p_ref",
                "max |ρ/ρ0 - 1|",
                "height drift",
                "v_max end [m/s]",
                "Pareto",
            ],
            [
                [
                    r["eos"],
                    f"{r['spacing']:.3g}",
                    str(r["particles"]),
                    f"{r['cfl']:g}",
                    _fmt(r["dt"]),
                    str(r["steps"]),
                    _fmt(r["wall_s"], ".2f"),
                    _fmt(r["error"]) if r["status"] == "ok" else r["status"],
                    _fmt(r["profile_error"]),
                    _fmt(r.get("pressure_ratio"), ".3f"),
                    _fmt(r["density_error"], ".4f"),
                    _fmt(r["height_drift"], "+.4f"),
                    _fmt(r["v_max"]),
                    "✓" if r["pareto"] else "",
                ]
                for r in hydro
            ],
        ),
        "",
        _pareto_sentence(hydro, "p L2 (particles)"),
        "",
        f"Lattice moment of the spiky gradient (1 = exact; see above): {moment}.",
        "",
    ]
    samp = results["sampling"]
    out += [
        "### Surface sampling (bunny, 12 200 triangles)",
        "",
        _table(
            ["method", "N", "wall [ms]", "TV distance", "expected (ideal iid)", "TV / expected", "Pareto"],
            [
                [
                    r["method"],
                    f"{r['count']:.0e}",
                    _fmt(r["wall_s"] * 1e3, ".3g"),
                    _fmt(r["error"], ".4f"),
                    _fmt(r["expected"], ".4f"),
                    _fmt(r["ratio"], ".3f"),
                    "✓" if r["pareto"] else "",
                ]
                for r in samp
            ],
        ),
        "",
        _pareto_sentence(samp, "TV distance"),
        "",
    ]
    return "\n".join(out)


def _spread(values: Iterable[float]) -> float:
    v = [x for x in values if math.isfinite(x)]
    return max(v) - min(v) if v else math.nan


def accuracy_findings(results: dict[str, list[dict]]) -> list[str]:
    """Plain statements read off ``results`` (so they stay true when the study is rerun)."""
    out = []
    dam = [r for r in results["dam_break"] if r["status"] == "ok"]
    if dam:
        by_spacing = {}
        for r in dam:
            by_spacing.setdefault(round(r["spacing"], 6), []).append(r)
        order = sorted(by_spacing, reverse=True)
        maes = ", ".join(f"{np.mean([r['mae'] for r in by_spacing[sp]]):.3f} at {sp:.3g} m" for sp in order)
        selfs = ", ".join(
            f"{np.mean([r['self_error'] for r in by_spacing[sp] if not r['reference']]):.3g} at {sp:.3g} m"
            for sp in order
            if not any(r["reference"] for r in by_spacing[sp])
        )
        cfl_spread = max(
            _spread(r["mae"] for r in dam if r["eos"] == eos and round(r["spacing"], 6) == sp)
            for eos in {r["eos"] for r in dam}
            for sp in order
        )
        pairs = {}
        for r in dam:
            pairs.setdefault((round(r["spacing"], 6), r["cfl"]), {})[r["eos"]] = r["mae"]
        eos_spread = max((_spread(v.values()) for v in pairs.values() if len(v) > 1), default=math.nan)
        out.append(
            f"- Dam break: the simulated surge runs ahead of the measured one in every run (bias "
            f"{min(r['bias'] for r in dam):+.3f} to {max(r['bias'] for r in dam):+.3f}), and further "
            f"ahead the finer the spacing (mean MAE {maes}). The numerical error against the finest "
            f"run falls as the spacing does ({selfs}): the converged SPH surge runs ahead of Martin & "
            "Moyce's (whose front is usually said to be held back by the gate's lift and the floor's "
            "friction), and the coarse runs look closer to the experiment only because their "
            "numerical dissipation slows them. "
            f"The time step hardly matters: at one spacing and EOS the MAE varies by at most "
            f"{cfl_spread:.3f} between cfl values, and between the two EOS by at most {eos_spread:.3f}; "
            "cfl = 1 is stable and the cheapest."
        )
    hydro = [r for r in results["hydrostatic"] if r["status"] == "ok"]
    if hydro:
        ratio = np.mean([r.get("pressure_ratio", math.nan) for r in hydro])
        out.append(
            f"- Hydrostatic column: the layer-mean pressure is {ratio:.3f} × ρ0 g (H - y) on average "
            f"(layer-mean L2 error {min(r['profile_error'] for r in hydro):.3f}–"
            f"{max(r['profile_error'] for r in hydro):.3f}, at every spacing and cfl). Part of that "
            f"excess, 1/{spiky_gradient_moment(2.0):.3f} = {1 / spiky_gradient_moment(2.0):.3f}, is "
            "the spiky gradient's lattice moment at h = 2 spacings: the discrete pressure gradient "
            "is that much weaker than the true one, so the column needs more pressure to carry its "
            "weight. The particle-level L2 error "
            f"({min(r['error'] for r in hydro):.3f}–{max(r['error'] for r in hydro):.3f}) adds the "
            "particle-scale pressure noise of weakly compressible SPH, which does not shrink with "
            "the spacing. max |ρ/ρ0 - 1| is "
            f"{min(r['density_error'] for r in hydro):.4f}–{max(r['density_error'] for r in hydro):.4f}; "
            f"the column settles {-max(r['height_drift'] for r in hydro):.2%}–"
            f"{-min(r['height_drift'] for r in hydro):.2%} lower than it started (see the notes "
            "above for where that goes) and keeps ringing at "
            f"{min(r['v_max'] for r in hydro):.2g}–{max(r['v_max'] for r in hydro):.2g} m/s."
        )
    rand = [r for r in results["sampling"] if r["method"] == "random"]
    blue = [r for r in results["sampling"] if r["method"] == "blue_noise"]
    times = {r["count"]: r["wall_s"] for r in rand}
    cost = [r["wall_s"] / times[r["count"]] for r in blue if r["count"] in times]
    if rand:
        out.append(
            f"- Surface sampling: the random sampler's TV distance is {min(r['ratio'] for r in rand):.3f}–"
            f"{max(r['ratio'] for r in rand):.3f} × the expectation for ideal independent "
            "area-weighted draws at every N: its error is the sampling noise itself, falling as "
            "N^-1/2 once N exceeds the triangle count. Blue noise spreads samples more evenly "
            f"(lower TV at the same N) at {min(cost, default=math.nan):.0f}–"
            f"{max(cost, default=math.nan):.0f} × the cost, so it is not Pareto-best for "
            "this measure; its point is the absence of clumps for splatting, not area accuracy."
        )
    return out


def _pareto_sentence(rows: list[dict], metric: str, key: str = "error", flag: str = "pareto") -> str:
    best = sorted((r for r in rows if r.get(flag)), key=lambda r: r["wall_s"])
    if not best:
        return "No run finished, so there is no Pareto front."
    items = "; ".join(f"{_setting(r)} ({r['wall_s']:.3g} s, {metric} {r[key]:.3g})" for r in best)
    return f"Pareto-best (no other run is both faster and more accurate), fastest first: {items}."


ACCURACY_INTRO = """\
# Accuracy: error against wall time

Generated by `python -m warp_erosion.study accuracy` (warp_erosion/study.py); one section per
device, each replaced only by a run on that device. Definitions:

- **Dam break**: scenes/dam_break.toml (column a = 0.2 m wide, 2a high, tank 1 m = 5a long,
  6 cm deep; column and depth rounded to whole lattice layers of the spacing), Tait with its c = 25 m/s or ideal gas with k = c² (the same linearised sound speed),
  output at 120 fps so that the front is read every ΔT ≈ 0.08. The front is the 99.5th
  percentile of x over the particles less than 2 spacings above the floor, not the largest x:
  a single particle thrown ahead of the surge sets the maximum, while Martin & Moyce read the
  toe of the surge on the floor (column "MAE Z (max x)" shows the maximum's error beside it).
  The simulated Z(T) is interpolated at every measured T of both series (a = 2.25 in and
  1.125 in) up to the run's end and while the front is more than 2 spacings from the far wall;
  bias > 0 means the simulated surge runs ahead of the measured one.
- **Hydrostatic column**: 0.1 × 0.3 × 0.06 m of water-like fluid in a closed box, relaxed for
  a while with kinetic damping (v ← v e^(-Δt/τ), τ = 0.02 s), then run free, then measured over
  interior particles (y < H - h): L2 relative error of the particle pressures against
  ρ0 g (H - y) with H the settled surface, the same for layer means, max |ρ/ρ0 - 1|, and the
  drift of the column height (its volume: the box fixes the cross-section).
  The relaxation is needed because the lattice starts at rest density, not in hydrostatic
  balance, and the column's lowest acoustic mode is damped only by the artificial viscosity
  (time constant 15–30 s at α = 0.05, estimated from ν ≈ α c ℓ/10 with ℓ = h/2).
- **Surface sampling**: `sample_surface` on the bunny with a prebuilt sampler (NumPy output),
  total-variation distance ½ Σ |n_k/N - A_k/A| between per-triangle sample fractions and area
  fractions. The expected value for independent area-weighted draws (de Moivre's binomial mean
  absolute deviation per triangle) is the floor a correct random sampler sits on: TV/expected ≈ 1.
  Blue noise is not independent draws and may sit below it.
- **Numerical error of the dam break**: mean |Z - Z_finest| over the frames against the run of
  the same EOS at the finest spacing and smallest cfl ("reference"), since the error against the
  experiment does not fall with the spacing (see below).
- **Pareto front**: a run is Pareto-best when no other run of the same case on the same device
  is both faster and more accurate; computed by `warp_erosion.study.pareto_front`. Differences
  of a few thousandths in Z (noise) decide some memberships: read a cluster of equal errors as one
  setting.

Notes from the runs behind the first report (Tait, spacing 0.01 m, cfl 1, particles tracked by
id): in the hydrostatic column the interior layers sink by at most 1.8 mm (0.7%), while the top
layer sinks 4.6 mm, to 0.6 spacings above the layer below: its truncated kernel reads a density
below ρ0, its pressure is clamped to 0, and nothing holds it off the layer below but that layer's
pressure. That collapse is most of the height drift. Without the
relaxation the column rings on: over the second half of a 3 s run at spacing 0.02 m, v_max
0.51 m/s, max |ρ/ρ0 - 1| = 11% and a pressure L2 error of 0.43, against 0.05 m/s, 0.6% and 0.14
after a 0.4 s relaxation. The relaxation is part of the protocol, not a tuning.
"""

STABILITY_INTRO = """\
# Stability: stiff and extreme cases

Generated by `python -m warp_erosion.study stability` (warp_erosion/study.py); one section per
device. Each case is a variant of a small dam break (6 × 12 × 4 = 288 particles, spacing 0.02 m,
Tait c = 25 m/s, μ = 0.01 Pa·s, α = 0.05, 30 fps) run for the frames shown. Outcomes:

- **stable**: every frame ran and the state is finite;
- **stopped with a clear message**: a `SimulationBlowUp` naming step, time and particle, or a
  `SceneError` naming the scene key;
- **clamped dt**: the fixed `time_step` exceeded the stability bound and the run warned (dt kept)
  or reduced it (dt reduced), and ran to the end with a finite state;
- **not available**: the case needs a scene key this build does not have.

After every case that did not stop, all fluid positions, velocities, densities and pressures are
checked finite ("finite" column). "max compression" is max over frames and particles of ρ/ρ0 - 1
(free-surface particles read low densities from their truncated kernels; that is not error).
Energy E = kinetic + gravitational potential (above the floor) + compressive internal energy
Σ m e(ρ), e = ∫ p/ρ² dρ of the EOS from the zero-pressure density up (0 below it, where the
pressure is clamped or tensile and free-surface particles sit only because their kernels are
truncated);
"ΔE/E0" is the change at the end and "max gain" the largest rise above E0. Viscosity,
artificial viscosity and inelastic walls dissipate, so a healthy run loses energy; a gain of more
than 1% is noted in the message as an instability (the outcome stays "stable": the run ended
with a finite state, which is all that outcome claims). "dt" is the range of steps used (the
default `time_step = "auto"` re-chooses it each frame); "dt bound at start" is the stability
bound the run started with.
"""


def stability_markdown(rows: list[dict], meta: dict[str, str]) -> str:
    """The device section of docs/stability.md for ``rows`` of the run ``meta``."""
    table = _table(
        [
            "case",
            "outcome",
            "frames",
            "steps",
            "particles",
            "dt [s]",
            "dt bound at start [s]",
            "max compression",
            "ΔE/E0",
            "max gain",
            "finite",
            "wall [s]",
            "message",
        ],
        [
            [
                r["case"],
                f"**{r['outcome']}**",
                str(r["frames"]),
                str(r["steps"]),
                str(r["particles"]),
                _dt_range(r),
                _fmt(r["dt_bound"]),
                _fmt(r["density_error"], ".3g"),
                _fmt(r["energy_change"], "+.3g"),
                _fmt(r["energy_gain"], ".3g"),
                {True: "yes", False: "**no**", None: "—"}[r["finite"]],
                _fmt(r["wall_s"], ".2f"),
                r["message"],
            ]
            for r in rows
        ],
    )
    return "\n".join(
        [
            f"## {_heading(meta)}",
            "",
            f"Generated {meta['date']} by `{meta['command']}` (Warp {meta['warp']}).",
            "",
            table,
            "",
        ]
    )


def _heading(meta: dict[str, str]) -> str:
    prefix = meta["label"].upper() + ":"
    return meta["device"] if meta["device"].startswith(prefix) else f"{prefix} {meta['device']}"


def _dt_range(row: dict) -> str:
    lo, hi = row.get("dt_min", math.nan), row.get("dt_max", math.nan)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return _fmt(row["dt"])
    text = _fmt(lo) if hi <= lo * (1 + 1e-3) else f"{_fmt(lo)}–{_fmt(hi)}"
    return text + (" (adaptive)" if row.get("dt_mode") == "adaptive" else "")


def _device_label(device: str) -> str:
    return "cuda" if wp.get_device(device).is_cuda else "cpu"


_SECTION = "<!-- study:{label}:{edge} -->"


def write_report(path: Path, intro: str, section: str, label: str) -> None:
    """Write ``intro`` then one section per device into ``path``, replacing this device's
    section and keeping the others found in the file."""
    sections: dict[str, str] = {}
    if path.is_file():
        text = path.read_text(encoding="utf-8")
        for m in re.finditer(r"<!-- study:(\w+):begin -->\n(.*?)<!-- study:\1:end -->", text, re.S):
            sections[m.group(1)] = m.group(2)
    sections[label] = section.rstrip() + "\n"
    body = [intro.rstrip() + "\n"]
    for name in sorted(sections):
        b, e = _SECTION.format(label=name, edge="begin"), _SECTION.format(label=name, edge="end")
        body.append(f"{b}\n{sections[name]}{e}\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(body), encoding="utf-8")


def plot_accuracy(results: dict[str, list[dict]], path: Path, title: str) -> bool:
    """Log-log error against wall time, one panel per case, Pareto fronts as dashed steps.
    Returns False (and writes nothing) when matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    fig, axes = plt.subplots(2, 2, figsize=(13, 9.5))
    panels = (
        ("dam_break", "error", "pareto", "dam break: MAE of Z = x_front/a against Martin & Moyce"),
        ("dam_break", "self_error", "pareto_self", "dam break: mean |Z - Z_finest| (numerical error)"),
        ("hydrostatic", "error", "pareto", "hydrostatic column: pressure L2 relative error"),
        ("sampling", "error", "pareto", "surface sampling (bunny): TV distance of triangle counts"),
    )
    for ax, (case, key, flag, label) in zip(axes.ravel(), panels, strict=True):
        rows = [
            r
            for r in results[case]
            if math.isfinite(r.get(key, math.nan)) and r["wall_s"] > 0 and not r.get("reference")
        ]
        if case == "sampling":
            styles = {"random": ("tab:blue", "o"), "blue_noise": ("tab:orange", "D")}
            for method, (colour, marker) in styles.items():
                pts = sorted((r["wall_s"], r["error"], r["count"]) for r in rows if r["method"] == method)
                if not pts:
                    continue
                ax.plot(
                    [p[0] for p in pts],
                    [p[1] for p in pts],
                    marker=marker,
                    color=colour,
                    lw=0.8,
                    label=method,
                )
                for t, e, n in pts:
                    ax.annotate(f"N={n:.0e}", (t, e), fontsize=7, xytext=(4, 2), textcoords="offset points")
            exp = sorted((r["wall_s"], r["expected"]) for r in rows if r["method"] == "random")
            ax.plot(
                [e[0] for e in exp], [e[1] for e in exp], ":", color="grey", label="expected, ideal iid draws"
            )
        else:
            spacings = sorted({r["spacing"] for r in results[case]}, reverse=True)
            colours = {sp: plt.cm.viridis(i / max(1, len(spacings) - 1)) for i, sp in enumerate(spacings)}
            for r in rows:
                marker = "o" if r["eos"] == "tait" else "s"
                ax.scatter(r["wall_s"], r[key], color=colours[r["spacing"]], marker=marker, s=36, zorder=3)
                ax.annotate(
                    f"{r['cfl']:g}",
                    (r["wall_s"], r[key]),
                    fontsize=7,
                    xytext=(3, 3),
                    textcoords="offset points",
                )
            for sp in spacings:
                ax.scatter([], [], color=colours[sp], marker="o", label=f"spacing {sp:.3g} m")
            ax.scatter([], [], facecolors="none", edgecolors="k", marker="o", label="tait (labels: cfl)")
            ax.scatter([], [], facecolors="none", edgecolors="k", marker="s", label="ideal_gas, k = c²")
        front = sorted((r["wall_s"], r[key]) for r in rows if r.get(flag))
        if front:
            fx, fy = zip(*front, strict=True)
            ax.step(fx, fy, "--", where="post", color="crimson", lw=1, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            # Label the minor ticks of a short axis (within ~1.5 decades), where few majors show.
            short = math.log10(hi / lo) < 1.5
            axis.set_minor_locator(LogLocator(subs=(2, 5) if short else (2, 3, 5)))
            axis.set_minor_formatter(FormatStrFormatter("%g") if short else NullFormatter())
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(key.replace("_", " "))
        ax.set_title(label, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m warp_erosion.study", description=__doc__.splitlines()[0])
    p.add_argument("study", choices=("accuracy", "stability"))
    p.add_argument("--device", default="auto", help="cpu, cuda, cuda:N or auto (default: auto)")
    p.add_argument("--quick", action="store_true", help="fewer, coarser settings; no report unless --docs")
    p.add_argument("--docs", default=None, help="folder of the reports (default: ./docs; none with --quick)")
    p.add_argument("--json", default=None, help="also save the raw results to this JSON file")
    p.add_argument(
        "--render", default=None, metavar="JSON", help="run nothing: write the reports from a --json file"
    )
    return p


def _write_reports(study: str, results: Any, meta: dict[str, str], docs: Path | None) -> None:
    if study == "accuracy":
        add_pareto_flags(results)  # again: a --render of an older file gets every flag
        section = accuracy_markdown(results, meta)
        print("\n" + section)
        if docs is None:
            return
        write_report(docs / "accuracy.md", ACCURACY_INTRO, section, meta["label"])
        png = docs / "images" / f"accuracy_{meta['label']}.png"
        if plot_accuracy(results, png, f"warp_erosion: error against wall time, {meta['device']}"):
            print(f"wrote {docs / 'accuracy.md'} and {png}")
        else:
            print(
                f"wrote {docs / 'accuracy.md'}; no plot: matplotlib is missing (pip install 'warp_erosion[study]')"
            )
    else:
        section = stability_markdown(results, meta)
        print("\n" + section)
        if docs is not None:
            write_report(docs / "stability.md", STABILITY_INTRO, section, meta["label"])
            print(f"wrote {docs / 'stability.md'}")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    wp.config.quiet = True
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(name)s: %(message)s")
    docs = Path(args.docs) if args.docs is not None else (None if args.quick else Path("docs"))
    if args.render is not None:
        saved = json.loads(Path(args.render).read_text(encoding="utf-8"))
        if saved["study"] != args.study:
            print(f"error: {args.render} holds a {saved['study']} study, not {args.study}", file=sys.stderr)
            return 2
        _write_reports(args.study, saved["results"], saved["meta"], docs)
        return 0
    try:
        device = resolve_device(args.device)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    command = " ".join(
        ["python -m warp_erosion.study", args.study, f"--device {_device_label(device)}"]
        + (["--quick"] if args.quick else [])
    )
    meta = run_metadata(device, command)
    print(f"{args.study} study on {meta['device']}")
    if args.study == "accuracy":
        results: Any = accuracy_study(device, AccuracyPlan.quick() if args.quick else AccuracyPlan())
    else:
        results = stability_study(device, cheap_only=args.quick)
    if args.json is not None:
        Path(args.json).write_text(
            json.dumps({"study": args.study, "meta": meta, "results": results}, indent=1), encoding="utf-8"
        )
    _write_reports(args.study, results, meta, docs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
