"""Sweeps: one scene over a grid or list of overrides, each run a Ray task, one results table.

    python -m warp_erosion.sweep scenes/sweeps/castle_erosion.toml [--workers N]
        [--address auto|ray://head:10001] [--max-retries N] [--resume | --overwrite]
        [--output DIR] [--frames N] [--device auto|cpu|cuda] [--in-process] [--list]

Many runs of one shot (twenty erosion rates, three sound speeds) or of a study are work for a
distributed engine, not a loop of subprocesses: Ray places each run on a free GPU or core of this
machine or of a cluster, reruns a run whose worker died, and shows them on its dashboard.

- :mod:`.spec`: the sweep file → :class:`Sweep` of :class:`RunSpec`, every run's scene checked by
  the scene loader before any run starts (:func:`load_sweep`).
- :mod:`.job`: one run as the command line does it (``load_scene``, ``Simulation``,
  ``writers_for``, ``sim.run``) into its own folder, and its row (:class:`RunResult`).
- :mod:`.runner`: cases as Ray tasks, results in order (:func:`run_cases`, also for the studies:
  ``(name, scene dict or None, RunPlan or callable)``).
- :mod:`.driver`: the sweep's folder, ``--resume``, the table (:func:`run_sweep`); :mod:`.table`
  writes ``results.csv`` and ``results.md``.

Python::

    from warp_erosion import sweep

    rows = sweep.run_sweep(sweep.load_sweep("scenes/sweeps/castle_erosion.toml"), workers=2)
    [(r.run, r.status, r.eroded_percent) for r in rows]

    import functools
    from warp_erosion.study import run_sampling
    cases = [(f"N={n}", None, functools.partial(run_sampling, n)) for n in (10**3, 10**4)]
    rows = sweep.run_cases(cases, device="cpu")   # the dicts run_sampling returns, in order
"""

from .driver import run_sweep, sweep_cases
from .job import BLEW_UP, DONE, ERROR, STATUSES, RunPlan, RunResult, run_scene
from .runner import FAULT_ENV, Case, CaseFailure, run_cases
from .spec import RunSpec, Sweep, SweepError, load_sweep
from .table import results_csv, results_markdown, write_tables

__all__ = [
    "BLEW_UP",
    "DONE",
    "ERROR",
    "FAULT_ENV",
    "STATUSES",
    "Case",
    "CaseFailure",
    "RunPlan",
    "RunResult",
    "RunSpec",
    "Sweep",
    "SweepError",
    "load_sweep",
    "results_csv",
    "results_markdown",
    "run_cases",
    "run_scene",
    "run_sweep",
    "sweep_cases",
    "write_tables",
]
