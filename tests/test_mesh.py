"""Mesh loading, placement and validation (host only: no Warp kernels run here)."""

import logging
from pathlib import Path

import numpy as np
import pytest
import trimesh

from warp_erosion.mesh import BUILTIN_MESHES, MeshError, TriangleMesh, load_mesh, resolve_mesh_source


@pytest.fixture(scope="module")
def bunny() -> TriangleMesh:
    return load_mesh("bunny")


def test_bunny_matches_the_asset_shipped_with_warp(bunny):
    # Warp's asset (warp.examples, bunny.usd, prim /root/bunny): 6102 vertices, 12200 triangles,
    # watertight, volume 0.876.
    assert bunny.vertex_count == 6102
    assert bunny.face_count == 12200
    assert bunny.is_watertight
    assert bunny.volume == pytest.approx(0.876, abs=5e-4)
    assert bunny.name == "bunny"


@pytest.mark.parametrize("name", BUILTIN_MESHES)
def test_builtin_area_and_volume_agree_with_trimesh(name):
    mesh = load_mesh(name)
    reference = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    assert mesh.is_watertight
    assert mesh.area == pytest.approx(reference.area, rel=1e-12)
    assert mesh.volume == pytest.approx(reference.volume, rel=1e-12)
    assert mesh.volume > 0.0


def test_builtin_shapes_have_their_documented_size():
    assert load_mesh("box").area == pytest.approx(6.0, rel=1e-12)
    assert load_mesh("box").volume == pytest.approx(1.0, rel=1e-12)
    # Icosphere of radius 1 inscribed in the unit sphere: slightly below 4/3 pi.
    sphere = load_mesh("sphere")
    assert np.linalg.norm(sphere.vertices, axis=1) == pytest.approx(1.0, abs=1e-12)
    assert 0.99 * 4.0 / 3.0 * np.pi < sphere.volume < 4.0 / 3.0 * np.pi
    torus = load_mesh("torus")  # 2 pi^2 R r^2 for R = 1, r = 0.25, less the polygonal deficit
    assert torus.volume == pytest.approx(2.0 * np.pi**2 * 0.25**2, rel=0.01)


def test_builtin_names_ignore_case():
    assert load_mesh("BOX").face_count == load_mesh("box").face_count


def test_uniform_scale_scales_area_and_volume(bunny):
    scaled = load_mesh("bunny", scale=2.0)
    assert scaled.area == pytest.approx(4.0 * bunny.area, rel=1e-12)
    assert scaled.volume == pytest.approx(8.0 * bunny.volume, rel=1e-12)


def test_per_axis_scale_scales_volume_by_the_product():
    box = load_mesh("box", scale=(1.0, 2.0, 3.0))
    assert box.volume == pytest.approx(6.0, rel=1e-12)
    np.testing.assert_allclose(box.bounds, [[-0.5, -1.0, -1.5], [0.5, 1.0, 1.5]], atol=1e-12)


def test_mirroring_scale_keeps_the_mesh_outward_facing(bunny, caplog):
    with caplog.at_level(logging.WARNING, logger="warp_erosion.mesh"):
        mirrored = load_mesh("bunny", scale=(-1.0, 1.0, 1.0))
    assert "inside out" not in caplog.text  # the winding is flipped with the mirror, not repaired after
    assert mirrored.is_watertight
    assert mirrored.volume == pytest.approx(bunny.volume, rel=1e-12)


def test_rotation_is_about_fixed_x_then_y_then_z():
    # A box 1 x 2 x 3 (x, y, z). Rotating 90 deg about x swaps the y and z extents; a further
    # 90 deg about z then swaps x and y: extents (3, 1, 2). The opposite order would give (2, 3, 1).
    box = load_mesh("box", scale=(1.0, 2.0, 3.0), rotation=(90.0, 0.0, 90.0))
    np.testing.assert_allclose(box.bounds[1] - box.bounds[0], [3.0, 1.0, 2.0], atol=1e-12)
    assert box.volume == pytest.approx(6.0, rel=1e-12)


def test_rotation_of_a_point_follows_the_right_hand_rule():
    # +90 deg about z maps the +x face centre (0.5, 0, 0) to (0, 0.5, 0).
    box = load_mesh("box", rotation=(0.0, 0.0, 90.0), translation=(0.0, 0.0, 0.0))
    plus_x_corners = load_mesh("box").vertices[:, 0] > 0.0
    np.testing.assert_allclose(box.vertices[plus_x_corners, 1], 0.5, atol=1e-12)


