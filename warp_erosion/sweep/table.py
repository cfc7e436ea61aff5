"""The results table of a sweep: ``results.csv`` (every field, for a notebook or a spreadsheet)
and ``results.md`` (the columns a reader scans), one row per run in the sweep's order."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from ..output import atomic_write
from .job import RunResult
from .spec import Sweep

__all__ = ["CSV_FILE", "MARKDOWN_FILE", "results_csv", "results_markdown", "write_tables"]

CSV_FILE = "results.csv"
MARKDOWN_FILE = "results.md"

_CSV_COLUMNS = (
    "status",
    "frames",
    "steps",
    "sim_time",
    "wall_s",
    "setup_s",
    "device",
    "host",
    "particles",
    "eroded_percent",
    "density_error",
    "compression",
    "resumed_from",
    "warnings",
    "digest",
    "message",
)
"""The :class:`~.job.RunResult` fields of the CSV, after ``run`` and one column per varied key."""

_MARKDOWN_COLUMNS = (
    ("status", "status"),
    ("frames", "frames"),
    ("steps", "steps"),
    ("sim_time", "t [s]"),
    ("wall_s", "wall [s]"),
    ("device", "device"),
    ("eroded_percent", "eroded [%]"),
    ("density_error", "max \\|ρ/ρ0 − 1\\|"),
    ("compression", "max ρ/ρ0 − 1"),
    ("message", "message"),
)


def results_csv(sweep: Sweep, rows: list[RunResult]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    keys = sweep.keys
    writer.writerow(["run", *keys, *_CSV_COLUMNS])
    for row in rows:
        writer.writerow(
            [
                row.run,
                *(_cell(row.overrides.get(k, "")) for k in keys),
                *(_cell(getattr(row, c)) for c in _CSV_COLUMNS),
            ]
        )
    return out.getvalue()


def results_markdown(sweep: Sweep, rows: list[RunResult]) -> str:
    keys = sweep.keys
    fixed = ", ".join(f"`{k} = {_fixed(v)}`" for k, v in sweep.fixed.items()) or "no fixed overrides"
    lines = [
        f"# Sweep `{sweep.name}`",
        "",
        f"Base scene `{sweep.scene}`; for every run {fixed}; {len(rows)} of {len(sweep.runs)} runs "
        f"reported. Each run's files are in its folder beside this table; every field is in {CSV_FILE}.",
        "",
        "| "
        + " | ".join(["run", *(f"`{k}`" for k in keys), *(title for _, title in _MARKDOWN_COLUMNS)])
        + " |",
        "|" + "---|" * (1 + len(keys) + len(_MARKDOWN_COLUMNS)),
    ]
    for row in rows:
        cells = [row.run, *(_cell(row.overrides.get(k, ""), True) for k in keys)]
        cells += [_cell(getattr(row, name), markdown=True) for name, _ in _MARKDOWN_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_tables(sweep: Sweep, rows: list[RunResult]) -> tuple[Path, Path]:
    """Write both tables into the sweep's folder (each whole or not at all); their paths."""
    paths = sweep.directory / CSV_FILE, sweep.directory / MARKDOWN_FILE
    for path, text in zip(paths, (results_csv(sweep, rows), results_markdown(sweep, rows)), strict=True):
        data = text.encode("utf-8")
        atomic_write(path, lambda f, data=data: f.write(data))
    return paths


def _fixed(value: Any) -> str:
    return f'"{value}"' if isinstance(value, str) else _cell(value, True)


def _cell(value: Any, markdown: bool = False) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        return f"{value:.4g}" if markdown else repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_cell(v, markdown) for v in value) + "]"
    text = str(value)
    return text.replace("|", "\\|") if markdown else text
