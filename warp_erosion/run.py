"""Command line: ``python -m warp_erosion.run [scene.toml] [--device ...] [--frames N] ...``.

A thin shell over the Python API: load the scene, build a :class:`Simulation`, run it with a
progress bar, write the frames, print a summary. Exit codes: 0 done, 2 bad input (one line,
no traceback), 3 the simulation blew up, 130 interrupted (finished frames are kept).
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
    for stage in ("setup", "step", "check"):
        print(f"{stage}:")
        for p in sim.plan():
            if p.stage == stage:
                mark = "run " if p.enabled else "skip"
                kernel = f"in {p.kernel}" if p.fused else p.kernel
                print(f"  [{mark}] {p.name:<22} {kernel:<26} {p.reason}")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s")
    # Warp reports module loads through logging; only --verbose shows them.
    logging.getLogger("warp").setLevel(logging.DEBUG if args.verbose else logging.WARNING)

    import warp as wp

    wp.config.log_level = wp.LOG_DEBUG if args.verbose else wp.LOG_WARNING
    from .config import SceneError
    from .device import resolve_device
    from .mesh import MeshError
    from .output import FrameRenderer, NpzFrameWriter, UsdFrameWriter, write_checkpoint
    from .scene import load_scene
    from .solver import Simulation, SimulationBlowUp

    try:
        if args.frames is not None and args.frames <= 0:
            raise SceneError(f"--frames {args.frames}: expected a positive integer")
        device = resolve_device(args.device)
        scene = load_scene(args.scene, device=device)
        if args.strict:
            scene.config.simulation.strict = True
        sim = Simulation(scene, device=device)
    except (SceneError, MeshError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    if args.plan:
        _print_plan(sim)
        return 0

    frames = args.frames if args.frames is not None else scene.config.simulation.frames
    out_cfg = scene.config.output
    out_dir = Path(args.output or out_cfg.directory) / scene.name
    checkpoint_path = out_dir / "checkpoint.npz"
    resumed = False
    if args.resume:
        if not checkpoint_path.is_file():
            print(f"error: --resume: no checkpoint {checkpoint_path}; run without --resume", file=sys.stderr)
            return 2
        try:
            with np.load(checkpoint_path) as data:
                sim.restore(data)
        except SceneError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        resumed = True
        log.info("resuming %s after frame %d (t = %.4g s)", scene.name, sim.frame, sim.time)
    writers = []
    if out_cfg.state:
        writers.append(NpzFrameWriter(out_dir / "frames"))
    if out_cfg.usd:
        try:
            writers.append(UsdFrameWriter(out_dir / out_cfg.usd, sim, resume=resumed))
        except (OSError, ValueError) as exc:
            print(f"error: [output].usd: {exc}", file=sys.stderr)
            return 2
    render_cfg = scene.config.render
    if render_cfg.images or render_cfg.animation:
        writers.append(FrameRenderer(out_dir / "renders", sim, animation=render_cfg.animation))
    extra_files = []
    if out_cfg.ply:
        from .sampling import write_ply

        out_dir.mkdir(parents=True, exist_ok=True)
        st = sim.state.numpy(("positions", "normals", "object_id", "phase"))
        for k, obj in enumerate(scene.solids):  # by object id: the particle order may change
            part = (st["object_id"] == k) & (st["phase"] == 1)
            extra_files.append(
                write_ply(out_dir / f"{obj.name}.ply", st["positions"][part], st["normals"][part])
            )
    if not resumed:
        for w in writers:  # frame 0: the initial state
            w.write(sim)
        write_checkpoint(checkpoint_path, sim)

    from tqdm import tqdm

    bar = tqdm(
        total=frames, initial=sim.frame, unit="frame", disable=args.quiet, dynamic_ncols=True, desc=scene.name
    )
    first_step = sim.step_count
    start = time.perf_counter()

    def on_frame(s) -> None:
        for w in writers:
            w.write(s)
        write_checkpoint(checkpoint_path, s)  # after the frame's files: never ahead of them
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
        sim.run(frames=max(0, frames - sim.frame), on_frame=on_frame)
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
    finally:
        bar.close()
        for w in writers:
            w.close()
    wall = time.perf_counter() - start
    files = sorted({f for w in writers for f in w.files}) + extra_files
    print(f"{scene.name}: {status}")
    print(
        f"  particles   {sim.particle_count} ({scene.fluid_particle_count} fluid, "
        f"{scene.solid_particle_count} solid at the start)"
    )
    if sim.has_erosion:
        budget = sim.mass_budget()
        solid0 = float(scene.particles.mass[scene.particles.phase == 1].astype(np.float64).sum())
        eroded = max(0.0, 1.0 - budget.intact / max(solid0, 1e-30))
        print(
            f"  erosion     {100 * eroded:.2f}% of the solid mass eroded, {budget.detached} "
            f"samples detached into the fluid"
        )
    print(f"  frames      {sim.frame} of {frames}, t = {sim.time:.4g} s")
    print(f"  steps       {sim.step_count} (dt = {sim.dt:.3g} s)")
    steps_run = sim.step_count - first_step
    print(f"  wall time   {wall:.2f} s ({steps_run / max(wall, 1e-9):.0f} steps/s)")
    print(f"  device      {sim.device} ({sim.device.name})")
    print(
        f"  output      {len(files)} files in {out_dir}"
        + (f" ({files[0].name} … {files[-1].name})" if files else "")
    )
    return code


if __name__ == "__main__":
    sys.exit(main())
