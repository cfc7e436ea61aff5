"""Colour maps: per-particle albedo from a scalar field, or from the particle phase."""

from __future__ import annotations

import difflib
from typing import Any

import numpy as np
import warp as wp

from warp_erosion.kernels import phase as _phase

from .camera import Vec3


def _hex(code: str) -> tuple[float, float, float]:
    return tuple(int(code[i : i + 2], 16) / 255.0 for i in (1, 3, 5))


_COLORMAPS: dict[str, np.ndarray] = {
    # Piecewise-linear through the 5-class viridis palette.
    "viridis": np.array([_hex(c) for c in ("#440154", "#3b528b", "#21918c", "#5ec962", "#fde725")]),
    # Diverging, for signed fields (pressure, density error): blue, grey, red.
    "coolwarm": np.array([(0.23, 0.3, 0.75), (0.87, 0.87, 0.87), (0.71, 0.02, 0.15)]),
    # Fluid speed: deep water to foam.
    "water": np.array([(0.04, 0.16, 0.4), (0.16, 0.48, 0.8), (0.6, 0.86, 1.0), (1.0, 1.0, 1.0)]),
    "gray": np.array([(0.0, 0.0, 0.0), (1.0, 1.0, 1.0)]),
    # Erosion of a solid sample: intact sandstone to rust as its material goes.
    "erosion": np.array([(0.8, 0.7, 0.55), (0.85, 0.45, 0.2), (0.6, 0.1, 0.05)]),
}

PHASE_COLORS: dict[int, Vec3] = {
    int(_phase.FLUID): (0.22, 0.5, 0.85),
    int(_phase.SOLID): (0.8, 0.7, 0.55),
    int(_phase.INACTIVE): (0.45, 0.45, 0.45),
}
"""Albedo per particle phase for ``color_by(phase, "phase")``: water blue, sandstone, grey."""


def color_by(
    values: Any, cmap: str = "viridis", vmin: float | None = None, vmax: float | None = None
) -> np.ndarray:
    """Per-particle colours, shape (N, 3) float32, from a scalar per particle.

    ``cmap`` is one of "viridis" (density), "water" (speed), "coolwarm" (signed fields), "erosion"
    (the eroded fraction of solid samples), "gray", or
    "phase" (categorical, :data:`PHASE_COLORS`). Continuous maps stretch [vmin, vmax] (default: the
    data's range) over the map; NaN values are grey.
    """
    values = np.asarray(values.numpy() if isinstance(values, wp.array) else values).reshape(-1)
    if cmap == "phase":
        out = np.empty((len(values), 3), np.float32)
        out[:] = PHASE_COLORS[int(_phase.INACTIVE)]
        for code, rgb in PHASE_COLORS.items():
            out[values == code] = rgb
        return out
    if cmap not in _COLORMAPS:
        names = [*_COLORMAPS, "phase"]
        close = difflib.get_close_matches(cmap, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(f"unknown colour map {cmap!r}, expected one of {names}{hint}")
    values = values.astype(np.float64)
    finite = np.isfinite(values)
    lo = vmin if vmin is not None else (float(values[finite].min()) if finite.any() else 0.0)
    hi = vmax if vmax is not None else (float(values[finite].max()) if finite.any() else 1.0)
    t = np.clip((values - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(values)
    anchors = _COLORMAPS[cmap]
    x = np.linspace(0.0, 1.0, len(anchors))
    out = np.stack([np.interp(np.nan_to_num(t), x, anchors[:, c]) for c in range(3)], axis=1)
    out[~finite] = 0.5
    return out.astype(np.float32)
