"""Splat attributes of fluid particles from the colour field (Müller et al. 2003): their surface
normals, and extra splats on the fluid's iso-surface so that a coarse fluid renders closed."""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from warp_erosion.kernels import phase as _phase
from warp_erosion.kernels import splat as _splat

from .arrays import device_array, hash_grid, per_splat, splat_count


def _fluid_arrays(positions: Any, phase: Any, volumes: Any, h: float, count: int, dev: wp.Device):
    """Device positions, volumes (default (h/2)³) and phases (default all fluid) of a particle
    set, with a hash grid of cell h over it: the inputs of the colour-field kernels."""
    pos = device_array(positions, wp.vec3, dev, "positions")
    phases = np.full(count, int(_phase.FLUID), np.int32) if phase is None else np.asarray(phase, np.int32)
    vol = per_splat((0.5 * h) ** 3 if volumes is None else volumes, count, 1, None, "volumes")
    return (
        pos,
        device_array(vol, wp.float32, dev, "volumes", count),
        device_array(phases, wp.int32, dev, "phase", count),
        hash_grid(pos, h, dev),
    )


def estimate_fluid_normals(
    positions: Any,
    smoothing_length: float,
    phase: Any = None,
    volumes: Any = None,
    surface_threshold: float = 0.1,
    device: wp.DeviceLike = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Outward normals of fluid particles from the colour-field gradient (Müller et al. 2003, §5).

    Args:
        positions: particle positions [m], shape (N, 3).
        smoothing_length: kernel support h [m] of the poly6 colour field.
        phase: particle phase, shape (N,) (:data:`~warp_erosion.kernels.phase.FLUID` etc.);
            None → all fluid. Only fluid particles get a normal, and only fluid neighbours count.
        volumes: particle volumes m/ρ [m³], shape (N,) or one value; None → (h/2)³, the volume of a
            particle on a lattice of spacing h/2.
        surface_threshold: |∇c|·h below which a particle is interior (no normal, drawn facing).

    Returns:
        ``(normals, facing)``: unit normals, shape (N, 3) float32 (zero for interior and non-fluid
        particles), and the facing flag, shape (N,) bool (interior fluid particles).
    """
    h = float(smoothing_length)
    if not h > 0.0:
        raise ValueError(f"smoothing_length must be > 0, got {smoothing_length}")
    dev = wp.get_device(device)
    count = splat_count(positions)
    if count == 0:
        return np.zeros((0, 3), np.float32), np.zeros(0, bool)
    pos, vol, phases, grid = _fluid_arrays(positions, phase, volumes, h, count, dev)
    normals = wp.zeros(count, dtype=wp.vec3, device=dev)
    facing = wp.zeros(count, dtype=wp.uint8, device=dev)
    wp.launch(
        _splat.color_field_normals,
        dim=count,
        inputs=[
            grid.id,
            pos,
            vol,
            phases,
            h,
            float(surface_threshold),
        ],
        outputs=[normals, facing],
        device=dev,
    )
    return normals.numpy(), facing.numpy().astype(bool)


def fluid_surface_splats(
    positions: Any,
    normals: Any,
    smoothing_length: float,
    spacing: float,
    phase: Any = None,
    volumes: Any = None,
    per_particle: int = 4,
    iso: float = 0.5,
    device: wp.DeviceLike = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Extra splats on the fluid's colour-field iso-surface, for rendering only.

    For every fluid particle with a surface normal (from :func:`estimate_fluid_normals`),
    ``per_particle`` points on a ring of radius spacing/2 around it are projected onto the
    iso-surface c = ``iso`` (half the interior value of the colour field), so a coarse fluid
    renders as a closed surface. Inputs are copied; nothing goes back to the simulation.

    Returns:
        ``(points, normals, source)``: shape (M, 3) float32 each, M ≤ per_particle × surface
        particles, and the index of the particle each extra splat was made from (shape (M,)),
        to colour it like its particle.
    """
    if int(per_particle) < 1:
        raise ValueError(f"per_particle must be ≥ 1, got {per_particle!r}")
    h = float(smoothing_length)
    dev = wp.get_device(device)
    count = splat_count(positions)
    if count == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
    pos, vol, phases, grid = _fluid_arrays(positions, phase, volumes, h, count, dev)
    nrm = device_array(normals, wp.vec3, dev, "normals")
    total = count * int(per_particle)
    out_p = wp.zeros(total, dtype=wp.vec3, device=dev)
    out_n = wp.zeros(total, dtype=wp.vec3, device=dev)
    valid = wp.zeros(total, dtype=wp.uint8, device=dev)
    wp.launch(
        _splat.surface_splats,
        dim=total,
        inputs=[
            grid.id,
            pos,
            vol,
            phases,
            nrm,
            h,
            0.5 * float(spacing),
            float(iso),
            int(per_particle),
        ],
        outputs=[out_p, out_n, valid],
        device=dev,
    )
    keep = valid.numpy().astype(bool)
    source = np.nonzero(keep)[0] // int(per_particle)
    return out_p.numpy()[keep], out_n.numpy()[keep], source