def test_translation_is_applied_after_scaling_and_rotation():
    box = load_mesh("box", scale=2.0, rotation=(0.0, 0.0, 45.0), translation=(10.0, -3.0, 0.5))
    centre = box.bounds.mean(axis=0)
    np.testing.assert_allclose(centre, [10.0, -3.0, 0.5], atol=1e-12)
    assert box.volume == pytest.approx(8.0, rel=1e-12)


@pytest.mark.parametrize(
    ("argument", "value"),
    [
        ("scale", 0.0),
        ("scale", (1.0, 0.0, 1.0)),
        ("scale", (1.0, 2.0)),
        ("rotation", (0.0, np.nan, 0.0)),
        ("translation", "up"),
        ("translation", (1.0, 2.0, 3.0, 4.0)),
    ],
)
def test_bad_placement_arguments_name_the_argument(argument, value):
    with pytest.raises(ValueError, match=argument):
        load_mesh("box", **{argument: value})


@pytest.mark.parametrize(
    ("suffix", "text"),
    [
        (".obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 nan 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n"),
        (
            ".ply",
            "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 4\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
            "0 inf 1\n3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n",
        ),
    ],
)
def test_nan_vertices_in_a_file_are_refused_not_dropped(tmp_path, suffix, text):
    # trimesh's processing would drop vertex 3 and the three faces using it: a tetrahedron would
    # load as one triangle.
    path = tmp_path / f"tetra{suffix}"
    path.write_text(text)
    with pytest.raises(
        MeshError, match=r"1 of 4 vertices have NaN or Inf coordinates \(first: vertex 3, counting from 0"
    ):
        load_mesh(path)


def test_a_file_trimesh_cannot_decode_is_one_line_without_the_import_error(tmp_path, monkeypatch):
    def cannot_decode(*args, **kwargs):
        raise ModuleNotFoundError("No module named 'charset_normalizer'")

    monkeypatch.setattr(trimesh, "load_mesh", cannot_decode)
    path = tmp_path / "scan.stl"
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(MeshError) as error:
        load_mesh(path)
    assert str(error.value) == f"{path}: not a readable STL file (its bytes are not text trimesh can decode)"


def test_meshes_in_memory_are_placed_like_files():
    box = load_mesh("box")
    moved = load_mesh(box, scale=2.0, translation=(1.0, 0.0, 0.0))
    assert moved.volume == pytest.approx(8.0) and moved.name == "box"
    np.testing.assert_allclose(moved.bounds.mean(axis=0), [1.0, 0.0, 0.0], atol=1e-12)
    from_trimesh = load_mesh(trimesh.creation.box(extents=(1.0, 2.0, 3.0)))
    assert from_trimesh.volume == pytest.approx(6.0) and from_trimesh.name == "trimesh"
    assert repr(box) == "TriangleMesh('box', 8 vertices, 12 triangles)"


def test_relative_mesh_paths_resolve_against_the_given_folder(tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "ico.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert resolve_mesh_source("parts/ico.obj", tmp_path) == str(tmp_path / "parts" / "ico.obj")
    assert resolve_mesh_source(str(tmp_path / "parts" / "ico.obj"), Path("/elsewhere")) == str(
        tmp_path / "parts" / "ico.obj"
    )
    assert resolve_mesh_source("box", tmp_path) == "box"  # a built-in name, no file of that name here
    (tmp_path / "box").write_text("")
    assert resolve_mesh_source("box", tmp_path) == str(tmp_path / "box")  # a file wins, as in the cwd
    (tmp_path / "parts" / "a.usda").write_text("#usda 1.0\n")
    assert (
        resolve_mesh_source("a.usda:/World/Box", tmp_path / "parts")
        == f"{tmp_path / 'parts' / 'a.usda'}:/World/Box"
    )
    with pytest.raises(MeshError) as error:
        resolve_mesh_source("ico.obj", tmp_path, "the scene file's folder")
    assert str(error.value) == (
        f"mesh file not found: {tmp_path / 'ico.obj'} (a relative mesh path is resolved against the scene "
        "file's folder)"
    )


def test_missing_file_is_reported_with_its_path(tmp_path):
    missing = tmp_path / "nothing_here.obj"
    with pytest.raises(MeshError, match="not found") as error:
        load_mesh(missing)
    assert str(missing) in str(error.value)


def test_unknown_builtin_suggests_the_closest_name():
    with pytest.raises(MeshError, match="Did you mean 'bunny'") as error:
        load_mesh("bunyy")
    assert "bunyy" in str(error.value)
    for name in BUILTIN_MESHES:
        assert name in str(error.value)


def test_unsupported_suffix_lists_the_supported_ones(tmp_path):
    path = tmp_path / "mesh.xyz"
    path.write_text("1 2 3\n")
    with pytest.raises(MeshError, match=r"unsupported mesh format '\.xyz'.*\.obj"):
        load_mesh(path)


def test_empty_mesh_file_is_rejected(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("# no geometry\n")
    with pytest.raises(MeshError, match="empty.obj"):
        load_mesh(path)


def test_empty_arrays_are_rejected():
    with pytest.raises(MeshError, match="empty"):
        TriangleMesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int32), name="nothing")


