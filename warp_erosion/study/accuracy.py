"""The accuracy study: dam break, hydrostatic column and surface sampling, each run timed."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..solver import Simulation, SimulationBlowUp
from .metrics import compare_front, expected_tv_distance, load_martin_moyce, pareto_front, surge_front
from .scenes import (
    dam_break_scene,
    dt_mode,
    hydrostatic_scene,
    study_simulation,
    sync_device,
    warm_up_kernels,
)

RELAX_TIME_CONSTANT = 0.02
"""τ [s] of the kinetic damping v ← v exp(-Δt/τ) during a hydrostatic column's relaxation."""
HYDROSTATIC_SNAPSHOT_INTERVAL = 0.02
"""[s] between the snapshots, over the second half of the free run, that the measures average."""


def run_dam_break(
    spacing: float | None = None,
    cfl: float | None = None,
    eos: str = "tait",
    *,
    device: str = "cpu",
    t_end: float = 3.4,
    reference: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
    no_slip: str = "none",
    solver: str = "wcsph",
) -> dict:
    """One dam-break run up to dimensionless time ``t_end``, its front errors and wall time.

    Wall time covers the stepping and the per-frame front read-back, not the scene set-up or the
    kernel compile; ``cpu_s`` is this process's CPU time (``time.process_time``) over the same
    span, the measure that a shared machine's load does not inflate. A blow-up ends the run; its row carries the message and NaN errors.
    ``no_slip = "floor"`` runs it with a no-slip floor (``[domain].no_slip``).
    """
    reference = load_martin_moyce() if reference is None else reference
    scene = dam_break_scene(spacing, cfl, eos, no_slip=no_slip, solver=solver)
    sim = study_simulation(scene, device)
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
    compression, solves = [], []
    sync_device(device)
    start, cpu_start = time.perf_counter(), time.process_time()
    try:
        for _ in range(frames):
            sim.advance_frame()
            x = sim.positions()
            t_sim.append(sim.time * t_scale)
            z_front.append(surge_front(x, s, floor, back) / a)
            z_max.append(float(x[:, 0].max() - back) / a)
            dts.append(sim.dt)
            compression.append(compression_errors(sim))
            if sim.solver_stats:
                solves.append(sim.solver_stats)
    except SimulationBlowUp as exc:
        status = f"blew up at step {exc.step}"
    sync_device(device)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    t_arr = np.asarray(t_sim)
    errors = compare_front(t_arr, np.asarray(z_front), reference, z_limit)
    errors_max = compare_front(t_arr, np.asarray(z_max), reference, z_limit)
    if status != "ok":
        errors = {k: (math.nan if k != "points" else v) for k, v in errors.items()}
        errors_max = {k: (math.nan if k != "points" else v) for k, v in errors_max.items()}
    return {
        "case": "dam_break",
        "solver": solver,
        "eos": eos if solver == "wcsph" else "-",
        "no_slip": no_slip,
        "spacing": s,
        "cfl": cfg.simulation.cfl,
        "particles": sim.particle_count,
        "dt": float(np.mean(dts)),
        "dt_mode": dt_mode(sim),
        "dt_limit": sim.dt_limit,
        "steps": sim.step_count,
        "wall_s": wall,
        "cpu_s": cpu,
        "error": errors["mae"],
        "mae": errors["mae"],
        "rmse": errors["rmse"],
        "max_error": errors["max"],
        "bias": errors["bias"],
        "points": errors["points"],
        "mae_max_x": errors_max["mae"],
        "z_limit": z_limit,
        "density_mean": max((c[0] for c in compression), default=math.nan),
        "density_max": max((c[1] for c in compression), default=math.nan),
        **solve_summary(solves),
        "status": status,
        "T": t_arr.tolist(),
        "Z": z_front,
    }


def compression_errors(sim: Simulation) -> tuple[float, float]:
    """(mean, max) over the fluid of the compression max(ρ/ρ0 - 1, 0): the density error an
    incompressible solver bounds (a free surface's truncated kernel reads ρ < ρ0 by itself)."""
    rho = sim.density().astype(np.float64) / sim.config.fluid.rest_density
    if rho.size == 0:
        return 0.0, 0.0
    excess = np.maximum(rho - 1.0, 0.0)
    return float(excess.mean()), float(excess.max())


