"""Which rows a run measures, at what sizes and in what order: :func:`run_benchmarks` over the
solver, passes, peer and paper rows, and :func:`bench_modules` over the benchmarks of the sampler,
the USD cache and the renderer, which report plain dicts that are turned into rows here."""

from __future__ import annotations

import importlib
import traceback
from collections.abc import Iterable

import warp as wp

from .peer import bench_peer
from .solver import DEVELOPED_TIME, LARGE_SIZES, bench_paper, bench_passes, bench_solver
from .table import GROUPS, BenchRow, join_notes

__all__ = ["MODULE_GROUPS", "MODULE_SIZES", "bench_modules", "run_benchmarks"]

MODULE_GROUPS = ("sampling", "usd", "render", "surface")
"""The groups measured by a module of their own (``warp_erosion.bench.<group>``), in table order."""

MODULE_SIZES = {
    "sampling": {"quick": (10**4,), "default": (10**4, 10**5)},
    "usd": {"quick": (10**4,), "default": (10**4, 10**5)},
    "render": {"quick": (10**4,), "default": (10**4, 10**5)},
    "surface": {"quick": (10**4, 10**5), "default": (10**5, 10**6)},
}
"""Particle (sample, splat) counts of the module groups, with ``--quick`` and without."""


def _import_bench(name: str):
    """The module ``warp_erosion.bench.<name>``, or None (the reason printed) if it fails to import:
    each of these modules needs an optional dependency (trimesh, usd-core, the renderer)."""
    try:
        return importlib.import_module(f"warp_erosion.bench.{name}")
    except Exception as exc:  # a missing or unfinished module skips its rows, it does not stop the table
        print(f"{name}: skipped, warp_erosion.bench.{name} does not import ({type(exc).__name__}: {exc})")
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
                notes=join_notes(
                    detail.replace("), ", "; ").rstrip(")"), f"on {r['device']}", "Stanford bunny surface"
                ),
            )
        )
    return rows


def _usd_rows(module, sizes, frames: int) -> list[BenchRow]:
    return [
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
        for r in module.bench_usd(sizes, frames, None)
    ]


def _render_rows(module, device: str, sizes, width: int, height: int, repeats: int) -> list[BenchRow]:
    return [
        BenchRow(
            "render",
            r["name"],
            int(r["splats"]),
            float(r["ms_per_frame"]),
            "frame",
            notes=f"{r.get('resolution', f'{width}x{height}')}; unit sphere of splats",
        )
        for r in module.bench_render(device, sizes, width, height, repeats)
    ]


def bench_modules(device: str, groups: Iterable[str], quick: bool) -> list[BenchRow]:
    """Rows of the sampling, USD and render benchmark modules among ``groups``. A module that does
    not import, or fails, loses its own rows only (the reason is printed)."""
    wp.init()
    groups = set(groups)
    mode = "quick" if quick else "default"
    repeats = 3 if quick else 5
    rows: list[BenchRow] = []
    for name in MODULE_GROUPS:
        if name not in groups:
            continue
        module = _import_bench(name)
        if module is None:
            continue
        sizes = MODULE_SIZES[name][mode]
        try:
            if name == "sampling":
                rows += _sampling_rows(module, device, sizes, repeats)
            elif name == "usd":
                rows += _usd_rows(module, sizes, 3 if quick else 5)
            elif name == "surface":
                rows += module.surface_rows(device, sizes, 3 if quick else 5)
            else:
                width, height = (640, 360) if quick or not wp.get_device(device).is_cuda else (1920, 1080)
                rows += _render_rows(module, device, sizes, width, height, repeats)
        except Exception as exc:  # an unfinished module must not lose the rest of the table
            detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
            print(f"{name}: skipped, warp_erosion.bench.{name} failed ({detail})")
    return rows


def run_benchmarks(
    device: str, groups: Iterable[str] = GROUPS, quick: bool = False, full: bool = False
) -> list[BenchRow]:
    """Every row of the requested ``groups`` on ``device``: the solver groups in the order of
    :data:`~warp_erosion.bench.table.GROUPS`, then the module groups (:data:`MODULE_GROUPS`)."""
    wp.init()
    groups = tuple(groups)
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
            solver_sizes = sizes + LARGE_SIZES if is_cuda and not quick else sizes
            developed = solver_sizes if is_cuda or not quick else sizes[:1]
            rows += bench_solver(
                device, solver_sizes, steps, repeats, developed=developed, without_lists=LARGE_SIZES
            )
        elif group == "passes":
            count = 10**6 if is_cuda else 10**5
            rows += bench_passes(device, count, steps)
            if is_cuda or not quick:  # the developed flow: DEVELOPED_TIME of simulation first
                rows += bench_passes(device, count, steps, settle=DEVELOPED_TIME)
        elif group == "peer":
            rows += bench_peer(device, 10 if is_cuda else steps, repeats, scaled=is_cuda or full)
        elif group == "paper":
            rows += bench_paper(device, steps, repeats)
        elif group == "dfsph":
            from .dfsph import bench_dfsph

            rows += bench_dfsph(device, (10**5, 10**6) if is_cuda else (10**4,), frames=3 if quick else 6)
    rows += bench_modules(device, groups, quick)
    return rows
