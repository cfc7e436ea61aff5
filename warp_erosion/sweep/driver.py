"""What the sweep's own process does around the runs: its folder, what ``--resume`` skips, the table.

The folder policy is the command line's, per run: a new sweep refuses to mix its files with an
earlier sweep's (``--overwrite`` clears the runs' files first, and only those); ``--resume`` keeps
every run whose ``result.json`` says it ended (done, or blew up: the physics is deterministic, so
running it again would blow up the same way) for the same scene and frames, and runs the others,
each continuing from its checkpoint if it has one.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..output import prepare_run_directory, run_files
from ..solver.checkpoint import fingerprint
from .job import BLEW_UP, DONE, ERROR, LOG_FILE, RESULT_FILE, RunPlan, RunResult, read_result
from .runner import Case, CaseFailure, run_cases
from .spec import RunSpec, Sweep
from .table import CSV_FILE, MARKDOWN_FILE, write_tables

__all__ = ["run_sweep", "sweep_cases"]


def sweep_cases(sweep: Sweep, runs: list[RunSpec] | None = None) -> list[Case]:
    """The runs of ``sweep`` (default: all) as the cases :func:`~.runner.run_cases` runs."""
    runs = sweep.runs if runs is None else runs
    return [Case(run.id, run.scene, RunPlan(str(sweep.directory / run.id), sweep.frames)) for run in runs]


def run_sweep(
    sweep: Sweep,
    *,
    workers: int | None = None,
    address: str | None = None,
    max_retries: int = 3,
    resume: bool = False,
    overwrite: bool = False,
    in_process: bool = False,
    progress: bool = True,
) -> list[RunResult]:
    """Run every run of ``sweep`` (on Ray, see :func:`~.runner.run_cases` for ``workers``,
    ``address``, ``max_retries`` and ``in_process``) and return its rows in the sweep's order;
    the tables in the sweep's folder are rewritten as each run comes back.

    Raises:
        InputError: the folder cannot be written, or holds an earlier sweep's runs and neither
            ``resume`` nor ``overwrite`` is set; or a Ray that cannot be started or reached.
    """
    if resume and overwrite:
        raise InputError("--resume and --overwrite: choose one (continue the sweep, or replace it)")
    rows = _prepare(sweep, resume=resume, overwrite=overwrite)
    todo = [run for run in sweep.runs if run.index not in rows]
    if rows and progress:
        print(
            f"{sweep.name}: {len(rows)} of {len(sweep.runs)} runs ended earlier; running the other {len(todo)}"
        )
    write_tables(sweep, _ordered(rows))

    def on_result(i: int, result: RunResult | CaseFailure) -> None:
        run = todo[i]
        if isinstance(result, CaseFailure):
            result = RunResult(run=run.id, status=ERROR, message=result.message)
        result.overrides = dict(run.overrides)
        rows[run.index] = result
        write_tables(sweep, _ordered(rows))

    run_cases(
        sweep_cases(sweep, todo),
        device=sweep.device,
        workers=workers,
        address=address,
        max_retries=max_retries,
        in_process=in_process,
        progress=progress,
        on_result=on_result,
        description=sweep.name,
    )
    return _ordered(rows)


def _ordered(rows: dict[int, RunResult]) -> list[RunResult]:
    return [rows[i] for i in sorted(rows)]


def _prepare(sweep: Sweep, *, resume: bool, overwrite: bool) -> dict[int, RunResult]:
    """Make the sweep's folder ready; the rows of the runs ``resume`` keeps, by run index."""
    folder = sweep.directory
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"sweep folder {str(folder)!r}: cannot create it: {exc.strerror or exc}") from None
    if resume:
        return {run.index: row for run in sweep.runs if (row := _ended(sweep, run)) is not None}
    earlier = [run for run in sweep.runs if _has_files(run, folder / run.id)]
    if earlier and not overwrite:
        raise InputError(
            f"{folder} holds {len(earlier)} runs of an earlier sweep (e.g. {earlier[0].id}/); pass "
            f"--overwrite to replace their files, or --resume to continue that sweep"
        )
    for run in earlier:
        directory = folder / run.id
        prepare_run_directory(run.config, directory, overwrite=True)
        for name in (RESULT_FILE, LOG_FILE):
            (directory / name).unlink(missing_ok=True)
    for path in [folder / CSV_FILE, folder / MARKDOWN_FILE, *folder.glob(".killed-*")]:
        path.unlink(missing_ok=True)
    return {}


def _has_files(run: RunSpec, directory: Path) -> bool:
    return directory.is_dir() and bool(
        run_files(run.config, directory)
        or (directory / RESULT_FILE).exists()
        or (directory / LOG_FILE).exists()
    )


def _ended(sweep: Sweep, run: RunSpec) -> RunResult | None:
    """The row of ``run`` if an earlier sweep ran it to its end with this scene and frames."""
    record = read_result(sweep.directory / run.id)
    if record is None:
        return None
    row, scene_fingerprint, frames = record
    if (
        row.status not in (DONE, BLEW_UP)
        or scene_fingerprint != fingerprint(run.config)
        or frames != sweep.frames
    ):
        return None
    row.overrides = dict(run.overrides)
    return row
