"""Scene overrides from the command line: ``--set fluid.spacing=0.02 --set solid.0.erosion_rate=2``.

An override names a scene key by its dotted path (a number picks an entry of an array of tables:
``solid.0`` is the first ``[[solid]]``, ``fluid.block.1`` the second ``[[fluid.block]]``) and
gives a TOML value (``0.02``, ``true``, ``"bunny"``, ``[0, 1, 0]``; a word that is no TOML value
is taken as a string, so ``--set render.color_by=speed`` needs no quotes). The overrides are
written into the scene's dict and the dict is validated as a scene file is, by
:func:`~warp_erosion.config.load_scene_config`: an unknown key or a bad value is refused with the
loader's own message, prefixed by the override that caused it.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .config import SceneConfig, SceneError, config_to_dict, load_scene_config

__all__ = ["Override", "apply_overrides", "parse_override"]


@dataclass(frozen=True)
class Override:
    """One ``key=value`` of ``--set``: the dotted key split into its parts, and the value."""

    text: str
    """As given on the command line (messages quote it; escaped if it holds a control character)."""
    path: tuple[str | int, ...]
    value: Any


def parse_override(text: str) -> Override:
    """``"fluid.block.0.velocity=[1, 0, 0]"`` → the key's parts and the TOML value.

    Raises:
        SceneError: no ``=``, or an empty part in the key (``fluid..spacing``).
    """
    shown = text if text.isprintable() else repr(text)
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SceneError(f"--set {shown}: expected key=value, e.g. --set fluid.spacing=0.02")
    parts = key.split(".")
    if any(not p.strip() for p in parts):
        raise SceneError(f"--set {shown}: empty part in the key {key!r}")
    path = tuple(int(p) if p.isascii() and p.isdigit() else p.strip() for p in parts)
    return Override(shown, path, _toml_value(raw.strip()))


def _toml_value(raw: str) -> Any:
    """``raw`` read as a TOML value; a bare word that is not one (``speed``) stays a string."""
    try:
        table = tomllib.loads(f"value = {raw}")
    except tomllib.TOMLDecodeError:
        return raw
    # "1\nother = 2" would smuggle in a second key: such a value is taken as a string too.
    return table["value"] if len(table) == 1 else raw


def _set(data: dict, override: Override) -> None:
    """Write one override into ``data`` (tables on the way are made if missing)."""
    node: Any = data
    where = ""
    *parents, last = override.path
    for part in parents:
        node = _child(node, part, where, override, make=True)
        where = f"{where}.{part}" if where else str(part)
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            _child(node, last, where, override, make=False)  # raises, naming what is there
        node[last] = override.value
    elif isinstance(node, dict):
        node[last] = override.value
    else:
        raise SceneError(f"--set {override.text}: {where} is {_kind(node)}, not a table")


def _child(node: Any, part: str | int, where: str, override: Override, *, make: bool) -> Any:
    if isinstance(part, int):
        if not isinstance(node, list):
            raise SceneError(f"--set {override.text}: {where} is {_kind(node)}, not an array of tables")
        if part >= len(node):
            raise SceneError(
                f"--set {override.text}: {where} has {len(node)} entries, so index {part} does not "
                f"exist (entries are numbered from 0)"
            )
        return node[part]
    if not isinstance(node, dict):
        raise SceneError(f"--set {override.text}: {where} is {_kind(node)}, not a table")
    if part not in node and make:
        node[part] = {}
    return node[part]


def _kind(value: Any) -> str:
    if isinstance(value, list):
        return f"an array of {len(value)} entries"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    return type(value).__name__


def apply_overrides(config: SceneConfig, overrides: Sequence[str | Override]) -> SceneConfig:
    """``config`` with the overrides applied in order, validated as a scene file is.

    Raises:
        SceneError: a malformed override, a key path that does not fit the scene, or a result
            the loader refuses; one line naming the override (the first one whose addition makes
            the scene invalid) and the loader's reason.
    """
    parsed = [o if isinstance(o, Override) else parse_override(o) for o in overrides]
    if not parsed:
        return config
    base = config_to_dict(config)
    data = copy.deepcopy(base)
    for o in parsed:
        _set(data, o)
    try:
        return load_scene_config(data)
    except SceneError as exc:
        raise SceneError(f"--set {_culprit(base, parsed).text}: {exc}") from None


def _culprit(base: dict, parsed: list[Override]) -> Override:
    """The first override whose addition (to the ones before it) the loader refuses; the last
    one if only the whole set is refused."""
    data = copy.deepcopy(base)
    for o in parsed:
        _set(data, o)
        try:
            load_scene_config(copy.deepcopy(data))
        except SceneError:
            return o
    return parsed[-1]
