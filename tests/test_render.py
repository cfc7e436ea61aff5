"""Splat renderer: coverage against a mesh ray cast, Phong shading, determinism, devices, helpers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh
import warp as wp
from PIL import Image as PILImage

from warp_erosion.kernels import phase
from warp_erosion.render import (
    Camera,
    Image,
    Light,
    RenderSettings,
    color_by,
    coverage_metrics,
    estimate_fluid_normals,
    estimate_splat_radii,
    raycast_mesh,
    render_splats,
    render_splats_with_weights,
    save_animation,
    save_png,
)

HAS_CUDA = wp.get_cuda_device_count() > 0


def _bunny_triangles() -> tuple[np.ndarray, np.ndarray]:
    import warp.examples
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(os.path.join(warp.examples.get_asset_directory(), "bunny.usd"))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/root/bunny"))
    vertices = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
    faces = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
    return vertices, faces


def _surface_samples(mesh: trimesh.Trimesh, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    points, face = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return points.astype(np.float32), mesh.face_normals[face].astype(np.float32)


@pytest.fixture(scope="module")
def sphere():
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    return (mesh.vertices, mesh.faces, *_surface_samples(mesh, 40_000, seed=7))


@pytest.fixture(scope="module")
def bunny():
    vertices, faces = _bunny_triangles()
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.volume > 0.0  # outward winding, so face normals point out (back-face culling relies on it)
    return (vertices, faces, *_surface_samples(mesh, 80_000, seed=11))


VIEWS = [(0.4, 0.3, 1.0), (1.0, 0.0, 0.0), (-0.5, 0.8, -1.0)]


@pytest.mark.parametrize("shape", ["sphere", "bunny"])
def test_splats_cover_the_raycast_silhouette_without_holes(shape, device, request):
    vertices, faces, points, normals = request.getfixturevalue(shape)
    radii = estimate_splat_radii(points, device=device)
    for view in VIEWS:
        camera = Camera.framing(vertices, direction=view, width=256, height=256)
        _, weights = render_splats_with_weights(points, normals, radii, None, camera, device=device)
        silhouette, _ = raycast_mesh(vertices, faces, camera, device=device)
        metrics = coverage_metrics(weights, silhouette)
        assert metrics["silhouette_pixels"] > 10_000, (view, metrics)
        assert metrics["hole_ratio"] < 0.005, (view, metrics)
        assert metrics["iou"] >= 0.98, (view, metrics)


def _plane(spacing: float = 0.02, half: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    axis = np.arange(-half, half + 0.5 * spacing, spacing)
    x, y = np.meshgrid(axis, axis, indexing="ij")
    points = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1).astype(np.float32)
    normals = np.tile(np.float32([0.0, 0.0, 1.0]), (len(points), 1))
    return points, normals


def _pixel_view_vector(camera: Camera, i: int, j: int) -> np.ndarray:
    right, up, forward = camera.basis()
    ray = (
        forward
        + ((i + 0.5 - camera.width / 2) * right + (camera.height / 2 - j - 0.5) * up) / camera.focal_px
    )
    return -ray / np.linalg.norm(ray)


@pytest.mark.parametrize(
    "light_direction",
    [
        (0.0, 0.0, 1.0),
        (0.6, 0.0, 0.8),
        (0.0, -0.8, 0.6),
        (-0.5, 0.5, 0.5),
        (1.0, 0.0, 0.0),
        (0.3, 0.4, -0.87),
    ],
)
def test_plane_shading_follows_phong(light_direction, device):
    points, normals = _plane()
    camera = Camera(eye=(0.0, 0.0, 2.0), target=(0.0, 0.0, 0.0), fov_y=30.0, width=64, height=64)
    l_dir = np.asarray(light_direction) / np.linalg.norm(light_direction)
    n = np.array([0.0, 0.0, 1.0])
    n_dot_l = max(0.0, float(n @ l_dir))
    i = j = 32

    # Diffuse only: the pixel is max(0, n·l) for a white light and a white splat.
    flat = RenderSettings(ambient=0.0, specular=0.0)
    image = render_splats(
        points, normals, 0.03, (1.0, 1.0, 1.0), camera, [Light(light_direction)], device, settings=flat
    )
    np.testing.assert_allclose(image[j, i], n_dot_l, atol=1e-4)

    # Full Phong with a coloured light: k_a a + L (a max(0, n·l) + k_s max(0, r·v)^s).
    albedo = np.array([0.9, 0.6, 0.3])
    light = Light(light_direction, color=(1.0, 0.8, 0.5), intensity=0.5)
    settings = RenderSettings(ambient=0.1, specular=0.4, shininess=20.0)
    image = render_splats(points, normals, 0.03, albedo, camera, [light], device, settings=settings)
    v = _pixel_view_vector(camera, i, j)
    r = 2.0 * (n @ l_dir) * n - l_dir
    highlight = 0.4 * max(0.0, float(r @ v)) ** 20.0 if n_dot_l > 0.0 else 0.0
    expected = 0.1 * albedo + 0.5 * np.array(light.color) * (albedo * n_dot_l + highlight)
    np.testing.assert_allclose(image[j, i], expected, atol=1e-4)


def test_facing_splat_is_shaded_as_a_sphere(device):
    # One camera-facing splat of radius 0.5 at the origin, seen from z = 3 with a head light: the
    # impostor normal gives n·l = sqrt(1 - ρ²) at ρ radii from the centre.
    camera = Camera(eye=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov_y=30.0, width=48, height=48)
    settings = RenderSettings(ambient=0.0, specular=0.0)
    image, weights = render_splats_with_weights(
        np.zeros((1, 3)),
        None,
        0.5,
        (1.0, 1.0, 1.0),
        camera,
        [Light((0.0, 0.0, 1.0))],
        device,
        settings=settings,
    )
    jj, ii = np.mgrid[0 : camera.height, 0 : camera.width]
    sx = (ii + 0.5 - camera.width / 2) / camera.focal_px
    sy = (camera.height / 2 - jj - 0.5) / camera.focal_px
    rho2 = 9.0 * (sx**2 + sy**2) / 0.25
    inside = rho2 <= 1.0
    assert inside.sum() > 300
    np.testing.assert_array_equal(weights > 0.0, inside)
    np.testing.assert_allclose(image[..., 0][inside], np.sqrt(1.0 - rho2[inside]), atol=2e-3)


def test_render_is_deterministic(bunny, device):
    vertices, _, points, normals = bunny
    radii = estimate_splat_radii(points, device=device)
    camera = Camera.framing(vertices, direction=VIEWS[0], width=256, height=256)
    colors = color_by(points[:, 1], "viridis")
    first = render_splats_with_weights(points, normals, radii, colors, camera, device=device)
    second = render_splats_with_weights(points, normals, radii, colors, camera, device=device)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])


@pytest.mark.skipif(not HAS_CUDA, reason="needs a CUDA device")
def test_cpu_and_cuda_agree(bunny):
    vertices, _, points, normals = bunny
    radii_cpu = estimate_splat_radii(points, device="cpu")
    np.testing.assert_allclose(estimate_splat_radii(points, device="cuda:0"), radii_cpu, rtol=1e-5)
    camera = Camera.framing(vertices, direction=VIEWS[0], width=256, height=256)
    image_cpu, weight_cpu = render_splats_with_weights(points, normals, radii_cpu, None, camera, device="cpu")
    image_gpu, weight_gpu = render_splats_with_weights(
        points, normals, radii_cpu, None, camera, device="cuda:0"
    )
    # Float contraction differs between the backends, so a fragment on the edge of a disc or of the
    # ε depth window can flip; such pixels are rare and the rest agree to quantisation.
    differ = np.abs(image_cpu - image_gpu).max(axis=2) > 1e-4
    assert differ.mean() < 0.002
    assert np.abs(image_cpu - image_gpu).mean() < 1e-4
    assert ((weight_cpu > 0) != (weight_gpu > 0)).mean() < 0.001


def test_package_exposes_every_name_its_callers_use():
    # The writers (output/images.py), bench_render and warp_erosion/__init__ reach these through
    # `warp_erosion.render`; the package keeps the single-file module's names, __all__ included.
    import warp_erosion.render as render

    assert sorted(render.__all__) == sorted(
        "Camera Image Light RenderSettings SplatRenderer color_by coverage_metrics default_lights "
        "estimate_fluid_normals estimate_splat_radii fluid_surface_splats raycast_mesh render_splats "
        "render_splats_with_weights save_animation save_png".split()
    )
    for name in (*render.__all__, "DEFAULT_SPLAT_COLOR", "PHASE_COLORS", "Vec3"):
        assert getattr(render, name) is not None, name
    assert render.PHASE_COLORS[int(phase.FLUID)] == (0.22, 0.5, 0.85)


def test_import_and_empty_frame_build_and_launch_no_kernel():
    # A fresh interpreter, so other tests' kernels are not loaded yet: count wp.launch calls and
    # read the splat module's loaded executables (Module.execs, one per device once built).
    script = textwrap.dedent(
        """
        import json
        import numpy as np
        import warp as wp
        launched = []
        launch = wp.launch
        wp.launch = lambda kernel, *a, **k: (launched.append(kernel.key), launch(kernel, *a, **k))
        import warp_erosion.render as render
        module = wp.get_module("warp_erosion.kernels.splat")
        after_import = len(module.execs)
        camera = render.Camera(width=8, height=4)
        image = render.render_splats(np.zeros((0, 3)), None, 0.1, None, camera, device="cpu")
        frame, weight = render.SplatRenderer("cpu").render(np.zeros((0, 3)), None, 0.1, None, camera)
        print(json.dumps({
            "after_import": after_import,
            "loaded": len(module.execs),
            "launched": launched,
            "image": image.tolist(),
            "frame": frame.numpy().tolist(),
            "weight_max": float(weight.numpy().max()),
        }))
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=120
    )
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["after_import"] == 0
    assert report["loaded"] == 0
    assert report["launched"] == []
    background = RenderSettings().background
    np.testing.assert_allclose(np.asarray(report["image"]), np.broadcast_to(background, (4, 8, 3)), atol=1e-7)
    np.testing.assert_allclose(np.asarray(report["frame"]), np.broadcast_to(background, (4, 8, 3)), atol=1e-7)
    assert report["weight_max"] == 0.0


