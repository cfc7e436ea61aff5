"""A hostile corpus: scenes written to break the loader (issue 15), each refused while it loads,
before anything is sampled or simulated, with one line that names the key.

Every case is a scene dict and the start of the message it must give; a few go through the CLI as
files (exit 2, one ``error:`` line on stderr). The checks that need the meshes or the device (size,
memory, overlaps) run in :class:`~warp_erosion.scene.Scene`, the rest already in
:func:`~warp_erosion.config.load_scene_config`.
"""

from __future__ import annotations

import logging
import re
import subprocess
import sys
import time

import pytest

from warp_erosion.config import SceneError, load_scene_config
from warp_erosion.errors import InputError
from warp_erosion.kernels import fields
from warp_erosion.model import size
from warp_erosion.scene import Scene, flow_speed_warnings

BOX = {"lower": [0.0, 0.0, 0.0], "upper": [0.1, 0.1, 0.1]}
FLUID = {"block": [BOX]}


def _scene(**tables) -> dict:
    return {"fluid": FLUID, **tables}


def _solid(**solid) -> dict:
    return _scene(solid=[{"mesh": "sphere", "scale": 0.05, "translation": [0.5, 0.5, 0.5], **solid}])


def refusal(data: dict) -> str:
    """The one-line message with which loading ``data`` (config, then Scene on the CPU) fails."""
    with pytest.raises(InputError) as info:
        Scene(load_scene_config(data), device="cpu")
    message = str(info.value)
    assert "\n" not in message and "np.float" not in message and "Traceback" not in message
    return message


