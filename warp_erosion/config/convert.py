"""One generic converter between TOML tables and the schema's dataclasses, both ways.

:func:`from_dict` walks a dataclass's type hints (scikit-build-core's settings reader is the
model): it rejects unknown keys with the full key path and a "did you mean", and every wrong type
or out-of-range value gives one line naming the key, the value and what was expected. The limits
come from each field's :func:`~.schema.param` metadata, and once a table is built its check from
:data:`~.checks.TABLE_CHECKS` runs. :func:`config_to_dict` goes back, so that a config built in
code can be checked exactly as a file is.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
import types
import typing
from typing import Any, Literal

from ..mesh import MeshError, TriangleMesh, as_triangle_mesh
from .checks import TABLE_CHECKS, SceneError, check_file_name, fits_float32, format_value

__all__ = ["config_to_dict", "from_dict"]


def _key_name(key: Any) -> str:
    # Empty, blank-edged or unprintable keys are shown quoted, so the message still names them.
    plain = isinstance(key, str) and key and key.isprintable() and key.strip() == key
    return key if plain else repr(key)


def _limits_text(meta: dict | None) -> str:
    """ "> 0", "≥ 0 and ≤ 1": a field's numeric limits, as messages and the reference show them."""
    meta = meta or {}
    parts = [
        f"{op} {meta[k]}" for k, op in (("gt", ">"), ("ge", "≥"), ("le", "≤")) if meta.get(k) is not None
    ]
    return " and ".join(parts)


