"""Generate the scene-file reference (docs/scene_reference.md) from the config dataclasses.

Every key, its type, unit, default, limits and documentation come from :mod:`warp_erosion.config`
(the ``param(...)`` metadata of each field), walked recursively from :class:`SceneConfig`, so the
reference cannot drift from the code::

    python -m warp_erosion.docs             # write docs/scene_reference.md
    python -m warp_erosion.docs --check     # exit 1 if the file on disk is out of date
    python -m warp_erosion.docs --output -  # print it

The key paths in the reference are those the error messages use (``[fluid].viscosity``,
``[fluid.block][0].radius``), so an error can be looked up here.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import types
import typing
from pathlib import Path
from typing import Any, Literal

from . import config as _config
from .config import SceneConfig

__all__ = ["DEFAULT_OUTPUT", "TableDoc", "KeyDoc", "collect_tables", "generate_scene_reference", "main"]

DEFAULT_OUTPUT = Path(__file__).resolve().parent.parent / "docs" / "scene_reference.md"
"""docs/scene_reference.md of the source tree this module lives in."""

_VEC3 = _config.Vec3


@dataclasses.dataclass(frozen=True)
class KeyDoc:
    """One key of a table, rendered to Markdown cell text."""

    name: str
    type: str
    default: str
    unit: str
    allowed: str
    doc: str


@dataclasses.dataclass(frozen=True)
class TableDoc:
    """One TOML table (``[fluid]``) or array of tables (``[[fluid.block]]``)."""

    path: str
    """Dotted table path without brackets: ``fluid.block``; "" for the top level."""
    array: bool
    """True for an array of tables (``[[solid]]``)."""
    cls: type
    keys: tuple[KeyDoc, ...]

    @property
    def header(self) -> str:
        if not self.path:
            return "top level"
        return f"[[{self.path}]]" if self.array else f"[{self.path}]"


# --------------------------------------------------------------------------------------------
# Types, defaults and limits as text
# --------------------------------------------------------------------------------------------


def _is_none(tp: Any) -> bool:
    return tp is type(None)


def _union_args(tp: Any) -> tuple[Any, ...] | None:
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return typing.get_args(tp)
    return None


def _table_item(tp: Any) -> type | None:
    """The dataclass of a ``list[Dataclass]`` field, else None."""
    if typing.get_origin(tp) is list:
        (item,) = typing.get_args(tp)
        if dataclasses.is_dataclass(item):
            return item
    return None


def _toml(value: Any) -> str:
    """A Python value as TOML text."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _type_text(tp: Any, path: str) -> str:
    """Type of a TOML value: "number", "[x, y, z] numbers", "string", ..."""
    if tp is float:
        return "number"
    if tp is int:
        return "integer"
    if tp is bool:
        return "boolean"
    if tp is str:
        return "string"
    if tp is _config.TriangleMesh:
        return "mesh object (Python only)"
    if tp == _VEC3 or typing.get_origin(tp) is tuple:
        n = len(typing.get_args(tp))
        return "[x, y, z]" if n == 3 else f"array of {n} numbers"
    origin = typing.get_origin(tp)
    if origin is Literal:
        kinds = {type(a) for a in typing.get_args(tp)}
        return "string" if kinds == {str} else "one of the values listed"
    args = _union_args(tp)
    if args is not None:
        options = [a for a in args if not _is_none(a)]
        # Inside a union, a Literal reads best as its values: number or "auto".
        text = " or ".join(
            " or ".join(_toml(c) for c in typing.get_args(a))
            if typing.get_origin(a) is Literal
            else _type_text(a, path)
            for a in options
        )
        return f"{text}, optional" if len(options) < len(args) else text
    item = _table_item(tp)
    if item is not None:
        return f"array of tables `[[{path}]]`"
    if typing.get_origin(tp) is list:
        return f"array of {_type_text(typing.get_args(tp)[0], path)}s"
    if dataclasses.is_dataclass(tp):
        return f"table `[{path}]`"
    raise TypeError(f"docs: no rendering for the config type {tp!r} at {path}")


def _choices(tp: Any) -> list[Any]:
    """Every Literal choice inside ``tp`` (through unions)."""
    if typing.get_origin(tp) is Literal:
        return list(typing.get_args(tp))
    if typing.get_origin(tp) is list and _table_item(tp) is None:
        return _choices(typing.get_args(tp)[0])
    args = _union_args(tp)
    if args is not None:
        return [c for a in args for c in _choices(a)]
    return []


def _has_numbers(tp: Any) -> bool:
    if tp in (float, int):
        return True
    args = _union_args(tp)
    return args is not None and any(_has_numbers(a) for a in args)


