"""Command line: ``warp-erosion [scene.toml] [--device ...] [--frames N] [--set key=value] ...``
(also ``python -m warp_erosion.run``).

A thin shell over the Python API: load the scene (with ``--set`` overrides,
:func:`warp_erosion.overrides.apply_overrides`), make its output folder ready
(:func:`warp_erosion.output.prepare_run_directory`: created and checked before anything is
sampled; an earlier run's files refused unless ``--overwrite`` or ``--resume``), build a
:class:`Simulation`, resume it if asked (:func:`warp_erosion.output.resume`), run it with the
writers the scene asks for (:func:`warp_erosion.output.writers_for`) and a progress bar, print a
summary. Exit codes: 0 done (or nothing left to run), 2 bad input (one line, no traceback), 3 the
simulation blew up (or a writer refused a non-finite value), 130 interrupted (finished frames are
kept).
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DEFAULT_SCENE = "bunny_erosion"
log = logging.getLogger("warp_erosion")

_NO_DRIVER = "Could not find or load the NVIDIA CUDA driver"
"""What Warp's native library prints on stderr at initialisation when no CUDA driver loads."""


def _prog() -> str:
    """The program name as it was run: ``warp-erosion`` through the console script, else the
    module form (``python -m`` gives argv[0] as the path of this file)."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    if name in ("", "-c", "run.py", "__main__.py") or name.endswith(".py"):
        return "python -m warp_erosion.run"
    return name


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=_prog(),
        description="Run a warp_erosion scene (SPH fluid eroding point clouds) and write its frames.",
    )
    p.add_argument(
        "scene",
        nargs="?",
        default=DEFAULT_SCENE,
        help=f"scene TOML file or built-in scene name (default: {DEFAULT_SCENE})",
    )
    p.add_argument(
        "--device", default="auto", help="cpu, cuda, cuda:N or auto (CUDA when present; the default)"
    )
    p.add_argument("--frames", type=int, default=None, help="frames to simulate (overrides the scene)")
    p.add_argument("--output", default=None, help="output directory (overrides [output].directory)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene key by its dotted path, the value in TOML (repeatable): "
        "--set fluid.spacing=0.02 --set solid.0.erosion_rate=2 --set render.color_by=speed",
    )
    p.add_argument("--images", action="store_true", help="write a PNG of each frame ([render] images = true)")
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="continue from the checkpoint of an interrupted run in the output directory",
    )
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the files of an earlier run in the output directory (only the files a run "
        "writes; anything else there stays)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="refuse a fixed time step above the stability bound (instead of warning)",
    )
    p.add_argument(
        "--plan",
        action="store_true",
        help="print the passes the scene will run (and those left out, and why); run nothing",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar, warnings and errors only")
    p.add_argument("--verbose", action="store_true", help="debug logging, Warp's banner and module loads")
    return p


class _BarSafeHandler(logging.Handler):
    """Log records written above the progress bar (``tqdm.write``) instead of through it."""

    def emit(self, record: logging.LogRecord) -> None:
        from tqdm import tqdm

        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # logging must never raise
            self.handleError(record)


def _init_warp(device: str, verbose: bool) -> None:
    """Initialise Warp quietly: its banner and module-load lines only with ``--verbose``, and,
    with ``--device cpu``, no warning that no CUDA driver loads (nobody asked for one).

    The banner and module loads go through ``wp.config.log_level``. The driver warning is
    printed by Warp's native library straight onto file descriptor 2, with no setting to turn it
    off (Warp 1.20), so for ``--device cpu`` stderr is caught around ``wp.init()`` and passed on
    without that one line.
    """
    import warp as wp

    wp.config.log_level = wp.LOG_DEBUG if verbose else wp.LOG_WARNING
    if device != "cpu" or verbose:
        wp.init()
        return
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no file descriptor 2 to catch
        wp.init()
        return
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        caught.seek(0)
        text = caught.read().decode("utf-8", errors="replace")
    kept = [line for line in text.splitlines(keepends=True) if _NO_DRIVER not in line]
    if kept:
        sys.stderr.write("".join(kept))
        sys.stderr.flush()


def _load_config(args):
    """The scene's configuration with ``--images`` and ``--set`` applied, validated."""
    from .config import load_scene_config
    from .overrides import apply_overrides

    config = load_scene_config(args.scene)
    overrides = (["render.images=true"] if args.images else []) + list(args.overrides)
    return apply_overrides(config, overrides)


