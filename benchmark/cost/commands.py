"""``cost``: each stage's predicted core-hours and wall-clock for a profile on an executor, from units measured on
this machine (``--measure``; `benchmark.cost.model`)."""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import given, positive_int, selected_profile, text_value, with_profile

EXECUTOR_NAMES = ("local", "ray", "slurm")
"""`benchmark.cost.model.EXECUTORS`, here for ``--help`` (the same tuple; a test keeps them equal)."""


def cmd_cost(args: argparse.Namespace) -> int:
    from benchmark.common.console import format_table
    from benchmark.cost.model import (
        at_speed,
        check_units,
        measurement_note,
        predict,
        read_units,
        resources,
        units_path,
    )

    params, name, _ = selected_profile(args)
    path = Path(given(args.units, units_path(name)))
    if args.measure:
        from benchmark.cost.measure import measure_units
        from benchmark.pipeline.commands.common import SELECTION_DIR
        from benchmark.pipeline.config import check_method_configs
        from benchmark.pipeline.selection_files import read_selection

        check_method_configs(params)
        settings = read_selection(Path(SELECTION_DIR)).settings
        units = measure_units(params, name, list(params.families), list(params.methods), settings)
        atomic_write_text(path, json.dumps(units, indent=1, sort_keys=True) + "\n")
        print(path)
    units = read_units(path, name)
    check_units(units, params.families, params.methods, str(path))
    stages = predict(params, name, units, args.executor, args.workers)
    if args.speed:
        from benchmark.cost.speed import read_trace, speed_ratio

        readings = read_trace(args.speed)
        ratio = speed_ratio(readings, units["machine"].get("speed_s"), str(path))
        stages = at_speed(stages, ratio)
        print(f"at the speed of {args.speed} ({len(readings)} readings): {ratio:.2f}x the units' time "
              f"(median reading {statistics.median(readings):.4f} s against {units['machine']['speed_s']:.4f} s)")
    rows = [[s.stage, s.jobs, round(s.core_hours, 3), round(s.wall_hours, 3)] for s in stages]
    rows.append(["total", sum(s.jobs for s in stages), round(sum(s.core_hours for s in stages), 3),
                 round(sum(s.wall_hours for s in stages), 3)])
    workers = f"{args.workers} workers" if args.workers else "default workers"
    print(f"profile {name} on {args.executor} ({workers}), from {path} "
          f"(measured on {units['machine']['cpu']}, {units['machine']['cpu_capability']}):")
    print(format_table(["stage", "jobs", "core-hours", "wall-clock hours"], rows), end="")
    print(", ".join(f"{k.replace('_', ' ')}: {v:.0f}" for k, v in resources(units, params, name).items()))
    note = measurement_note(units)
    if note:
        print(note)
    if "disentanglement" not in units:
        print("note: the units predate the disentanglement scoring's measurement, so that stage is charged its "
              "start-up only; measure again to cost it")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    sub = commands.add_parser(
        "cost", help="predict each stage's core-hours and wall-clock for a profile from measured units",
        description="Predict the core-hours and wall-clock of every stage of dvc.yaml for the profile on an "
                    "executor, from unit costs (a collection step, each method's training step, an evaluation "
                    "step, a checkpoint, process start-up) measured on this machine at the profile's shapes. "
                    "--measure measures them first (minutes) and writes results/cost/units-<profile>.json. "
                    "docs/performance.md, 'The cost model'.")
    with_profile(sub)
    sub.add_argument("--executor", choices=EXECUTOR_NAMES, default="local",
                     help="local: this machine's process pool; ray: a cluster of --workers cores; slurm: an array "
                          "job, --workers jobs at a time (default: %(default)s)")
    sub.add_argument("--workers", type=positive_int,
                     help="parallel workers (default: local and ray, the profile's workers or this machine's "
                          "cores; slurm, one per job)")
    sub.add_argument("--measure", action="store_true", help="measure the units at the profile's shapes first")
    sub.add_argument("--units", type=text_value, help="units file (default: results/cost/units-<profile>.json)")
    sub.add_argument("--speed", type=text_value, metavar="TRACE",
                     help="scale the prediction to the machine's speed in a trace written by `speed --trace` "
                          "(the median reading over the units' own)")
    sub.set_defaults(run=cmd_cost)

    sub = commands.add_parser(
        "speed", help="read this machine's speed now, or trace it beside a run",
        description="The CPU seconds of a fixed piece of work (larger is slower; benchmark.cost.speed). "
                    "Without --trace, one reading is printed. With --trace FILE, a reading is appended to FILE "
                    "every --every seconds until killed (or --count readings), beside a run whose wall-clock is "
                    "to be set against `cost --speed FILE`. docs/performance.md, 'The machine's speed'.")
    sub.add_argument("--trace", type=text_value, metavar="FILE", help="append readings to this CSV trace")
    sub.add_argument("--every", type=positive_int, default=60, help="seconds between readings (default: %(default)s)")
    sub.add_argument("--count", type=positive_int, help="stop after this many readings (default: until killed)")
    sub.set_defaults(run=cmd_speed)


def cmd_speed(args: argparse.Namespace) -> int:
    from benchmark.cost.speed import speed_reading, trace_speed

    if args.trace is None:
        print(f"{speed_reading():.4f}")
    else:
        trace_speed(args.trace, args.every, args.count)
    return 0