@pytest.mark.parametrize("k", [1, 8, 16])
def test_knn_radii_match_brute_force(k, device):
    rng = np.random.default_rng(5)
    # Points at negative coordinates and a dense clump: wp.HashGrid cells once missed neighbours at
    # negative coordinates (NVIDIA/warp #1256) and wrapped wrongly at the grid's lower bound (#283).
    points = np.concatenate([rng.uniform(-5.0, -3.0, (1200, 3)), rng.normal(-4.0, 0.01, (300, 3))])
    points = points.astype(np.float32)
    radii = estimate_splat_radii(points, k=k, scale=2.0, device=device)
    d = np.sqrt(((points[:, None, :].astype(np.float64) - points[None, :, :]) ** 2).sum(axis=2))
    np.fill_diagonal(d, np.inf)
    expected = 2.0 * np.sort(d, axis=1)[:, :k].mean(axis=1)
    np.testing.assert_allclose(radii, expected, rtol=1e-4)


def test_knn_radii_reject_k_beyond_list_length():
    with pytest.raises(ValueError, match="k must be between 1 and 16"):
        estimate_splat_radii(np.zeros((4, 3)), k=17, device="cpu")


def test_color_field_normals_point_outward_and_flag_interior(device):
    h = 0.1
    axis = np.arange(-10, 11) * (h / 2.0)
    lattice = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    points = lattice[np.linalg.norm(lattice, axis=1) <= 0.5].astype(np.float32)
    distance = np.linalg.norm(points, axis=1)
    phases = np.full(len(points), int(phase.FLUID), np.int32)
    phases[:5] = int(phase.SOLID)
    normals, facing = estimate_fluid_normals(points, h, phase=phases, device=device)
    fluid = phases == int(phase.FLUID)
    outer = fluid & (distance > 0.46)
    inner = fluid & (distance < 0.38)
    radial = points / np.maximum(distance, 1e-9)[:, None]
    assert not facing[outer].any()
    assert (np.sum(normals[outer] * radial[outer], axis=1) > 0.9).all()
    assert facing[inner].all()
    assert np.all(normals[inner] == 0.0)
    assert not facing[~fluid].any() and np.all(normals[~fluid] == 0.0)