def solve_summary(frames: list[dict]) -> dict[str, float]:
    """DFSPH iterations per step over a run's frames (mean of the frames' means, and the most),
    each solve; NaN for a WCSPH run."""
    out = {}
    for name in ("density", "divergence"):
        means = [f[name]["iterations"] for f in frames]
        out[f"{name}_iterations"] = float(np.mean(means)) if means else math.nan
        out[f"{name}_iterations_max"] = max((f[name]["max_iterations"] for f in frames), default=math.nan)
    return out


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
    gradient_correction: str = "none",
    solver: str = "wcsph",
) -> dict:
    """A hydrostatic column: relax, run free, then measure against p = ρ0 g (H - y);
    ``gradient_correction`` ("none", "bonet_lok") is the scene's ``[fluid].gradient_correction``.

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
    same for layer means (one spacing thick); ``pressure_slope`` -dp/dy of a least-squares line
    through the interior pressures over ρ0 g (1 = exact, independent of where H is read);
    ``density_error`` max |ρ/ρ0 - 1| (max over
    snapshots); ``height_drift`` (H - H0)/H0 at the end, the volume drift (the box fixes the
    cross-section); ``v_max`` the largest speed seen in the snapshots; ``density_mean`` the mean
    |ρ/ρ0 - 1| over the interior (mean over snapshots); ``compression_mean`` the mean over the
    whole fluid of max(ρ/ρ0 - 1, 0) (worst snapshot), the dam break's measure and Bender &
    Koschier's average density error (ρ_avg - ρ0)/ρ0 with ρ clamped at ρ0, which DFSPH's
    density solve bounds: the interior mean leaves out the particles within h of the surface,
    which read no compression (their kernel is truncated), so it reads higher.
    """
    scene = hydrostatic_scene(
        spacing,
        cfl,
        eos,
        height=height,
        sound_speed=sound_speed,
        gradient_correction=gradient_correction,
        solver=solver,
    )
    sim = study_simulation(scene, device)
    cfg = sim.config
    x0 = sim.positions()
    top_count = int(np.count_nonzero(np.isclose(x0[:, 1], x0[:, 1].max())))
    h0 = _top_layer_height(x0[:, 1], top_count, spacing)
    relax_frames = round(relax_time * cfg.simulation.fps)
    free_frames = round(free_time * cfg.simulation.fps)
    every = max(1, round(HYDROSTATIC_SNAPSHOT_INTERVAL * cfg.simulation.fps))
    status = "ok"
    dts, snapshots, solves = [], [], []
    sync_device(device)
    start = time.perf_counter()
    try:
        for frame in range(relax_frames + free_frames):
            sim.advance_frame()
            dts.append(sim.dt)
            if sim.solver_stats and frame >= relax_frames:
                solves.append(sim.solver_stats)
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
    sync_device(device)
    wall = time.perf_counter() - start
    row = {
        "case": "hydrostatic",
        "solver": solver,
        "eos": eos if solver == "wcsph" else "-",
        "correction": gradient_correction,
        "spacing": spacing,
        "cfl": cfg.simulation.cfl,
        "particles": sim.particle_count,
        "dt": float(np.mean(dts)) if dts else sim.dt,
        "dt_mode": dt_mode(sim),
        "dt_limit": sim.dt_limit,
        "steps": sim.step_count,
        "wall_s": wall,
        "status": status,
        "snapshots": len(snapshots),
        **solve_summary(solves),
    }
    keys = (
        "error",
        "profile_error",
        "pressure_ratio",
        "pressure_slope",
        "density_error",
        "density_mean",
        "compression_mean",
        "height_drift",
        "v_max",
    )
    if status != "ok" or not snapshots:
        return row | dict.fromkeys(keys, math.nan)
    table = {k: np.array([snap[k] for snap in snapshots]) for k in keys}
    return row | {
        "error": float(table["error"].mean()),
        "profile_error": float(table["profile_error"].mean()),
        "pressure_ratio": float(table["pressure_ratio"].mean()),
        "pressure_slope": float(table["pressure_slope"].mean()),
        "density_error": float(table["density_error"].max()),
        "density_mean": float(table["density_mean"].mean()),
        "compression_mean": float(table["compression_mean"].max()),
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
        "pressure_slope": float(-np.polyfit(y[interior], pi, 1)[0] / (rho0 * g)),
        "density_error": float(np.max(np.abs(rho[interior] / rho0 - 1.0))),
        "density_mean": float(np.mean(np.abs(rho[interior] / rho0 - 1.0))),
        "compression_mean": compression_errors(sim)[0],
        "height_drift": surface,
        "v_max": float(np.linalg.norm(sim.velocities(), axis=1).max()),
    }


