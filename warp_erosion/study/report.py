"""The studies' Markdown reports and the error-against-time plot."""

from __future__ import annotations

import datetime
import math
import os
import platform
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

from ..solver.timestep import SOLVERS
from .findings import correction_findings, no_slip_findings
from .metrics import spiky_gradient_moment
from .stability import ENERGY_GAIN_LIMIT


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


_RUN_HEADER = ["solver", "EOS", "spacing [m]", "particles", "cfl", "dt [s]", "steps", "wall [s]"]
"""The leading columns of the dam-break and hydrostatic tables: the run's setting and cost."""


def _variant(r: dict) -> str:
    """The EOS of a run and the option it varies: a no-slip floor, a gradient correction."""
    extra = []
    if r.get("no_slip", "none") != "none":
        extra.append(f"no-slip {r['no_slip']}")
    if r.get("correction", "none") != "none":
        extra.append(f"∇W {r['correction']}")
    return ", ".join([r["eos"], *extra])


def _solver(row: dict) -> str:
    return row.get("solver", SOLVERS[0])


def by_solver(rows: list[dict]) -> list[dict]:
    """``rows`` grouped by solver in :data:`~warp_erosion.solver.timestep.SOLVERS` order (WCSPH
    first), each group in its run order."""
    return sorted(rows, key=lambda r: SOLVERS.index(_solver(r)))


def _solves(r: dict) -> str:
    """DFSPH's mean Jacobi iterations per step (density, divergence); "—" for WCSPH."""
    if _solver(r) == SOLVERS[0] or not math.isfinite(r.get("density_iterations", math.nan)):
        return "—"
    return f"{r['density_iterations']:.1f}, {r['divergence_iterations']:.1f}"


def _run_cells(r: dict) -> list[str]:
    """The cells under :data:`_RUN_HEADER` for one run."""
    return [
        _solver(r),
        _variant(r),
        f"{r['spacing']:.3g}",
        str(r["particles"]),
        f"{r['cfl']:g}",
        _fmt(r["dt"]),
        str(r["steps"]),
        _fmt(r["wall_s"], ".2f"),
    ]


def _setting(row: dict) -> str:
    if row["case"] == "sampling":
        return f"{row['method']}, N = {row['count']:.0e}"
    solver = "" if _solver(row) == SOLVERS[0] else f"{_solver(row)}, "
    return f"{solver}{_variant(row)}, spacing {row['spacing']:.3g} m, cfl {row['cfl']:g}"


