"""A sweep file: a base scene and the overrides of each run, every run validated before any starts.

::

    [sweep]
    scene = "sand_castle"          # a scene file (relative to this file) or a built-in scene name
    name = "castle_rates"          # default: the file's name; the runs go to <output>/<name>/
    output = "out/sweeps"          # default
    frames = 30                    # default: the scene's [simulation].frames
    device = "auto"                # auto, cpu or cuda

    [set]                          # the same for every run
    "output.usd" = ""

    [grid]                         # every combination of these (a Cartesian product)
    "solid.0.erosion_rate" = [5.0, 15.0, 45.0]
    "fluid.sound_speed" = [20.0, 30.0]

    [[runs]]                       # and/or a list: each entry one run (times every grid point)
    "fluid.viscosity" = 0.01

A key is a dotted path into the scene, with the meaning ``--set key=value`` has on the command
line (:mod:`warp_erosion.overrides`: ``solid.0`` is the first ``[[solid]]``); unquoted dotted keys
(``solid.0.erosion_rate = [...]`` makes TOML tables) are read as the same path. Each run's scene
is the base with ``[set]``, its ``[[runs]]`` entry and its grid point applied, checked by the scene
loader (:func:`~warp_erosion.config.load_scene_config`); :func:`load_sweep` reports the errors of
every run at once, one line each naming the run and the override, so a sweep of hours never stops
at its 30th run for a typo.
"""

from __future__ import annotations

import difflib
import itertools
import os
import re
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..config import SceneConfig, config_to_dict, format_value, load_scene_config, scene_path
from ..errors import InputError
from ..overrides import Override, apply_overrides, parse_override

__all__ = ["DEVICES", "RunSpec", "Sweep", "SweepError", "load_sweep"]

DEVICES = ("auto", "cpu", "cuda")
"""Devices a sweep may ask for: on Ray a run gets a whole GPU (``cuda``) or a CPU core."""

_SWEEP_KEYS = {
    "scene": "the base scene: a scene file (relative to the sweep file) or a built-in name",
    "name": "the sweep's name, the folder of its runs under output",
    "output": "the folder that holds the sweep's folder",
    "frames": "frames each run simulates",
    "device": "auto, cpu or cuda",
}
_TABLES = ("sweep", "set", "grid", "runs")


class SweepError(InputError):
    """A sweep file that cannot run; ``errors`` holds one line per problem (all runs' at once)."""

    def __init__(self, errors: list[str]):
        self.errors = list(errors)
        super().__init__(self.errors[0] if len(self.errors) == 1 else f"{len(self.errors)} errors")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its overrides and the validated scene they make."""

    index: int
    """Position in the sweep (from 0); results come back in this order."""
    id: str
    """Folder name of its outputs: the index and the varied overrides (``003_erosion_rate=15``)."""
    overrides: dict[str, Any]
    """The varied keys (grid and ``[[runs]]``) and their values, as the results table shows them."""
    config: SceneConfig
    """The validated scene of this run (mesh paths absolute)."""

    @property
    def scene(self) -> dict:
        """The scene as the dict :func:`~warp_erosion.scene.load_scene` takes (what a worker gets)."""
        return config_to_dict(self.config)


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep file (see the module docstring)."""

    source: Path
    name: str
    scene: Path
    """The base scene's file."""
    output: Path
    """The folder of the sweep's folder: the runs go to ``output / name / run.id``."""
    frames: int | None
    device: str
    fixed: dict[str, Any]
    """The ``[set]`` overrides, the same for every run."""
    runs: list[RunSpec]

    @property
    def directory(self) -> Path:
        """The sweep's folder: one folder per run and the results tables."""
        return self.output / self.name

    @property
    def keys(self) -> list[str]:
        """The varied override keys, in the order the file names them (the table's columns)."""
        return list(dict.fromkeys(k for run in self.runs for k in run.overrides))


def load_sweep(
    source: str | Path,
    *,
    output: str | Path | None = None,
    frames: int | None = None,
    device: str | None = None,
) -> Sweep:
    """Read a sweep file and validate every run's scene; ``output``, ``frames`` and ``device``
    replace the file's ``[sweep]`` values (the command line's ``--output``, ``--frames``,
    ``--device``).

    Raises:
        SweepError: a malformed sweep file, or runs whose scene the loader refuses; ``errors``
            lists every one (a run's line names its id and the override).
    """
    path = Path(source)
    data = _read(path)
    where = _shown(path)
    unknown = [k for k in data if k not in _TABLES]
    if unknown:
        raise SweepError([f"{where}: {_unknown(unknown[0], _TABLES, 'table')}"])
    head = _table(data, "sweep", where)
    for key in head:
        if key not in _SWEEP_KEYS:
            raise SweepError([f"{where}: [sweep].{_unknown(key, tuple(_SWEEP_KEYS), 'key')}"])
    if "scene" not in head:
        raise SweepError([f"{where}: [sweep].scene is missing: {_SWEEP_KEYS['scene']}"])
    name = _word(head.get("name", path.stem), "[sweep].name", where)
    out = (
        Path(output)
        if output is not None
        else Path(_text(head.get("output", "out/sweeps"), "[sweep].output", where))
    )
    frames = frames if frames is not None else head.get("frames")
    if frames is not None and (isinstance(frames, bool) or not isinstance(frames, int) or frames <= 0):
        raise SweepError([f"{where}: frames = {format_value(frames)}: expected a positive integer"])
    device = device if device is not None else head.get("device", "auto")
    if device not in DEVICES:
        raise SweepError([f"{where}: device = {format_value(device)}: expected one of {', '.join(DEVICES)}"])

    scene_file = _scene_file(head["scene"], path, where)
    try:
        base = load_scene_config(scene_file)
    except InputError as exc:
        raise SweepError([f"{where}: [sweep].scene = {format_value(head['scene'])}: {exc}"]) from None
    fixed = _flat(_table(data, "set", where), "[set]", where)
    grid = _flat(_table(data, "grid", where), "[grid]", where)
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(
                [f"{where}: [grid].{key} = {format_value(values)}: expected a non-empty list of values"]
            )
    entries = data.get("runs", [{}])
    if not isinstance(entries, list) or not entries or not all(isinstance(e, dict) for e in entries):
        raise SweepError([f"{where}: runs: expected [[runs]] tables, each a run's overrides"])
    entries = [_flat(e, f"[[runs]][{k}]", where) for k, e in enumerate(entries)]

    runs, errors = [], []
    for index, varied in enumerate(_combinations(entries, grid)):
        run_id = _run_id(index, varied)
        try:
            config = apply_overrides(base, [_override(k, v) for k, v in {**fixed, **varied}.items()])
        except InputError as exc:
            errors.append(f"{where}: run {run_id}: {exc}")
            continue
        runs.append(RunSpec(index, run_id, varied, config))
    if errors:
        raise SweepError(errors)
    return Sweep(path, name, scene_file, out, frames, device, fixed, runs)