def test_nan_vertices_are_rejected_with_the_first_bad_vertex():
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, np.nan, 0.0], [0.0, 0.0, np.inf]])
    with pytest.raises(MeshError, match=r"2 of 4 vertices have NaN or Inf.*vertex 2") as error:
        TriangleMesh(vertices, np.array([[0, 1, 2], [0, 1, 3]]), name="broken")
    assert "broken" in str(error.value)


def test_out_of_range_face_indices_are_rejected():
    with pytest.raises(MeshError, match=r"indices in \[0, 2\]"):
        TriangleMesh(np.eye(3), np.array([[0, 1, 3]]), name="bad_index")


def test_zero_area_triangles_are_removed_with_a_warning(caplog):
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]])
    faces = np.array([[0, 1, 2], [0, 1, 3], [1, 1, 2]])  # collinear; repeated vertex
    with caplog.at_level(logging.WARNING, logger="warp_erosion.mesh"):
        mesh = TriangleMesh(vertices, faces, name="slivers")
    assert mesh.faces.tolist() == [[0, 1, 2]]
    assert mesh.area == pytest.approx(0.5)
    assert "slivers: removed 2 zero-area triangles of 3" in caplog.text


def test_only_zero_area_triangles_is_an_error():
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    with pytest.raises(MeshError, match="all 1 triangles have zero area"):
        TriangleMesh(vertices, np.array([[0, 1, 2]]), name="line")


def test_zero_area_triangles_in_a_file_are_removed(tmp_path, caplog):
    path = tmp_path / "with_sliver.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\n")
    with caplog.at_level(logging.WARNING, logger="warp_erosion.mesh"):
        mesh = load_mesh(path)
    assert mesh.face_count == 1
    assert "removed 1 zero-area" in caplog.text


def test_mesh_arrays_are_read_only(bunny):
    with pytest.raises(ValueError, match="read-only"):
        bunny.vertices[0, 0] = 1.0


def test_open_mesh_is_not_watertight():
    sphere = load_mesh("sphere")
    opened = TriangleMesh(sphere.vertices, sphere.faces[1:], name="open")
    assert sphere.is_watertight
    assert not opened.is_watertight


def test_edge_counts_tell_open_from_misoriented_edges():
    sphere = load_mesh("sphere")
    assert sphere.edge_counts == {"open": 0, "misoriented": 0, "non_manifold": 0} and sphere.is_closed
    opened = TriangleMesh(sphere.vertices, sphere.faces[2:], name="open")
    assert opened.edge_counts["open"] > 0 and not opened.is_closed
    assert opened.closure_problem().startswith(f"it is open: {opened.edge_counts['open']} boundary edges")
    faces = sphere.faces.copy()
    faces[0] = faces[0, ::-1]
    flipped = TriangleMesh(sphere.vertices, faces, name="flipped")
    assert flipped.edge_counts == {"open": 0, "misoriented": 3, "non_manifold": 0}
    assert (
        flipped.closure_problem()
        == "3 edges join triangles wound in opposite senses (inconsistent orientation)"
    )


def test_a_dangling_triangle_opens_a_mesh_and_its_non_manifold_edge_is_not_blamed():
    box = load_mesh("box")
    a, b = box.faces[0, 0], box.faces[0, 1]  # an edge of the box, now shared by three triangles
    vertices = np.vstack([box.vertices, [[2.0, 2.0, 2.0]]])
    fin = TriangleMesh(vertices, np.vstack([box.faces, [[a, b, 8]]]), name="fin")
    assert fin.edge_counts == {"open": 3, "misoriented": 0, "non_manifold": 1}
    assert fin.closure_problem() == (
        "it is open: 3 boundary edges have an unmatched side (holes); non-manifold edges (1, shared by "
        "more than two triangles) are not the problem"
    )


def test_inconsistently_wound_mesh_is_not_watertight():
    sphere = load_mesh("sphere")
    faces = sphere.faces.copy()
    faces[0] = faces[0, ::-1]
    assert not TriangleMesh(sphere.vertices, faces, name="flipped_one").is_watertight


