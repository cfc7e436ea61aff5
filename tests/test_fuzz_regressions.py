"""The crashes fuzzing the scene loader found (13 of them, all fixed), kept as regression tests.

Each case names the bug it found. Inputs that make Scene allocate without bound (a tiny spacing, a
huge block) run in a child process under a 4 GiB address-space limit, so a bug there fails fast
instead of swapping the machine.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from fuzz_scenes import BLOCK, assert_clean_error, names_a_key, with_solid

from warp_erosion.config import SceneError, load_scene_config
from warp_erosion.mesh import MeshError
from warp_erosion.scene import Scene

# --------------------------------------------------------------------------------------------
# Bugs the fuzzing found (all fixed), kept as regression tests
# --------------------------------------------------------------------------------------------


def test_non_string_key_in_a_dict_is_a_scene_error():
    with pytest.raises(SceneError):
        load_scene_config({1: 2, **{"fluid": BLOCK}})


LINE_BREAK_CASES = {
    "literal value": {"fluid": {**BLOCK, "eos": "ta\nit"}},
    "string for a number": {"fluid": {**BLOCK, "spacing": "0.\n02"}},
    "unknown key": {"fluid": BLOCK, "a\nb": 1},
    "duplicate names": {
        "fluid": BLOCK,
        "solid": [
            {"mesh": "sphere", "name": "a\nb", "scale": 0.05, "translation": [0.5] * 3},
            {"mesh": "box", "name": "a\nb", "scale": 0.05, "translation": [0.2] * 3},
        ],
    },
    "mesh name": with_solid(mesh="bun\nny"),
    "mesh block": {"fluid": {"block": [{"shape": "mesh", "mesh": "bun\nny", "scale": 0.05}]}},
}


@pytest.mark.parametrize("case", sorted(LINE_BREAK_CASES))
def test_line_breaks_in_values_keep_the_message_on_one_line(case):
    data = LINE_BREAK_CASES[case]
    with pytest.raises((SceneError, MeshError)) as info:
        Scene(load_scene_config(data), device="cpu")
    assert_clean_error(info.value, data)


@pytest.mark.parametrize("suffix", [".usd", ".usda", ".usdc"])
def test_garbage_usd_files_give_a_one_line_error(tmp_path, suffix):
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(b"\x00\x01 not a stage\n\xff")
    with pytest.raises(SceneError) as info:
        Scene(load_scene_config(with_solid(mesh=str(path))), device="cpu")
    assert_clean_error(info.value)


@pytest.mark.parametrize("where", ["scene file", "solid mesh", "mesh block"])
def test_overlong_file_names_are_clean_errors(where):
    name = "x" * 5000 + (".toml" if where == "scene file" else ".obj")
    with pytest.raises(SceneError):
        if where == "scene file":
            load_scene_config(name)
        elif where == "solid mesh":
            Scene(load_scene_config(with_solid(mesh=name)), device="cpu")
        else:
            Scene(load_scene_config({"fluid": {"block": [{"shape": "mesh", "mesh": name}]}}), device="cpu")


def test_deeply_nested_toml_is_a_clean_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n", encoding="utf-8")
    with pytest.raises(SceneError):
        load_scene_config(path)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy's overflow warning, part of the bug
@pytest.mark.parametrize(
    "fluid", [{"smoothing_ratio": 1e-300}, {"spacing": 1e300}], ids=["tiny smoothing_ratio", "huge spacing"]
)
def test_extreme_kernel_sizes_are_clean_errors(fluid):
    with pytest.raises(SceneError):
        Scene(load_scene_config({"fluid": {**BLOCK, **fluid}}), device="cpu")


def test_tiny_rest_density_gives_particles_with_mass():
    data = {"fluid": {**BLOCK, "rest_density": 5e-324}}
    try:
        scene = Scene(load_scene_config(data), device="cpu")
    except SceneError as error:
        assert_clean_error(error, data)
        return
    assert (scene.particles.mass > 0).all()


def test_a_huge_domain_is_a_clean_error_for_the_simulation():
    from warp_erosion.solver import Simulation

    data = {"fluid": BLOCK, "domain": {"lower": [-1e308] * 3, "upper": [1e308] * 3}}
    with pytest.raises(SceneError) as info:  # the extent overflows: refused while loading
        Simulation(Scene(load_scene_config(data), device="cpu"), device="cpu")
    assert_clean_error(info.value, data)


# Valid-but-extreme scenes that may allocate without bound: each runs in a child process under
# an address-space limit, so a bug fails fast. name → (scene dict, the bug it found, or None).
EXTREME_CASES: dict[str, tuple[dict, str | None]] = {
    "tiny fluid spacing": (
        {"fluid": {**BLOCK, "spacing": 1e-6}},
        "scene.lattice_in_block builds a 1e5³ lattice (MemoryError): no bound on the particle count",
    ),
    "huge smoothing_ratio": (
        {"fluid": {**BLOCK, "smoothing_ratio": 1e5}},
        "scene.poly6_lattice_sum meshgrids (2h/spacing+1)³ points (MemoryError)",
    ),
    "huge box block": (
        {
            "domain": {"walls": "none"},
            "fluid": {"block": [{"lower": [0, 0, 0], "upper": [1e9, 1, 1]}]},
        },
        "scene.lattice_in_block allocates before the domain check (MemoryError, 373 GiB)",
    ),
    "huge sphere block": (
        {"fluid": {"block": [{"shape": "sphere", "center": [0.5] * 3, "radius": 1e6}]}},
        "scene.lattice_in_block: ValueError('broadcast dimensions too large') for a huge sphere",
    ),
    "tiny surface spacing": (
        with_solid(sampling="surface", spacing=1e-5, scale=0.1),
        "sampling.sample_surface accepts up to 2^31-1 samples; 1.2e9 of them fail in Warp's "
        "allocator (RuntimeError: Failed to allocate ... bytes), which Scene does not catch",
    ),
    "volume lattice of 1.5e9 nodes": (
        with_solid(spacing=1.7467e-4, scale=0.1),
        "sampling.sample_volume_points allows up to 2^31-1 lattice nodes, an int32 index bound "
        "rather than a memory or time bound: 1.5e9 nodes need 12 GB of flags and offsets "
        "(RuntimeError: Failed to allocate, under a 4 GiB limit) and hours of winding-number "
        "queries on a CPU",
    ),
    "lattice over the node limit": (with_solid(spacing=1e-5, scale=0.1), None),
    "huge solid scale": (with_solid(scale=1e300), None),
    "tiny sphere radius": (
        {"fluid": {"block": [{"shape": "sphere", "center": [0.5] * 3, "radius": 1e-300}]}},
        None,
    ),
    "huge block velocity": ({"fluid": {"block": [{**BLOCK["block"][0], "velocity": [1e308, 0, 0]}]}}, None),
    "huge rotation": (with_solid(rotation=[1e300, -1e300, 7.0]), None),
    "far translation, no walls": (
        {**with_solid(mesh="box", translation=[1e30, 0, 0]), "domain": {"walls": "none"}},
        None,
    ),
    "huge frames and fps": ({"fluid": BLOCK, "simulation": {"frames": 2**62, "fps": 1e300}}, None),
}

_CHILD = textwrap.dedent(
    """
    import json, resource, sys, traceback
    limit = 4 * 2**30
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    import warp as wp
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    from warp_erosion.config import SceneError, load_scene_config
    from warp_erosion.mesh import MeshError
    from warp_erosion.scene import Scene
    results = {}
    for name, data in json.loads(sys.stdin.read()).items():
        try:
            scene = Scene(load_scene_config(data), device="cpu")
            results[name] = ["scene", repr(scene)]
        except (SceneError, MeshError) as error:
            results[name] = ["error", str(error)]
        except BaseException as error:
            last = traceback.extract_tb(error.__traceback__)[-1]
            where = f"{last.filename.split('/')[-1]}:{last.lineno} {last.name}"
            results[name] = ["crash", f"{type(error).__name__} at {where}: {error}"[:400]]
    print("RESULTS" + json.dumps(results))
    """
)


@pytest.fixture(scope="module")
def extreme_results() -> dict[str, list[str]]:
    cases = {name: data for name, (data, _) in EXTREME_CASES.items()}
    run = subprocess.run(
        [sys.executable, "-c", _CHILD],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).resolve().parent.parent,
    )
    line = next((x for x in run.stdout.splitlines() if x.startswith("RESULTS")), None)
    assert line is not None, f"child failed (rc {run.returncode}): {run.stderr[-2000:]}"
    return json.loads(line[len("RESULTS") :])


@pytest.mark.parametrize(
    "name",
    [pytest.param(name) for name in EXTREME_CASES],
)
def test_extreme_but_valid_values_give_a_clean_error_or_a_scene(extreme_results, name):
    kind, detail = extreme_results[name]
    assert kind in ("scene", "error"), detail
    if kind == "error":
        assert "\n" not in detail and names_a_key(detail, EXTREME_CASES[name][0]), detail
