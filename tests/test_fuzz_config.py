"""Random and sensible scenes: the loader gives a valid config or a one-line error naming the key.

Property tests (hypothesis) throw scene dicts and TOML texts at
:func:`warp_erosion.config.load_scene_config`, and the configs that validate at
:class:`warp_erosion.scene.Scene` (CPU, small sizes: a few thousand particles at most). The scenes
come from the schema-driven strategies of fuzz_scenes.py: sensible ones, the same broken (wrong
types, NaN/Inf, negative, zero, huge, unknown keys, nested garbage), random bytes and corrupted
TOML. Every outcome must be either a :class:`SceneError` / :class:`MeshError` whose message is one
line naming a key (``[fluid].spacing``, ``[solid][0].mesh``) or the file, or a valid scene; and a
scene reads the same from a TOML file as from its dict.

test_fuzz_refusals.py puts one forbidden value at one key and requires that key be named;
test_fuzz_regressions.py keeps the crashes this fuzzing found.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import tomllib
from typing import Any

import pytest
from fuzz_scenes import (
    FAST,
    GARBAGE,
    KEY_TEXT,
    REFUSED,
    SCENES,
    broken_scene,
    check_scene,
    load_or_error,
    sensible_scene,
)
from hypothesis import given
from hypothesis import strategies as st

from warp_erosion.config import SceneError, load_scene_config
from warp_erosion.mesh import resolve_mesh_source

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
    # Run from the file's folder, so that relative mesh paths name the same files both ways (a
    # file's resolve against its folder, a dict's against the working directory).
    folder = tmp_path_factory.mktemp("same")
    path = folder / "scene.toml"
    path.write_text(to_toml(data), encoding="utf-8")
    with contextlib.chdir(folder):
        try:
            from_dict = load_scene_config(data)
        except SceneError as error:
            with pytest.raises(SceneError) as from_file:
                load_scene_config(path)
            # The same refusal; a missing mesh's message states the resolution rule of each.
            assert str(from_file.value).split(": ")[0] == str(error).split(": ")[0]
            return
        from_file = load_scene_config(path)
        for spec in [b for b in from_dict.fluid.block if b.shape == "mesh"] + from_dict.solid:
            spec.mesh = resolve_mesh_source(spec.mesh, folder)  # what the file's config holds
    assert from_file == from_dict
