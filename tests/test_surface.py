"""Surface meshes (warp_erosion/surface/, kernels/surface.py): the colour field against a float64
NumPy brute force, the meshes' closure, the scene keys, the pass and the plan, the outputs."""

from __future__ import annotations

import copy
from collections import Counter

import numpy as np
import pytest
import warp as wp

from warp_erosion.config import SceneError, load_scene_config
from warp_erosion.kernels import surface as k_surface
from warp_erosion.scene import Scene
from warp_erosion.solver import Simulation
from warp_erosion.surface import SurfaceMesher, SurfaceOptions, mesh_points
from warp_erosion.surface.mesher import set_arrays

# --------------------------------------------------------------------------------------------------
# The field against a float64 brute force
# --------------------------------------------------------------------------------------------------


def _spline64(r: np.ndarray, radius: float) -> np.ndarray:
    """Monaghan's cubic B-spline of support R, float64 (kernels/surface.py's formula)."""
    q = 2.0 * r / radius
    sigma = 8.0 / (np.pi * radius**3)
    inner = 1.0 - 1.5 * q**2 + 0.75 * q**3
    outer = 0.25 * np.clip(2.0 - q, 0.0, None) ** 3
    return sigma * np.where(q < 1.0, inner, np.where(q < 2.0, outer, 0.0))


def _field64(points: np.ndarray, weights: np.ndarray, radius: float, at: np.ndarray) -> np.ndarray:
    """φ(x) = Σ_j w_j / n_j W(|x − x_j|), n_j = Σ_{k: w_k > 0} W(|x_j − x_k|), by all pairs."""
    p = points.astype(np.float64)
    member = weights > 0
    n = _spline64(np.linalg.norm(p[:, None] - p[None, member], axis=2), radius).sum(axis=1)
    scale = np.where(member, weights / np.where(member, n, 1.0), 0.0)
    w = _spline64(np.linalg.norm(at.astype(np.float64)[:, None] - p[None], axis=2), radius)
    return w @ scale


def _mesher_field(points, weights, radius, at, device):
    mesher = SurfaceMesher(device, len(points), points.min(axis=0), points.max(axis=0) + radius, radius)
    mesher.build(wp.array(points, dtype=wp.vec3, device=device))
    mesher.select(k_surface.KIND_SOLID, 0, *set_arrays(weights, len(points), device))
    mesher.scale(radius)
    return mesher.field_at(at, radius)


CASES = ["random", "coincident", "lone", "weighted"]


@pytest.mark.parametrize("case", CASES)
def test_field_matches_float64_brute_force(device, case):
    rng = np.random.default_rng(CASES.index(case))
    radius = 0.04
    if case == "lone":
        points = np.array([[0.1, 0.2, 0.3]], np.float32)
    else:
        points = rng.uniform(0.0, 0.15, (300, 3)).astype(np.float32)
    if case == "coincident":
        points[100:200] = points[:100]  # pairs on one spot
        points[250:] = points[249]  # a clump
    weights = np.ones(len(points), np.float32)
    if case == "weighted":
        weights = rng.uniform(0.0, 1.0, len(points)).astype(np.float32)
        weights[::7] = 0.0  # eroded away: out of the set
    at = np.concatenate([points[:50], rng.uniform(-0.05, 0.2, (200, 3))]).astype(np.float32)
    ours = _mesher_field(points, weights, radius, at, device)
    reference = _field64(points, weights, radius, at)
    assert reference.max() > 0.5
    np.testing.assert_allclose(ours, reference, rtol=2e-5, atol=2e-5 * reference.max())


def test_lone_particle_field_is_its_normalised_kernel(device):
    at = np.array([[0.1, 0.2, 0.3], [0.11, 0.2, 0.3], [0.2, 0.2, 0.3]], np.float32)
    ours = _mesher_field(np.array([[0.1, 0.2, 0.3]], np.float32), np.ones(1, np.float32), 0.04, at, device)
    np.testing.assert_allclose(
        ours, [1.0, _spline64(np.array(0.01), 0.04) / _spline64(np.array(0.0), 0.04), 0.0], rtol=1e-5
    )