def _type_name(tp: Any, meta: dict | None = None) -> str:
    """What a value of ``tp`` must be, in words; numbers carry their limits (``a number > 0``)."""
    origin = typing.get_origin(tp)
    if tp in (float, int):
        limits = _limits_text(meta)
        return ("a number" if tp is float else "an integer") + (f" {limits}" if limits else "")
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if tp is TriangleMesh:
        return "a TriangleMesh or trimesh.Trimesh"
    if origin is Literal:
        choices = typing.get_args(tp)
        return (
            format_value(choices[0])
            if len(choices) == 1
            else "one of " + ", ".join(format_value(a) for a in choices)
        )
    if origin is tuple:
        return f"a list of {len(typing.get_args(tp))} numbers"
    if origin is list:
        (item,) = typing.get_args(tp)
        return "a list of tables" if dataclasses.is_dataclass(item) else f"a list of {_type_name(item)}"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a, meta) for a in typing.get_args(tp) if a is not type(None))
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _to_float(value: int | float) -> float:
    """``float(value)``, with an integer beyond float64 (TOML integers have no bound here) as ±inf
    rather than an ``OverflowError``; the float32 check refuses it."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _float32_error(path: str, value: Any) -> SceneError:
    what = "numbers" if isinstance(value, list | tuple) else "a number"
    return SceneError(
        f"{path} = {format_value(value)}: expected {what} that float32 can hold (0, or 1.4e-45 ≤ |x| ≤ "
        "3.4e+38): the solver computes in float32"
    )


def _convert(value: Any, tp: Any, path: str, meta: dict) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if _is_number(value) and float in typing.get_args(tp) and not fits_float32(_to_float(value)):
            if isinstance(value, float) and not math.isfinite(value):
                raise SceneError(f"{path} = {format_value(value)}: expected a finite number")
            raise _float32_error(path, value)
        for option in typing.get_args(tp):
            if option is type(None):
                continue
            try:
                return _convert(value, option, path, meta)
            except SceneError:
                if option is str and isinstance(value, str):
                    raise  # a string for a string key: its own message (a NUL, a bad file name)
        hint = ""
        if isinstance(value, str):
            words = [
                str(c)
                for a in typing.get_args(tp)
                if typing.get_origin(a) is Literal
                for c in typing.get_args(a)
            ]
            close = difflib.get_close_matches(value, words, n=1)
            hint = f' (did you mean "{close[0]}"?)' if close else ""
        raise SceneError(f"{path} = {format_value(value)}: expected {_type_name(tp, meta)}{hint}")
    if tp is TriangleMesh:
        try:
            mesh = as_triangle_mesh(value)
        except MeshError as exc:
            raise SceneError(f"{path}: {exc}") from None
        if mesh is None:
            raise SceneError(f"{path} = {format_value(value)}: expected {_type_name(tp)}")
        return mesh
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise SceneError(f"{path}: expected a table, got {format_value(value)}")
        return from_dict(tp, value, path)
    if origin is list:
        (item_tp,) = typing.get_args(tp)
        if isinstance(value, dict):
            value = [value]
        if not isinstance(value, list):
            raise SceneError(f"{path}: expected {_type_name(tp)}, got {format_value(value)}")
        return [_convert(v, item_tp, f"{path}[{k}]", meta) for k, v in enumerate(value)]
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            hint = ""
            if isinstance(value, str):
                close = difflib.get_close_matches(value, [str(c) for c in choices], n=1)
                hint = f' (did you mean "{close[0]}"?)' if close else ""
            raise SceneError(f"{path} = {format_value(value)}: expected {_type_name(tp)}{hint}")
        return value
    if origin is tuple:
        n = len(typing.get_args(tp))
        if not isinstance(value, list | tuple) or len(value) != n or not all(_is_number(v) for v in value):
            raise SceneError(f"{path} = {format_value(value)}: expected {_type_name(tp)}")
        out = tuple(_to_float(v) for v in value)
        if not all(math.isfinite(v) or isinstance(raw, int) for v, raw in zip(out, value, strict=True)):
            raise SceneError(f"{path} = {format_value(value)}: expected finite numbers")
        if not all(fits_float32(v) for v in out):
            raise _float32_error(path, value)
        return out
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{path} = {format_value(value)}: expected true or false")
        return value
    if tp is int:
        if not _is_number(value) or not isinstance(value, int):
            raise SceneError(f"{path} = {format_value(value)}: expected an integer")
        _check_limits(value, path, meta)
        return value
    if tp is float:
        if not _is_number(value):
            raise SceneError(f"{path} = {format_value(value)}: expected a number")
        number = _to_float(value)
        if isinstance(value, float) and not math.isfinite(value):
            raise SceneError(f"{path} = {format_value(value)}: expected a finite number")
        if not fits_float32(number):
            raise _float32_error(path, value)
        value = number
        _check_limits(value, path, meta)
        return value
    if tp is str:
        if meta.get("path") and isinstance(value, os.PathLike):
            value = os.fspath(value)
        if not isinstance(value, str):
            raise SceneError(f"{path} = {format_value(value)}: expected a string")
        if meta.get("file_name"):
            check_file_name(value, path, empty_ok=meta["file_name"] == "optional")
        elif "\x00" in value:
            raise SceneError(
                f"{path} = {format_value(value)}: contains a NUL byte; no file or folder can be named so"
            )
        return value
    raise TypeError(f"unsupported config type {tp!r} at {path}")  # a bug in the schema, not input


def _check_limits(value: float, path: str, meta: dict) -> None:
    gt, ge, le = meta.get("gt"), meta.get("ge"), meta.get("le")
    if gt is not None and not value > gt:
        raise SceneError(f"{path} = {format_value(value)}: expected a value > {gt}")
    if ge is not None and not value >= ge:
        raise SceneError(f"{path} = {format_value(value)}: expected a value ≥ {ge}")
    if le is not None and not value <= le:
        raise SceneError(f"{path} = {format_value(value)}: expected a value ≤ {le}")


def _is_table(tp: Any) -> bool:
    """A table or an array of tables (a list of plain values, e.g. axis names, is a value)."""
    if typing.get_origin(tp) is list:
        return dataclasses.is_dataclass(typing.get_args(tp)[0])
    return dataclasses.is_dataclass(tp)


def _key_path(parent: str, key: str, tp: Any) -> str:
    """``[fluid].viscosity`` style paths; nested tables become ``[fluid.block][0]`` (a list of
    plain values stays a key: ``[output].surface_meshes[0]``), and a table inside an entry of a
    list of tables a key of that entry: ``[solid][0].motion.type``."""
    if not parent:
        return f"[{key}]" if _is_table(tp) else key
    in_table = parent.startswith("[") and parent.endswith("]") and not re.search(r"\[\d+\]$", parent)
    if in_table and _is_table(tp):
        return f"{parent[:-1]}.{key}]"
    return f"{parent}.{key}"


def from_dict(cls: type, data: dict, path: str = "") -> Any:
    """Build the dataclass ``cls`` from a TOML table, checking every key and value."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1) if isinstance(key, str) else []
            hint = f' (did you mean "{close[0]}"?)' if close else ""
            where = _key_path(path, _key_name(key), None)
            valid = ", ".join(fields)
            raise SceneError(f"{where}: unknown key{hint}; valid keys here: {valid}")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(
                data[name], hints[name], _key_path(path, name, hints[name]), dict(f.metadata)
            )
    obj = cls(**kwargs)
    check = TABLE_CHECKS.get(cls)
    if check is not None:
        check(obj, path)
    return obj


def config_to_dict(config: Any) -> Any:
    """A config dataclass as the TOML-like dict it would be read from (None fields left out; a
    mesh in memory stays the object it is)."""
    if isinstance(config, TriangleMesh):
        return config
    if dataclasses.is_dataclass(config):
        out = {}
        for f in dataclasses.fields(config):
            value = getattr(config, f.name)
            if value is not None:
                out[f.name] = config_to_dict(value)
        return out
    if isinstance(config, list | tuple):
        return [config_to_dict(v) for v in config]
    return config