def _allowed_text(tp: Any, meta: dict) -> str:
    """Choices and numeric limits, as the converter checks them."""
    parts = []
    choices = _choices(tp)
    if choices:
        parts.append(", ".join(f"`{_toml(c)}`" for c in choices))
    if _has_numbers(tp):
        limits = []
        if meta.get("gt") is not None:
            limits.append(f"> {meta['gt']}")
        if meta.get("ge") is not None:
            limits.append(f"≥ {meta['ge']}")
        if meta.get("le") is not None:
            limits.append(f"≤ {meta['le']}")
        if limits:
            parts.append(" and ".join(limits))
    return "; ".join(parts)


def _default_text(f: dataclasses.Field, tp: Any, path: str) -> str:
    if f.default is not dataclasses.MISSING:
        return "none" if f.default is None else f"`{_toml(f.default)}`"
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        if _table_item(tp) is not None:
            return "none"
        if dataclasses.is_dataclass(tp):
            return f"see [`[{path}]`](#{path.replace('.', '-')})"
        return f"`{_toml(f.default_factory())}`"  # type: ignore[misc]
    return "required"


def _cell(text: str) -> str:
    """Markdown table cell: pipes escaped, one line."""
    return " ".join(str(text).split()).replace("|", "\\|")


# --------------------------------------------------------------------------------------------
# The walk
# --------------------------------------------------------------------------------------------


def collect_tables(cls: type = SceneConfig, path: str = "", array: bool = False) -> list[TableDoc]:
    """Every table of ``cls``, depth first, starting with ``cls`` itself."""
    hints = typing.get_type_hints(cls)
    keys = []
    children: list[TableDoc] = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        meta = dict(f.metadata)
        child_path = f"{path}.{f.name}" if path else f.name
        item = _table_item(tp)
        if item is not None:
            children.extend(collect_tables(item, child_path, array=True))
        elif dataclasses.is_dataclass(tp):
            children.extend(collect_tables(tp, child_path, array=False))
        if not meta.get("doc"):
            raise ValueError(f"docs: {cls.__name__}.{f.name} has no documentation (param(doc=...))")
        keys.append(
            KeyDoc(
                name=f.name,
                type=_type_text(tp, child_path),
                default=_default_text(f, tp, child_path),
                unit=meta.get("unit") or "",
                allowed=_allowed_text(tp, meta),
                doc=meta["doc"],
            )
        )
    return [TableDoc(path, array, cls, tuple(keys)), *children]


def _doc_of(cls: type) -> str:
    doc = (cls.__doc__ or "").strip()
    # The docstrings start with the table name in double backticks: "``[fluid]``: ..."
    head, sep, rest = doc.partition(":")
    if sep and head.startswith("``") and head.endswith("``"):
        doc = rest.strip()
    doc = " ".join(doc.split())
    return doc[:1].upper() + doc[1:]


def _anchor(table: TableDoc) -> str:
    return table.path.replace(".", "-") if table.path else "top-level"


def _derived(table: TableDoc) -> list[str]:
    """Read-only properties of the table's dataclass (derived values), with their docstrings."""
    lines = []
    for name, value in sorted(vars(table.cls).items()):
        if isinstance(value, property) and not name.startswith("_") and value.__doc__:
            lines.append(f"- `{name}` (derived, not a key): {' '.join(value.__doc__.split())}")
    return lines


# Rules that involve more than one key; warp_erosion/config/ (checks.py: TABLE_CHECKS and the checks across tables; load.py),
# model/size.py (check_scene_size), model/assembly.py (the overlap checks) and scene.py (the speed warnings)
# enforce them. Keep in step with those functions.
_CROSS_KEY_RULES = """\
- A scene needs at least one `[[fluid.block]]`.
- `[domain].upper` must exceed `[domain].lower` on every axis.
- A `shape = "box"` block needs `lower` and `upper`, with `upper` above `lower` on every axis;
  a `shape = "sphere"` block needs `center` and `radius`; a `shape = "mesh"` block needs `mesh`
  (a closed mesh, volume-sampled at `[fluid].spacing`). Every block's `scale` follows the rule
  for solids below; other keys of the other shapes are checked for type and range, then ignored.
- Fluid blocks may touch but not overlap (their particles would coincide and blow up).
- Every block must hold at least one particle at `[fluid].spacing`, and with walls
  (`[domain].walls` other than `"none"`) every particle must lie inside the domain. No block
  may start faster than `[simulation].max_speed`.
- Every `[[solid]]` needs a `mesh`; a uniform `scale` must be > 0 and no per-axis component
  may be 0 (a negative component mirrors the mesh). With walls, every sample must lie inside
  the domain, and sampling must give at least one sample. Volume sampling needs a closed,
  consistently wound mesh; edges shared by more than two triangles are fine.
- Mesh files in a scene file are found relative to the scene file's folder (absolute paths as
  they are); in a dict scene, relative to the working directory. A missing file is refused
  while loading.
- `name`, `[output].usd`, `[render].animation` and solid names (`name`, or the mesh's file name
  when empty) become file names inside the output directory: no `/` or `\\`, no `..`, no
  control characters, at most 100 characters. Solid names must be unique. `[output].usd` ends
  in .usdc, .usda or .usd; `[render].animation` in .gif (.mp4 with imageio).
- Every number must fit float32, and so must what the solver derives from several keys: c²,
  ρ0 c²/7 and c²/h (Tait), stiffness × ρ0 and stiffness/h (ideal gas), 1/fps and
  max_speed/fps, the viscous and surface-tension acceleration scales, erosion_rate × the
  largest shear stress × a frame, critical_stress + hardening × the domain's diagonal. The
  message names the key that makes the quantity large.
- An image has at most 8192 × 8192 pixels in all; an animation holds its frames (3 bytes a
  pixel) until the end, at most 4 GiB. `[render].eye` may not sit on the target or look
  straight along Y (the camera's up); `[render].light` must not be zero.
- All blocks and solids together may hold at most 1.2 × 10⁸ particles, estimated from their
  volumes before anything is sampled, and must fit the device's memory (the solver's bytes
  per particle, ~280 at `smoothing_ratio` = 2 without solids and ~348 with them, against the
  GPU's memory or the host's RAM).
- Loading warns (it does not refuse) when a block's speed, or the free-fall speed over the
  domain's height sqrt(2 g H), exceeds 0.3 of the sound speed.
- Fluid inside a solid mesh, or closer than 0.9 spacing to a solid sample, is removed; if
  nothing is left the scene is refused.
"""