def _print_plan(sim) -> None:
    print(
        f"scene {sim.scene.name!r}: {sim.particle_count} particles on {sim.device}, "
        f"dt = {sim.dt:.3g} s ({sim.steps_per_frame} steps/frame; bound {sim.dt_bound:.3g} s "
        f"from the {sim.dt_limit} limit), h = {sim.smoothing_length:g} m"
    )
    passes = sim.plan()
    for stage in dict.fromkeys(p.stage for p in passes):  # in the order the plan reports them
        print(f"{stage}:")
        for p in passes:
            if p.stage == stage:
                mark = "run " if p.enabled else "skip"
                kernel = f"in {p.kernel}" if p.fused else p.kernel
                when = f" [only {p.when}]" if p.when and p.enabled else ""
                print(f"  [{mark}] {p.name:<22} {kernel:<26} {p.reason}{when}")


class _InsideWatch:
    """Fluid particles inside solids, frame by frame (the ``fluid_in_solids`` pass): an info
    line for each frame that has some, and the figures for the summary."""

    def __init__(self, sim):
        self.sim = sim
        self.last: int | None = None
        self.most = 0
        self.most_frame = 0
        self._read_at = -1

    def frame_done(self) -> None:
        """Read the count of the frame that just ended (once per frame)."""
        from .passes.frame import fluid_in_solids

        if self.sim.frame == self._read_at:
            return
        count = fluid_in_solids(self.sim.workspace)
        if count is None:
            return
        self._read_at = self.sim.frame
        self.last = count
        if count > self.most:
            self.most, self.most_frame = count, self.sim.frame
        if count:
            log.info(
                "frame %d: %d fluid particles inside solids (fluid that hits a solid faster than "
                "about half [fluid].sound_speed tunnels into it)",
                self.sim.frame,
                count,
            )

    def summary(self) -> str | None:
        if self.last is None:
            return None
        most = f" (at most {self.most}, at frame {self.most_frame})" if self.most > self.last else ""
        return f"{self.last} fluid particles at the last frame{most}"


def _print_summary(sim, status: str, frames: int, wall: float, steps_run: int, writers, out_dir, inside):
    from .model import SOLID

    scene = sim.scene
    print(f"{scene.name}: {status}")
    print(
        f"  particles   {sim.particle_count} ({scene.fluid_particle_count} fluid, "
        f"{scene.solid_particle_count} solid at the start)"
    )
    if sim.features.erosion:
        budget = sim.mass_budget()
        solid0 = float(scene.particles.mass[scene.particles.phase == SOLID].astype(np.float64).sum())
        eroded = max(0.0, 1.0 - budget.intact / max(solid0, 1e-30))
        print(
            f"  erosion     {100 * eroded:.2f}% of the solid mass eroded, {budget.detached} "
            f"samples detached into the fluid"
        )
    in_solids = inside.summary()
    if in_solids is not None:
        print(f"  in solids   {in_solids}")
    print(f"  frames      {sim.frame} of {frames}, t = {sim.time:.4g} s")
    print(f"  steps       {sim.step_count} (dt = {sim.dt:.3g} s)")
    print(f"  wall time   {wall:.2f} s ({steps_run / max(wall, 1e-9):.0f} steps/s)")
    print(f"  device      {sim.device} ({sim.device.name})")
    # What the run's folder holds of this run, as it is on disk now: every frame, render and PLY,
    # the USD cache's frame layers and the checkpoint (those of the run resumed included).
    from .output import run_files

    files = run_files(sim.config, out_dir)
    print(
        f"  output      {len(files)} files in {out_dir}"
        + (f" ({files[0].name} … {files[-1].name})" if files else "")
    )
    for w in writers:
        describe = getattr(w, "describe", None)  # a writer with more to say (the USD layout)
        if describe is not None:
            print(f"{'':14}{describe()}")


def _missing_folders(directory: Path) -> list[Path]:
    """``directory`` and those of its parents that do not exist yet, innermost first: what
    preparing the run's folder will create."""
    missing = []
    for folder in (directory, *directory.parents):
        try:
            if folder.exists():
                break
        except OSError:  # a name too long for the file system: preparing the folder says so
            pass
        missing.append(folder)
    return missing


