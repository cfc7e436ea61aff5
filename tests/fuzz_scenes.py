"""Scene strategies and the checks of a clean error, shared by the fuzz tests of the scene loader.

The scenes are drawn from the schema itself (the ``param(...)`` limits of every field, read
through :func:`warp_erosion.docs.collect_tables`), mostly in sensible ranges, then broken: wrong
types, NaN/Inf, negative, zero, huge, unknown keys, nested garbage. An acceptable outcome is a
valid scene or a :class:`SceneError` / :class:`MeshError` whose message is one line naming a key
(``[fluid].spacing``, ``[solid][0].mesh``) or the file: :func:`assert_clean_error`.

Used by test_fuzz_config.py (random and sensible scenes), test_fuzz_refusals.py (one forbidden
value at one key) and test_fuzz_regressions.py (the crashes fuzzing found); tests/ is on sys.path
as sph_harness.py is.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal

import numpy as np
from hypothesis import HealthCheck, event, settings
from hypothesis import strategies as st

from warp_erosion.config import SceneConfig, SceneError, load_scene_config
from warp_erosion.docs import collect_tables
from warp_erosion.mesh import BUILTIN_MESHES, MeshError, TriangleMesh
from warp_erosion.model import FLUID, INACTIVE, SOLID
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


def names_a_key(message: str, data: Any) -> bool:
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
    assert names_a_key(message, data), f"message names no key or file: {message!r}"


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
    assert 0 < len(p)
    active = p.phase != INACTIVE  # the spare slots of [simulation].capacity: massless, parked
    capacity = config.simulation.capacity
    if capacity:
        assert len(p) == max(capacity, int(active.sum()))
    elif not config.emitter:
        assert active.all()
    assert scene.fluid_particle_count > 0
    assert scene.fluid_particle_count + scene.solid_particle_count == active.sum() <= MAX_PARTICLES
    assert np.isfinite(p.positions).all() and np.isfinite(p.mass).all() and (p.mass[active] > 0).all()
    assert set(np.unique(p.phase[active])) <= {FLUID, SOLID} and (p.mass[~active] == 0).all()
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
# separately, in test_fuzz_regressions.py).
SAFE_TEXT = st.text(st.characters(blacklist_categories=("Cc", "Cs", "Zl", "Zp")), max_size=12)
# What a valid name (a file name inside the output folder) may be: printable, no separators.
NAME_TEXT = st.text(
    st.characters(whitelist_categories=("L", "N"), whitelist_characters="_- ."), min_size=1, max_size=12
).filter(lambda t: ".." not in t and t.strip("."))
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
    # Nothing below float32's range (refused: test_fuzz_refusals.py): here every value is valid.
    if meta.get("gt") is not None:
        return st.floats(max(lo, 1e-6), hi, allow_nan=False)
    return st.floats(lo, hi, allow_nan=False).map(_float32_range)


def _float32_range(x: float) -> float:
    """``x``, or 0 where float32 would flush it to zero."""
    return x if abs(x) > 1e-30 else 0.0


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
        return NAME_TEXT if meta.get("file_name") else SAFE_TEXT
    if tp is TriangleMesh:
        return st.nothing()  # TOML cannot hold one; the Python API's meshes are tested on their own
    if origin is Literal:
        return st.sampled_from(typing.get_args(tp))
    if origin is tuple:
        return st.tuples(*[st.floats(-10, 10).map(_float32_range)] * len(typing.get_args(tp))).map(list)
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
# EXTREME_CASES (test_fuzz_regressions.py), and the loader-only tests break these keys too.
GEOMETRY = {
    "fluid": {"spacing", "smoothing_ratio", "rest_density", "block"},
    "fluid.block": {"lower", "upper", "center", "radius", "mesh", "scale"},
    "solid": {"scale", "spacing"},
}


@st.composite
def box_block(draw, upper) -> dict:
    """Mostly inside the domain and a few spacings wide; sometimes empty, flat or sticking out."""
    inside = draw(st.integers(0, 5)) != 3  # (hypothesis favours the ends of a range)
    size = [
        draw(st.floats(0.04, 0.15) if inside else st.floats(0.0, 0.15).map(_float32_range)) for _ in range(3)
    ]
    lower = [
        draw(
            st.floats(0.0, max(0.0, u - s)).map(_float32_range)
            if inside
            else st.floats(-0.02, u).map(_float32_range)
        )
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
    center = [
        draw(st.floats(min(radius, u / 2), max(u - radius, u / 2)) | st.floats(0.0, u).map(_float32_range))
        for u in upper
    ]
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
        "translation": [
            draw(st.floats(0.3 * u, 0.7 * u) | st.floats(0.0, u).map(_float32_range)) for u in upper
        ],
        "name": draw(st.just(f"solid{index}") | st.sampled_from(["", "a"])),
    }
    uniform = st.floats(0.02, 0.06)
    axis = st.floats(0.02, 0.06).flatmap(lambda s: st.sampled_from([s, s, -s]))
    solid["scale"] = draw(st.one_of(uniform, st.lists(axis, min_size=3, max_size=3)))
    optional = {
        "rotation": st.lists(st.floats(-360, 360).map(_float32_range), min_size=3, max_size=3),
        "sampling": st.sampled_from(["volume", "surface"]),
        "spacing": st.floats(0.015, 0.05),
        "erosion_rate": st.floats(0, 10).map(_float32_range),
        "critical_stress": st.floats(0, 1).map(_float32_range),
        "hardening": st.floats(0, 10).map(_float32_range),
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
    if "rest_density" in fluid:  # tiny densities: test_fuzz_regressions.py (float32 mass underflow)
        fluid["rest_density"] = draw(st.floats(1.0, 3000.0))
    fluid["smoothing_ratio"] = draw(st.floats(1.0, 3.0))
    shapes = st.one_of(box_block(upper), sphere_block(upper), mesh_block(upper))
    blocks = draw(st.lists(shapes, min_size=1, max_size=2))
    # Mostly the list; sometimes one bare table (an array of one) or none at all.
    fluid["block"] = [blocks, blocks, blocks[0], [], blocks, blocks][draw(st.integers(0, 5))]
    data: dict[str, Any] = {"domain": domain, "fluid": fluid}
    for path in ("simulation", "output", "render", "erosion"):
        if draw(st.booleans()):
            data[path] = draw(generic_table(path))
    solids = [draw(solid_table(upper, k)) for k in range(draw(st.integers(0, 2)))]
    if solids:
        data["solid"] = solids
    if draw(st.booleans()):
        data["name"] = draw(NAME_TEXT)
    # The file names of outputs end as their writers require.
    for table, key, suffix in (("output", "usd", ".usdc"), ("render", "animation", ".gif")):
        if data.get(table, {}).get(key):
            data[table][key] += suffix
    return data


def _tables_of(data: dict) -> list[tuple[str, dict]]:
    """(path, table dict) of every table in a scene dict, the top level as ""."""
    out = [("", data)]
    for key in ("simulation", "domain", "fluid", "erosion", "output", "render"):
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
# nested. Valid-but-extreme numbers (1e-300, 1e300) are in EXTREME_CASES (test_fuzz_regressions.py).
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

# Small valid pieces of the fixed cases: one fluid box, and a scene with one solid beside it.
BLOCK = {"block": [{"lower": [0.0, 0.0, 0.0], "upper": [0.1, 0.1, 0.1]}]}


def with_solid(**solid) -> dict:
    return {"fluid": BLOCK, "solid": [{"mesh": "sphere", "scale": 0.05, "translation": [0.5] * 3, **solid}]}
