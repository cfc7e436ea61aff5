"""One benchmark table for warp_erosion (issue 8): every row measured in one run, on one device.

Run ``python -m warp_erosion.bench [--device cpu|cuda|auto] [--quick] [--full]
[--only solver,peer,paper,sampling,render,usd] [--markdown docs/performance.md]``.

Groups of rows:

- ``peer``: NVIDIA Warp's own ``warp.examples.core.example_sph`` (its ``Example`` class, imported,
  on its own configuration: 62,499 particles, h = 0.8, dt = 0.008, an 80³ box) next to our solver on
  a scene that reproduces it (:func:`~warp_erosion.bench_peer.example_scene`), then both with the
  example's lattice at spacing h/2 (~33 neighbours inside the fluid, ~27 on average with its
  surface). ``ratio`` is our ms/step over the example's (< 1: ours is faster). What differs between
  the two is listed in :data:`~warp_erosion.bench_peer.PEER_DIFFERENCES`. Each timed frame of the
  example restarts from its initial state, restored outside the timed span: at h/2 its lattice blows
  apart (measured on an H100: 4 m/s after one substep, 50 m/s after 40; 27 neighbours fall to 19
  within 40 substeps and to 0.3 within 200), so peer batches are 10 substeps on CUDA (2, or 5
  without ``--quick``, on CPU) rather than its 40. Ours steps on: it stays near its start.
- ``solver``: our solver on the standard configuration
  (:func:`~warp_erosion.bench_solver.standard_scene`: a cube of fluid at one end of a walled box,
  smoothing_ratio 2, ~33 neighbours inside the fluid) at 1e4, 1e5, 1e6 particles (on CPU 1e6 only
  with ``--full``); on CUDA also the largest count that fits, found by doubling from 1e6 until
  allocation fails (capped at :data:`~warp_erosion.bench_solver.LARGEST_CAP`; skipped with
  ``--quick``).
- ``paper``: the seed paper's Table 1 (§5.1) cases, a cube of fluid at the paper's h and dt
  (:data:`~warp_erosion.bench_solver.PAPER_TABLE_1`), as steps per second next to the paper's FPS on
  a 4-core i7-6700HQ. ``ratio`` is our steps/s over the paper's FPS, taking one paper frame as one
  step.
- ``sampling``, ``usd``, ``render``: rows of :mod:`warp_erosion.bench_sampling`,
  :mod:`warp_erosion.bench_usd` and :mod:`warp_erosion.bench_render` at modest sizes, each module
  imported on its own so that a missing or unfinished one skips its rows (the reason is printed).

Timing: ``time.perf_counter()`` around a batch of steps, with ``wp.synchronize_device`` before and
after, after warm-up steps (kernel compile and module load, first grid allocation, the first
stability check); each row is the median over ``repeats`` batches. Our solver is timed through
:meth:`Simulation.step` only, so the table measures whatever ``Simulation`` does (graph capture,
particle sorting, its every-10-steps stability check) without reaching into it.

Memory per particle: on a CUDA device with a memory pool, the growth of
``wp.get_mempool_used_mem_current`` from before the solver is built to after its first steps, over the
particle count ("pool": every device allocation, neighbour grids included). Elsewhere the bytes of
the ``wp.array`` attributes of the solver object, its state and its neighbour grid ("arrays"; the
example's ``wp.HashGrid`` is not counted).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import difflib
import importlib
import logging
import math
import os
import platform
import re
import shlex
import sys
import traceback
from pathlib import Path

import warp as wp

__all__ = [
    "GROUPS",
    "BenchRow",
    "bench_modules",
    "format_table",
    "main",
    "run_benchmarks",
    "write_markdown",
]

GROUPS = ("solver", "passes", "peer", "paper", "sampling", "render", "usd")
LARGEST_CAP = 20_000_000

# Sizes of the module benchmarks by mode.
_MODULE_SIZES = {
    "sampling": {"quick": (10**4,), "default": (10**4, 10**5)},
    "usd": {"quick": (10**4,), "default": (10**4, 10**5)},
    "render": {"quick": (10**4,), "default": (10**4, 10**5)},
}

log = logging.getLogger(__name__)


@dataclasses.dataclass
class BenchRow:
    """One row of the table; ``ms`` is per ``per`` (a solver step, a frame, a call)."""

    group: str
    case: str
    particles: int
    ms: float
    per: str = "step"
    ratio: float = math.nan
    bytes_per_particle: float = math.nan
    memory: str = ""
    """What ``bytes_per_particle`` counts: "pool", "arrays" or "disk"."""
    notes: str = ""

    @property
    def rate(self) -> float:
        """Particles × steps (or frames, calls) per second."""
        return self.particles / (self.ms * 1e-3) if self.ms > 0 and self.particles else math.nan


def _notes(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


# ------------------------------------------------------------------------------------------------
# The other modules' benchmarks
# ------------------------------------------------------------------------------------------------


def _import_bench(name: str):
    """The module ``warp_erosion.bench_<name>``, or None (the reason printed) if it fails to import."""
    try:
        return importlib.import_module(f"warp_erosion.bench_{name}")
    except Exception as exc:  # a missing or unfinished module skips its rows, it does not stop the table
        print(f"{name}: skipped, warp_erosion.bench_{name} does not import ({type(exc).__name__}: {exc})")
        return None


def _sampling_rows(module, device: str, sizes, repeats: int) -> list[BenchRow]:
    rows = []
    for r in module.bench_sampling(device, sizes, repeats):
        case, _, detail = r["name"].partition(" (")
        rows.append(
            BenchRow(
                "sampling",
                case,
                int(r["samples"]),
                float(r["ms"]),
                "call",
                float(r["ratio_vs_trimesh"]),
                notes=_notes(
                    detail.replace("), ", "; ").rstrip(")"), f"on {r['device']}", "Stanford bunny surface"
                ),
            )
        )
    return rows


def _usd_rows(module, sizes, frames: int) -> list[BenchRow]:
    rows = []
    for r in module.bench_usd(sizes, frames, None):
        rows.append(
            BenchRow(
                "usd",
                f"UsdCacheWriter {r['name']}",
                int(r["points"]),
                float(r["ms_per_frame"]),
                "frame",
                bytes_per_particle=r["bytes_per_frame"] / r["points"],
                memory="disk",
                notes=f"host only; median of {frames} frames; fluid + solid groups",
            )
        )
    return rows


def _render_rows(module, device: str, sizes, width: int, height: int, repeats: int) -> list[BenchRow]:
    rows = []
    for r in module.bench_render(device, sizes, width, height, repeats):
        rows.append(
            BenchRow(
                "render",
                r["name"],
                int(r["splats"]),
                float(r["ms_per_frame"]),
                "frame",
                notes=f"{r.get('resolution', f'{width}x{height}')}; unit sphere of splats",
            )
        )
    return rows


def bench_modules(device: str, groups, quick: bool) -> list[BenchRow]:
    """Rows of the sampling, USD and render benchmark modules among ``groups``."""
    wp.init()
    mode = "quick" if quick else "default"
    repeats = 3 if quick else 5
    rows: list[BenchRow] = []
    for name in ("sampling", "usd", "render"):
        if name not in groups:
            continue
        module = _import_bench(name)
        if module is None:
            continue
        sizes = _MODULE_SIZES[name][mode]
        try:
            if name == "sampling":
                rows += _sampling_rows(module, device, sizes, repeats)
            elif name == "usd":
                rows += _usd_rows(module, sizes, 3 if quick else 5)
            else:
                width, height = (640, 360) if quick or not wp.get_device(device).is_cuda else (1920, 1080)
                rows += _render_rows(module, device, sizes, width, height, repeats)
        except Exception as exc:  # an unfinished module must not lose the rest of the table
            detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
            print(f"{name}: skipped, bench_{name} failed ({detail})")
    return rows


# ------------------------------------------------------------------------------------------------
# The table
# ------------------------------------------------------------------------------------------------


def run_benchmarks(device: str, groups=GROUPS, quick: bool = False, full: bool = False) -> list[BenchRow]:
    """Every row of the requested ``groups`` on ``device``, in the order of :data:`GROUPS`."""
    from .bench_peer import bench_peer
    from .bench_solver import bench_paper, bench_passes, bench_solver

    wp.init()
    is_cuda = wp.get_device(device).is_cuda
    repeats = 5  # also with --quick: a shared CPU's slow spells need a median of more than 3
    steps = (10 if quick else 40) if is_cuda else (2 if quick else 5)
    sizes = (10**4, 10**5, 10**6) if is_cuda or full else (10**4, 10**5)
    rows: list[BenchRow] = []
    for group in GROUPS:
        if group not in groups:
            continue
        if group == "solver":
            # The developed-flow rows cost DEVELOPED_TIME of simulation each: on the CPU with
            # --quick only the smallest size has them.
            developed = sizes if is_cuda or not quick else sizes[:1]
            rows += bench_solver(
                device, sizes, steps, repeats, find_largest=is_cuda and not quick, developed=developed
            )
        elif group == "passes":
            rows += bench_passes(device, 10**6 if is_cuda else 10**5, steps)
        elif group == "peer":
            rows += bench_peer(device, 10 if is_cuda else steps, repeats, scaled=is_cuda or full)
        elif group == "paper":
            rows += bench_paper(device, steps, repeats)
    rows += bench_modules(device, groups, quick)
    return rows


_COLUMNS = ("group", "case", "particles", "ms", "per", "rate [1/s]", "ratio", "memory/particle", "notes")


def _fmt(value: float, spec: str) -> str:
    return "—" if value is None or not math.isfinite(value) else format(value, spec)


def _cells(row: BenchRow) -> list[str]:
    memory = (
        f"{row.bytes_per_particle:.0f} B ({row.memory})" if math.isfinite(row.bytes_per_particle) else "—"
    )
    ms = _fmt(row.ms, ".4g")
    return [
        row.group,
        row.case,
        str(row.particles) if row.particles else "—",
        ms,
        row.per,
        _fmt(row.rate, ".3g"),
        _fmt(row.ratio, ".2f"),
        memory,
        row.notes.replace("|", "/"),
    ]


def format_table(rows: list[BenchRow]) -> str:
    """A Markdown table, columns padded so that it also reads as plain text."""
    body = [list(_COLUMNS)] + [_cells(r) for r in rows]
    widths = [max(len(line[k]) for line in body) for k in range(len(_COLUMNS))]
    right = {2, 3, 5, 6, 7}

    def line(cells: list[str]) -> str:
        return (
            "| "
            + " | ".join(
                c.rjust(w) if k in right else c.ljust(w)
                for k, (c, w) in enumerate(zip(cells, widths, strict=True))
            )
            + " |"
        )

    rule = (
        "|"
        + "|".join(("-" * (w + 1) + ":") if k in right else "-" * (w + 2) for k, w in enumerate(widths))
        + "|"
    )
    return "\n".join([line(body[0]), rule] + [line(c) for c in body[1:]])


_PREAMBLE = """# Performance

