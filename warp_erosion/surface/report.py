"""The numbers of docs/surface.md: our meshes against pysplashsurf's on full-size frames, and the
bunny's mesh volume against its intact mass over the whole default scene.

    python -m warp_erosion.surface.report [--device cpu] [--frames 30]
"""

from __future__ import annotations

import argparse
import time

import warp as wp

from .mesher import SurfaceOptions, mesh_points
from .quality import compare_meshes


def _frames(device: str):
    """(case, fluid positions, spacing) of the three frames of the comparison."""
    import warp_erosion as we
    from warp_erosion.bench.surface import SPACING, particle_frame

    yield "settled block (jittered lattice, sloped top)", particle_frame(10**5), SPACING
    sim = we.Simulation(we.load_scene("dam_break"), device=device)
    sim.run(frames=10)
    yield f"dam break, frame 10 (t = {sim.time:.2f} s)", sim.positions(), sim.config.fluid.spacing
    sim = we.Simulation(we.load_scene("bunny_erosion"), device=device)
    sim.run(frames=20)
    yield f"eroded bunny's fluid, frame 20 (t = {sim.time:.2f} s)", sim.positions(), sim.config.fluid.spacing


def compare(device: str) -> None:
    from warp_erosion.bench.surface import splashsurf_mesh

    options = SurfaceOptions()
    print(
        "| frame | particles | Chamfer / spacing | max / spacing | volume ours, theirs [L] | difference | watertight ours, theirs | triangles ours, theirs |"
    )
    print("|---|--:|--:|--:|--:|--:|---|--:|")  # fmt: skip
    for case, points, spacing in _frames(device):
        mesh_points(points, spacing, options, device=device)  # compile
        start = time.perf_counter()
        ours = mesh_points(points, spacing, options, device=device)
        ours_ms = 1e3 * (time.perf_counter() - start)
        start = time.perf_counter()
        theirs = splashsurf_mesh(points, spacing, options)
        theirs_ms = 1e3 * (time.perf_counter() - start)
        c = compare_meshes((ours.vertices, ours.faces), theirs)
        print(
            f"| {case} | {len(points):,} | {c.chamfer / spacing:.2g} | {c.max_distance / spacing:.2g} | "
            f"{1e3 * c.volume:.4g}, {1e3 * c.reference_volume:.4g} | {100 * c.volume_difference:.3f}% | "
            f"{c.watertight}, {c.reference_watertight} | {len(ours):,}, {len(theirs[1]):,} |"
            f"  <!-- {ours_ms:.0f} ms ours on {device}, {theirs_ms:.0f} ms pysplashsurf -->",
            flush=True,
        )


def solid_tracking(device: str, frames: int) -> None:
    import warp_erosion as we
    from warp_erosion.config import config_to_dict

    data = config_to_dict(we.load_scene_config("bunny_erosion"))
    data["output"]["surface_meshes"] = ["solid"]
    sim = we.Simulation(we.Scene(we.load_scene_config(data), device=device), device=device)
    v0 = sim.surface_meshes()["bunny"].volume
    density = sim.mass_budget().initial_solid / v0
    print("| frame | eroded | intact mass [kg] | mesh volume [L] | volume / (intact / ρ) − 1 |")
    print("|--:|--:|--:|--:|--:|")
    worst = 0.0
    for frame in range(frames + 1):
        if frame:
            sim.advance_frame()
        b = sim.mass_budget()
        volume = sim.surface_meshes()["bunny"].volume
        error = volume / (b.intact / density) - 1.0
        worst = max(worst, abs(error))
        if frame % 5 == 0 or frame == frames:
            print(
                f"| {frame} | {100 * b.eroded_fraction:.1f}% | {b.intact:.3f} | {1e3 * volume:.3f} | {100 * error:+.2f}% |"
            )
    print(f"worst |error| over frames 0-{frames}: {100 * worst:.2f}%; ρ = {density:.1f} kg/m³ from frame 0")


def main() -> None:
    p = argparse.ArgumentParser(prog="python -m warp_erosion.surface.report")
    p.add_argument("--device", default="cpu")
    p.add_argument("--frames", type=int, default=30)
    args = p.parse_args()
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    compare(args.device)
    solid_tracking(args.device, args.frames)


if __name__ == "__main__":
    main()
