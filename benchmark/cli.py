"""Command-line entry point: ``python -m benchmark <command>`` (also installed as ``catal-bench``).

A dispatcher over the three command layers: the pipeline's stages (`benchmark.pipeline.commands`, one module per
group), the studies (`benchmark.studies.commands`, one module per group) and the cost model
(`benchmark.cost.commands`). It sits above all three, so that none of them imports another's commands.
`main` parses the arguments, runs the command, and turns user errors
(`benchmark.common.errors.CatalBenchError`) and operating-system errors into one line on stderr and exit
status 2.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence

from benchmark import __version__
from benchmark.common.allocator import tune_allocator
from benchmark.common.errors import CatalBenchError
from benchmark.common.quick_exit import skip_final_collection
from benchmark.cost import commands as cost_commands
from benchmark.pipeline import commands as pipeline_commands
from benchmark.pipeline import profile_switch
from benchmark.pipeline.commands.common import OneLineParser
from benchmark.studies import commands as study_commands

GROUPS = (*pipeline_commands.GROUPS, *study_commands.GROUPS, cost_commands)
"""Every command group, in the order ``--help`` lists their commands."""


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


def _out_of_memory(exc: BaseException) -> bool:
    """Whether ``exc`` is an allocation failure: Python's, or torch's (a RuntimeError on the CPU, its
    OutOfMemoryError subclass on a GPU)."""
    text = str(exc)
    return isinstance(exc, MemoryError) or (isinstance(exc, RuntimeError) and (
        "can't allocate memory" in text or "out of memory" in text.lower()))


def _exit_site(exc: SystemExit) -> str:
    """``file:line: `` of the innermost frame that raised ``exc`` (empty when unknown)."""
    frames = traceback.extract_tb(exc.__traceback__)
    return f"{frames[-1].filename}:{frames[-1].lineno}: " if frames else ""


def main(argv: Sequence[str] | None = None) -> int:
    tune_allocator()  # before the first tensor: training steps then reuse freed memory (benchmark.common.allocator)
    skip_final_collection()  # the process's end skips the collector's last pass (benchmark.common.quick_exit)
    args = None
    try:
        args = build_parser().parse_args(argv)  # --help and --version exit here, as argparse means them to
        # use-profile is how an edited file is resolved after an interrupted with-profile: it clears the journal.
        if getattr(args, "params", None) is not None and args.command != "use-profile" \
                and (line := profile_switch.recover(args.params)):
            print(line, file=sys.stderr)
        try:
            return args.run(args)
        except SystemExit as exc:  # sys.exit inside a command is a plug-in's (the suite's commands return)
            where = _exit_site(exc)
            raise CatalBenchError(f"{where}called sys.exit({exc.code!r}) during '{args.command}'; a method must "
                                  "raise an exception instead, so that the run can say what went wrong") from None
    except CatalBenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # read-only or full disk, a missing directory: the path and the reason, one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except (MemoryError, RuntimeError) as exc:
        if not _out_of_memory(exc):
            raise
        # A width or batch size too large for the machine is a mistake in the params file, not a crash.
        params = getattr(args, "params", "params.yaml")
        detail = str(exc).split("DefaultCPUAllocator: ")[-1].splitlines()[0] if str(exc) else "MemoryError"
        print(f"error: {params}: out of memory ({detail}); a network width (hidden_sizes) or a batch size of "
              "the profile is too large for this machine", file=sys.stderr)
        return 2
