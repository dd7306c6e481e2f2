"""Command-line entry point: ``python -m benchmark <command>`` (also installed as ``catal-bench``).

A dispatcher: the commands live with their layer in `benchmark.pipeline.commands`, one module per group.
`main` parses the arguments, runs the command, and turns user errors
(`benchmark.common.errors.CatalBenchError`) and operating-system errors into one line on stderr and exit
status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from benchmark import __version__
from benchmark.common.errors import CatalBenchError
from benchmark.pipeline.commands import GROUPS
from benchmark.pipeline.commands.common import OneLineParser


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="python -m benchmark",
        description="catal-bench: replicate CATAL and compare task-representation methods for offline meta-RL.",
    )
    parser.add_argument("--version", action="version", version=f"catal-bench {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in GROUPS:
        group.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.run(args)
    except CatalBenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # read-only or full disk, a missing directory: the path and the reason, one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
