"""Command line: ``python -m warp_erosion.run [scene.toml] [--device ...] [--frames N] ...``.

A thin shell over the Python API: load the scene, build a :class:`Simulation`, run it with a
progress bar, write the frames, print a summary. Exit codes: 0 done, 2 bad input (one line,
no traceback), 3 the simulation blew up, 130 interrupted (finished frames are kept).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

DEFAULT_SCENE = "drop"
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
    for stage in ("setup", "step", "check"):
        print(f"{stage}:")
        for p in sim.plan():
            if p.stage == stage:
                mark = "run " if p.enabled else "skip"
                print(f"  [{mark}] {p.name:<22} {p.kernel:<26} {p.reason}")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s")
    # Warp reports module loads through logging; only --verbose shows them.
    logging.getLogger("warp").setLevel(logging.DEBUG if args.verbose else logging.WARNING)

    import warp as wp

    wp.config.log_level = wp.LOG_DEBUG if args.verbose else wp.LOG_WARNING
    from .config import SceneError
    from .output import NpzFrameWriter
    from .scene import load_scene
    from .simulation import Simulation, SimulationBlowUp

    try:
        if args.frames is not None and args.frames <= 0:
            raise SceneError(f"--frames {args.frames}: expected a positive integer")
        scene = load_scene(args.scene)
        sim = Simulation(scene, device=args.device)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    if args.plan:
        _print_plan(sim)
        return 0

    frames = args.frames if args.frames is not None else scene.config.simulation.frames
    out_dir = Path(args.output or scene.config.output.directory) / scene.name
    writer = NpzFrameWriter(out_dir / "frames")
    writers = [writer]

    from tqdm import tqdm

    bar = tqdm(total=frames, unit="frame", disable=args.quiet, dynamic_ncols=True, desc=scene.name)
    start = time.perf_counter()

    def on_frame(s) -> None:
        for w in writers:
            w.write(s)
        elapsed = time.perf_counter() - start
        bar.set_postfix_str(
            f"t={s.time:.3f}s {s.step_count / elapsed:.0f} steps/s {s.particle_count} particles",
            refresh=False,
        )
        bar.update(1)

    code = 0
    status = "done"
    try:
        sim.run(frames=frames, on_frame=on_frame)
    except SimulationBlowUp as exc:
        status, code = f"stopped: {exc}", 3
    except KeyboardInterrupt:
        status, code = f"interrupted after frame {sim.frame}", 130
    finally:
        bar.close()
        for w in writers:
            w.close()
    wall = time.perf_counter() - start
    files = [f for w in writers for f in w.files]
    print(f"{scene.name}: {status}")
    print(f"  particles   {sim.particle_count} ({scene.fluid_particle_count} fluid)")
    print(f"  frames      {sim.frame} of {frames}, t = {sim.time:.4g} s")
    print(f"  steps       {sim.step_count} (dt = {sim.dt:.3g} s)")
    print(f"  wall time   {wall:.2f} s ({sim.step_count / max(wall, 1e-9):.0f} steps/s)")
    print(f"  device      {sim.device} ({sim.device.name})")
    print(
        f"  output      {len(files)} files in {out_dir}"
        + (f" ({files[0].name} … {files[-1].name})" if files else "")
    )
    return code


if __name__ == "__main__":
    sys.exit(main())
