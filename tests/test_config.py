"""Scene files: typed, validated, and every error is one clear line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from warp_erosion.config import SceneError, load_scene_config
from warp_erosion.scene import Scene

BLOCK = {"block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]}


def _error(data) -> str:
    with pytest.raises(SceneError) as info:
        Scene(load_scene_config(data))
    return str(info.value)


@pytest.mark.parametrize(
    "data, expected",
    [
        ({"fluid": {**BLOCK, "viscosty": 1.0}}, '[fluid].viscosty: unknown key (did you mean "viscosity"?)'),
        ({"fluid": BLOCK, "simulaton": {}}, 'simulaton: unknown key (did you mean "simulation"?)'),
        ({"fluid": {**BLOCK, "viscosity": -1.0}}, "[fluid].viscosity = -1.0: expected a value ≥ 0"),
        ({"fluid": {**BLOCK, "spacing": 0}}, "[fluid].spacing = 0.0: expected a value > 0"),
        ({"fluid": {**BLOCK, "spacing": "fine"}}, '[fluid].spacing = "fine": expected a number'),
        (
            {"fluid": {**BLOCK, "eos": "tiat"}},
            '[fluid].eos = "tiat": expected one of "tait", "ideal_gas" (did you mean "tait"?)',
        ),
        ({"fluid": BLOCK, "simulation": {"frames": 2.5}}, "[simulation].frames = 2.5: expected an integer"),
        ({"fluid": BLOCK, "simulation": {"frames": 0}}, "[simulation].frames = 0: expected a value > 0"),
        (
            {"fluid": BLOCK, "simulation": {"gravity": [0, -9.8]}},
            "[simulation].gravity = [0, -9.8]: expected a list of 3 numbers",
        ),
        (
            {"fluid": BLOCK, "domain": {"lower": [0, 1, 0], "upper": [1, 1, 1]}},
            "[domain].upper = [1.0, 1.0, 1.0]: must exceed lower",
        ),
        ({"fluid": {"block": [{"lower": [0, 0, 0], "upper": [1, -1, 1]}]}}, "[fluid.block][0].upper"),
        (
            {"fluid": {"block": [{"shape": "sphere", "center": [0.5, 0.5, 0.5]}]}},
            "[fluid.block][0]: a sphere block needs both",
        ),
        ({"fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.001, 0.001, 0.001]}]}}, "holds no particle"),
        ({"fluid": {}}, "the scene has no fluid"),
        (
            {"fluid": {"block": [{"lower": [0.9, 0.9, 0.9], "upper": [1.2, 1.0, 1.0]}]}},
            "lie outside the domain",
        ),
        (
            {"fluid": BLOCK, "simulation": {"time_step": "aut"}},
            '[simulation].time_step = "aut": expected a number > 0 or "auto" (did you mean "auto"?)',
        ),
    ],
)
def test_bad_scene_gives_one_clear_line(data, expected):
    message = _error(data)
    assert expected in message
    assert "\n" not in message


def test_defaults_are_a_valid_scene():
    cfg = load_scene_config({"fluid": BLOCK})
    assert cfg.fluid.eos == "tait" and cfg.simulation.time_step == "auto"
    assert cfg.fluid.smoothing_length == pytest.approx(2 * cfg.fluid.spacing)


def test_cli_bad_input_exits_2_with_one_line_and_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[fluid]\nviscosty = 1\n")
    for args in (
        [str(bad)],
        [str(tmp_path / "missing.toml")],
        ["no_such_scene"],
        ["drop", "--frames", "0"],
        ["drop", "--device", "gpu"],
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "warp_erosion.run", *args], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 2, (args, proc.stderr)
        lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
        assert len(lines) == 1, proc.stderr
        assert "Traceback" not in proc.stderr


def test_a_config_built_in_code_is_checked_like_a_file():
    from warp_erosion.config import FluidBlock, FluidConfig, SceneConfig, SolidConfig

    bad = SceneConfig(
        fluid=FluidConfig(viscosity=-2.0, block=[FluidBlock(lower=(0, 0, 0), upper=(0.1, 0.1, 0.1))])
    )
    with pytest.raises(SceneError, match=r"^\[fluid\]\.viscosity = -2\.0: expected a value ≥ 0$"):
        Scene(bad)
    no_mesh = SceneConfig(
        fluid=FluidConfig(block=[FluidBlock(lower=(0, 0, 0), upper=(0.1, 0.1, 0.1))]), solid=[SolidConfig()]
    )
    with pytest.raises(SceneError, match=r"^\[solid\]\[0\]\.mesh: missing"):
        Scene(no_mesh)
    good = SceneConfig(
        fluid=FluidConfig(block=[FluidBlock(shape="sphere", center=(0.5, 0.5, 0.5), radius=0.1)])
    )
    assert Scene(good, device="cpu").fluid_particle_count > 0


ICO = "v 0 0 1\nv 1 0 -1\nv -1 1 -1\nv -1 -1 -1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n"  # a tetrahedron


def _scene_with_mesh(mesh: str) -> str:
    return (
        "[[fluid.block]]\nlower = [0.0, 0.0, 0.0]\nupper = [0.1, 0.1, 0.1]\n\n"
        f'[[solid]]\nmesh = "{mesh}"\nscale = 0.05\ntranslation = [0.5, 0.5, 0.5]\n'
    )


def test_mesh_paths_in_a_scene_file_are_relative_to_its_folder(tmp_path, monkeypatch):
    folder = tmp_path / "project" / "scenes"
    (folder / "meshes").mkdir(parents=True)
    (folder / "meshes" / "ico.obj").write_text(ICO)
    (folder / "scene.toml").write_text(_scene_with_mesh("meshes/ico.obj"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    config = load_scene_config(folder / "scene.toml")
    assert config.solid[0].mesh == str(folder / "meshes" / "ico.obj")  # held resolved
    assert config.solid[0].label == "ico"
    assert Scene(config, device="cpu").solid_particle_count > 0
    relative = load_scene_config("../project/scenes/scene.toml")  # a relative scene path too
    assert relative.solid[0].mesh == str(folder / "meshes" / "ico.obj")


def test_a_missing_mesh_names_the_resolved_path_and_the_rule(tmp_path, monkeypatch):
    (tmp_path / "scene.toml").write_text(_scene_with_mesh("ico.obj"))
    monkeypatch.chdir("/")
    with pytest.raises(SceneError) as info:
        load_scene_config(tmp_path / "scene.toml")
    assert str(info.value) == (
        f'[solid][0].mesh = "ico.obj": mesh file not found: {tmp_path / "ico.obj"} (a relative mesh path '
        f"is resolved against the scene file's folder ({tmp_path}))"
    )


def test_mesh_paths_in_a_dict_are_relative_to_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "ico.obj").write_text(ICO)
    data = {"fluid": BLOCK, "solid": [{"mesh": "ico.obj", "scale": 0.05, "translation": [0.5] * 3}]}
    monkeypatch.chdir(tmp_path)
    assert load_scene_config(data).solid[0].mesh == "ico.obj"
    monkeypatch.chdir("/")
    with pytest.raises(SceneError, match=r"resolved against the working directory"):
        load_scene_config(data)


def test_meshes_in_memory_and_paths_are_accepted_from_python(tmp_path):
    import trimesh

    from warp_erosion.config import FluidBlock, FluidConfig, SceneConfig, SolidConfig
    from warp_erosion.mesh import load_mesh

    (tmp_path / "ico.obj").write_text(ICO)
    place = {"scale": 0.05, "translation": (0.5, 0.5, 0.5)}
    solids = [
        SolidConfig(mesh=trimesh.creation.icosphere(subdivisions=1), name="tri", **place),
        SolidConfig(mesh=load_mesh("box"), **place | {"translation": (0.3, 0.5, 0.5)}),
        SolidConfig(mesh=tmp_path / "ico.obj", **place | {"translation": (0.7, 0.5, 0.5)}),
    ]
    config = SceneConfig(
        fluid=FluidConfig(block=[FluidBlock(lower=(0, 0, 0), upper=(0.1, 0.1, 0.1))]), solid=solids
    )
    scene = Scene(config, device="cpu")
    assert [obj.name for obj in scene.solids] == ["tri", "box", "ico"]
    assert all(obj.count > 0 for obj in scene.solids)
    assert scene.config.solid[2].mesh == str(tmp_path / "ico.obj")  # a Path is held as its string
    with pytest.raises(SceneError, match=r"^\[solid\]\[0\]\.mesh = 5: expected a string or a TriangleMesh"):
        load_scene_config({"fluid": BLOCK, "solid": [{"mesh": 5}]})


def test_load_scene_config_takes_a_built_in_scene_name():
    config = load_scene_config("bunny_erosion")
    assert config.name == "bunny_erosion" and config.solid[0].mesh == "bunny"
    with pytest.raises(
        SceneError, match="no built-in scene 'bunny_erosio'; built-in scenes: (\\w+, )*bunny_erosion, "
    ):
        load_scene_config("bunny_erosio")
