"""The ``surface`` rows: meshing one particle frame with our device pipeline (warp_erosion/surface/)
next to pysplashsurf (splashsurf's Python bindings, on every core of this host's CPU) on the same
frame in the same run, and the cost of meshing both surfaces of the default scene per frame.

The frame: a block of fluid on a cubic lattice of 1 cm spacing (a 2:1:2 box, jittered by
±0.1 spacing, seed 0) with a wave-like slope cut into its top, so the surface has flats, an
incline and edges. Both reconstruct the same field (kernels/surface.py: splashsurf's normalised
cubic-spline colour field) with the same support (2 spacings), cell (½ spacing) and iso (0.6);
splashsurf takes lengths in particle radii (r = ½ spacing): ``smoothing_length`` = 2,
``cube_size`` = 1. Times are medians of ``repeats`` after one warm-up call (compilation), ours
from device positions to a device mesh with normals (its host reads included), splashsurf's
from a NumPy array to its mesh (no normals).

    python -m warp_erosion.bench --only surface [--quick] [--device cuda]
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np
import warp as wp

from ..kernels import surface as k_surface
from .table import BenchRow, join_notes

__all__ = ["particle_frame", "splashsurf_mesh", "surface_rows"]

SPACING = 0.01


def particle_frame(count: int, seed: int = 0) -> np.ndarray:
    """About ``count`` fluid positions (see the module notes), float32 (N, 3) [m]."""
    side = max(2, round((count / 4.0 / 0.9) ** (1.0 / 3.0)))
    dims = (2 * side, side, 2 * side)
    axes = [np.arange(d) * SPACING for d in dims]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    slope = (side - 1) * SPACING * (1.0 - 0.2 * x[:, 0] / max(axes[0][-1], SPACING))
    x = x[x[:, 1] <= slope]
    rng = np.random.default_rng(seed)
    return (x + rng.uniform(-0.1, 0.1, x.shape) * SPACING).astype(np.float32)


def splashsurf_mesh(points: np.ndarray, spacing: float, options) -> tuple[np.ndarray, np.ndarray]:
    """pysplashsurf's mesh of ``points`` with the parameters that match ``options``."""
    import pysplashsurf

    radius = 0.5 * spacing
    mesh, _ = pysplashsurf.reconstruction_pipeline(
        np.asarray(points, np.float64),
        particle_radius=radius,
        smoothing_length=options.radius * spacing / (2.0 * radius),
        cube_size=options.cell * spacing / radius,
        iso_surface_threshold=options.iso,
        rest_density=1000.0,
        multi_threading=True,
    )
    return np.asarray(mesh.mesh.vertices), np.asarray(mesh.mesh.triangles)


def _median_ms(call, repeats: int, device=None) -> tuple[float, object]:
    result = call()  # warm-up: compiles the kernels, fills the caches
    times = []
    for _ in range(repeats):
        if device is not None:
            wp.synchronize_device(device)
        start = time.perf_counter()
        result = call()
        if device is not None:
            wp.synchronize_device(device)
        times.append(1e3 * (time.perf_counter() - start))
    return statistics.median(times), result


def _frame_rows(device: str, sizes, repeats: int) -> list[BenchRow]:
    from ..surface import SurfaceMesher, SurfaceOptions
    from ..surface.mesher import set_arrays

    options = SurfaceOptions()
    rows = []
    for size in sizes:
        points = particle_frame(size)
        radius = options.radius * SPACING
        mesher = SurfaceMesher(device, len(points), points.min(axis=0), points.max(axis=0), radius)
        positions = wp.array(points, dtype=wp.vec3, device=device)
        arrays = set_arrays(None, len(points), device)

        def ours(mesher=mesher, positions=positions, arrays=arrays):
            mesher.build(positions)
            return mesher.mesh("fluid", k_surface.KIND_FLUID, -1, SPACING, options, *arrays)

        ms, mesh = _median_ms(ours, repeats, device)
        try:
            theirs_ms, (tv, tf) = _median_ms(lambda p=points: splashsurf_mesh(p, SPACING, options), repeats)
            theirs = f"pysplashsurf {theirs_ms:.4g} ms on {os.cpu_count()} CPU cores, {len(tf)} triangles"
            ratio = theirs_ms / ms
        except ImportError:
            theirs, ratio = "pysplashsurf not installed (pip install pysplashsurf)", float("nan")
        rows.append(
            BenchRow(
                "surface",
                "fluid mesh of one frame",
                len(points),
                ms,
                "frame",
                ratio,
                notes=join_notes(
                    f"ours on {device}: {len(mesh.vertices)} vertices, {len(mesh)} triangles",
                    theirs,
                    "ratio: pysplashsurf ms / ours",
                    "support 2, cell 0.5 spacings, iso 0.6",
                ),  # fmt: skip
            )
        )
    return rows


def _scene_row(device: str, frames: int) -> BenchRow:
    """Both surfaces of the default scene: meshing ms per frame against the frame's own time."""
    import warp_erosion as we
    from warp_erosion.config import config_to_dict
    from warp_erosion.surface.frame import surfaces_of

    data = config_to_dict(we.load_scene_config("bunny_erosion"))
    data["output"]["surface_meshes"] = ["fluid", "solid"]
    sim = we.Simulation(we.Scene(we.load_scene_config(data), device=device), device=device)
    sim.run(frames=2)  # compiles everything, fills the graphs
    ws = sim.workspace
    frame_ms, mesh_ms = [], []
    for _ in range(frames):
        wp.synchronize_device(sim.device)
        start = time.perf_counter()
        sim.advance_frame()  # its frame end meshes both surfaces
        wp.synchronize_device(sim.device)
        frame_ms.append(1e3 * (time.perf_counter() - start))
        start = time.perf_counter()
        meshes = surfaces_of(ws).update(ws, ("fluid", "solid"), None)  # the same work again, alone
        wp.synchronize_device(sim.device)
        mesh_ms.append(1e3 * (time.perf_counter() - start))
    mesh, frame = statistics.median(mesh_ms), statistics.median(frame_ms)
    triangles = ", ".join(f"{name} {len(m)}" for name, m in meshes.items())
    return BenchRow(
        "surface",
        "both surfaces, default scene",
        sim.particle_count,
        mesh,
        "frame",
        mesh / frame,
        notes=join_notes(
            f"ratio: share of a frame ({frame:.4g} ms with the meshing, {sim.steps_per_frame} steps)",
            f"triangles: {triangles}",
            f"median of {frames} frames after frame 2 on {device}",
        ),  # fmt: skip
    )


def surface_rows(device: str, sizes, repeats: int) -> list[BenchRow]:
    """Every row of the ``surface`` group."""
    return _frame_rows(device, sizes, repeats) + [_scene_row(device, 3)]
