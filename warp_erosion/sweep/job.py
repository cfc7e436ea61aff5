"""One run of a sweep, as a worker executes it: the command line's steps, then the run's figures.

:func:`run_scene` does what ``python -m warp_erosion.run`` does for one scene:
:func:`~warp_erosion.load_scene`, :class:`~warp_erosion.Simulation`, the run's folder made ready
(:func:`~warp_erosion.output.prepare_run_directory`), :func:`~warp_erosion.output.writers_for`,
``sim.run(writers=...)``. A checkpoint of the same scene in the folder (left by an earlier attempt
whose worker died, or by an interrupted sweep continued with ``--resume``) is continued with
:func:`~warp_erosion.output.resume`, which gives the same state, bit for bit, as a run never
stopped; so the folder is prepared once the simulation is built and its fingerprint known (the
command line prepares it first, as its ``--resume`` is the user's choice). A blow-up or any other error ends the run with its row, never the sweep. Nothing here
knows about Ray: the runner calls it in a Ray task or, with ``in_process``, in a loop.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import one_line

__all__ = [
    "BLEW_UP",
    "DONE",
    "ERROR",
    "LOG_FILE",
    "RESULT_FILE",
    "STATUSES",
    "RunPlan",
    "RunResult",
    "quiet_warp",
    "read_result",
    "run_scene",
]

DONE, BLEW_UP, ERROR = "done", "blew up", "error"
STATUSES = (DONE, BLEW_UP, ERROR)
"""A run's outcome: all its frames; stopped by :class:`~warp_erosion.SimulationBlowUp` (the state
went non-finite or too fast); or anything else raised (bad input the scene check cannot see, a
full disk, a worker that died more often than the retries allow)."""

RESULT_FILE = "result.json"
"""A finished run's row in its folder, written last: what ``--resume`` reads to skip it."""
LOG_FILE = "run.log"
"""The run's log lines (the warnings and notes the command line would print)."""


@dataclass(frozen=True)
class RunPlan:
    """How a case runs as a sweep run does: where its files go and how many frames."""

    directory: str
    """The run's folder (its frames, USD cache, renders, checkpoint, ``result.json``)."""
    frames: int | None = None
    """Frames to simulate in all (default: the scene's ``[simulation].frames``); a continued
    run simulates only those its checkpoint lacks."""


@dataclass
class RunResult:
    """One row of the results table."""

    run: str
    overrides: dict[str, Any] = field(default_factory=dict)
    status: str = ERROR
    frames: int = 0
    """Frames completed."""
    steps: int = 0
    sim_time: float = 0.0
    """Simulated time reached [s]."""
    wall_s: float = 0.0
    """Wall time of the time loop [s] (the command line's ``wall time``: no set-up)."""
    setup_s: float = 0.0
    """Wall time of loading the scene, sampling it and building the simulation [s]."""
    device: str = ""
    host: str = ""
    particles: int = 0
    eroded_percent: float = math.nan
    """Solid mass eroded [%]: 100 (1 - intact / initial solid mass), from
    :meth:`~warp_erosion.Simulation.mass_budget`; NaN without solids."""
    density_error: float = math.nan
    """max |ρ/ρ0 - 1| over the fluid at the end. Splashed particles with few neighbours read
    low (kernel truncation), so this is near 1 once a flow breaks up; ``compression`` is the
    weakly compressible error."""
    compression: float = math.nan
    """max (ρ/ρ0 - 1) over the fluid at the end: the largest compression, which weakly
    compressible SPH keeps near Mach² (~1% at Mach 0.1)."""
    resumed_from: int = 0
    """The frame it continued from (an earlier attempt's checkpoint), 0 for a run from the start."""
    digest: str = ""
    """SHA-256 (first 16 hex digits) of the final persistent particle state and counters: equal
    digests mean the same result, bit for bit."""
    message: str = ""
    """Why it stopped (the blow-up report, the error), one line."""
    warnings: int = 0
    """Warnings it logged (in its folder's ``run.log``)."""

    def line(self) -> str:
        """The run's last status line, as the progress shows it."""
        plural = "s" if self.warnings > 1 else ""
        notes = f" ({self.warnings} warning{plural} in {LOG_FILE})" if self.warnings else ""
        if self.status != DONE:
            return f"{self.run}: {self.status}: {self.message}{notes}"
        eroded = "" if math.isnan(self.eroded_percent) else f", {self.eroded_percent:.2f}% eroded"
        return (
            f"{self.run}: done, {self.frames} frames, {self.steps} steps, t = {self.sim_time:.4g} s, "
            f"{self.wall_s:.2f} s on {self.device}{eroded}, max |rho/rho0 - 1| {self.density_error:.3g}{notes}"
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunResult:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names})