Generated by `python -m warp_erosion.bench` (`warp_erosion/bench.py`); one section per device,
replaced when the benchmark runs again on that device. Every row of a section was measured in one run
on that device. `ms` is per `per` (a solver step, a rendered or written frame, a sampler call);
`rate` is particles × steps (or frames, calls) per second; `ratio` is our ms/step over NVIDIA Warp's
`example_sph` (peer rows, < 1: ours is faster), our steps/s over the paper's FPS (paper rows), or the
speed against trimesh (sampling rows). `memory/particle` counts the CUDA memory pool's growth
(pool), the solver's Warp arrays (arrays; ours with its neighbour grid, the example's without its
hash grid) or the bytes on disk (disk).
No number here is asserted by a test.
"""

_SECTION = re.compile(r"<!-- bench-section: (?P<key>.*?) -->\n.*?<!-- /bench-section -->\n?", re.S)


def _device_key(device) -> str:
    """The section key: ``wp.get_device(d).name``, with the processor model for a CPU (whose Warp
    name is just "CPU")."""
    device = wp.get_device(device)
    if device.is_cuda:
        return device.name
    model = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for text in Path("/proc/cpuinfo").read_text().splitlines():
            if text.startswith("model name"):
                model = text.split(":", 1)[1].strip()
                break
    return f"{device.name} ({model}, {os.cpu_count()} cores visible)"


def _section(key: str, device, table: str, command: str, groups) -> str:
    device = wp.get_device(device)
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        f"<!-- bench-section: {key} -->",
        f"## {key}",
        "",
        f"- device: `{device.alias}`, {device.name}",
        f"- date: {now}; Warp {wp.__version__}; Python {platform.python_version()}",
        f"- command: `{command}`",
        "",
        table,
        "",
    ]
    if "peer" in groups:
        from .bench_peer import PEER_DIFFERENCES

        lines += ["What differs between `example_sph` and our scene for it:", ""]
        lines += [f"- {text}" for text in PEER_DIFFERENCES]
        lines.append("")
    lines.append("<!-- /bench-section -->")
    return "\n".join(lines) + "\n"


def write_markdown(path: str | Path, table: str, device, command: str, groups=GROUPS) -> None:
    """Write ``table`` as this device's section of ``path``, keeping the other devices' sections
    (and replacing an earlier section for the same device)."""
    path = Path(path)
    key = _device_key(device)
    text = path.read_text(encoding="utf-8") if path.is_file() else _PREAMBLE
    new = _section(key, device, table, command, groups)
    sections = {m["key"]: m.group(0) for m in _SECTION.finditer(text)}
    preamble = _SECTION.sub("", text).rstrip() + "\n"
    sections[key] = new
    out = preamble + "".join("\n" + (s if s.endswith("\n") else s + "\n") for s in sections.values())
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(out, encoding="utf-8")


# ------------------------------------------------------------------------------------------------
# Command line
# ------------------------------------------------------------------------------------------------


def _parse_groups(text: str) -> tuple[str, ...]:
    names = tuple(g.strip() for g in text.split(",") if g.strip())
    for name in names:
        if name not in GROUPS:
            close = difflib.get_close_matches(name, GROUPS, n=1)
            hint = f' (did you mean "{close[0]}"?)' if close else ""
            raise argparse.ArgumentTypeError(f"unknown group {name!r}{hint}; groups: {','.join(GROUPS)}")
    return names


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m warp_erosion.bench",
        description="One benchmark table for warp_erosion, every row measured now on one device.",
    )
    p.add_argument("--device", default="auto", help="cpu, cuda, cuda:N or auto (CUDA when present)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="fewer steps per timed batch, smaller module sizes, no largest-size search",
    )
    p.add_argument("--full", action="store_true", help="on CPU, also the 1e6-particle solver row")
    p.add_argument(
        "--only",
        type=_parse_groups,
        default=GROUPS,
        help=f"comma-separated groups (default: {','.join(GROUPS)})",
    )
    p.add_argument("--markdown", metavar="PATH", help="also write the table as this device's section of PATH")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    logging.getLogger("warp").setLevel(logging.WARNING)
    wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
    from .config import SceneError
    from .device import resolve_device

    try:
        device = resolve_device(args.device)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    wp.init()
    dev = wp.get_device(device)
    print(f"device {dev.alias} ({dev.name}), Warp {wp.__version__}; groups: {','.join(args.only)}")
    rows = run_benchmarks(device, args.only, quick=args.quick, full=args.full)
    table = format_table(rows)
    print(table)
    if args.markdown:
        command = "python -m warp_erosion.bench " + " ".join(shlex.quote(a) for a in argv)
        write_markdown(args.markdown, table, device, command.strip(), args.only)
        print(f"wrote the {_device_key(device)} section of {args.markdown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