def test_color_by_maps_ranges_and_phases():
    viridis = color_by(np.array([0.0, 0.5, 1.0, np.nan]), "viridis")
    np.testing.assert_allclose(viridis[0], np.array([0x44, 0x01, 0x54]) / 255.0, atol=1e-6)
    np.testing.assert_allclose(viridis[2], np.array([0xFD, 0xE7, 0x25]) / 255.0, atol=1e-6)
    np.testing.assert_allclose(viridis[3], 0.5)
    clipped = color_by(np.array([-1.0, 2.0]), "gray", vmin=0.0, vmax=1.0)
    np.testing.assert_allclose(clipped, [[0.0] * 3, [1.0] * 3])
    phases = color_by(np.array([int(phase.FLUID), int(phase.SOLID)]), "phase")
    assert phases[0, 2] > phases[0, 0] and phases[1, 0] > phases[1, 2]
    with pytest.raises(ValueError, match="did you mean 'viridis'"):
        color_by(np.zeros(2), "virdis")


def test_png_notebook_display_and_gif(tmp_path):
    frame = np.zeros((6, 10, 3), np.float32)
    frame[:, :5, 0] = 1.0
    path = save_png(tmp_path / "frames" / "a.png", frame)
    back = np.asarray(PILImage.open(path))
    assert back.shape == (6, 10, 3) and back[0, 0, 0] == 255 and back[0, 9, 0] == 0
    assert Image(frame)._repr_png_().startswith(b"\x89PNG\r\n\x1a\n")
    gif = save_animation(tmp_path / "a.gif", [frame, 1.0 - frame, Image(frame)], fps=10)
    assert PILImage.open(gif).n_frames == 3
    with pytest.raises(ValueError, match=".gif or .mp4"):
        save_animation(tmp_path / "a.avi", [frame])