# name -> (scene, regex the message must start with)
CORPUS: dict[str, tuple[dict, str]] = {
    # Names never steer a path out of the output folder.
    "name escapes the folder": (
        {"name": "../../escape", "fluid": FLUID},
        r'name = "\.\./\.\./escape": contains a path separator',
    ),
    "name is ..": ({"name": "..", "fluid": FLUID}, r'name = "\.\.": contains "\.\."'),
    "name has a NUL": ({"name": "a\x00b", "fluid": FLUID}, r"name = 'a\\x00b': contains a NUL byte"),
    "name has a line break": ({"name": "a\nb", "fluid": FLUID}, r"name = 'a\\nb': contains a control"),
    "name of 300 characters": ({"name": "n" * 300, "fluid": FLUID}, r'name = "n+…": is 300 characters long'),
    "empty name": ({"name": "", "fluid": FLUID}, r'name = "": is empty'),
    "usd file outside": (_scene(output={"usd": "../../x.usdc"}), r"\[output\]\.usd = .*path separator"),
    "animation outside": (
        _scene(render={"animation": "/tmp/a.gif"}),
        r"\[render\]\.animation = .*path separator",
    ),
    "solid name outside": (_solid(name="../bunny"), r"\[solid\]\[0\]\.name = .*path separator"),
    "solid name from a long mesh name": (
        _solid(mesh="m" * 300 + ".obj"),
        r"\[solid\]\[0\]\.name: the default name .* taken from \[solid\]\[0\]\.mesh",
    ),
    "NUL in the output directory": (
        _scene(output={"directory": "out\x00put"}),
        r"\[output\]\.directory = .*NUL",
    ),
    # Render and output options, checked before anything runs.
    "image of 200000 pixels a side": (
        _scene(render={"width": 200000}),
        r"\[render\]\.width = 200000: expected a value ≤ 16384",
    ),
    "image of 16384 x 16384": (
        _scene(render={"width": 16384, "height": 16384}),
        r"\[render\]\.width = 16384: a 16384×16384 image",
    ),
    "eye on the default target": (
        _scene(render={"eye": [0.5, 0.5, 0.5]}),
        r"\[render\]\.eye = .*sits on the domain centre",
    ),
    "eye on the target": (
        _scene(render={"eye": [1, 2, 3], "target": [1, 2, 3]}),
        r"\[render\]\.eye = .*sits on \[render\]\.target",
    ),
    "eye straight above": (_scene(render={"eye": [0.5, 3.0, 0.5]}), r"\[render\]\.eye = .*along the Y axis"),
    "no light direction": (_scene(render={"light": [0, 0, 0]}), r"\[render\]\.light = .*non-zero"),
    "animation not a gif": (
        _scene(render={"animation": "anim.xyz"}),
        r'\[render\]\.animation = "anim\.xyz": expected a file name ending in \.gif',
    ),
    "animation too large to hold": (
        _scene(simulation={"frames": 5000}, render={"animation": "a.gif", "width": 1920, "height": 1080}),
        r'\[render\]\.animation = "a\.gif": 5001 frames of 1920×1080',
    ),
    "usd of another format": (
        _scene(output={"usd": "scene.abc"}),
        r'\[output\]\.usd = "scene\.abc": expected a file name ending in \.usdc',
    ),
    # Numbers that float32 cannot hold, and derived quantities that overflow it.
    "unknown surface-tension model": (
        {"fluid": {**FLUID, "surface_tension": 0.07, "surface_tension_model": "akinci"}},
        r'\[fluid\]\.surface_tension_model = "akinci": expected one of "akinci2013", "muller2003"',
    ),
    "negative adhesion": (
        {"fluid": {**FLUID, "adhesion": -1.0}},
        r"\[fluid\]\.adhesion = -1\.0: expected a value ≥ 0",
    ),
    "adhesion beyond float32 once scaled": (
        {"fluid": {**FLUID, "rest_density": 1.0, "adhesion": 1e36}},
        r"\[fluid\]\.adhesion = 1e\+36: Akinci's β",
    ),
    "unknown viscosity model": (
        {"fluid": {**FLUID, "viscosity_model": "monaghan"}},
        r'\[fluid\]\.viscosity_model = "monaghan": expected one of "muller2003", "morris"',
    ),
    "unknown gradient correction": (
        {"fluid": {**FLUID, "gradient_correction": "yes"}},
        r'\[fluid\]\.gradient_correction = "yes": expected one of "none", "bonet_lok"',
    ),
    "unknown no-slip walls": (
        {"fluid": FLUID, "domain": {"no_slip": True}},
        r'\[domain\]\.no_slip = True: expected one of "none", "floor", "all"',
    ),
    "velocity beyond float32": (
        {"fluid": {"block": [{**BOX, "velocity": [1e39, 0, 0]}]}},
        r"\[fluid\.block\]\[0\]\.velocity = \[1e\+39, 0, 0\]: expected numbers that float32",
    ),
    "velocity above max_speed": (
        {"fluid": {"block": [{**BOX, "velocity": [0, -150, 0]}]}},
        r"\[fluid\.block\]\[0\]\.velocity = .*exceeds \[simulation\]\.max_speed",
    ),
    "stiffness beyond float32": (
        {"fluid": {**FLUID, "eos": "ideal_gas", "stiffness": 1e39}},
        r"\[fluid\]\.stiffness = 1e\+39: expected a number that float32",
    ),
    "stiffness times density": (
        {"fluid": {**FLUID, "eos": "ideal_gas", "stiffness": 1e37}},
        r"\[fluid\]\.stiffness = 1e\+37: stiffness × ρ0",
    ),
    "sound speed squared": (
        {"fluid": {**FLUID, "sound_speed": 1e30}},
        r"\[fluid\]\.sound_speed = 1e\+30: c² = 1e\+60 does not fit in float32",
    ),
    "Tait stiffness": (
        {"fluid": {**FLUID, "sound_speed": 5e18}},
        r"\[fluid\]\.sound_speed = 5e\+18: ρ0 c²/7",
    ),
    "erosion rate beyond float32": (
        _solid(erosion_rate=1e39),
        r"\[solid\]\[0\]\.erosion_rate = 1e\+39: expected a number that float32",
    ),
    "unknown shear model": (
        _scene(erosion={"shear_model": "turbulent"}),
        r'\[erosion\]\.shear_model = "turbulent": expected one of "laminar", "log_law"',
    ),
    "unknown erosion key": (
        _scene(erosion={"shear": "log_law"}),
        r'\[erosion\]\.shear: unknown key \(did you mean "shear_model"\?\)',
    ),
    "log-law stress times erosion rate times dt": (
        {**_solid(erosion_rate=1e36), "erosion": {"shear_model": "log_law"}},
        r"\[solid\]\[0\]\.erosion_rate = 1e\+36: erosion_rate × τ × dt",
    ),
    "erosion rate times stress times dt": (
        _solid(erosion_rate=1e38),
        r"\[solid\]\[0\]\.erosion_rate = 1e\+38: erosion_rate × τ × dt",
    ),
    "frame time": (_scene(simulation={"fps": 1e-40}), r"\[simulation\]\.fps = 1e-40: the frame time 1/fps"),
    "integer beyond float64": (
        {"fluid": {**FLUID, "spacing": 10**400}},
        r"\[fluid\]\.spacing = 1000+…: expected a number that float32 can hold",
    ),
    "value float32 flushes to zero": (
        _scene(domain={"restitution": 1e-50}),
        r"\[domain\]\.restitution = 1e-50: expected a number that float32",
    ),
    # Overlapping blocks.
    "two overlapping boxes": (
        {"fluid": {"block": [BOX, {"lower": [0.05, 0.0, 0.0], "upper": [0.2, 0.1, 0.1]}]}},
        r"\[fluid\.block\]\[1\] \(box\) overlaps \[fluid\.block\]\[0\] \(box\)",
    ),
    "two identical boxes": (
        {"fluid": {"block": [BOX, BOX]}},
        r"\[fluid\.block\]\[1\] \(box\) overlaps \[fluid\.block\]\[0\]",
    ),
    "a sphere in a box": (
        {"fluid": {"block": [BOX, {"shape": "sphere", "center": [0.15, 0.05, 0.05], "radius": 0.06}]}},
        r"\[fluid\.block\]\[1\] \(sphere\) overlaps \[fluid\.block\]\[0\] \(box\)",
    ),
    "a mesh block in a box": (
        {
            "fluid": {
                "block": [
                    {"lower": [0, 0, 0], "upper": [0.4, 0.4, 0.4]},
                    {"shape": "mesh", "mesh": "sphere", "scale": 0.1, "translation": [0.3, 0.3, 0.3]},
                ]
            }
        },
        r"\[fluid\.block\]\[1\] \(mesh\) overlaps \[fluid\.block\]\[0\] \(box\)",
    ),
    # Messages keep their limits and say what is wrong.
    "optional spacing below its limit": (
        _solid(spacing=-0.01),
        r"\[solid\]\[0\]\.spacing = -0\.01: expected a number > 0$",
    ),
    "time step of zero": (
        _scene(simulation={"time_step": 0.0}),
        r'\[simulation\]\.time_step = 0\.0: expected a number > 0 or "auto"$',
    ),
    "box too small, sizes as plain numbers": (
        {"fluid": {"block": [{"lower": [0, 0, 0], "upper": [0.01, 0.01, 0.01]}]}},
        r"\[fluid\.block\]\[0\]: the box \(size \[0\.01, 0\.01, 0\.01\] m\) holds no particle",
    ),
}