_INTRO = """\
<!-- Generated by `python -m warp_erosion.docs` from warp_erosion/config/. Do not edit by
hand: change the field's param(...) there and regenerate; `python -m warp_erosion.docs --check`
(run by the tests) fails when this file is out of date. -->

# Scene file reference

A scene is a TOML file (or the same data as a Python dict, or the dataclasses of
`warp_erosion.config` built in code). Units are SI: metres, seconds, kilograms, pascals.
Unknown keys are refused with a "did you mean" and the list of valid keys; every wrong type or
out-of-range value is one error line naming the key as written here, e.g.
`[fluid].viscosity = -1.0: expected a value ≥ 0`. Entries of an array of tables are numbered
from 0 in messages (`[fluid.block][0].radius`); a single table given where an array of tables
is expected counts as an array of one.

Types: "number" accepts a TOML integer or float and must be finite (no `nan`, `inf`);
"[x, y, z]" is an array of three finite numbers; "optional" keys may be left out (their default
is none).
"""

_EXAMPLE = """\
## A minimal scene

Everything not given takes its default.

```toml
name = "splash"

[domain]
lower = [0.0, 0.0, 0.0]
upper = [0.4, 0.4, 0.4]

[fluid]
spacing = 0.02

[[fluid.block]]
lower = [0.0, 0.0, 0.0]
upper = [0.2, 0.3, 0.4]

[[solid]]
mesh = "sphere"
scale = 0.06
translation = [0.3, 0.06, 0.2]
erosion_rate = 5.0
```
"""


def generate_scene_reference() -> str:
    """The whole of docs/scene_reference.md as a string."""
    tables = collect_tables()
    out = [_INTRO, "## Tables\n"]
    for t in tables:
        label = f"`{t.header}`" if t.path else "Top level"
        out.append(f"- [{label}](#{_anchor(t)}): {_doc_of(t.cls)}")
    out.append("")
    for t in tables:
        out.append(f'<a id="{_anchor(t)}"></a>\n')
        out.append(f"## `{t.header}`\n" if t.path else "## Top level\n")
        out.append(_doc_of(t.cls) + "\n")
        out.append("| key | type | default | unit | allowed | description |")
        out.append("| --- | --- | --- | --- | --- | --- |")
        for k in t.keys:
            cells = (f"`{k.name}`", k.type, k.default, k.unit, k.allowed, k.doc)
            out.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        derived = _derived(t)
        if derived:
            out.append("")
            out.extend(derived)
        out.append("")
    out.append("## Rules across keys\n")
    out.append(_CROSS_KEY_RULES)
    out.append(_EXAMPLE)
    return "\n".join(out).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m warp_erosion.docs",
        description="Write docs/scene_reference.md from the scene-config dataclasses.",
    )
    parser.add_argument(
        "--output", default=str(DEFAULT_OUTPUT), help="file to write, or - for stdout (default: %(default)s)"
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if the file differs from what would be generated",
    )
    args = parser.parse_args(argv)
    text = generate_scene_reference()
    if args.output == "-":
        sys.stdout.write(text)
        return 0
    path = Path(args.output)
    if args.check:
        current = path.read_text(encoding="utf-8") if path.is_file() else None
        if current != text:
            why = "does not exist" if current is None else "is out of date"
            print(f"{path} {why}; run: python -m warp_erosion.docs", file=sys.stderr)
            return 1
        print(f"{path} is up to date")
        return 0
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