def test_camera_look_at_and_framing_keep_points_in_view():
    camera = Camera(eye=(1.0, 2.0, 3.0), target=(0.0, 0.5, 0.0), width=80, height=60)
    view = camera.look_at()
    np.testing.assert_allclose(view @ [1.0, 2.0, 3.0, 1.0], [0.0, 0.0, 0.0, 1.0], atol=1e-12)
    target = view @ [0.0, 0.5, 0.0, 1.0]
    np.testing.assert_allclose(target[:2], 0.0, atol=1e-12)
    assert target[2] < 0.0
    points = np.random.default_rng(0).normal(size=(500, 3))
    framed = Camera.framing(points, direction=(1.0, 1.0, 0.2), width=160, height=90)
    right, up, forward = framed.basis()
    rel = points - np.asarray(framed.eye)
    depth = rel @ forward
    u = framed.width / 2 + framed.focal_px * (rel @ right) / depth
    v = framed.height / 2 - framed.focal_px * (rel @ up) / depth
    assert (depth > 0).all() and (u > 0).all() and (u < 160).all() and (v > 0).all() and (v < 90).all()
    with pytest.raises(ValueError, match="parallel"):
        Camera(eye=(0.0, 3.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0)).basis()


def test_surface_splats_lie_on_the_colour_field_iso_surface(device):
    from warp_erosion.render import estimate_fluid_normals, fluid_surface_splats

    spacing, h = 0.02, 0.04
    k = (np.arange(-6, 7)) * spacing
    grid = np.stack([g.ravel() for g in np.meshgrid(k, k, k, indexing="ij")], axis=1)
    ball = grid[np.linalg.norm(grid, axis=1) <= 0.11].astype(np.float32)
    volume = spacing**3
    normals, facing = estimate_fluid_normals(ball, h, volumes=volume, device=device)
    before = ball.copy()
    points, splat_normals, source = fluid_surface_splats(
        ball, normals, h, spacing, volumes=volume, per_particle=4, device=device
    )
    np.testing.assert_array_equal(ball, before)  # rendering only: the inputs are untouched
    surface = int((~facing).sum())
    # Second-layer particles that pass the lenient surface threshold may not reach the
    # iso-surface within h and get no splat; the outer layer does.
    assert surface > 100 and len(points) > 0.6 * 4 * surface
    # The colour field c(p) = Σ V W(p - x_j) at the splats is the iso value 0.5 (float64 check).
    r2 = np.sum((points[:, None, :].astype(np.float64) - ball[None, :, :]) ** 2, axis=2)
    c = volume * 315.0 / (64.0 * np.pi * h**9) * np.sum(np.where(r2 < h * h, (h * h - r2) ** 3, 0.0), axis=1)
    assert np.abs(c - 0.5).max() < 0.02
    # Outside the particles, pointing outward, each next to the particle it came from.
    radius = np.linalg.norm(points, axis=1)
    assert radius.min() > np.linalg.norm(ball[source], axis=1).min()
    assert np.all(np.sum(splat_normals * points, axis=1) > 0)
    assert np.all(np.linalg.norm(points - ball[source], axis=1) < h)


