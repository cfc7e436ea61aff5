"""Cases run as Ray tasks: Ray schedules them over the workers, retries a run whose worker died,
and its dashboard shows them; this module only submits, waits and collects, in order.

A case is a name, a scene dict (or None) and what to do with it: a :class:`~.job.RunPlan` runs the
scene as a sweep run does (:func:`~.job.run_scene`, a :class:`~.job.RunResult` back), a callable
is called in the worker as ``fn(scene, device=...)`` (``fn(device=...)`` without a scene) and its
return value comes back (the studies' cases: ``functools.partial(run_dam_break, 0.02, 0.5)``).

- Local (the default): ``ray.init`` in this process, one task at a time per GPU if Ray finds
  GPUs (each task holds one, ``num_gpus=1``), else one per CPU core; ``workers`` caps either.
- ``address="auto"`` or ``"ray://head:10001"``: an existing cluster (its nodes need
  warp_erosion installed, see docs/sweep.md); ``workers`` caps the tasks in flight.
- ``in_process=True``: no Ray, the cases one after another in this process (the serial
  reference, and a sweep where Ray is not installed).

Faults: a case that raises comes back as a :class:`CaseFailure` (a run's blow-up or error is its
row instead); a task whose worker process dies (killed, out of memory, node lost) is a system
failure, which Ray retries up to ``max_retries`` times; a run then continues from its last
checkpoint. A case still failing after that comes back as a :class:`CaseFailure`.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import InputError, one_line
from .job import DONE, RunPlan, RunResult, quiet_warp, run_scene
from .spec import DEVICES

__all__ = ["FAULT_ENV", "Case", "CaseFailure", "run_cases"]

FAULT_ENV = "WARP_EROSION_SWEEP_KILL"
"""Test fault hook: the name of a case whose worker kills itself after the run's first frame,
in its first attempt (read by the driver and handed to the task, so a Ray started earlier sees it)."""


@dataclass(frozen=True)
class Case:
    """One unit of work: a name (progress, failures), a scene dict or None, and what to run."""

    name: str
    scene: dict | None
    task: RunPlan | Callable[..., Any]


@dataclass(frozen=True)
class CaseFailure:
    """A case that raised, or whose worker died more often than the retries allow."""

    name: str
    message: str

    def line(self) -> str:
        return f"{self.name}: failed: {self.message}"


def run_cases(
    cases: Sequence[Case | tuple],
    *,
    device: str = "auto",
    workers: int | None = None,
    address: str | None = None,
    max_retries: int = 3,
    in_process: bool = False,
    progress: bool = True,
    on_result: Callable[[int, Any], None] | None = None,
    description: str = "runs",
) -> list[Any]:
    """Run ``cases`` (each a :class:`Case` or a ``(name, scene, task)`` tuple) and return their
    results in the order given, whichever finished first; ``on_result(index, result)`` is called
    as each one comes back. A Ray this process already started (``ray.init``) is used as it is and
    left running; one started here is shut down at the end.

    Raises:
        InputError: bad options, Ray missing, or a cluster that cannot be reached or has no GPU
            for ``device="cuda"``.
    """
    cases = [c if isinstance(c, Case) else Case(*c) for c in cases]
    if device not in DEVICES:
        raise InputError(f"device {device!r}: expected one of {', '.join(DEVICES)}")
    if workers is not None and workers < 1:
        raise InputError(f"--workers {workers}: expected a positive integer")
    if max_retries < 0:
        raise InputError(f"--max-retries {max_retries}: expected 0 or more")
    kill = os.environ.get(FAULT_ENV, "")
    bar = _Progress(len(cases), progress, description)
    results: list[Any] = [None] * len(cases)

    def done(index: int, result: Any) -> None:
        results[index] = result
        bar.update(cases[index].name, result)
        if on_result is not None:
            on_result(index, result)

    if not cases:  # nothing to run (a resumed sweep whose runs all ended): no Ray to start
        return results
    try:
        if in_process:
            from ..device import resolve_device

            quiet_warp()
            resolved = resolve_device(device)
            bar.start()
            for i, case in enumerate(cases):
                done(i, _execute(case, resolved))  # no fault hook: it would end this process
        else:
            _run_on_ray(cases, device, workers, address, max_retries, kill, done, bar)
    finally:
        bar.close()
    return results


def _execute(case: Case, device: str, kill: bool = False) -> Any:
    """A case's work, in whichever process runs it. Exceptions come back as values, so that
    Ray retries only what it should: the death of the worker, not an error of the case."""
    try:
        if isinstance(case.task, RunPlan):
            return run_scene(case.name, case.scene or {}, case.task, device, kill_after_first_frame=kill)
        if case.scene is None:
            return case.task(device=device)
        return case.task(case.scene, device=device)
    except Exception as exc:
        return CaseFailure(case.name, one_line(f"{type(exc).__name__}: {exc}"))


@functools.cache
def _remote(gpu: bool):
    """:func:`_execute` as a Ray task holding one CPU core, or one GPU (then Ray gives each task
    a fresh worker process, ``max_calls=1``, so each CUDA context sees only its own GPU)."""
    import ray

    return ray.remote(num_cpus=1, num_gpus=1 if gpu else 0)(_execute)


def _run_on_ray(cases, device, workers, address, max_retries, kill, done, bar) -> None:
    try:
        import ray
    except ImportError:
        raise InputError(
            "the sweep runs on Ray, which is not installed: pip install 'warp_erosion[cluster]' "
            "(or run the cases one after another with --in-process)"
        ) from None
    owned, dashboard = _connect(ray, address, workers)
    if dashboard:
        bar.write(f"Ray dashboard: {dashboard}")
    try:
        gpus = ray.cluster_resources().get("GPU", 0)
        if device == "cuda" and not gpus:
            raise InputError("--device cuda: the Ray cluster has no GPU; use --device cpu or auto")
        gpu = device != "cpu" and gpus > 0
        task = _remote(gpu).options(max_retries=max_retries, retry_exceptions=False)
        worker_device = "cuda" if gpu else "cpu"  # Ray sets CUDA_VISIBLE_DEVICES to the task's GPU
        window = workers or len(cases)
        bar.start()
        queue = list(enumerate(cases))[::-1]
        pending: dict[Any, int] = {}
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    i, case = queue.pop()
                    pending[task.remote(case, worker_device, case.name == kill)] = i
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    i = pending.pop(ref)
                    done(i, _collect(ray, ref, cases[i], max_retries))
        except BaseException:  # Ctrl-C: stop what runs; finished runs and checkpoints stay
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if owned:
            ray.shutdown()


def _collect(ray, ref, case: Case, max_retries: int) -> Any:
    try:
        return ray.get(ref)
    except ray.exceptions.RayError as exc:
        first = one_line(str(exc))[:300]
        return CaseFailure(
            case.name, f"its worker failed {max_retries + 1} times (retries: {max_retries}): {first}"
        )


def _connect(ray, address: str | None, workers: int | None) -> tuple[bool, str]:
    """Start or join Ray: whether this call did (and must shut it down), and the dashboard's
    address (empty where there is none: plain ``ray`` without the ``[default]`` extra)."""
    if ray.is_initialized():
        return False, ""
    # Workers' output stays in Ray's log files: the console is the progress bar's, and each run
    # logs into its own folder (run.log).
    options: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
    try:
        if address:
            context = ray.init(address=address, **options)
        else:
            context = ray.init(num_cpus=workers or os.cpu_count() or 1, **options)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = f"--address {address}" if address else "a local Ray"
        raise InputError(f"{where}: cannot start or reach Ray: {one_line(str(exc))[:300]}") from None
    url = getattr(context, "dashboard_url", None) or ""
    return True, url if not url or "://" in url else f"http://{url}"


class _Progress:
    """One bar over the cases, started once they can run (an error before then prints alone);
    each case's last line printed above it as it comes back."""

    def __init__(self, total: int, enabled: bool, description: str):
        self.total, self.enabled, self.description = total, enabled, description
        self.bar = None
        self.counts: dict[str, int] = {}

    def start(self) -> None:
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(
                total=self.total,
                unit="run",
                desc=self.description,
                disable=not self.enabled,
                dynamic_ncols=True,
            )

    def update(self, name: str, result: Any) -> None:
        if isinstance(result, RunResult):
            status, line = result.status, result.line()
        elif isinstance(result, CaseFailure):
            status, line = "failed", result.line()
        else:
            status, line = DONE, f"{name}: done"
        self.counts[status] = self.counts.get(status, 0) + 1
        self.start()
        self.write(line)
        self.bar.set_postfix_str(", ".join(f"{n} {s}" for s, n in self.counts.items()), refresh=False)
        self.bar.update(1)

    def write(self, line: str) -> None:
        from tqdm import tqdm

        if self.enabled:
            tqdm.write(line)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
