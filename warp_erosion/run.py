"""Command line: ``python -m warp_erosion.run [scene.toml] [--device ...] [--frames N] ...``.

A thin shell over the Python API: load the scene, build a :class:`Simulation`, resume it if
asked (:func:`warp_erosion.output.resume`), run it with the writers the scene asks for
(:func:`warp_erosion.output.writers_for`) and a progress bar, print a summary. Exit codes: 0 done,
2 bad input (one line, no traceback), 3 the simulation blew up, 130 interrupted (finished frames
are kept).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time
from pathlib import Path

import numpy as np

DEFAULT_SCENE = "bunny_erosion"
log = logging.getLogger("warp_erosion")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m warp_erosion.run",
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
        "--resume",
        action="store_true",
        help="continue from the checkpoint of an interrupted run in the output directory",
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
    p.add_argument("--verbose", action="store_true", help="debug logging")
    return p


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
                print(f"  [{mark}] {p.name:<22} {kernel:<26} {p.reason}")


def _print_summary(sim, status: str, frames: int, wall: float, steps_run: int, files, out_dir) -> None:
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
    print(f"  frames      {sim.frame} of {frames}, t = {sim.time:.4g} s")
    print(f"  steps       {sim.step_count} (dt = {sim.dt:.3g} s)")
    print(f"  wall time   {wall:.2f} s ({steps_run / max(wall, 1e-9):.0f} steps/s)")
    print(f"  device      {sim.device} ({sim.device.name})")
    print(
        f"  output      {len(files)} files in {out_dir}"
        + (f" ({files[0].name} … {files[-1].name})" if files else "")
    )


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s")
    # Warp reports module loads through logging; only --verbose shows them.
    logging.getLogger("warp").setLevel(logging.DEBUG if args.verbose else logging.WARNING)

    import warp as wp

    wp.config.log_level = wp.LOG_DEBUG if args.verbose else wp.LOG_WARNING
    from . import output
    from .device import resolve_device
    from .errors import InputError
    from .scene import load_scene
    from .solver import Simulation, SimulationBlowUp

    try:
        if args.frames is not None and args.frames <= 0:
            raise InputError(f"--frames {args.frames}: expected a positive integer")
        device = resolve_device(args.device)
        scene = load_scene(args.scene, device=device)
        # A run option, not a config edit: the checkpoint fingerprint is the same either way, so
        # --resume works with or without it. Without the flag the scene's [simulation].strict holds.
        sim = Simulation(scene, device=device, strict=True if args.strict else None)
        if args.plan:
            _print_plan(sim)
            return 0
        frames = args.frames if args.frames is not None else scene.config.simulation.frames
        out_dir = Path(args.output or scene.config.output.directory) / scene.name
        if args.resume:
            output.resume(sim, out_dir)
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

    def on_frame(s) -> None:
        elapsed = time.perf_counter() - start
        bar.set_postfix_str(
            f"t={s.time:.3f}s {(s.step_count - first_step) / elapsed:.0f} steps/s "
            f"{s.particle_count} particles",
            refresh=False,
        )
        bar.update(1)

    def _terminate(signum, frame):  # a job scheduler's SIGTERM stops the run like Ctrl-C
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminate)
    code = 0
    status = "done"
    try:
        sim.run(frames=max(0, frames - sim.frame), on_frame=on_frame, writers=writers)
    except SimulationBlowUp as exc:
        status, code = f"stopped: {exc}", 3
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
    files = sorted({f for w in writers for f in w.files})
    _print_summary(sim, status, frames, wall, sim.step_count - first_step, files, out_dir)
    return code


if __name__ == "__main__":
    sys.exit(main())
