"""Command line: ``python -m warp_erosion.sweep sweep.toml [--workers N] [--address auto] ...``.

A thin shell over :func:`~warp_erosion.sweep.load_sweep` and :func:`~warp_erosion.sweep.run_sweep`.
Exit codes: 0 every run done, 2 bad input (one ``error:`` line per problem, every run's before any
run starts), 3 the sweep ended but some run blew up or failed (see the table), 130 interrupted
(finished runs and each run's checkpoint are kept: continue with ``--resume``).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
import typing

from ..errors import InputError, one_line
from .driver import run_sweep
from .job import DONE
from .spec import DEVICES, SweepError, load_sweep
from .table import MARKDOWN_FILE


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one ``error:`` line and exit 2, like every other bad input."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"error: {one_line(message)} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m warp_erosion.sweep",
        description="Run a scene over a grid or list of overrides, each run a Ray task; one results table.",
    )
    p.add_argument(
        "sweep", help="sweep file (TOML: [sweep] scene = ..., [grid] and/or [[runs]]; see docs/sweep.md)"
    )
    p.add_argument("--output", default=None, help="folder of the sweep's folder (overrides [sweep].output)")
    p.add_argument("--frames", type=int, default=None, help="frames per run (overrides [sweep].frames)")
    p.add_argument(
        "--device", choices=DEVICES, default=None, help="auto (a GPU per run where Ray has GPUs), cpu or cuda"
    )
    p.add_argument(
        "--workers", type=int, default=None, help="runs at once (default: one per GPU, else one per CPU core)"
    )
    p.add_argument(
        "--address",
        default=None,
        help="an existing Ray cluster: auto (the one this node belongs to) or ray://head:10001 "
        "(default: start a local Ray)",
    )
    p.add_argument(
        "--max-retries",
        type=int,
        default=3,
        help="times Ray reruns a run whose worker died (killed, out of memory, node lost); default 3",
    )
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs that ended; run the others (from their checkpoints)",
    )
    again.add_argument(
        "--overwrite", action="store_true", help="replace the files of an earlier sweep's runs"
    )
    p.add_argument(
        "--in-process", action="store_true", help="no Ray: the runs one after another in this process"
    )
    p.add_argument("--list", action="store_true", help="validate every run and list them; run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar or run lines")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s", force=True)
    try:
        if args.frames is not None and args.frames <= 0:
            raise InputError(f"--frames {args.frames}: expected a positive integer")
        sweep = load_sweep(args.sweep, output=args.output, frames=args.frames, device=args.device)
        if args.list:
            print(f"{sweep.name}: {len(sweep.runs)} runs of {sweep.scene} into {sweep.directory}")
            for run in sweep.runs:
                print(f"  {run.id}")
            return 0
        start = time.perf_counter()
        rows = run_sweep(
            sweep,
            workers=args.workers,
            address=args.address,
            max_retries=args.max_retries,
            resume=args.resume,
            overwrite=args.overwrite,
            in_process=args.in_process,
            progress=not args.quiet,
        )
    except SweepError as exc:
        for line in exc.errors:
            print(f"error: {line}", file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: finished runs are kept; continue with --resume", file=sys.stderr)
        return 130
    counts: dict[str, int] = {}
    for row in rows:
        counts[row.status] = counts.get(row.status, 0) + 1
    summary = ", ".join(f"{n} {status}" for status, n in counts.items())
    print(
        f"{sweep.name}: {len(rows)} runs ({summary}) in {time.perf_counter() - start:.1f} s; "
        f"table: {sweep.directory / MARKDOWN_FILE}"
    )
    return 0 if counts.get(DONE, 0) == len(rows) else 3


if __name__ == "__main__":
    sys.exit(main())
