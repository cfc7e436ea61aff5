"""The stability study: stiff and extreme scenes, and what each one does."""

from __future__ import annotations

import functools
import logging
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import SceneError
from ..solver import Simulation, SimulationBlowUp
from .metrics import fluid_energy
from .scenes import deep_merge, dt_mode, has_config_key, study_simulation

STABLE = "stable"
STOPPED = "stopped with a clear message"
CLAMPED = "clamped dt"
NOT_AVAILABLE = "not available"
GAINS_ENERGY = "gains energy"
ENERGY_GAIN_LIMIT = 0.01
"""A run whose energy rises more than this fraction above E0 ends in :data:`GAINS_ENERGY`, not
:data:`STABLE`: viscosity and walls only dissipate, so such a gain is an instability, one that the
speed check does not stop."""
ALLOWED_OUTCOMES = (STABLE, STOPPED, CLAMPED)
"""The outcomes a stability case may end in; "not available" only where a feature is missing, and
:data:`GAINS_ENERGY` only where the case says why (:attr:`StabilityCase.gains_energy`)."""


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
    gains_energy: str = ""
    """Why the case is known to gain energy (a default it switches off); such a case must end in
    :data:`GAINS_ENERGY`: it shows what that default is for."""

    def scene(self) -> dict:
        return deep_merge(_STABILITY_BASE, self.overrides)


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
        gains_energy="without artificial viscosity acoustic noise grows (physics.md §7)",
    ),
    StabilityCase(
        "water viscosity, no artificial viscosity, XSPH ε = 0.5",
        {"fluid": {"viscosity": 1e-3, "artificial_viscosity": 0.0, "xsph": 0.5}},
        requires=("fluid.xsph",),
        gains_energy="XSPH halves the gain without artificial viscosity but does not remove it",
    ),
    StabilityCase(
        "paper's soft ideal gas k = 400, μ = 1e-3, no artificial viscosity",
        {"fluid": {"eos": "ideal_gas", "stiffness": 400.0, "viscosity": 1e-3, "artificial_viscosity": 0.0}},
        gains_energy="the paper's soft EOS without damping (physics.md §4)",
    ),
    StabilityCase("honey μ = 10 Pa·s", {"fluid": {"viscosity": 10.0}}),
    StabilityCase(
        "tar-like μ = 1e4 Pa·s: the viscous step limit h²/(30 ν) sets dt",
        {"fluid": {"viscosity": 1e4}},
        frames=1,  # 6250 steps of 5.3e-6 s
        cheap=False,
    ),
    StabilityCase(
        "honey μ = 10 Pa·s, Morris 1997 Laplacian",
        {"fluid": {"viscosity": 10.0, "viscosity_model": "morris"}},
        requires=("fluid.viscosity_model",),
    ),
    StabilityCase(
        "tar-like μ = 1e4 Pa·s, Morris 1997 Laplacian: its limit h²/(48 ν) sets dt",
        {"fluid": {"viscosity": 1e4, "viscosity_model": "morris"}},
        frames=1,  # 10 000 steps of 3.3e-6 s
        cheap=False,
        requires=("fluid.viscosity_model",),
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
    StabilityCase(
        "no pressure clamp (tensile instability)",
        {"fluid": {"clamp_negative_pressure": False}},
        gains_energy="tensile pressure pulls particles into clumps (physics.md §4)",
    ),
    StabilityCase(
        "surface tension of water σ = 0.0728 N/m, Akinci 2013 (the default model)",
        {"fluid": {"surface_tension": 0.0728, "surface_tension_model": "akinci2013"}},
        requires=("fluid.surface_tension_model",),
    ),
    StabilityCase(
        "surface tension of water σ = 0.0728 N/m, Müller 2003 colour field",
        {"fluid": {"surface_tension": 0.0728, "surface_tension_model": "muller2003"}},
        requires=("fluid.surface_tension_model",),
    ),
    StabilityCase(
        "strong surface tension σ = 1 N/m, Akinci 2013",
        {"fluid": {"surface_tension": 1.0, "surface_tension_model": "akinci2013"}},
        requires=("fluid.surface_tension_model",),
    ),
    StabilityCase(
        "strong surface tension σ = 1 N/m, Müller 2003 colour field",
        {"fluid": {"surface_tension": 1.0, "surface_tension_model": "muller2003"}},
        requires=("fluid.surface_tension_model",),
    ),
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
"""The WCSPH cases of ``python -m warp_erosion.study stability``, and (below) DFSPH's."""

DFSPH_CASE_NAMES = (
    "baseline: small dam break (Tait c = 25 m/s)",
    "water viscosity μ = 1e-3 Pa·s, no artificial viscosity",
    "honey μ = 10 Pa·s",
    "honey μ = 10 Pa·s, Morris 1997 Laplacian",
    "fixed dt = 0.01 s, far above the bound",
    "fixed dt = 0.01 s, far above the bound, strict",
    "coincident particles: two identical blocks",
    "impact on the floor at 20 m/s",
    "impact at 150 m/s, above [simulation].max_speed = 100 m/s",
    "few neighbours: h/spacing = 1.2",
    "many neighbours: h/spacing = 4",
    "surface tension of water σ = 0.0728 N/m, Akinci 2013 (the default model)",
    "single particle falling onto the floor",
    "empty fluid (no block)",
)
"""The stiff and extreme cases also run with ``[fluid] solver = "dfsph"`` (the EOS cases have no
meaning for an incompressible solver, whose step has no acoustic limit)."""

DFSPH_GAINS_ENERGY = {
    "single particle falling onto the floor": (
        "symplectic Euler, the paper's integrator, sampled after the kick: in free fall E rises by "
        "½ g²Δt² a step, ½ g Δt t / H ≈ 2% by the impact (Velocity Verlet, WCSPH's, is exact)"
    ),
}
"""DFSPH cases known to gain energy, and why (tests/test_study.py holds them to it)."""

DFSPH_UNTESTED = ("few neighbours: h/spacing = 1.2",)
"""DFSPH cases left out of the tests: they end in :data:`GAINS_ENERGY` (docs/stability.md). At
h = 1.2 spacings (6 neighbours) it is the Jacobi iteration: with plain relaxed Jacobi the case ran
stable at ω_J ≤ 0.7 (energy gain 0.97% at 0.7, 0.84% at 0.6) but gained 1.4% at 0.8 and 1.9% at
0.95: off the lattice, with so few neighbours, the iteration's largest eigenvalue exceeds the
lattice's. With the Chebyshev weights (passes/dfsph.py: ω_J = 0.8 there, ρ = 0.8) it gains
1.1%."""

STABILITY_CASES = STABILITY_CASES + tuple(
    StabilityCase(
        "DFSPH: " + case.name.replace(" (Tait c = 25 m/s)", ""),
        deep_merge(case.overrides, {"fluid": {"solver": "dfsph"}}),
        frames=case.frames,
        cheap=case.name not in DFSPH_UNTESTED,
        requires=("fluid.solver",),
        gains_energy=DFSPH_GAINS_ENERGY.get(case.name, ""),
    )
    for case in STABILITY_CASES
    if case.name in DFSPH_CASE_NAMES
)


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
    (a feature the case needs is missing), :data:`GAINS_ENERGY` (it ran with a finite state but
    its energy rose more than :data:`ENERGY_GAIN_LIMIT` above E0), or a failing outcome
    ("unclear stop: ...", "NaN in memory", "error: ...") that the report shows as it is.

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
        sim = study_simulation(scene, device)
        row.update(particles=sim.particle_count, dt=sim.dt, dt_bound=sim.dt_bound)
        rho0 = sim.config.fluid.rest_density
        e0 = sum(fluid_energy(sim))
        scale = max(abs(e0), 1e-12)
        compression, gain = float(np.max(sim.density() / rho0 - 1.0, initial=0.0)), 0.0
        energy = e0
        for _ in range(case.frames):
            dts.append(sim.dt)
            sim.advance_frame()
            row["frames"] += 1
            compression = max(compression, float(np.max(sim.density() / rho0 - 1.0, initial=0.0)))
            energy = sum(fluid_energy(sim))
            gain = max(gain, (energy - e0) / scale)
        row.update(density_error=compression, energy_change=(energy - e0) / scale, energy_gain=gain)
        row["finite"] = _state_finite(sim)
        clamped = isinstance(requested, float) and min(dts, default=sim.dt) < frame_rounded(
            requested, sim.frame_dt
        ) * (1 - 1e-6)
        warned = [m for m in records.messages if "time_step" in m or "bound" in m]
        if not row["finite"]:
            row["outcome"] = "NaN in memory"
        elif gain > ENERGY_GAIN_LIMIT:
            row["outcome"] = GAINS_ENERGY  # the note below says by how much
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
        row["dt_mode"] = dt_mode(sim)
        if dts:
            row["dt_min"], row["dt_max"] = min(dts), max(dts)
    if math.isfinite(row["energy_gain"]) and row["energy_gain"] > ENERGY_GAIN_LIMIT:
        note = (
            f"energy rose {row['energy_gain']:.1%} above E0, though viscosity and walls only "
            "dissipate: an instability that the speed check does not stop"
            + (f" (expected: {case.gains_energy})" if case.gains_energy else "")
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
    device: str = "cpu",
    cheap_only: bool = False,
    progress: Callable[[str], None] = print,
    run_all: Callable[[list], list[dict]] | None = None,
) -> list[dict]:
    """Run :data:`STABILITY_CASES` (only the cheap ones if asked) on ``device``; ``run_all``, as
    in :func:`~warp_erosion.study.accuracy.accuracy_study`, runs them elsewhere (in parallel)."""
    cases = [
        ("stability", case.name, functools.partial(run_stability_case, case))
        for case in STABILITY_CASES
        if case.cheap or not cheap_only
    ]
    if run_all is not None:
        return run_all(cases)
    run_stability_case(STABILITY_CASES[0], device)  # warm-up: kernel compile/load is not timed
    rows = []
    for _, name, run in cases:
        row = run(device=device)
        rows.append(row)
        progress(f"{row['outcome']:30s} {row['wall_s']:6.2f} s  {name}")
    return rows
