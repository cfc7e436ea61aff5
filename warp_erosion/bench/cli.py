"""``python -m warp_erosion.bench``: parse the flags, resolve the device, print the table and, with
``--markdown``, write it as this device's section of a Markdown file. Everything it prints is
built by :mod:`~warp_erosion.bench.suite` and :mod:`~warp_erosion.bench.table`."""

from __future__ import annotations

import argparse
import difflib
import logging
import shlex
import sys

import warp as wp

from ..device import resolve_device
from ..errors import InputError
from .peer import differences_markdown
from .suite import run_benchmarks
from .table import GROUPS, device_key, format_table, write_markdown

__all__ = ["main"]


def _parse_groups(text: str) -> tuple[str, ...]:
    names = tuple(g.strip() for g in text.split(",") if g.strip())
    for name in names:
        if name not in GROUPS:
            close = difflib.get_close_matches(name, GROUPS, n=1)
            hint = f' (did you mean "{close[0]}"?)' if close else ""
            raise argparse.ArgumentTypeError(f"unknown group {name!r}{hint}; groups: {','.join(GROUPS)}")
    return names


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m warp_erosion.bench",
        description="One benchmark table for warp_erosion, every row measured now on one device.",
    )
    p.add_argument("--device", default="auto", help="cpu, cuda, cuda:N or auto (CUDA when present)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="fewer steps per timed batch, smaller module sizes, no largest-size search",
    )
    p.add_argument("--full", action="store_true", help="on CPU, also the 1e6-particle solver row")
    p.add_argument(
        "--only",
        type=_parse_groups,
        default=GROUPS,
        help=f"comma-separated groups (default: {','.join(GROUPS)})",
    )
    p.add_argument("--markdown", metavar="PATH", help="also write the table as this device's section of PATH")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark with the command-line flags ``argv`` (default ``sys.argv[1:]``); returns
    the exit code: 0, or 2 after a one-line error (a device that is not there, a Markdown path
    that cannot be written; argparse reports bad flags itself, also with 2)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    logging.getLogger("warp").setLevel(logging.WARNING)
    wp.config.log_level = wp.LOG_WARNING
    try:
        device = resolve_device(args.device)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    wp.init()
    dev = wp.get_device(device)
    print(f"device {dev.alias} ({dev.name}), Warp {wp.__version__}; groups: {','.join(args.only)}")
    rows = run_benchmarks(device, args.only, quick=args.quick, full=args.full)
    table = format_table(rows)
    print(table)
    if args.markdown:
        command = "python -m warp_erosion.bench " + " ".join(shlex.quote(a) for a in argv)
        notes = differences_markdown() if "peer" in args.only else ""
        try:
            write_markdown(args.markdown, table, device, command.strip(), notes)
        except OSError as exc:
            print(f"error: --markdown {args.markdown!r}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        print(f"wrote the {device_key(device)} section of {args.markdown}")
    return 0
