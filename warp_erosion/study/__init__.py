"""Accuracy and stability studies: error against wall time, and what stiff or extreme scenes do.

    python -m warp_erosion.study accuracy [--device cpu|cuda|auto] [--quick] [--docs DIR]
    python -m warp_erosion.study stability [--device cpu|cuda|auto] [--quick] [--docs DIR]

``accuracy`` runs three validation cases over a grid of settings and times each run (their report:
docs/accuracy.md):

- **dam break** (Martin & Moyce 1952): the surge front Z = x_front/a against T = t sqrt(2g/a),
  compared at every measured T of both series (MAE, RMSE and max error of Z);
- **hydrostatic column**: a column relaxed to rest in a box; L2 relative error of the pressure
  against ρ0 g (H - y), max |ρ/ρ0 - 1| and the drift of the column height (its volume);
- **surface sampling**: total-variation distance between the per-triangle sample fractions and
  the area fractions of the bunny, against the sample count, beside its expected value for an
  ideal area-weighted sampler.

It computes the Pareto front (wall time, error) of each case, writes Markdown tables and a log-log
plot (``docs/images/accuracy_<device>.png``, needs matplotlib: ``pip install warp_erosion[study]``)
into ``docs/accuracy.md``. ``stability`` runs :data:`STABILITY_CASES` and writes
``docs/stability.md``. Each report keeps one section per device, so a run on ``cuda`` replaces the
CUDA section and leaves the CPU one. A full run writes into ``./docs`` unless ``--docs`` says
elsewhere; ``--quick`` (fewer, coarser settings) writes only where ``--docs`` is given.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import warp as wp

from ..device import resolve_device
from ..errors import InputError, one_line
from .accuracy import (
    AccuracyPlan,
    accuracy_study,
    add_pareto_flags,
    add_self_convergence,
    front_difference,
    run_dam_break,
    run_hydrostatic,
    run_sampling,
)
from .analytic import AnalyticPlan, analytic_markdown, analytic_study
from .metrics import (
    binomial_mean_absolute_deviation,
    compare_front,
    expected_tv_distance,
    find_reference_data,
    internal_energy,
    load_martin_moyce,
    pareto_front,
    spiky_gradient_moment,
    surge_front,
)
from .plot import plot_accuracy
from .report import (
    ACCURACY_INTRO,
    STABILITY_INTRO,
    accuracy_findings,
    accuracy_markdown,
    device_label,
    run_metadata,
    stability_markdown,
    write_report,
)
from .scenes import dam_break_scene, has_config_key, hydrostatic_scene
from .stability import (
    ALLOWED_OUTCOMES,
    CLAMPED,
    ENERGY_GAIN_LIMIT,
    GAINS_ENERGY,
    NOT_AVAILABLE,
    STABILITY_CASES,
    STABLE,
    STOPPED,
    StabilityCase,
    run_stability_case,
    stability_study,
)

__all__ = [
    "ALLOWED_OUTCOMES",
    "CLAMPED",
    "ENERGY_GAIN_LIMIT",
    "GAINS_ENERGY",
    "NOT_AVAILABLE",
    "STABILITY_CASES",
    "STABLE",
    "STOPPED",
    "AccuracyPlan",
    "StabilityCase",
    "accuracy_findings",
    "accuracy_markdown",
    "accuracy_study",
    "add_pareto_flags",
    "add_self_convergence",
    "binomial_mean_absolute_deviation",
    "compare_front",
    "dam_break_scene",
    "expected_tv_distance",
    "find_reference_data",
    "front_difference",
    "has_config_key",
    "hydrostatic_scene",
    "internal_energy",
    "load_martin_moyce",
    "main",
    "pareto_front",
    "plot_accuracy",
    "run_dam_break",
    "run_hydrostatic",
    "run_sampling",
    "run_stability_case",
    "spiky_gradient_moment",
    "stability_markdown",
    "stability_study",
    "surge_front",
    "write_report",
]


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors as one line (``error: ...``, exit 2) like every other bad input,
    instead of the usage text followed by the message."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"error: {one_line(message)} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m warp_erosion.study", description=__doc__.splitlines()[0])
    p.add_argument("study", choices=("accuracy", "stability"))
    p.add_argument("--device", default="auto", help="cpu, cuda, cuda:N or auto (default: auto)")
    p.add_argument("--quick", action="store_true", help="fewer, coarser settings; no report unless --docs")
    p.add_argument("--docs", default=None, help="folder of the reports (default: ./docs; none with --quick)")
    p.add_argument("--json", default=None, help="also save the raw results to this JSON file")
    p.add_argument(
        "--parallel",
        action="store_true",
        help="run the cases as tasks on Ray (warp_erosion.sweep; local by default): one per GPU, else per core",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="with --parallel: at most this many cases at once"
    )
    p.add_argument("--address", default=None, help="with --parallel: a Ray cluster (auto or ray://host:port)")
    p.add_argument(
        "--render", default=None, metavar="JSON", help="run nothing: write the reports from a --json file"
    )
    p.add_argument(
        "--analytic-only",
        action="store_true",
        help="accuracy: run only the analytic flows (Taylor–Green, Poiseuille); their own report section",
    )
    return p


def _write_reports(study: str, results: Any, meta: dict[str, str], docs: Path | None) -> None:
    if study == "accuracy":
        add_pareto_flags(results)  # again: a --render of an older file gets every flag
        section = accuracy_markdown(results, meta)
        print("\n" + section)
        if docs is None:
            return
        write_report(docs / "accuracy.md", ACCURACY_INTRO, section, meta["label"])
        png = docs / "images" / f"accuracy_{meta['label']}.png"
        if plot_accuracy(results, png, f"warp_erosion: error against wall time, {meta['device']}"):
            print(f"wrote {docs / 'accuracy.md'} and {png}")
        else:
            print(
                f"wrote {docs / 'accuracy.md'}; no plot: matplotlib is missing (pip install 'warp_erosion[study]')"
            )
    else:
        section = stability_markdown(results, meta)
        print("\n" + section)
        if docs is not None:
            write_report(docs / "stability.md", STABILITY_INTRO, section, meta["label"])
            print(f"wrote {docs / 'stability.md'}")


def _read_saved(path: str, study: str) -> dict[str, Any]:
    """The results a ``--json`` run saved, checked to be a ``study`` study."""
    try:
        saved = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(
            f"--render {path!r}: {exc.strerror or exc}; expected a file written by --json"
        ) from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"--render {path!r}: not JSON ({exc}); expected a file written by --json") from None
    if not isinstance(saved, dict) or not {"study", "meta", "results"} <= saved.keys():
        raise InputError(f"--render {path!r}: expected the keys study, meta and results that --json writes")
    if saved["study"] != study:
        raise InputError(f"--render {path!r}: holds the {saved['study']!r} study; expected {study!r}")
    return saved


def _write(option: str, write: Callable[[], object]) -> None:
    """Run ``write``; a file it cannot write (full disk, no permission) is an :class:`InputError`
    naming ``option`` and the file, not a traceback."""
    try:
        write()
    except OSError as exc:
        raise InputError(f"{option}: cannot write {exc.filename or ''}: {exc.strerror or exc}") from None


def _parallel_runner(args: argparse.Namespace, device: str):
    """``run_all`` for the studies: their ``(kind, name, run)`` cases as Ray tasks through the
    sweep's machinery, rows back in order; a case that failed stops the study with its message."""
    from ..sweep import run_cases

    def run_all(cases: list) -> list[dict]:
        tasks = [(name, None, run) for _, name, run in cases]
        kind = "cuda" if device.startswith("cuda") else "cpu"
        rows = run_cases(tasks, device=kind, workers=args.workers, address=args.address, description="cases")
        failed = [r for r in rows if not isinstance(r, dict)]
        if failed:
            raise RuntimeError("; ".join(f.line() for f in failed))
        return rows

    return run_all


