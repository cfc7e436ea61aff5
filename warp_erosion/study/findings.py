"""Findings of the accuracy study on issue 22's options: the no-slip floor in the dam break and
the Bonet & Lok gradient correction in the hydrostatic column, read off the rows."""

from __future__ import annotations

import math

import numpy as np


def _key(r: dict) -> tuple:
    return (r["eos"], round(r["spacing"], 6), r["cfl"])


def no_slip_findings(rows: list[dict]) -> list[str]:
    """Free-slip against no-slip floor, at the settings run both ways."""
    ok = [r for r in rows if r["status"] == "ok"]
    free = {_key(r): r for r in ok if r.get("no_slip", "none") == "none"}
    pairs = [(free[_key(r)], r) for r in ok if r.get("no_slip", "none") != "none" and _key(r) in free]
    if not pairs:
        return []
    text = "; ".join(
        f"{a['spacing']:.3g} m, cfl {a['cfl']:g}: bias {a['bias']:+.3f} → {b['bias']:+.3f}, "
        f"MAE {a['mae']:.3f} → {b['mae']:.3f}"
        for a, b in sorted(pairs, key=lambda p: (-p[0]["spacing"], p[0]["cfl"]))
    )
    return [
        '- Dam break with a no-slip floor (`[domain].no_slip = "floor"`: the floor\'s ghosts carry '
        "the reversed velocity, so the scene's μ = 0.01 Pa·s acts as wall friction), against the "
        f"free-slip floor at the same setting ({text}). Wall friction at this viscosity holds the "
        "toe back only a little: the surge still runs ahead of Martin & Moyce's. What the "
        "experiment has that the model lacks: the release (the column was freed by removing a "
        "barrier, which takes a finite time and drags the water beside it; the model lets go "
        "instantly and everywhere at once), a turbulent boundary layer on a real floor (the "
        "laminar SPH viscosity at this resolution is not a wall model), the surface tension and "
        "contact line of the thin toe, and the air ahead of it."
    ]


def correction_findings(rows: list[dict]) -> list[str]:
    """Pressure slope of the hydrostatic column with and without the gradient correction."""
    ok = [r for r in rows if r["status"] == "ok" and math.isfinite(r.get("pressure_slope", math.nan))]
    by = {}
    for r in ok:
        by.setdefault(r.get("correction", "none"), []).append(r["pressure_slope"])
    if "bonet_lok" not in by or "none" not in by:
        return []
    plain, corrected = np.asarray(by["none"]), np.asarray(by["bonet_lok"])
    within = int(np.sum(np.abs(corrected - 1.0) <= 0.01))
    return [
        "- Hydrostatic column, pressure slope -dp/dy / ρ0 g (a least-squares line through the "
        "interior pressures; 1 = exact): "
        f"{plain.mean():.4f} on average without correction ({plain.min():.4f}–{plain.max():.4f}), "
        f"{corrected.mean():.4f} with the Bonet & Lok 1999 renormalisation "
        f'(`[fluid].gradient_correction = "bonet_lok"`; {corrected.min():.4f}–{corrected.max():.4f}, '
        f"within 1% of ρ0 g in {within} of {len(corrected)} runs). The uncorrected excess is the "
        "spiky gradient's moment (the discrete gradient of a linear field is too weak by that "
        "factor); L_i = (Σ V_j ∇W_ij ⊗ (x_j - x_i))⁻¹ makes it exact for linear fields. The "
        "corrected force is not pairwise antisymmetric where L varies (free surface, walls), "
        "docs/physics.md §5."
    ]