def _remove_if_empty(created: list[Path]) -> None:
    """Remove the folders this run created (innermost first) while they are empty, so a scene
    refused after its folder was prepared (an overlap found while sampling, say) leaves nothing
    behind. A folder that holds anything stays, and so do those above it."""
    for folder in created:
        try:
            folder.rmdir()  # only an empty folder goes
        except OSError:
            return


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    created: list[Path] = []  # filled once the run's folder is known
    try:
        code = _main(args, created)
    except BaseException:  # Ctrl-C while sampling, or an error we did not foresee
        _remove_if_empty(created)
        raise
    if code:
        _remove_if_empty(created)
    return code


def _main(args: argparse.Namespace, created: list[Path]) -> int:
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    handler = _BarSafeHandler()
    handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    logging.basicConfig(level=level, handlers=[handler])  # a no-op where logging is set up already
    log.setLevel(level)
    # Warp reports module loads through logging too; only --verbose shows them.
    logging.getLogger("warp").setLevel(logging.DEBUG if args.verbose else logging.WARNING)
    _init_warp(args.device, args.verbose)

    from . import output
    from .config import scene_path
    from .device import resolve_device
    from .errors import InputError
    from .scene import Scene
    from .solver import Simulation, SimulationBlowUp

    try:
        if args.frames is not None and args.frames <= 0:
            raise InputError(f"--frames {args.frames}: expected a positive integer")
        device = resolve_device(args.device)
        config = _load_config(args)
        out_dir = Path(args.output or config.output.directory) / config.name
        if not args.plan:  # before anything is sampled: a folder that cannot be written ends here
            created[:] = _missing_folders(out_dir)
            removed = output.prepare_run_directory(
                config, out_dir, resume=args.resume, overwrite=args.overwrite
            )
            if removed:
                log.info(
                    "removed %d files of an earlier run or interrupted write in %s", len(removed), out_dir
                )
        scene = Scene(config, source=scene_path(args.scene), device=device)
        # A run option, not a config edit: the checkpoint fingerprint is the same either way, so
        # --resume works with or without it. Without the flag the scene's [simulation].strict holds.
        sim = Simulation(scene, device=device, strict=True if args.strict else None)
        if args.plan:
            _print_plan(sim)
            return 0
        frames = args.frames if args.frames is not None else scene.config.simulation.frames
        if args.resume:
            output.resume(sim, out_dir)
            if sim.frame >= frames:
                print(
                    f"{scene.name}: nothing left to run: {out_dir} holds frames up to {sim.frame} and "
                    f"{frames} were asked for; give a larger --frames to continue it"
                )
                return 0
            log.info("resuming %s after frame %d (t = %.4g s)", scene.name, sim.frame, sim.time)
        writers = output.writers_for(sim, out_dir, resume=args.resume)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    from tqdm import tqdm

    bar = tqdm(
        total=frames, initial=sim.frame, unit="frame", disable=args.quiet, dynamic_ncols=True, desc=scene.name
    )
    first_step = sim.step_count
    start = time.perf_counter()
    inside = _InsideWatch(sim)

    def on_frame(s) -> None:
        elapsed = time.perf_counter() - start
        bar.set_postfix_str(
            f"t={s.time:.3f}s {(s.step_count - first_step) / elapsed:.0f} steps/s "
            f"{s.particle_count} particles",
            refresh=False,
        )
        bar.update(1)
        inside.frame_done()

    def _terminate(signum, frame):  # a job scheduler's SIGTERM stops the run like Ctrl-C
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    code = 0
    status = "done"
    try:
        sim.run(frames=frames - sim.frame, on_frame=on_frame, writers=writers)
    except SimulationBlowUp as exc:
        status, code = f"stopped: {exc}", 3
        inside.frame_done()  # a frame whose end-of-frame check failed was counted, not yet read
    except KeyboardInterrupt:
        status, code = (
            (
                f"interrupted during frame {sim.frame + 1}; frames up to {sim.frame} are "
                f"complete (continue with --resume)"
            ),
            130,
        )
    except InputError as exc:  # a writer that could not write where the scene points it
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        bar.close()
    wall = time.perf_counter() - start
    _print_summary(sim, status, frames, wall, sim.step_count - first_step, writers, out_dir, inside)
    return code


if __name__ == "__main__":
    sys.exit(main())
