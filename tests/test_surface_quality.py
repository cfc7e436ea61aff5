"""Our fluid meshes against pysplashsurf's on the same small frames (issue 19): a settled block,
a dam break under way, the eroded bunny's fluid. Symmetric Chamfer distance ≤ 0.5 spacing,
enclosed volumes within 3%, ours watertight and consistently wound wherever theirs is; and the
solid's mesh tracking the intact solid mass over a short eroding run."""

from __future__ import annotations

import functools

import numpy as np
import pytest

import warp_erosion as we
from warp_erosion.bench.surface import particle_frame, splashsurf_mesh
from warp_erosion.config import config_to_dict
from warp_erosion.surface import SurfaceOptions, mesh_points
from warp_erosion.surface.quality import compare_meshes

pytest.importorskip("pysplashsurf")


def _coarse(name: str, spacing: float, **output) -> we.Simulation:
    data = config_to_dict(we.load_scene_config(name))
    data["fluid"]["spacing"] = spacing
    for solid in data["solid"]:
        solid["spacing"] = spacing
    data["output"].update(output)
    return we.Simulation(we.Scene(we.load_scene_config(data), device="cpu"), device="cpu")


@functools.cache
def _bunny_run() -> tuple[list[tuple[float, float]], np.ndarray, float]:
    """A coarse default scene (spacing 4 cm) over 12 frames, meshing the bunny each frame:
    [(mesh volume, intact mass / density)] per frame, the last frame's fluid, its eroded share."""
    sim = _coarse("bunny_erosion", 0.04, surface_meshes=["solid"])
    density = sim.mass_budget().initial_solid / sim.surface_meshes()["bunny"].volume
    rows = []
    for _ in range(12):
        sim.advance_frame()
        rows.append((sim.surface_meshes()["bunny"].volume, sim.mass_budget().intact / density))
    return rows, sim.positions(), sim.mass_budget().eroded_fraction


def _frame(case: str) -> tuple[np.ndarray, float]:
    """(fluid positions, spacing) of a small frame of ``case``."""
    if case == "settled block":
        return particle_frame(3000, seed=1), 0.01
    if case == "eroded bunny":
        return _bunny_run()[1], 0.04
    sim = _coarse("dam_break", 0.04)
    sim.run(frames=6)
    return sim.positions(), 0.04


@pytest.mark.parametrize("case", ["settled block", "dam break", "eroded bunny"])
def test_fluid_mesh_matches_splashsurf(case):
    points, spacing = _frame(case)
    options = SurfaceOptions()
    ours = mesh_points(points, spacing, options, device="cpu")
    theirs = splashsurf_mesh(points, spacing, options)
    c = compare_meshes((ours.vertices, ours.faces), theirs, samples=5000)
    assert c.chamfer <= 0.5 * spacing, (case, c.chamfer / spacing)
    assert c.volume_difference <= 0.03, (case, c.volume_difference)
    assert c.watertight or not c.reference_watertight, case


def test_solid_mesh_tracks_the_intact_mass():
    rows, _, eroded = _bunny_run()
    for frame, (volume, intact_volume) in enumerate(rows, 1):
        assert volume == pytest.approx(intact_volume, rel=0.05), frame
    assert eroded > 0.02, "the run should erode the bunny measurably"