def _run(args: argparse.Namespace, docs: Path | None) -> int:
    if args.render is not None:
        saved = _read_saved(args.render, args.study)
        try:
            _write("--docs", lambda: _write_reports(args.study, saved["results"], saved["meta"], docs))
        except (KeyError, TypeError, AttributeError) as exc:
            raise InputError(
                f"--render {args.render!r}: its results lack {exc} or have another form than --json writes"
            ) from None
        return 0
    # Checked before a study runs for minutes to hours, not when its results are written.
    if docs is not None and docs.exists() and not docs.is_dir():
        raise InputError(f"--docs {str(docs)!r}: is a file; expected a folder for the reports")
    if args.json is not None and not Path(args.json).parent.is_dir():
        raise InputError(f"--json {args.json!r}: the folder {Path(args.json).parent} does not exist")
    device = resolve_device(args.device)
    command = " ".join(
        ["python -m warp_erosion.study", args.study, f"--device {device_label(device)}"]
        + (["--quick"] if args.quick else [])
    )
    meta = run_metadata(device, command)
    print(f"{args.study} study on {meta['device']}")
    run_all = _parallel_runner(args, device) if args.parallel else None
    if args.study == "accuracy":
        analytic = analytic_study(device, AnalyticPlan.quick() if args.quick else AnalyticPlan())
        section = analytic_markdown(analytic, meta)
        print("\n" + section)
        if docs is not None:
            _write(
                "--docs",
                lambda: write_report(
                    docs / "accuracy.md", ACCURACY_INTRO, section, f"analytic_{meta['label']}"
                ),
            )
        if args.analytic_only:
            return 0
        plan = AccuracyPlan.quick() if args.quick else AccuracyPlan()
        results: Any = accuracy_study(device, plan, run_all=run_all)
    else:
        results = stability_study(device, cheap_only=args.quick, run_all=run_all)
    if args.json is not None:
        text = json.dumps({"study": args.study, "meta": meta, "results": results}, indent=1)
        _write("--json", lambda: Path(args.json).write_text(text, encoding="utf-8"))
    _write("--docs", lambda: _write_reports(args.study, results, meta, docs))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code: 0, or 2 after a one-line error (a bad
    argument, a device that is not there, an unreadable ``--render`` file, a folder that cannot
    be written)."""
    args = _parser().parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING  # Warp 1.20 prints its start-up banner below this level
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(name)s: %(message)s")
    docs = Path(args.docs) if args.docs is not None else (None if args.quick else Path("docs"))
    try:
        return _run(args, docs)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
