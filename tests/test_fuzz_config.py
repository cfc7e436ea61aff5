"""Malformed and random scenes: the loader answers with one clear line or a valid scene, nothing else.

Property tests (hypothesis) throw scene dicts and TOML texts at
:func:`warp_erosion.config.load_scene_config`, and the configs that validate at
:class:`warp_erosion.scene.Scene` (CPU, small sizes: a few thousand particles at most). The
scenes are drawn from the schema itself (the ``param(...)`` limits of every field), mostly in
sensible ranges, then broken: wrong types, NaN/Inf, negative, zero, huge, unknown keys, nested
garbage, random bytes. Every outcome must be either a :class:`SceneError` / :class:`MeshError`
whose message is one line naming a key (``[fluid].spacing``, ``[solid][0].mesh``) or the file,
or a valid scene.

Inputs that make Scene allocate without bound (a tiny spacing, a huge block) run in a child
process under a 4 GiB address-space limit, so a bug there fails fast instead of swapping the
machine. The crashes this fuzzing found (13 of them, all fixed) are kept below as regression
tests, each with the bug it found.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import subprocess
import sys
import textwrap
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from warp_erosion.config import SceneConfig, SceneError, load_scene_config
from warp_erosion.docs import collect_tables
from warp_erosion.mesh import BUILTIN_MESHES, MeshError
from warp_erosion.model import FLUID, SOLID
from warp_erosion.scene import Scene

# No example database (the runs leave nothing behind in the work tree) and derandomized: CI
# runs the same examples every time, so a new finding shows up here, not as a flaky CI run.
FAST = settings(max_examples=300, deadline=None, database=None, derandomize=True)
SCENES = settings(
    max_examples=120,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)

TABLES = {t.path: t for t in collect_tables() if t.path}  # "fluid", "fluid.block", "solid", ...
TOP_KEYS = [f.name for f in dataclasses.fields(SceneConfig)]
MAX_PARTICLES = 5000

# --------------------------------------------------------------------------------------------
# What an acceptable error looks like
# --------------------------------------------------------------------------------------------


def _names_a_key(message: str, data: Any) -> bool:
    """The message starts with a key path: ``[table]...`` of a real table, or a top-level key."""
    match = re.match(r"\[([^\]]+)\]", message)
    if match:
        return match.group(1) in TABLES
    keys = list(TOP_KEYS) + ([str(k) for k in data] if isinstance(data, dict) else [])
    # A key with line breaks or other unprintable characters is named by its repr().
    keys += [repr(k) for k in data] if isinstance(data, dict) else []
    return any(message.startswith(f"{k}:") or message.startswith(f"{k} =") for k in keys)


def assert_clean_error(error: Exception, data: Any = None, path: Path | None = None) -> None:
    message = str(error)
    assert message.strip(), f"empty message from {type(error).__name__}"
    assert "\n" not in message and "\r" not in message, f"message spans lines: {message!r}"
    if path is not None and str(path) in message:
        return
    assert _names_a_key(message, data), f"message names no key or file: {message!r}"


def load_or_error(source: Any, data: Any = None, path: Path | None = None) -> SceneConfig | None:
    """The config, or None after checking the SceneError; anything else propagates (a bug)."""
    try:
        config = load_scene_config(source)
    except SceneError as error:
        if data is None and path is not None:
            try:  # the keys of the file, to recognise an unknown top-level key in the message
                data = tomllib.loads(path.read_text(encoding="utf-8"))
            except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError):
                pass
        assert_clean_error(error, data, path)
        event(f"SceneError {str(error).split(':')[0][:20]}")
        return None
    assert isinstance(config, SceneConfig)
    event("valid config")
    return config


def check_scene(config: SceneConfig, data: Any) -> Scene | None:
    """Scene(config) on the CPU: a clean error or a consistent scene."""
    try:
        scene = Scene(config, device="cpu")
    except (SceneError, MeshError) as error:
        assert_clean_error(error, data)
        event(f"Scene refused: {str(error)[:45]}")
        return None
    event("Scene built")
    p = scene.particles
    assert 0 < len(p) <= MAX_PARTICLES
    assert scene.fluid_particle_count > 0
    assert scene.fluid_particle_count + scene.solid_particle_count == len(p)
    assert np.isfinite(p.positions).all() and np.isfinite(p.mass).all() and (p.mass > 0).all()
    assert set(np.unique(p.phase)) <= {FLUID, SOLID}
    if config.domain.walls != "none":
        lo, hi = np.asarray(config.domain.lower), np.asarray(config.domain.upper)
        assert ((p.positions >= lo - 1e-5) & (p.positions <= hi + 1e-5)).all()
    for obj in scene.solids:
        assert np.all(p.phase[obj.first : obj.first + obj.count] == SOLID)
    return scene


# --------------------------------------------------------------------------------------------
# Strategies, driven by the schema
# --------------------------------------------------------------------------------------------

# Text without line breaks or other control characters (line breaks in messages are pinned
# separately below, as a known bug).
SAFE_TEXT = st.text(st.characters(blacklist_categories=("Cc", "Cs", "Zl", "Zp")), max_size=12)
KEY_TEXT = st.one_of(
    st.sampled_from(
        [*TOP_KEYS, *(k.name for t in TABLES.values() for k in t.keys), "viscosty", "blocks", "Fluid"]
    ),
    SAFE_TEXT,
)

ODD_FLOATS = st.sampled_from(
    [math.nan, math.inf, -math.inf, -0.0, 0.0, -1.0, 1e-300, 5e-324, 1e300, -1e300, 1.7976931348623157e308]
)
ODD_INTS = st.sampled_from([0, -1, 2**31, 2**63 - 1, -(2**63), 10**30])
WORDS = st.sampled_from(
    ["auto", "box", "sphere", "tait", "ideal_gas", "floor", "none", "volume", "bunny", ""]
)

SCALAR_GARBAGE = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    ODD_INTS,
    st.floats(),  # NaN and ±Inf included
    ODD_FLOATS,
    WORDS,
    SAFE_TEXT,
    st.lists(st.floats(), max_size=4),
    st.lists(st.integers(-3, 3), min_size=3, max_size=3),
    st.lists(WORDS, min_size=3, max_size=3),
)
GARBAGE = st.recursive(
    SCALAR_GARBAGE,
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(KEY_TEXT, inner, max_size=3)),
    max_leaves=8,
)


def _limits_float(meta: dict, low: float = 0.0, high: float = 10.0) -> st.SearchStrategy[float]:
    lo = max(low, meta["gt"] if meta.get("gt") is not None else meta.get("ge") or low)
    hi = min(high, meta["le"]) if meta.get("le") is not None else high
    return st.floats(lo, hi, exclude_min=meta.get("gt") is not None, allow_nan=False)


def value_for(tp: Any, meta: dict) -> st.SearchStrategy:
    """A valid value of a config type within its limits, in a modest range."""
    origin = typing.get_origin(tp)
    if tp is bool:
        return st.booleans()
    if tp is int:
        lo = (meta["gt"] + 1) if meta.get("gt") is not None else (meta.get("ge") or 0)
        return st.integers(lo, lo + 100)
    if tp is float:
        return _limits_float(meta)
    if tp is str:
        return SAFE_TEXT
    if origin is Literal:
        return st.sampled_from(typing.get_args(tp))
    if origin is tuple:
        return st.tuples(*[st.floats(-10, 10)] * len(typing.get_args(tp))).map(list)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(tp) if a is not type(None)]
        return st.one_of([value_for(a, meta) for a in options])
    raise NotImplementedError(tp)


def generic_table(path: str) -> st.SearchStrategy[dict]:
    """A random subset of the scalar keys of a table, each valid."""
    table = TABLES[path]
    hints = typing.get_type_hints(table.cls)
    fields = {f.name: f for f in dataclasses.fields(table.cls)}
    scalar = {
        name: value_for(hints[name], dict(f.metadata))
        for name, f in fields.items()
        if not dataclasses.is_dataclass(hints[name]) and typing.get_origin(hints[name]) is not list
    }
    return st.fixed_dictionaries({}, optional=scalar)


MESHES = st.sampled_from(BUILTIN_MESHES) | st.sampled_from(["Bunny", "sphre", "missing.obj", "x.usd:/a", ""])

# Keys that set how many particles a scene makes. broken_scene(geometry_too=False) leaves them
# alone, so that the scenes it hands to Scene stay small (a deleted scale is a 1 m solid of ~1e5
# samples; a random valid radius up to 10 m is 1e9 lattice points). Extreme sizes are pinned in
# EXTREME_CASES, and the loader-only tests break these keys too.
GEOMETRY = {
    "fluid": {"spacing", "smoothing_ratio", "rest_density", "block"},
    "fluid.block": {"lower", "upper", "center", "radius", "mesh", "scale"},
    "solid": {"scale", "spacing"},
}


@st.composite
def box_block(draw, upper) -> dict:
    """Mostly inside the domain and a few spacings wide; sometimes empty, flat or sticking out."""
    inside = draw(st.integers(0, 5)) != 3  # (hypothesis favours the ends of a range)
    size = [draw(st.floats(0.04, 0.15) if inside else st.floats(0.0, 0.15)) for _ in range(3)]
    lower = [
        draw(st.floats(0.0, max(0.0, u - s)) if inside else st.floats(-0.02, u))
        for u, s in zip(upper, size, strict=True)
    ]
    block = {"lower": lower, "upper": [lo + s for lo, s in zip(lower, size, strict=True)]}
    if draw(st.booleans()):
        block["shape"] = "box"
    if draw(st.booleans()):
        block["velocity"] = draw(value_for(tuple[float, float, float], {}))
    return block


@st.composite
def sphere_block(draw, upper) -> dict:
    radius = draw(st.floats(0.005, 0.08))
    center = [draw(st.floats(min(radius, u / 2), max(u - radius, u / 2)) | st.floats(0.0, u)) for u in upper]
    return {"shape": "sphere", "center": center, "radius": radius}


@st.composite
def mesh_block(draw, upper) -> dict:
    """A built-in mesh filled with fluid (shape = "mesh"), a few centimetres across."""
    return {
        "shape": "mesh",
        "mesh": draw(MESHES),
        "scale": draw(st.floats(0.03, 0.06)),
        "translation": [draw(st.floats(0.3 * u, 0.7 * u)) for u in upper],
    }


@st.composite
def solid_table(draw, upper, index: int = 0) -> dict:
    solid = {
        "mesh": draw(st.sampled_from(BUILTIN_MESHES) | MESHES),
        "translation": [draw(st.floats(0.3 * u, 0.7 * u) | st.floats(0.0, u)) for u in upper],
        "name": draw(st.just(f"solid{index}") | st.sampled_from(["", "a"])),
    }
    uniform = st.floats(0.02, 0.06)
    axis = st.floats(0.02, 0.06).flatmap(lambda s: st.sampled_from([s, s, -s]))
    solid["scale"] = draw(st.one_of(uniform, st.lists(axis, min_size=3, max_size=3)))
    optional = {
        "rotation": st.lists(st.floats(-360, 360), min_size=3, max_size=3),
        "sampling": st.sampled_from(["volume", "surface"]),
        "spacing": st.floats(0.015, 0.05),
        "erosion_rate": st.floats(0, 10),
        "critical_stress": st.floats(0, 1),
        "hardening": st.floats(0, 10),
        "seed": st.integers(0, 2**40),
    }
    for key, strategy in optional.items():
        if draw(st.booleans()):
            solid[key] = draw(strategy)
    return solid


@st.composite
def sensible_scene(draw) -> dict:
    """A scene dict that mostly validates: small domain, coarse spacing, few blocks and solids."""
    upper = [draw(st.floats(0.15, 0.3) | st.floats(0.1, 0.3)) for _ in range(3)]
    domain = draw(generic_table("domain"))
    domain.update(lower=[0.0, 0.0, 0.0], upper=upper)
    fluid = draw(generic_table("fluid"))
    fluid["spacing"] = draw(st.floats(0.02, 0.05))
    if "rest_density" in fluid:  # tiny densities are pinned below (float32 mass underflow)
        fluid["rest_density"] = draw(st.floats(1.0, 3000.0))
    fluid["smoothing_ratio"] = draw(st.floats(1.0, 3.0))
    shapes = st.one_of(box_block(upper), sphere_block(upper), mesh_block(upper))
    blocks = draw(st.lists(shapes, min_size=1, max_size=2))
    # Mostly the list; sometimes one bare table (an array of one) or none at all.
    fluid["block"] = [blocks, blocks, blocks[0], [], blocks, blocks][draw(st.integers(0, 5))]
    data: dict[str, Any] = {"domain": domain, "fluid": fluid}
    for path in ("simulation", "output", "render"):
        if draw(st.booleans()):
            data[path] = draw(generic_table(path))
    solids = [draw(solid_table(upper, k)) for k in range(draw(st.integers(0, 2)))]
    if solids:
        data["solid"] = solids
    if draw(st.booleans()):
        data["name"] = draw(SAFE_TEXT)
    return data


def _tables_of(data: dict) -> list[tuple[str, dict]]:
    """(path, table dict) of every table in a scene dict, the top level as ""."""
    out = [("", data)]
    for key in ("simulation", "domain", "fluid", "output", "render"):
        if isinstance(data.get(key), dict):
            out.append((key, data[key]))
    fluid = data.get("fluid")
    if isinstance(fluid, dict) and isinstance(fluid.get("block"), list):
        out += [("fluid.block", b) for b in fluid["block"] if isinstance(b, dict)]
    if isinstance(data.get("solid"), list):
        out += [("solid", s) for s in data["solid"] if isinstance(s, dict)]
    return out


def _valid_keys(path: str) -> list[str]:
    return TOP_KEYS if not path else [k.name for k in TABLES[path].keys]


def _valid_value(path: str, key: str) -> st.SearchStrategy:
    """Any valid value of a scalar key, within its limits (tables: nothing)."""
    cls = TABLES[path].cls if path else SceneConfig
    tp = typing.get_type_hints(cls)[key]
    if dataclasses.is_dataclass(tp) or typing.get_origin(tp) is list:
        return st.nothing()
    meta = dict(next(f for f in dataclasses.fields(cls) if f.name == key).metadata)
    return value_for(tp, meta)


ACTIONS = ("garbage", "garbage", "valid", "delete", "unknown", "retype_table")


@st.composite
def broken_scene(
    draw, garbage: st.SearchStrategy = GARBAGE, geometry_too: bool = True, actions: tuple = ACTIONS
) -> dict:
    """A sensible scene with one to three changes: a key set to garbage or to another valid
    value, a key deleted, an unknown key added, or a whole table replaced by garbage."""
    data = draw(sensible_scene())
    for _ in range(draw(st.integers(1, 3))):
        path, table = draw(st.sampled_from(_tables_of(data)))
        action = draw(st.sampled_from(actions))
        keys = [k for k in _valid_keys(path) if geometry_too or k not in GEOMETRY.get(path, ())]
        key = draw(st.sampled_from(keys))
        if action == "garbage":
            table[key] = draw(garbage)
        elif action == "valid":
            table[key] = draw(_valid_value(path, key) | garbage)
        elif action == "delete":
            table.pop(key, None)
        elif action == "unknown":
            table[draw(KEY_TEXT)] = draw(garbage)
        elif path:  # the table this one belongs to, replaced by garbage
            data[path.split(".")[0]] = draw(garbage)
    return data


# Garbage that a loader must refuse for any numeric key: wrong types, NaN/Inf, negative, zero,
# nested. Valid-but-extreme numbers (1e-300, 1e300) are in EXTREME_CASES below.
REFUSED = st.one_of(
    st.none(),
    st.booleans(),
    st.sampled_from([math.nan, math.inf, -math.inf, -1.0, -1e300, 0.0, -5]),
    WORDS,
    SAFE_TEXT,
    st.lists(st.floats(), max_size=2),
    st.dictionaries(KEY_TEXT, SCALAR_GARBAGE, max_size=2),
    st.lists(st.dictionaries(KEY_TEXT, SCALAR_GARBAGE, max_size=2), max_size=2),
)

# --------------------------------------------------------------------------------------------
# A small TOML writer (the standard library reads TOML but does not write it)
# --------------------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key, ensure_ascii=False)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return {math.inf: "inf", -math.inf: "-inf"}.get(value, "nan" if math.isnan(value) else repr(value))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if value is None:
        return '""'  # TOML has no null
    raise TypeError(value)


def to_toml(data: dict) -> str:
    """Scalars and inline values first, then tables, then arrays of tables (one level deep)."""
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            tables.extend((key, v, True) for v in value)  # type: ignore[misc]
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for entry in tables:
        key, table = entry[0], entry[1]
        header = f"[[{_toml_key(key)}]]" if len(entry) == 3 else f"[{_toml_key(key)}]"
        lines.append("")
        lines.append(header)
        for k, v in table.items():
            lines.append(f"{_toml_key(str(k))} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def test_toml_writer_round_trips_a_scene():
    data = {
        "name": "x",
        "fluid": {"spacing": 0.02, "block": [{"lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1]}]},
        "solid": [{"mesh": "sphere", "scale": 0.05}],
    }
    assert tomllib.loads(to_toml(data)) == data


# --------------------------------------------------------------------------------------------
# Property tests
# --------------------------------------------------------------------------------------------


@FAST
@given(st.dictionaries(KEY_TEXT, GARBAGE, max_size=6))
def test_random_dicts_give_a_clean_error_or_a_config(data):
    load_or_error(data, data)


@FAST
@given(broken_scene())
def test_broken_scene_dicts_give_a_clean_error_or_a_config(data):
    load_or_error(data, data)


@SCENES
@given(sensible_scene())
def test_sensible_scenes_build_or_fail_with_one_line(data):
    config = load_or_error(data, data)
    if config is not None:
        check_scene(config, data)


@SCENES
@given(
    broken_scene(
        garbage=REFUSED, geometry_too=False, actions=("valid", "valid", "garbage", "delete", "unknown")
    )
)
def test_broken_scenes_never_crash_the_scene_builder(data):
    config = load_or_error(data, data)
    if config is not None:
        check_scene(config, data)


@FAST
@given(st.binary(max_size=300))
def test_random_bytes_as_a_scene_file(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("bytes") / "scene.toml"
    path.write_bytes(raw)
    load_or_error(path, path=path)


@st.composite
def corrupted_toml(draw) -> str:
    text = to_toml(draw(broken_scene()) if draw(st.booleans()) else draw(sensible_scene()))
    for _ in range(draw(st.integers(0, 3))):
        where = draw(st.integers(0, len(text)))
        edit = draw(st.sampled_from(["insert", "delete", "truncate"]))
        if edit == "insert":
            piece = draw(st.sampled_from(["[", "]", "=", '"', "\n", "#", ",", "{", "[[", "e", "0", ".", "x"]))
            text = text[:where] + piece + text[where:]
        elif edit == "delete":
            text = text[:where] + text[where + 1 :]
        else:
            text = text[:where]
    return text


@FAST
@given(corrupted_toml())
def test_corrupted_toml_files_give_a_clean_error_or_a_config(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("toml") / "scene.toml"
    path.write_text(text, encoding="utf-8")
    load_or_error(path, path=path)


@SCENES
@given(sensible_scene())
def test_sensible_scenes_read_the_same_from_toml_and_from_a_dict(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("same") / "scene.toml"
    path.write_text(to_toml(data), encoding="utf-8")
    try:
        from_dict = load_scene_config(data)
    except SceneError as error:
        with pytest.raises(SceneError) as from_file:
            load_scene_config(path)
        assert str(from_file.value) == str(error)
        return
    assert load_scene_config(path) == from_dict


# --------------------------------------------------------------------------------------------
# Fixed cases: files and paths
# --------------------------------------------------------------------------------------------

BLOCK = {"block": [{"lower": [0.0, 0.0, 0.0], "upper": [0.1, 0.1, 0.1]}]}


def _with_solid(**solid) -> dict:
    return {"fluid": BLOCK, "solid": [{"mesh": "sphere", "scale": 0.05, "translation": [0.5] * 3, **solid}]}


def test_missing_file_and_directory_name_the_path(tmp_path):
    for source in (tmp_path / "nope.toml", tmp_path):
        with pytest.raises(SceneError) as info:
            load_scene_config(source)
        assert_clean_error(info.value, path=source)


def test_invalid_utf8_names_the_file(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "café"'.encode("latin-1"))
    with pytest.raises(SceneError, match="not a UTF-8 text file") as info:
        load_scene_config(path)
    assert_clean_error(info.value, path=path)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".off", ".glb"])
def test_garbage_mesh_files_give_a_clean_error(tmp_path, suffix):
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(b"\x00\x01 not a mesh\nv 1 2\nf 1 2 3 4\n\xff")
    config = load_scene_config(_with_solid(mesh=str(path)))
    with pytest.raises(SceneError) as info:
        Scene(config, device="cpu")
    assert_clean_error(info.value)
    assert str(path) in str(info.value)


def test_null_byte_in_a_mesh_name_is_a_clean_error():
    config = load_scene_config(_with_solid(mesh="a\x00b"))
    with pytest.raises(SceneError) as info:
        Scene(config, device="cpu")
    assert_clean_error(info.value)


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
    "mesh name": _with_solid(mesh="bun\nny"),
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
        Scene(load_scene_config(_with_solid(mesh=str(path))), device="cpu")
    assert_clean_error(info.value)


@pytest.mark.parametrize("where", ["scene file", "solid mesh", "mesh block"])
def test_overlong_file_names_are_clean_errors(where):
    name = "x" * 5000 + (".toml" if where == "scene file" else ".obj")
    with pytest.raises(SceneError):
        if where == "scene file":
            load_scene_config(name)
        elif where == "solid mesh":
            Scene(load_scene_config(_with_solid(mesh=name)), device="cpu")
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
        _with_solid(sampling="surface", spacing=1e-5, scale=0.1),
        "sampling.sample_surface accepts up to 2^31-1 samples; 1.2e9 of them fail in Warp's "
        "allocator (RuntimeError: Failed to allocate ... bytes), which Scene does not catch",
    ),
    "volume lattice of 1.5e9 nodes": (
        _with_solid(spacing=1.7467e-4, scale=0.1),
        "sampling.sample_volume_points allows up to 2^31-1 lattice nodes, an int32 index bound "
        "rather than a memory or time bound: 1.5e9 nodes need 12 GB of flags and offsets "
        "(RuntimeError: Failed to allocate, under a 4 GiB limit) and hours of winding-number "
        "queries on a CPU",
    ),
    "lattice over the node limit": (_with_solid(spacing=1e-5, scale=0.1), None),
    "huge solid scale": (_with_solid(scale=1e300), None),
    "tiny sphere radius": (
        {"fluid": {"block": [{"shape": "sphere", "center": [0.5] * 3, "radius": 1e-300}]}},
        None,
    ),
    "huge block velocity": ({"fluid": {"block": [{**BLOCK["block"][0], "velocity": [1e308, 0, 0]}]}}, None),
    "huge rotation": (_with_solid(rotation=[1e300, -1e300, 7.0]), None),
    "far translation, no walls": (
        {**_with_solid(mesh="box", translation=[1e30, 0, 0]), "domain": {"walls": "none"}},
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
        assert "\n" not in detail and _names_a_key(detail, EXTREME_CASES[name][0]), detail