def run_sampling(
    count: int, method: str = "random", *, device: str = "cpu", repeats: int = 3, mesh_name: str = "bunny"
) -> dict:
    """Surface samples of the bunny: total-variation distance between per-triangle sample
    fractions and area fractions, its expectation for independent area-weighted draws, and the
    median wall time of :func:`~warp_erosion.sampling.sample_surface` (prebuilt sampler, NumPy out)."""
    from ..mesh import load_mesh
    from ..sampling import SurfaceSampler, sample_surface

    mesh = load_mesh(mesh_name)
    sampler = SurfaceSampler(mesh, device)
    p = mesh.face_areas / mesh.face_areas.sum()
    sample_surface(sampler, min(count, 1000), seed=0, method=method, device=device)  # warm-up
    times, tvs = [], []
    for seed in range(1, repeats + 1):
        sync_device(device)
        start = time.perf_counter()
        samples = sample_surface(sampler, count, seed=seed, method=method, device=device)
        sync_device(device)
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
    hydro_corrections: tuple[str, ...] = ("none", "bonet_lok")
    """``[fluid].gradient_correction`` values each hydrostatic setting runs with."""
    dam_no_slip: tuple[tuple[float, float], ...] = ((0.02, 1.0), (0.2 / 15, 1.0), (0.01, 1.0), (0.01, 0.4))
    """(spacing, cfl) runs with a no-slip floor (Tait), beside the free-slip ones."""
    sample_counts: tuple[int, ...] = (10**3, 10**4, 10**5, 10**6, 10**7)
    blue_noise_counts: tuple[int, ...] = (10**3, 10**4, 10**5)
    dfsph_dam: tuple[tuple[float, float], ...] = ((0.02, 0.4), (0.02, 0.2), (0.2 / 15, 0.4), (0.01, 0.4))
    """(spacing, cfl) dam-break runs with ``[fluid] solver = "dfsph"`` (its CFL has no sound speed)."""
    dfsph_hydro: tuple[tuple[float, float], ...] = ((0.02, 0.4), (0.01, 0.4))
    """(spacing, cfl) hydrostatic-column runs with DFSPH."""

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
            dam_no_slip=((0.02, 1.0),),
            sample_counts=(10**3, 10**4, 10**5),
            blue_noise_counts=(10**3, 10**4),
            dfsph_dam=((0.02, 0.4),),
            dfsph_hydro=((0.02, 0.4),),
        )


def accuracy_cases(plan: AccuracyPlan, reference) -> list[tuple[str, str, Callable[..., dict]]]:
    """Every run of ``plan`` in order, as ``(kind, name, run)`` with ``run(device=...)`` returning
    its row: the one list the serial and the parallel study both run."""
    cases: list[tuple[str, str, Callable[..., dict]]] = []
    dam_runs = [(s, c) for s in plan.dam_spacings for c in plan.dam_cfls] + list(plan.dam_extra)
    for eos in plan.eos:
        for spacing, cfl in dam_runs:
            run = functools.partial(
                run_dam_break, spacing, cfl, eos, t_end=plan.dam_t_end, reference=reference
            )
            cases.append(("dam_break", f"dam_break   {eos:9s} spacing {spacing:<6.3g} cfl {cfl:<5g}", run))
    for spacing, cfl in plan.dam_no_slip:
        run = functools.partial(
            run_dam_break, spacing, cfl, "tait", t_end=plan.dam_t_end, reference=reference, no_slip="floor"
        )
        cases.append(
            ("dam_break", f"dam_break   tait no-slip floor spacing {spacing:<6.3g} cfl {cfl:<5g}", run)
        )
    for correction in plan.hydro_corrections:
        for eos in plan.eos:
            for spacing in plan.hydro_spacings:
                for cfl in plan.hydro_cfls:
                    run = functools.partial(
                        run_hydrostatic,
                        spacing,
                        cfl,
                        eos,
                        relax_time=plan.hydro_relax,
                        free_time=plan.hydro_free,
                        gradient_correction=correction,
                    )
                    name = f"hydrostatic {eos:9s} spacing {spacing:<6.3g} cfl {cfl:<5g} ∇W {correction}"
                    cases.append(("hydrostatic", name, run))
    for spacing, cfl in plan.dfsph_dam:
        run = functools.partial(
            run_dam_break, spacing, cfl, t_end=plan.dam_t_end, reference=reference, solver="dfsph"
        )
        cases.append(("dam_break", f"dam_break   dfsph     spacing {spacing:<6.3g} cfl {cfl:<5g}", run))
    for spacing, cfl in plan.dfsph_hydro:
        run = functools.partial(
            run_hydrostatic,
            spacing,
            cfl,
            relax_time=plan.hydro_relax,
            free_time=plan.hydro_free,
            solver="dfsph",
        )
        cases.append(("hydrostatic", f"hydrostatic dfsph     spacing {spacing:<6.3g} cfl {cfl:<5g}", run))
    for method, counts in (("random", plan.sample_counts), ("blue_noise", plan.blue_noise_counts)):
        for count in counts:
            cases.append(
                (
                    "sampling",
                    f"sampling    {method:10s} N {count:<9d}",
                    functools.partial(run_sampling, count, method),
                )
            )
    return cases


