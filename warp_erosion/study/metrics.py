"""Reference data and the metrics of the accuracy and stability studies."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from importlib import resources
from pathlib import Path

import numpy as np

from ..config import SceneConfig
from ..errors import InputError
from ..model import FLUID
from ..model.assembly import poly6_lattice_sum
from ..solver import Simulation

FRONT_PERCENTILE = 99.5
"""The surge front is this percentile of x over the bottom layer (see :func:`surge_front`)."""
FRONT_LAYER_SPACINGS = 2.0
"""Bottom layer: particles less than this many spacings above the floor."""


DATA_OVERRIDE = "WARP_EROSION_DATA"
"""Environment variable naming a folder whose reference files replace the packaged ones."""


def find_reference_data(name: str = "martin_moyce_1952.csv") -> Path:
    """The reference data file ``name``: shipped with the package in ``warp_erosion/study/data``
    (its header cites the source), or in the folder ``$WARP_EROSION_DATA`` names, which takes
    precedence so that other measurements can be compared without editing the package.

    Raises :class:`~warp_erosion.errors.InputError` when the override folder lacks the file, or
    the package was installed without its data."""
    override = os.environ.get(DATA_OVERRIDE)
    if override:
        path = Path(override) / name
        if not path.is_file():
            raise InputError(
                f"{DATA_OVERRIDE}={override!r}: no {name} in that folder; expected the folder that "
                f"holds it, or unset {DATA_OVERRIDE} to use the data shipped with warp_erosion"
            )
        return path
    path = Path(str(resources.files(__package__).joinpath("data", name)))
    if not path.is_file():
        raise InputError(
            f"{name}: not found in {path.parent}; the package was installed without its data "
            f"(reinstall warp_erosion, or set {DATA_OVERRIDE} to a folder that holds the file)"
        )
    return path


def load_martin_moyce(path: str | Path | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Martin & Moyce (1952) surge-front data: ``{series: (T, Z)}``, float64, sorted by T.

    The CSV has columns ``series,T,Z`` after ``#`` comment lines; T = t sqrt(2g/a), Z = z/a.
    Without ``path``, the file :func:`find_reference_data` finds (the packaged one by default).
    """
    path = find_reference_data() if path is None else Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read the Martin & Moyce data ({exc})") from None
    rows: dict[str, list[tuple[float, float]]] = {}
    lines = [(n, ln) for n, ln in enumerate(text.splitlines(), 1) if ln.strip() and not ln.startswith("#")]
    if not lines or [h.strip() for h in lines[0][1].split(",")] != ["series", "T", "Z"]:
        got = repr(lines[0][1]) if lines else "no data"
        raise InputError(f"{path}: expected the header series,T,Z after the # comments, got {got}")
    for n, line in lines[1:]:
        cells = [c.strip() for c in line.split(",")]
        try:
            series, t, z = cells[0], float(cells[1]), float(cells[2])
            if len(cells) != 3 or not (math.isfinite(t) and math.isfinite(z)):
                raise ValueError
        except (ValueError, IndexError):
            raise InputError(f"{path}, line {n}: {line!r}; expected series,T,Z with finite numbers") from None
        rows.setdefault(series, []).append((t, z))
    if not rows:
        raise InputError(f"{path}: no measurements below the header series,T,Z")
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
    particle volume V = 1/Σ W_poly6 (as :func:`~warp_erosion.model.assembly.fluid_particle_mass`).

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


def fluid_energy(sim: Simulation) -> tuple[float, float, float]:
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