@pytest.mark.parametrize("case", list(CORPUS))
def test_a_hostile_scene_is_refused_naming_its_key(case):
    data, expected = CORPUS[case]
    message = refusal(data)
    assert re.match(expected, message), message


def test_touching_blocks_are_not_an_overlap():
    data = {"fluid": {"block": [BOX, {"lower": [0.1, 0.0, 0.0], "upper": [0.2, 0.1, 0.1]}]}}
    assert Scene(load_scene_config(data), device="cpu").fluid_particle_count == 250


def test_ten_blocks_over_the_total_cap_are_refused_before_sampling():
    # Each block alone (1.46e7 particles) is under the cap of 1.2e8; together they are 1.2 times it.
    blocks = [{"lower": [0.12 * k, 0.0, 0.0], "upper": [0.12 * k + 0.1, 0.1, 1.46]} for k in range(10)]
    data = {"domain": {"upper": [1.2, 1.0, 1.5]}, "fluid": {"spacing": 0.001, "block": blocks}}
    start = time.perf_counter()
    message = refusal(data)
    assert time.perf_counter() - start < 5.0  # nothing of that size was built
    assert message.startswith("[fluid].spacing = 0.001: the scene would hold ~1.46e+08 particles")
    assert "more than the limit of 1.2e+08" in message


