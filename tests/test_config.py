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
            '[simulation].time_step = "aut": expected a number or one of "auto"',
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