def test_simulation_render_draws_the_particles_with_the_scene_camera(device):
    import warp_erosion as we

    sim = we.Simulation(we.load_scene("drop", device=device), device=device)
    image = sim.render(width=160, height=90)
    pixels = np.asarray(image.pixels)
    assert pixels.shape == (90, 160, 3)
    background = pixels[0, 0]
    drawn = np.any(np.abs(pixels - background) > 1e-3, axis=2)
    # The drop (a sphere of radius 0.14 m in a 0.8 m box) covers a small, central patch.
    rows, cols = np.nonzero(drawn)
    assert 10 < drawn.sum() < 0.5 * drawn.size
    assert 40 < cols.mean() < 120 and 20 < rows.mean() < 70
    by_speed = np.asarray(sim.render(width=160, height=90, color_by="speed").pixels)
    assert not np.array_equal(by_speed, pixels)  # another colouring, same coverage
    assert np.array_equal(np.any(np.abs(by_speed - background) > 1e-3, axis=2), drawn)
    with pytest.raises(ValueError, match="color_by"):
        sim.render(color_by="temperature")


def _render_scene(**render) -> dict:
    """A 125-particle fluid cube that renders 64×48 frames (``render`` adds [render] keys)."""
    return {
        "name": "tiny",
        "simulation": {"fps": 50},
        "domain": {"upper": [0.2, 0.2, 0.2]},
        "fluid": {"spacing": 0.02, "block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]},
        "output": {"state": False},
        "render": {"images": True, "width": 64, "height": 48, **render},
    }


def _png_size(path) -> tuple[int, int]:
    with PILImage.open(path) as im:
        return im.size


def _pixels(path) -> np.ndarray:
    with PILImage.open(path) as im:
        return np.asarray(im.convert("RGB"))


def test_rendered_frames_are_frame_zero_and_the_multiples_of_every():
    from warp_erosion.output.images import rendered_frames

    assert rendered_frames(15, 0, 60) == [0, 15, 30, 45, 60]
    assert rendered_frames(10, 0, 29) == [0, 10, 20]
    assert rendered_frames(1, 0, 3) == [0, 1, 2, 3]
    assert rendered_frames(4, 5, 13) == [8, 12]  # a resumed run: the same frames as one run through
    with pytest.raises(ValueError, match="every"):
        rendered_frames(0, 0, 10)


def test_contact_sheet_fills_rows_of_columns_tiles_in_frame_order():
    from warp_erosion.output.images import contact_sheet

    tiles = [np.full((4, 6, 3), 10 * (k + 1), np.uint8) for k in range(5)]
    sheet = contact_sheet(tiles, 2)
    assert sheet.shape == (3 * 4, 2 * 6, 3) and sheet.dtype == np.uint8
    for k in range(5):
        row, col = divmod(k, 2)
        assert np.all(sheet[4 * row : 4 * row + 4, 6 * col : 6 * col + 6] == 10 * (k + 1)), k
    assert np.all(sheet[8:, 6:] == 10)  # the empty cell of the short last row: the background
    assert contact_sheet(tiles[:3], 4).shape == (4, 18, 3)  # fewer tiles than columns: one row
    labelled = contact_sheet(tiles[:2], 2, ["a", "b"])
    assert labelled.shape == (4, 12, 3)
    with pytest.raises(ValueError, match="one size"):
        contact_sheet([tiles[0], np.zeros((5, 6, 3), np.uint8)], 2)


def test_frame_renderer_draws_every_nth_frame_and_keeps_the_sheet_up_to_date(tmp_path):
    import warp_erosion as we

    scene = _render_scene(every=2, contact_sheet="sheet.png", contact_columns=2, animation="tiny.gif")
    sim = we.Simulation(we.load_scene(scene, device="cpu"), device="cpu")
    sheet = tmp_path / "tiny" / "renders" / "sheet.png"
    sizes = []  # the sheet on disk after each frame: what a kill then would leave
    sim.run(
        frames=5,
        writers=we.writers_for(sim, tmp_path / "tiny"),
        on_frame=lambda s: sizes.append(_png_size(sheet)),
    )
    renders = tmp_path / "tiny" / "renders"
    assert sorted(p.name for p in renders.glob("frame_*.png")) == [
        "frame_00000.png",
        "frame_00002.png",
        "frame_00004.png",
    ]
    # Frame 0 alone, then 0 and 2 in one row, then 4 starting the second row of two.
    assert sizes == [(64, 48), (128, 48), (128, 48), (128, 96), (128, 96)]
    pixels = _pixels(sheet)
    below_labels = slice(16, 48)  # each tile's label sits in its top rows
    for k, frame in enumerate((0, 2, 4)):
        row, col = divmod(k, 2)
        tile = pixels[48 * row : 48 * row + 48, 64 * col : 64 * col + 64]
        np.testing.assert_array_equal(
            tile[below_labels], _pixels(renders / f"frame_{frame:05d}.png")[below_labels]
        )
    assert not np.array_equal(pixels[:16, :64], _pixels(renders / "frame_00000.png")[:16])  # labelled
    with PILImage.open(tmp_path / "tiny" / "tiny.gif") as gif:
        assert gif.n_frames == 3  # the rendered frames only,
        assert gif.info["duration"] == 40  # each shown for the 2 frames of 20 ms it stands for


def test_a_resumed_run_extends_the_sheet_of_the_interrupted_one(tmp_path):
    import warp_erosion as we
    from warp_erosion.output import resume

    scene = _render_scene(every=2, contact_sheet="sheet.png", contact_columns=2)
    run_dir = tmp_path / "tiny"
    sheet = run_dir / "renders" / "sheet.png"

    def stop_at_3(s):
        if s.frame == 3:
            raise KeyboardInterrupt

    sim = we.Simulation(we.load_scene(scene, device="cpu"), device="cpu")
    with pytest.raises(KeyboardInterrupt):
        sim.run(frames=10, writers=we.writers_for(sim, run_dir), on_frame=stop_at_3)
    assert _png_size(sheet) == (128, 48)  # frames 0 and 2 survive the kill
    first = _pixels(sheet)

    again = we.Simulation(we.load_scene(scene, device="cpu"), device="cpu")
    resume(again, run_dir)
    writers = we.writers_for(again, run_dir, resume=True)
    again.run(frames=3, writers=writers)  # frames 4 to 6
    assert _png_size(sheet) == (128, 96)  # 0, 2 | 4, 6: the whole run, not only its continuation
    np.testing.assert_array_equal(_pixels(sheet)[:48], first)
    renderer = next(w for w in writers if isinstance(w, we.FrameRenderer))
    assert renderer.rendered == [0, 2, 4, 6]
    assert renderer.describe() == "renders/: frames 0, 2, 4, 6 rendered; contact sheet renders/sheet.png"


@pytest.mark.parametrize(
    ("render", "frames", "message"),
    [
        ({"every": 0}, 10, r"\[render\]\.every = 0"),
        ({"contact_columns": 0}, 10, r"\[render\]\.contact_columns = 0"),
        (
            {"contact_sheet": "sheet.jpg"},
            10,
            r"\[render\]\.contact_sheet = \"sheet\.jpg\": expected .* \.png",
        ),
        (
            {"contact_sheet": "frame_00010.png"},
            10,
            r"contact_sheet = \"frame_00010\.png\": the name of a frame",
        ),
        ({"contact_sheet": "../sheet.png"}, 10, r"\[render\]\.contact_sheet"),
        (
            {"contact_sheet": "sheet.png", "images": False},
            10,
            r"contact_sheet = \"sheet\.png\": needs \[render\]\.images",
        ),
        # 301 frames of 640×360: 69 million pixels in one sheet; every = 2 halves it and passes.
        (
            {"contact_sheet": "s.png", "width": 640, "height": 360},
            300,
            r"contact_sheet = \"s\.png\": 301 frames",
        ),
    ],
)
def test_render_cadence_and_sheet_keys_are_checked_at_load_time(render, frames, message):
    import warp_erosion as we

    scene = _render_scene(**render)
    scene["simulation"]["frames"] = frames
    with pytest.raises(we.config.SceneError, match=message) as err:
        we.load_scene_config(scene)
    assert "\n" not in str(err.value)
    if frames == 300:
        scene["render"]["every"] = 2
        assert we.load_scene_config(scene).render.every == 2