def test_empty_set_meshes_to_nothing(device):
    points = np.random.default_rng(0).uniform(0, 1, (50, 3)).astype(np.float32)
    mesh = mesh_points(points, 0.05, weights=np.zeros(50, np.float32), device=device)
    assert mesh.vertices.shape == (0, 3) and mesh.faces.shape == (0, 3) and len(mesh) == 0
    assert mesh_points(np.zeros((0, 3), np.float32), 0.05, device=device).faces.shape == (0, 3)


def _ball(spacing: float, radius: float) -> np.ndarray:
    g = np.arange(-radius, radius + spacing / 2, spacing)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    return x[np.linalg.norm(x, axis=1) <= radius].astype(np.float32)


def test_ball_mesh_is_closed_outward_and_of_the_ball_volume(device):
    spacing = 0.02
    points = _ball(spacing, 0.12) + np.float32(0.3)
    mesh = mesh_points(points, spacing, device=device)
    tri = mesh.to_trimesh()
    assert tri.is_watertight and tri.is_winding_consistent
    # The samples' own volume (one spacing³ each) against the enclosed volume: within 4%.
    assert mesh.volume == pytest.approx(len(points) * spacing**3, rel=0.04)
    # Normals point outward (the lattice's facets tilt them off the radius by up to ~45°) and
    # agree with the triangles' own.
    radial = mesh.vertices - 0.3
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", radial, mesh.normals).min() > 0.6
    geometric = tri.vertex_normals  # area-weighted face normals (the normals given are not used)
    assert np.einsum("ij,ij->i", geometric, mesh.normals).min() > 0.5


def test_smoothing_keeps_the_volume_and_closure(device):
    spacing = 0.02
    points = _ball(spacing, 0.1)
    plain = mesh_points(points, spacing, device=device)
    smooth = mesh_points(points, spacing, SurfaceOptions(smoothing=5), device=device)
    assert smooth.to_trimesh().is_watertight
    assert smooth.volume == pytest.approx(plain.volume, rel=0.02)
    assert not np.allclose(smooth.vertices, plain.vertices)


def test_weights_shrink_a_solid(device):
    spacing = 0.02
    points = _ball(spacing, 0.1)
    full = mesh_points(points, spacing, weights=np.ones(len(points)), device=device)
    half = mesh_points(points, spacing, weights=np.full(len(points), 0.8), device=device)
    assert 0 < half.volume < full.volume


def test_too_many_nodes_coarsens_the_grid(device, caplog):
    points = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], np.float32)
    mesher = SurfaceMesher(device, 2, points.min(axis=0), points.max(axis=0), 0.04, max_nodes=10**5)
    mesher.build(wp.array(points, dtype=wp.vec3, device=device))
    mesh = mesher.mesh("two", k_surface.KIND_FLUID, -1, 0.02, SurfaceOptions(), *set_arrays(None, 2, device))
    assert mesh.cell > 0.01 and "would exceed" in caplog.text


# --------------------------------------------------------------------------------------------------
# Scenes: keys, plan, pass, outputs
# --------------------------------------------------------------------------------------------------

SCENE = {
    "simulation": {"fps": 50},
    "domain": {"lower": [0, 0, 0], "upper": [0.3, 0.4, 0.3]},
    "fluid": {"spacing": 0.03, "block": [{"lower": [0.0, 0.1, 0.0], "upper": [0.15, 0.25, 0.3]}]},
    "solid": [
        {
            "mesh": "box",
            "name": "slab",
            "scale": [0.3, 0.06, 0.3],
            "translation": [0.15, 0.03, 0.15],
            "erosion_rate": 5000.0,
            "critical_stress": 0.0,
        }
    ],
}


def _scene(device, **output) -> Scene:
    data = copy.deepcopy(SCENE)
    data["output"] = output
    return Scene(load_scene_config(data), device=device)