def _combinations(entries: list[dict], grid: dict[str, list]) -> Iterator[dict[str, Any]]:
    """Each ``[[runs]]`` entry with each grid point, entries outermost, the grid's first key
    slowest (as nested loops in the file's order)."""
    points = [dict(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())]
    for entry in entries:
        for point in points:
            yield {**entry, **point}


def _override(key: str, value: Any) -> Override:
    """The :class:`~warp_erosion.overrides.Override` that ``--set key=value`` would be."""
    parsed = parse_override(f"{key}=0")  # the key's parts, checked as --set checks them
    return replace(parsed, text=f"{key}={_toml(value)}", value=value)


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, str):
        return format_value(value)
    return repr(value)


def _run_id(index: int, overrides: dict[str, Any]) -> str:
    """``003_erosion_rate=15_spacing=0.02``: unique by its index, readable by the rest (the
    last part of each key; characters a folder name should not hold become ``-``)."""
    parts = [f"{index:03d}"] + [f"{key.split('.')[-1]}={_plain(value)}" for key, value in overrides.items()]
    text = re.sub(r"[^A-Za-z0-9._=,+-]", "-", "_".join(parts))
    return text if len(text) <= 80 else text[:80]


def _plain(value: Any) -> str:
    if isinstance(value, list):
        return ",".join(_plain(v) for v in value)
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _flat(table: dict, where: str, file: str, prefix: str = "") -> dict[str, Any]:
    """A table's keys as dotted paths: ``{"solid": {"0": {"k": 1}}}`` and ``{"solid.0.k": 1}``
    alike become ``{"solid.0.k": 1}``."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            out.update(_flat(value, where, file, dotted))
        elif dotted in out:
            raise SweepError([f"{file}: {where}: {dotted} is given twice"])
        else:
            out[dotted] = value
    return out


def _scene_file(value: Any, sweep_file: Path, where: str) -> Path:
    """The base scene's file: a path relative to the sweep file's folder (if it is there),
    else as :func:`~warp_erosion.config.scene_path` reads it (a built-in name, or a path)."""
    text = _text(value, "[sweep].scene", where)
    beside = Path(os.path.normpath(sweep_file.parent / text))
    try:
        return beside if beside.is_file() else scene_path(text)
    except InputError as exc:
        raise SweepError([f"{where}: [sweep].scene = {format_value(text)}: {exc}"]) from None


def _read(path: Path) -> dict:
    where = _shown(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise SweepError([f"{where}: not valid TOML: {exc}"]) from None
    except UnicodeDecodeError:
        raise SweepError([f"{where}: not a UTF-8 text file"]) from None
    except IsADirectoryError:
        raise SweepError([f"sweep file {where}: is a folder; give a .toml sweep file"]) from None
    except (OSError, ValueError) as exc:
        raise SweepError([f"sweep file {where}: {getattr(exc, 'strerror', None) or exc}"]) from None


def _table(data: dict, name: str, where: str) -> dict:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise SweepError([f"{where}: {name} = {format_value(value)}: expected a table [{name}]"])
    return value


def _text(value: Any, key: str, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise SweepError([f"{where}: {key} = {format_value(value)}: expected a non-empty string"])
    return value


def _word(value: Any, key: str, where: str) -> str:
    text = _text(value, key, where)
    if not re.fullmatch(r"[A-Za-z0-9._-]+", text) or text in (".", ".."):
        raise SweepError(
            [f"{where}: {key} = {format_value(text)}: expected a folder name (letters, digits, . _ -)"]
        )
    return text


def _unknown(key: str, known: tuple[str, ...], what: str) -> str:
    close = difflib.get_close_matches(key, known, n=1)
    hint = f"did you mean {close[0]!r}?" if close else f"expected one of {', '.join(known)}"
    return f"{key}: unknown {what}; {hint}"


def _shown(path: Path) -> str:
    text = str(path)
    return text if len(text) <= 200 else text[:200] + "…"