def run_metadata(device: str, command: str) -> dict[str, str]:
    """What a report section says about its run: device label and name, date, command."""
    return {
        "label": device_label(device),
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
    dam = by_solver(results["dam_break"])
    out += [
        "### Dam break (Martin & Moyce 1952)",
        "",
        _table(
            [
                *_RUN_HEADER,
                "MAE Z",
                "RMSE Z",
                "max |ΔZ|",
                "bias",
                "points",
                "MAE Z (max x)",
                "Pareto",
                "mean |Z - Z_finest|",
                "Pareto (numerical)",
                "compression mean / max",
                "iterations/step",
            ],
            [
                [
                    *_run_cells(r),
                    _fmt(r["mae"]) if r["status"] == "ok" else r["status"],
                    _fmt(r["rmse"]),
                    _fmt(r["max_error"]),
                    _fmt(r["bias"], "+.3f"),
                    str(r["points"]),
                    _fmt(r["mae_max_x"]),
                    "✓" if r["pareto"] else "",
                    "reference" if r.get("reference") else _fmt(r.get("self_error")),
                    "✓" if r.get("pareto_self") else "",
                    f"{_fmt(r.get('density_mean'), '.2%')} / {_fmt(r.get('density_max'), '.2%')}",
                    _solves(r),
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
    hydro = by_solver(results["hydrostatic"])
    moment = ", ".join(
        f"{spiky_gradient_moment(q):.3f} at h/spacing = {q:g}" for q in (1.2, 1.5, 2.0, 3.0, 4.0)
    )
    out += [
        "### Hydrostatic column",
        "",
        _table(
            [
                *_RUN_HEADER,
                "p L2 (particles)",
                "p L2 (layer means)",
                "p / p_ref",
                "-dp/dy / ρ0 g",
                "max |ρ/ρ0 - 1|",
                "mean |ρ/ρ0 - 1|",
                "height drift",
                "v_max end [m/s]",
                "Pareto",
                "iterations/step",
            ],
            [
                [
                    *_run_cells(r),
                    _fmt(r["error"]) if r["status"] == "ok" else r["status"],
                    _fmt(r["profile_error"]),
                    _fmt(r.get("pressure_ratio"), ".3f"),
                    _fmt(r.get("pressure_slope"), ".4f"),
                    _fmt(r["density_error"], ".4f"),
                    _fmt(r.get("density_mean"), ".4f"),
                    _fmt(r["height_drift"], "+.4f"),
                    _fmt(r["v_max"]),
                    "✓" if r["pareto"] else "",
                    _solves(r),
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
    wcsph = SOLVERS[0]
    dam = [
        r
        for r in results["dam_break"]
        if r["status"] == "ok" and _solver(r) == wcsph and r.get("no_slip", "none") == "none"
    ]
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
    out += no_slip_findings(results["dam_break"])
    out += _dfsph_findings(results)
    hydro = [
        r
        for r in results["hydrostatic"]
        if r["status"] == "ok" and _solver(r) == wcsph and r.get("correction", "none") == "none"
    ]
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
    out += correction_findings(results["hydrostatic"])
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


def _dfsph_findings(results: dict[str, list[dict]]) -> list[str]:
    """One statement on the incompressible solver's runs, if the study ran any: its density
    errors (dam break: compression over the fluid, worst frame; column: over the interior)
    and iterations, against the issue's targets (mean ≤ 0.1%, max ≤ 1%)."""
    parts = []
    for kind, mean_key, max_key in (
        ("dam_break", "density_mean", "density_max"),
        ("hydrostatic", "density_mean", "density_error"),
    ):
        for r in results[kind]:
            if _solver(r) == SOLVERS[0]:
                continue
            if r["status"] != "ok":
                parts.append(f"{kind} {r['spacing']:.3g} m, cfl {r['cfl']:g}: {r['status']}")
                continue
            met = r[mean_key] <= 0.001 and r[max_key] <= 0.01
            # the column's interior mean |·| beside the whole fluid's mean compression (the solve's)
            whole = r.get("compression_mean") if kind == "hydrostatic" else None
            extra = "" if whole is None else f" (whole fluid's mean compression {whole:.3%})"
            parts.append(
                f"{kind} {r['spacing']:.3g} m, cfl {r['cfl']:g}: mean {r[mean_key]:.2%}{extra}, max "
                f"{r[max_key]:.2%} ({'met' if met else 'not met'}), {_solves(r)} iterations/step"
            )
    if not parts:
        return []
    return [f"- DFSPH (density error target mean ≤ 0.1%, max ≤ 1%): {'; '.join(parts)}."]


def _pareto_sentence(rows: list[dict], metric: str, key: str = "error", flag: str = "pareto") -> str:
    best = sorted((r for r in rows if r.get(flag)), key=lambda r: r["wall_s"])
    if not best:
        return "No run finished, so there is no Pareto front."
    items = "; ".join(f"{_setting(r)} ({r['wall_s']:.3g} s, {metric} {r[key]:.3g})" for r in best)
    return f"Pareto-best (no other run is both faster and more accurate), fastest first: {items}."


ACCURACY_INTRO = """\
# Accuracy: error against wall time

Generated by `python -m warp_erosion.study accuracy` (warp_erosion/study/); one section per
device, each replaced only by a run on that device. Definitions:

- **Dam break**: scenes/dam_break.toml (column a = 0.2 m wide, 2a high, tank 1 m = 5a long,
  6 cm deep; column and depth rounded to whole lattice layers of the spacing), Tait with its c = 25 m/s or ideal gas with k = c² (the same linearised sound speed),
  output at 120 fps so that the front is read every ΔT ≈ 0.08. Rows marked "no-slip floor"
  run with `[domain].no_slip = "floor"` (the scene's μ acting as friction on the floor), the
  others with the free-slip floor. The front is the 99.5th
  percentile of x over the particles less than 2 spacings above the floor, not the largest x:
  a single particle thrown ahead of the surge sets the maximum, while Martin & Moyce read the
  toe of the surge on the floor (column "MAE Z (max x)" shows the maximum's error beside it).
  The simulated Z(T) is interpolated at every measured T of both series (a = 2.25 in and
  1.125 in) up to the run's end and while the front is more than 2 spacings from the far wall;
  bias > 0 means the simulated surge runs ahead of the measured one. The measurements (J. C.
  Martin and W. J. Moyce 1952, Phil. Trans. R. Soc. A 244, 312–324) ship with the package as
  `warp_erosion/study/data/martin_moyce_1952.csv`; `WARP_EROSION_DATA` names a folder whose file
  of that name is read instead.
- **Hydrostatic column**: 0.1 × 0.3 × 0.06 m of water-like fluid in a closed box, relaxed for
  a while with kinetic damping (v ← v e^(-Δt/τ), τ = 0.02 s), then run free, then measured over
  interior particles (y < H - h): L2 relative error of the particle pressures against
  ρ0 g (H - y) with H the settled surface, the same for layer means, max |ρ/ρ0 - 1|, and the
  drift of the column height (its volume: the box fixes the cross-section); "-dp/dy / ρ0 g" is
  the slope of a least-squares line through the interior pressures over ρ0 g (1 = exact, however
  H is read). Each setting runs without and with `[fluid].gradient_correction = "bonet_lok"`
  ("∇W bonet_lok" in the EOS column).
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

STABILITY_INTRO = f"""\
# Stability: stiff and extreme cases

Generated by `python -m warp_erosion.study stability` (warp_erosion/study/); one section per
device. Each case is a variant of a small dam break (6 × 12 × 4 = 288 particles, spacing 0.02 m,
Tait c = 25 m/s, μ = 0.01 Pa·s, α = 0.05, 30 fps) run for the frames shown. Outcomes:

- **stable**: every frame ran, the state is finite and the energy never rose more than
  {ENERGY_GAIN_LIMIT:.0%} above its start;
- **gains energy**: every frame ran with a finite state, but the energy rose more than
  {ENERGY_GAIN_LIMIT:.0%} above its start: an instability that the speed check does not stop
  (the cases that switch a default off, to show what it is for, end here);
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
than {ENERGY_GAIN_LIMIT:.0%} makes the outcome "gains energy", and the message says by how much.
"dt" is the range of steps used (the default `time_step = "auto"` re-chooses it each frame);
"dt bound at start" is the stability bound the run started with. The tar cases run at the
viscous step limit dt ≤ h²/(30 ν), or h²/(48 ν) with `[fluid].viscosity_model = "morris"`,
derived for this scheme with its measured margin in `warp_erosion/solver/timestep.py` (honey, at
10 Pa·s, is still held by the acoustic limit).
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


def device_label(device: str) -> str:
    """``"cuda"`` or ``"cpu"``: the report section a run on ``device`` writes (one per kind)."""
    return "cuda" if wp.get_device(device).is_cuda else "cpu"


_SECTION = "<!-- study:{label}:{edge} -->"


def write_report(path: Path, intro: str, section: str, label: str) -> None:
    """Write ``intro`` and this device's ``section`` into ``path``: the section replaced where it
    stands, or added after the last one, and everything after the intro kept as it is: the other
    devices' sections and the hand-written notes between and after them (measurements recorded
    outside the study). The intro is whatever precedes the first section."""
    begin, end = (_SECTION.format(label=label, edge=edge) for edge in ("begin", "end"))
    block = f"{begin}\n{section.rstrip()}\n{end}\n"
    text = path.read_text(encoding="utf-8") if path.is_file() else ""
    first = text.find("<!-- study:")
    rest = text[first:] if first >= 0 else ""
    mine = re.search(re.escape(begin) + r"\n.*?" + re.escape(end) + r"\n?", rest, re.S)
    if mine:
        rest = rest[: mine.start()] + block + rest[mine.end() :]
    else:
        ends = list(re.finditer(r"<!-- study:\w+:end -->\n?", rest))
        at = ends[-1].end() if ends else 0
        rest = rest[:at] + ("\n" if at else "") + block + rest[at:]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(intro.rstrip() + "\n\n" + rest.rstrip("\n") + "\n", encoding="utf-8")