@pytest.mark.parametrize(
    ("output", "message"),
    [
        (
            {"surface_meshes": ["water"]},
            '[output].surface_meshes[0] = "water": expected one of "fluid", "solid"',
        ),
        ({"surface_meshes": ["fluid", "fluid"]}, '"fluid" is listed twice'),
        ({"surface_meshes": "fluid"}, "[output].surface_meshes"),
        ({"surface_cell": 0.0}, "[output].surface_cell = 0.0: expected a value ≥ 0.05"),
        ({"surface_iso": 1.5}, "[output].surface_iso = 1.5: expected a value ≤ 1.0"),
        ({"surface_smoothing": -1}, "[output].surface_smoothing = -1: expected a value ≥ 0"),
        ({"surface_files": "stl"}, '[output].surface_files = "stl"'),
        ({"surface_files": "obj"}, "no surface to write"),
    ],
)
def test_bad_surface_keys_name_the_key(output, message):
    data = copy.deepcopy(SCENE)
    data["output"] = output
    with pytest.raises(SceneError) as info:
        load_scene_config(data)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_render_surfaces_needs_meshes():
    data = copy.deepcopy(SCENE)
    data["render"] = {"surfaces": True}
    with pytest.raises(SceneError, match=r"\[render\].surfaces = true"):
        load_scene_config(data)


def test_off_by_default_nothing_runs(device):
    sim = Simulation(_scene(device), device)
    entry = next(p for p in sim.plan() if p.name == "surface_meshes")
    assert not entry.enabled and "surface_meshes is empty" in entry.reason
    sim.advance_frame()
    assert sim.launch_counts["surface_meshes"] == 0 and sim.workspace.surfaces is None


def test_pass_runs_once_a_frame_and_the_api_reuses_it(device):
    sim = Simulation(_scene(device, surface_meshes=["fluid", "solid"]), device)
    sim.use_graph = False
    entry = next(p for p in sim.plan() if p.name == "surface_meshes")
    assert entry.enabled and entry.stage == "frame end" and "fluid and solid" in entry.reason
    initial = sim.surface_meshes()  # frame 0: made on demand
    assert set(initial) == {"fluid", "slab"}
    for _ in range(2):
        sim.advance_frame()
    counts = Counter(sim.launch_counts)
    assert counts["surface_meshes"] == 3
    meshes = sim.surface_meshes()  # the pass's, not a fourth
    assert sim.launch_counts["surface_meshes"] == 3
    for mesh in meshes.values():
        assert mesh.to_trimesh().is_watertight
    # The slab's mesh encloses about its intact volume (its samples' lattice).
    budget = sim.mass_budget()
    density = budget.initial_solid / initial["slab"].volume
    assert meshes["slab"].volume == pytest.approx(budget.intact / density, rel=0.05)
    only_fluid = sim.surface_meshes(["fluid"])
    assert set(only_fluid) == {"fluid"} and only_fluid["fluid"] is meshes["fluid"]


def test_surface_files_and_usd_meshes(device, tmp_path):
    from usd_harness import validation_problems

    from warp_erosion.output import read_usd_frames, writers_for

    scene = _scene(
        device, surface_meshes=["fluid", "solid"], surface_files="obj", usd="cache.usda", state=False
    )
    sim = Simulation(scene, device)
    sim.run(frames=2, writers=writers_for(sim, tmp_path))
    objs = sorted(p.name for p in (tmp_path / "surfaces").iterdir())
    assert objs == [f"{n}_{f:05d}.obj" for n in ("fluid", "slab") for f in range(3)]
    frames = read_usd_frames(tmp_path / "cache.usda")
    assert sorted(frames) == [0, 1, 2]
    last = sim.surface_meshes()
    for prim, name in (("fluid_surface", "fluid"), ("slab_surface", "slab")):
        read = frames[2][prim]
        np.testing.assert_allclose(read["vertices"], last[name].vertices, rtol=1e-6)
        np.testing.assert_array_equal(read["faces"], last[name].faces)
        np.testing.assert_allclose(read["normals"], last[name].normals, rtol=1e-6)
    assert len(frames[0]["fluid_surface"]["faces"]) != len(frames[2]["fluid_surface"]["faces"])
    assert validation_problems(tmp_path / "cache.usda") == []


def test_renderer_draws_the_mesh_vertices(device):
    sim = Simulation(_scene(device, surface_meshes=["fluid"]), device)
    points = sim.render(width=64, height=48, surfaces=False).pixels
    mesh = sim.render(width=64, height=48, surfaces=True).pixels
    assert points.shape == mesh.shape and not np.allclose(points, mesh)