def test_inside_out_closed_mesh_is_flipped_on_load(tmp_path, caplog):
    box = trimesh.creation.box()
    box.invert()
    path = tmp_path / "inside_out.ply"
    box.export(path)
    with caplog.at_level(logging.WARNING, logger="warp_erosion.mesh"):
        mesh = load_mesh(path)
    assert mesh.volume == pytest.approx(1.0, rel=1e-6)
    assert "inside out" in caplog.text


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".glb"])
def test_file_written_by_trimesh_loads_back_with_equal_area(tmp_path, suffix):
    torus = load_mesh("torus", translation=(0.3, -0.2, 0.1))
    path = tmp_path / f"torus{suffix}"
    torus.to_trimesh().export(path)
    loaded = load_mesh(path)
    # STL and GLB store float32 coordinates.
    assert loaded.area == pytest.approx(torus.area, rel=1e-5)
    assert loaded.volume == pytest.approx(torus.volume, rel=1e-5)
    assert loaded.is_watertight  # STL has no shared vertices: merging must restore the topology
    assert loaded.name == path.name


def _write_usd_box(path, prim_path="/World/Box", translate=(0.0, 0.0, 0.0), left_handed=False):
    """A unit cube as six quads under a translated Xform."""
    from pxr import Gf, Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Xform.Define(stage, "/World").AddTranslateOp().Set(Gf.Vec3d(*translate))
    mesh = UsdGeom.Mesh.Define(stage, prim_path)
    corners = [(x, y, z) for z in (-0.5, 0.5) for y in (-0.5, 0.5) for x in (-0.5, 0.5)]
    # Outward counter-clockwise quads (right-handed) of the cube with corners indexed x + 2y + 4z.
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    if left_handed:
        quads = [quad[::-1] for quad in quads]
        mesh.CreateOrientationAttr(UsdGeom.Tokens.leftHanded)
    mesh.CreatePointsAttr([Gf.Vec3f(*c) for c in corners])
    mesh.CreateFaceVertexCountsAttr([4] * 6)
    mesh.CreateFaceVertexIndicesAttr([i for quad in quads for i in quad])
    UsdGeom.Mesh.Define(stage, "/World/Other").CreatePointsAttr([Gf.Vec3f(0, 0, 0)] * 3)
    stage.GetRootLayer().Save()


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_usd_quads_are_triangulated_and_placed_in_world_space(tmp_path, suffix):
    path = tmp_path / f"box{suffix}"
    _write_usd_box(path, translate=(1.0, 2.0, 3.0))
    mesh = load_mesh(f"{path}:/World/Box")
    assert mesh.face_count == 12
    assert mesh.area == pytest.approx(6.0, rel=1e-6)
    assert mesh.volume == pytest.approx(1.0, rel=1e-6)
    assert mesh.is_watertight
    np.testing.assert_allclose(mesh.bounds.mean(axis=0), [1.0, 2.0, 3.0], atol=1e-6)
    assert mesh.name == f"{path.name}:/World/Box"


def test_usd_left_handed_orientation_is_honoured(tmp_path, caplog):
    path = tmp_path / "left.usda"
    _write_usd_box(path, left_handed=True)
    with caplog.at_level(logging.WARNING, logger="warp_erosion.mesh"):
        mesh = load_mesh(f"{path}:/World/Box")
    assert mesh.volume == pytest.approx(1.0, rel=1e-6)
    assert "inside out" not in caplog.text


def test_usd_mesh_written_from_a_loaded_mesh_loads_back_with_equal_area(tmp_path, bunny):
    from pxr import Usd, UsdGeom, Vt

    path = tmp_path / "bunny_copy.usda"
    stage = Usd.Stage.CreateNew(str(path))
    prim = UsdGeom.Mesh.Define(stage, "/copy/bunny")
    prim.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(bunny.vertices.astype(np.float32)))
    prim.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(bunny.face_count, 3, dtype=np.int32)))
    prim.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(bunny.faces.reshape(-1)))
    stage.GetRootLayer().Save()
    loaded = load_mesh(path)  # no prim path: every mesh of the stage (here one)
    assert loaded.area == pytest.approx(bunny.area, rel=1e-6)
    assert loaded.face_count == bunny.face_count


def test_usd_unknown_prim_lists_the_mesh_prims(tmp_path):
    path = tmp_path / "box.usda"
    _write_usd_box(path)
    with pytest.raises(MeshError, match="no prim at /World/Nope.*/World/Box"):
        load_mesh(f"{path}:/World/Nope")


def test_usd_prim_that_is_not_a_mesh_is_rejected(tmp_path):
    path = tmp_path / "box.usda"
    _write_usd_box(path)
    with pytest.raises(MeshError, match="/World is a Xform, not a UsdGeom.Mesh"):
        load_mesh(f"{path}:/World")


def test_usd_empty_mesh_prim_is_rejected(tmp_path):
    path = tmp_path / "box.usda"
    _write_usd_box(path)
    with pytest.raises(MeshError, match="/World/Other: the mesh is empty"):
        load_mesh(f"{path}:/World/Other")