def test_a_solid_sampled_too_finely_is_blamed_on_its_own_spacing():
    # 0.6 m ball at 0.7 mm: ~3.3e8 samples; only the solid's spacing is at fault.
    message = refusal(_solid(scale=0.3, spacing=0.0007))
    assert re.match(
        r"\[solid\]\[0\]\.spacing = 0\.0007: the scene would hold ~3\.\d+e\+08 particles", message
    )


def test_a_scene_larger_than_the_device_memory_is_refused(monkeypatch):
    monkeypatch.setattr(size, "device_memory_bytes", lambda device: 2**20)  # a 1 MiB device
    message = refusal({"fluid": {"spacing": 0.005, "block": [BOX]}})
    assert re.match(
        r"\[fluid\]\.spacing = 0\.005: the scene's ~8e\+03 particles .* need ~0\.00[234]\d* GiB on cpu",
        message,
    )
    assert "(280 B each)" in message and "more than its 0.000977 GiB" in message


_TENSION = {"fluid": {"spacing": 0.02, "xsph": 0.1, "surface_tension": 0.05, "block": [BOX]}}
_DFSPH = {"fluid": {"spacing": 0.02, "solver": "dfsph", "block": [BOX]}}


@pytest.mark.parametrize(
    "scene, lists",
    [("dam_break", None), ("dam_break", 0), (_TENSION, None), (_DFSPH, None), ("bunny_erosion", None)],
    ids=["plain", "no lists", "xsph+tension", "dfsph", "solids"],
)
def test_the_bytes_per_particle_estimate_matches_what_a_simulation_holds(scene, lists):
    # docs/performance.md's table: the estimate read off the layout against every array a built
    # simulation holds (what the bench counts on the CPU), less the grid's cells, which are per
    # cell; with lists (40 entries at h = 2 spacings), without, with XSPH and surface tension
    # (the conditional scratch fields), with DFSPH's solve and with solids (their own fields).
    from warp_erosion.bench.timing import array_bytes
    from warp_erosion.scene import load_scene
    from warp_erosion.solver import Simulation

    sim = Simulation(load_scene(scene), device="cpu", list_capacity=lists)
    sim.advance_steps(1)  # every pass has made its scratch
    n = sim.particle_count
    cells = sim.neighbours.first.capacity  # the counts share it (the scan is in place)
    held = (array_bytes((sim,)) - cells) / n
    per = size.solver_bytes_per_particle(sim.config.fluid.smoothing_ratio, sim.list_capacity)
    per += size.option_bytes_per_particle(sim.config)
    assert held == pytest.approx(per, abs=8.0), (held, per)


def test_the_plain_layout_is_280_bytes_with_lists_and_120_without():
    assert size.solver_bytes_per_particle(2.0) == 280
    assert size.solver_bytes_per_particle(2.0, 0) == 120
    base = load_scene_config("dam_break")
    # A scene with solids also holds the samples' own fields (52 B: normals, object id, critical
    # stress, depth, exposed, remaining, shear stress, fluid velocity, boundary mass) and packs
    # each sample's normal and depth (Packed.surface, vec4).
    assert (
        size.option_bytes_per_particle(load_scene_config("bunny_erosion"))
        - size.option_bytes_per_particle(base)
        == 52 + 16
    )
    # Longer neighbour lists at h = 3 spacings: 4 B × (120 - 40) entries more.
    assert size.solver_bytes_per_particle(3.0) - size.solver_bytes_per_particle(2.0) == 4 * 80


