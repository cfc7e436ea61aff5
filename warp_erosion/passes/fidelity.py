"""The passes of issue 22's physics options: Akinci 2013 surface normals and forces, and the
Bonet & Lok 1999 gradient renormalisation (docs/physics.md §5, §12)."""

from __future__ import annotations

import warp as wp

from ..kernels import correction as k_correction
from ..kernels import surface_tension as k_tension
from .registry import PassSpec


def akinci(features) -> bool:
    """The Akinci 2013 model is on: σ > 0 and ``surface_tension_model = "akinci2013"``."""
    return features.surface_tension_model == "akinci2013"


def _normals(ws) -> wp.array:
    return ws.scratch_array("akinci_normals", ws.particle_count, wp.vec3)


def _surface_normals(ws) -> None:
    ws.launch(
        "surface_normals",
        k_tension.compute_akinci_normals,
        [ws.model, ws.grid, ws.state.struct, _normals(ws)],
    )


def launch_akinci_tension(ws, out: wp.array) -> None:
    """The Akinci 2013 cohesion + curvature (+ adhesion) accelerations, added to ``out``."""
    kernel = k_tension.akinci_tension_kernel(ws.features.adhesion)
    ws.launch("surface_tension", kernel, [ws.model, ws.grid, ws.state.struct, _normals(ws), out])


def correction_matrices(ws) -> wp.array:
    """L_i of each slot (Bonet & Lok 1999), written by the gradient_correction pass and read by
    the force kernel as ``packed.correction``."""
    matrices = ws.scratch_array("gradient_correction", ws.particle_count, wp.mat33)
    ws.packed.correction = matrices
    return matrices


def _gradient_correction(ws) -> None:
    f = ws.features
    kernel = k_correction.correction_kernel(f.solids, f.walls)
    ws.launch("gradient_correction", kernel, [ws.model, ws.grid, ws.packed, correction_matrices(ws)])


SURFACE_NORMALS = PassSpec(
    "surface_normals",
    ("setup", "step"),
    "compute_akinci_normals",
    akinci,
    lambda sim: "Akinci 2013 eq. 3 normals n_i = h Σ m_j/ρ_j ∇W, read by the surface-tension pass",
    _surface_normals,
    why_not=lambda sim: 'only for [fluid].surface_tension_model = "akinci2013" with σ > 0',
    prepare=_normals,
)


GRADIENT_CORRECTION = PassSpec(
    "gradient_correction",
    ("setup", "step"),
    "compute_gradient_correction",
    lambda f: f.gradient_correction,
    lambda sim: "Bonet & Lok 1999: L_i = (Σ_j V_j ∇W_ij ⊗ (x_j - x_i))⁻¹ for the pressure gradient",
    _gradient_correction,
    why_not=lambda sim: '[fluid].gradient_correction = "none"',
    prepare=correction_matrices,
)