def run_scene(
    name: str,
    scene: dict,
    plan: RunPlan,
    device: str = "auto",
    *,
    overrides: dict[str, Any] | None = None,
    kill_after_first_frame: bool = False,
) -> RunResult:
    """Run ``scene`` (a scene dict) into ``plan.directory`` on ``device`` and measure it.

    ``kill_after_first_frame`` is the fault hook of the tests: the first attempt's process ends
    itself (``os._exit``) after its first frame's files are written, as a node that is lost
    mid-run; a marker beside the run's folder makes later attempts run normally.
    """
    result = RunResult(run=name, overrides=dict(overrides or {}), host=socket.gethostname())
    directory = Path(plan.directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        (directory / RESULT_FILE).unlink(missing_ok=True)  # a stale row must never outlive a new run
    except OSError as exc:
        result.message = one_line(f"run folder {directory}: {exc.strerror or exc}")
        return result
    started = time.perf_counter()
    with _RunLog(directory / LOG_FILE) as log:
        try:
            sim, writers, frames, fingerprint = _start(scene, plan, device, result)
            result.setup_s = time.perf_counter() - started
            _run(sim, writers, frames, directory, result, kill_after_first_frame)
        except Exception as exc:  # the row says what happened; the sweep goes on
            result.status, result.message = _failure(exc)
            fingerprint = ""
            logging.getLogger("warp_erosion").error("%s", result.message)
        result.warnings = log.warnings
    _write_result(directory, result, fingerprint, plan.frames)
    return result


def _start(scene: dict, plan: RunPlan, device: str, result: RunResult):
    """The command line's set-up: the folder, the scene, the simulation, a resume if one is due."""
    from .. import output
    from ..config import load_scene_config
    from ..scene import load_scene
    from ..solver import Simulation

    quiet_warp()
    directory = Path(plan.directory)
    config = load_scene_config(scene)
    previous = _checkpoint_fingerprint(directory)
    sim = Simulation(load_scene(scene, device=device), device=device)
    fingerprint = sim.config_fingerprint()
    resume = previous == fingerprint  # another scene's checkpoint is replaced, not continued
    output.prepare_run_directory(config, directory, resume=resume, overwrite=not resume)
    if resume:
        output.resume(sim, directory)
        result.resumed_from = sim.frame
        logging.getLogger("warp_erosion").info("continuing after frame %d (t = %.4g s)", sim.frame, sim.time)
    result.device = f"{sim.device} ({sim.device.name})"
    result.particles = sim.particle_count
    frames = plan.frames if plan.frames is not None else sim.config.simulation.frames
    writers = output.writers_for(sim, directory, resume=resume)
    return sim, writers, frames, fingerprint


def _run(sim, writers: list, frames: int, directory: Path, result: RunResult, kill: bool) -> None:
    from ..solver import SimulationBlowUp

    def on_frame(s) -> None:
        if kill and not _marker(directory).exists():
            _marker(directory).touch()
            os._exit(1)  # the test's lost worker: no clean-up, no result, as a killed process

    start = time.perf_counter()
    try:
        sim.run(frames=max(0, frames - sim.frame), writers=writers, on_frame=on_frame)
        result.status = DONE
    except SimulationBlowUp as exc:
        result.status, result.message = BLEW_UP, one_line(str(exc))
    finally:
        result.wall_s = time.perf_counter() - start
        try:
            _measure(sim, result)
        except Exception as exc:  # a state that cannot be read back: the row keeps its status
            logging.getLogger("warp_erosion").error("measuring the final state: %s", exc)


def _measure(sim, result: RunResult) -> None:
    """The figures of the table, from the state the run ended in."""

    result.frames, result.steps, result.sim_time = sim.frame, sim.step_count, float(sim.time)
    budget = sim.mass_budget()
    if budget.initial_solid > 0.0:
        result.eroded_percent = 100.0 * budget.eroded_fraction
    rho = sim.density()
    if rho.size:
        with np.errstate(all="ignore"):
            excess = rho / sim.config.fluid.rest_density - 1.0
            result.density_error = float(np.max(np.abs(excess)))
            result.compression = float(np.max(excess))
    result.digest = sim.state_digest()[:16]


def _failure(exc: BaseException) -> tuple[str, str]:
    from ..errors import InputError
    from ..solver import SimulationBlowUp

    if isinstance(exc, SimulationBlowUp):  # a writer's finite check before the loop's own
        return BLEW_UP, one_line(str(exc))
    if isinstance(exc, InputError):
        return ERROR, one_line(str(exc))
    return ERROR, one_line(f"{type(exc).__name__}: {exc}")


def _checkpoint_fingerprint(directory: Path) -> str | None:
    """The scene fingerprint of the checkpoint in ``directory``; None if there is none usable."""
    from ..errors import InputError
    from ..output import CHECKPOINT_FILE, load_checkpoint

    if not (directory / CHECKPOINT_FILE).is_file():
        return None
    try:
        return str(load_checkpoint(directory / CHECKPOINT_FILE)["fingerprint"])
    except InputError:  # a torn or foreign file: start over
        return None


def _marker(directory: Path) -> Path:
    return directory.parent / f".killed-{directory.name}"


def _write_result(directory: Path, result: RunResult, fingerprint: str, frames: int | None) -> None:
    from ..output import atomic_write

    record = {"result": result.to_dict(), "fingerprint": fingerprint, "frames": frames}
    text = json.dumps(record, indent=1, allow_nan=True).encode()
    try:
        atomic_write(directory / RESULT_FILE, lambda f: f.write(text))
    except OSError as exc:  # the row still goes back to the driver
        result.message = one_line(
            f"{result.message} (result.json not written: {exc.strerror or exc})".strip()
        )


def read_result(directory: str | Path) -> tuple[RunResult, str, int | None] | None:
    """The row, scene fingerprint and frames asked of the run whose folder is ``directory``, as
    it wrote them when it ended; None if it did not end (or the file is unreadable)."""
    path = Path(directory) / RESULT_FILE
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        return RunResult.from_dict(record["result"]), str(record["fingerprint"]), record["frames"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def quiet_warp() -> None:
    """No Warp banner or module-load lines in a worker's log (the command line's default)."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING


class _RunLog(logging.Handler):
    """While a run runs, the ``warp_erosion`` log goes to its ``run.log`` (INFO and above) and
    nowhere else: a sweep's console holds its progress bar, and a worker's console is a Ray log
    file nobody reads. Warnings are counted for the run's row."""

    def __init__(self, path: Path):
        super().__init__(logging.INFO)
        self.file = logging.FileHandler(path, mode="a", encoding="utf-8")
        self.file.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        self.logger = logging.getLogger("warp_erosion")
        self.warnings = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.warnings += record.levelno == logging.WARNING
        self.file.emit(record)

    def __enter__(self) -> _RunLog:
        self.saved = self.logger.level, self.logger.propagate
        self.logger.setLevel(logging.INFO)
        self.logger.propagate = False
        self.logger.addHandler(self)
        return self

    def __exit__(self, *exc: Any) -> None:
        self.logger.removeHandler(self)
        self.logger.setLevel(self.saved[0])
        self.logger.propagate = self.saved[1]
        self.file.close()