def test_solver_bytes_per_particle_follow_the_field_list(monkeypatch):
    before = size.solver_bytes_per_particle(2.0)
    extra = fields.Field("extra", fields.wp.vec4, True, "zeros", "test")
    monkeypatch.setattr(fields, "FIELDS", (*fields.FIELDS, extra))
    # The field, and the reorder's own buffer of 16 B: a vec4 does not fit the grid's spare 12 B.
    assert size.solver_bytes_per_particle(2.0) == before + 16 + 16
    scratch = fields.Field("scratch", fields.wp.vec3, False, "zeros", "test", "xsph")
    monkeypatch.setattr(fields, "FIELDS", (*fields.FIELDS, scratch))
    assert size.solver_bytes_per_particle(2.0) == before + 16 + 16  # conditional: an option's bytes


def test_the_device_memory_is_the_host_ram_on_the_cpu():
    ram = size.device_memory_bytes("cpu")
    assert 2**28 < ram < 2**50


def test_fast_flow_warns_at_load_time(caplog):
    data = {"fluid": {"sound_speed": 20.0, "block": [{**BOX, "velocity": [8.0, 0.0, 0.0]}]}}
    with caplog.at_level(logging.WARNING, logger="warp_erosion.scene"):
        Scene(load_scene_config(data), device="cpu")
    assert (
        "[fluid.block][0].velocity: the initial speed 8 m/s, Mach 0.40 at the sound speed c = 20 m/s"
        in caplog.text
    )


def test_a_fall_over_the_domain_faster_than_the_sound_allows_warns():
    tall = load_scene_config({"domain": {"upper": [1.0, 10.0, 1.0]}, "fluid": {**FLUID, "sound_speed": 20.0}})
    (warning,) = flow_speed_warnings(tall)
    assert warning.startswith(
        "[simulation].gravity: a fall through the domain's height H = 10 m reaches sqrt(2 g H) = 14 m/s, "
        "Mach 0.70 at the sound speed c = 20 m/s"
    )
    assert flow_speed_warnings(load_scene_config("dam_break")) == []


def test_ideal_gas_warnings_name_the_stiffness():
    config = load_scene_config({"fluid": {"eos": "ideal_gas", "stiffness": 25.0, "block": [BOX]}})
    (warning,) = flow_speed_warnings(config)  # c = 5 m/s; a fall of 1 m gives 4.4 m/s
    assert "sound speed c = 5 m/s" in warning
    assert warning.endswith("raise [fluid].stiffness (c = sqrt(stiffness)) to ≥ 218 m²/s²")  # (4.43 / 0.3)²


def test_dev_null_and_an_empty_file_say_what_is_wrong(tmp_path):
    with pytest.raises(SceneError, match=r"^scene file '/dev/null' is not a regular file"):
        load_scene_config("/dev/null")
    empty = tmp_path / "empty.toml"
    empty.write_text("\n")
    with pytest.raises(SceneError, match=r"empty\.toml' is empty; expected a TOML scene"):
        load_scene_config(empty)