def _summary(kind: str, row: dict) -> str:
    if kind == "dam_break":
        return f"{row['wall_s']:7.2f} s  MAE {row['mae']:.3f}  bias {row['bias']:+.3f}  {row['status']}"
    if kind == "hydrostatic":
        return (
            f"{row['wall_s']:7.2f} s  p L2 {row['error']:.3f}  slope {row['pressure_slope']:.4f}  "
            f"max|ρ/ρ0-1| {row['density_error']:.4f}  "
            f"{row['status']}"
        )
    return f"{row['wall_s'] * 1e3:9.2f} ms  TV {row['error']:.4f}"


def accuracy_study(
    device: str = "cpu",
    plan: AccuracyPlan | None = None,
    progress: Callable[[str], None] = print,
    run_all: Callable[[list], list[dict]] | None = None,
) -> dict[str, list[dict]]:
    """Run every setting of ``plan`` on ``device``; rows per case, each with a ``pareto`` flag.

    ``run_all(cases)``, given, runs the ``(kind, name, run)`` cases of :func:`accuracy_cases`
    and returns their rows in order (the parallel study: :func:`warp_erosion.sweep.run_cases`);
    by default they run here one after another, after a warm-up, so no run times a compile."""
    plan = AccuracyPlan() if plan is None else plan
    cases = accuracy_cases(plan, load_martin_moyce())
    results: dict[str, list[dict]] = {"dam_break": [], "hydrostatic": [], "sampling": []}
    if run_all is None:
        warm_up_kernels(device, plan.eos)
        rows = []
        for kind, name, run in cases:
            rows.append(run(device=device))
            progress(f"{name} {_summary(kind, rows[-1])}")
    else:
        rows = run_all(cases)
    for (kind, _, _), row in zip(cases, rows, strict=True):
        results[kind].append(row)
    add_pareto_flags(results)
    return results


def add_self_convergence(rows: list[dict]) -> None:
    """Add ``self_error`` to dam-break rows: the mean |Z - Z_ref| over the frames, against the
    run of the same EOS and floor with the finest spacing (then the smallest cfl), flagged
    ``reference``.

    The error against the experiment does not fall with resolution here (the inviscid surge
    runs ahead of Martin & Moyce's, more so as numerical dissipation shrinks), so this is the
    measure of the numerical error that a finer spacing or a smaller step buys down.
    """
    for eos, floor in {(r["eos"], r.get("no_slip", "none")) for r in rows}:
        runs = [
            r for r in rows if (r["eos"], r.get("no_slip", "none")) == (eos, floor) and r["status"] == "ok"
        ]
        if not runs:
            continue
        ref = min(runs, key=lambda r: (r["spacing"], r["cfl"]))
        for r in runs:
            r["self_error"] = front_difference(r, ref)
            r["reference"] = r is ref
    for r in rows:
        r.setdefault("self_error", math.nan)
        r.setdefault("reference", False)


def front_difference(row: dict, ref: dict) -> float:
    """Mean |Z - Z_ref| of dam-break row ``row``'s front against the front of row ``ref``, which
    may be any run: another spacing or cfl, another EOS or floor, another solver.

    Taken at the reference's frames T_k > 0 up to ``row``'s last frame, ``row``'s Z(T)
    interpolated linearly there, and only where both fronts are short of their far-wall limit
    (``z_limit``, 2 spacings from the wall): mean over those k of |Z(T_k) - Z_ref(T_k)|. A
    reference that ends before ``row`` is compared over its own span; NaN when no frame is left.
    :func:`add_self_convergence` is this against the finest run of the same solver, EOS and floor.
    """
    t_ref, z_ref = np.asarray(ref["T"]), np.asarray(ref["Z"])
    t, z = np.asarray(row["T"]), np.asarray(row["Z"])
    keep = (t_ref <= t[-1]) & (z_ref < _z_limit(ref)) & (t_ref > 0.0)
    z_at = np.interp(t_ref[keep], t, z)
    ok = np.isfinite(z_at) & (z_at < _z_limit(row))
    diff = np.abs(z_at[ok] - z_ref[keep][ok])
    return float(diff.mean()) if len(diff) else math.nan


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
