"""The surface-mesh pass: the fluid's and the solids' surface meshes at the end of every frame
(warp_erosion/surface/, kernels/surface.py), for the writers and ``Simulation.surface_meshes()``."""

from __future__ import annotations

from .registry import PassSpec


def _mesh(ws) -> None:
    from ..surface.frame import run_pass  # imported on first use: nothing of it loads when off

    run_pass(ws)


def _why(sim) -> str:
    out = sim.config.output
    kinds = " and ".join(out.surface_meshes)
    smoothing = f", {out.surface_smoothing} Taubin passes" if out.surface_smoothing else ""
    readers = [
        r
        for r, on in (("the USD cache", out.usd), (f"surfaces/*.{out.surface_files}", out.surface_files))
        if on
    ]
    return (
        f"{kinds} surface meshes once a frame: colour field (support {out.surface_radius:g} spacings) "
        f"on a grid of {out.surface_cell:g}-spacing cells, marching cubes at φ = {out.surface_iso:g}"
        f"{smoothing}; for {', '.join(readers + ['Simulation.surface_meshes()'])}"
    )


SURFACE_MESHES = PassSpec(
    "surface_meshes",
    ("frame end",),
    "node_field",
    lambda f: bool(f.config is not None and f.config.output.surface_meshes),
    _why,
    _mesh,
    why_not=lambda sim: "[output].surface_meshes is empty (Simulation.surface_meshes() meshes on demand)",
)