@pytest.mark.parametrize("failure", [None, ModuleNotFoundError("No module named 'charset_normalizer'")])
def test_a_garbage_stl_as_a_solid_is_one_line_naming_the_key(tmp_path, monkeypatch, failure):
    # Garbage that is not UTF-8 text made trimesh import charset_normalizer, an optional package
    # (issue 15); with it installed, trimesh reads an empty mesh. Both end in one line.
    import trimesh

    path = tmp_path / "garbage.stl"
    path.write_bytes(b"\x00\x01 not a mesh\nv 1 2\nf 1 2 3 4\n\xff")
    if failure is not None:

        def load_mesh(*args, **kwargs):
            raise failure

        monkeypatch.setattr(trimesh, "load_mesh", load_mesh)
    message = refusal(_solid(mesh=str(path)))
    reason = (
        "not a readable STL file (its bytes are not text" if failure else "the mesh is empty (0 triangles)"
    )
    assert message.startswith(f'[solid][0].mesh = "{path}": {path}: {reason}')
    assert "charset" not in message and "ModuleNotFoundError" not in message


def test_nan_vertices_in_a_mesh_file_are_refused_naming_the_vertex(tmp_path):
    path = tmp_path / "tetra.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n")
    message = refusal(_solid(mesh=str(path), sampling="surface"))
    assert "1 of 4 vertices have NaN or Inf coordinates (first: vertex 3, counting from 0" in message


BLOCK_TOML = "[[fluid.block]]\nlower = [0.0, 0.0, 0.0]\nupper = [0.1, 0.1, 0.1]\n"
CLI_CASES = {  # file name -> (scene text, start of the error line)
    "escape.toml": (
        'name = "../../escape"\n' + BLOCK_TOML,
        'name = "../../escape": contains a path separator',
    ),
    "fast.toml": (
        BLOCK_TOML + "velocity = [1e39, 0.0, 0.0]\n",
        "[fluid.block][0].velocity = [1e+39, 0.0, 0.0]: expected numbers that float32",
    ),
    "wide.toml": (
        BLOCK_TOML + "[render]\nwidth = 200000\n",
        "[render].width = 200000: expected a value ≤ 16384",
    ),
    "twice.toml": (BLOCK_TOML * 2, "[fluid.block][1] (box) overlaps [fluid.block][0] (box)"),
}


@pytest.mark.parametrize("name", list(CLI_CASES))
def test_the_cli_refuses_a_hostile_scene_with_one_line_and_exit_2(tmp_path, name):
    text, expected = CLI_CASES[name]
    path = tmp_path / name
    path.write_text(text)
    command = [
        sys.executable,
        "-m",
        "warp_erosion.run",
        str(path),
        "--device",
        "cpu",
        "--output",
        str(tmp_path),
    ]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=120)
    lines = [ln for ln in proc.stderr.splitlines() if "CUDA driver" not in ln]  # Warp's first line
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f"error: {expected}"), lines


@pytest.mark.parametrize("bad", [-1, 2.5, True, "56", None])
def test_a_bad_list_capacity_is_refused_in_one_line(bad):
    from warp_erosion.passes.workspace import check_list_capacity

    with pytest.raises(
        InputError, match=r"^list_capacity = .*: expected a whole number ≥ 0 \(0: no lists\)$"
    ):
        check_list_capacity(bad)


def test_lists_may_pass_two_to_the_31_entries():
    # The lists are one 2-D array (capacity × slots) whose byte offsets are 64-bit: a 10⁸-particle
    # scene keeps its 40 entries a particle (4e9 in all), as the estimate counts them.
    base = load_scene_config("dam_break")
    assert size.scene_bytes_per_particle(base) == 280 + size.option_bytes_per_particle(base)
    need = size.solver_memory_bytes(1e8, base)
    assert 280e8 < need < 292e8


def test_unused_scratch_fields_are_allocated_empty():
    from warp_erosion.scene import load_scene
    from warp_erosion.solver import Simulation

    plain = Simulation(load_scene("dam_break"), device="cpu").state
    assert plain.xsph_velocity.shape == (0,) and plain.accelerations_new.shape == (0,)
    both = {"fluid": {"spacing": 0.02, "xsph": 0.1, "surface_tension": 0.05, "block": [BOX]}}
    drop = Simulation(load_scene(both), device="cpu").state
    assert drop.xsph_velocity.shape == drop.accelerations_new.shape == (drop.particle_count,)
