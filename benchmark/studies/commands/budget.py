"""The budget study's command (``budget-study``): which resource buys task inference per core-minute
(docs/studies/budget-study.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import given, text_value
from benchmark.studies.commands.common import cell_text, with_pilot_profile
from benchmark.tasks.families import FAMILIES

if TYPE_CHECKING:
    import pandas as pd

BUDGET_DIR = Path("results/budget")
"""Where ``budget-study`` writes ``budget.csv`` (one row per point), ``budget_runs.csv`` (every run measured) and
the figure ``budget.png`` / ``.pdf``, with its stores and runs below ``work/`` (kept, so a killed study resumes)."""
BUDGET_RESOURCES = ("n_train", "pretrain_steps", "meta_steps", "n_trajectories", "context_size", "data_draw")
"""`benchmark.studies.budget.RESOURCES`' names, here so that ``--help`` does not import torch (a test
keeps the two equal)."""


def cmd_budget_study(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis.csv_format import frame_csv
    from benchmark.analysis.figures.budget import figure_budget
    from benchmark.common.console import format_table
    from benchmark.pipeline.config import load_params
    from benchmark.studies.budget import budget_study

    params = load_params(args.params)
    profile = params.selected(args.profile)
    methods = given(args.method, list(params.methods))
    from benchmark.learning.registry import METHODS

    for name in methods:  # before any collection starts: an unknown name would fail only at its first run
        if name not in METHODS:
            raise ConfigError("--method", "unknown method", got=name, allowed=list(METHODS))
    for name in ("task-blind", "oracle"):
        if name not in methods:
            raise ConfigError("--method", f"the study measures against the references: include {name}",
                              got=",".join(methods))
    out_dir = Path(given(args.out_dir, BUDGET_DIR))

    def publish(point: pd.DataFrame, point_runs: pd.DataFrame) -> None:
        merged = _merged(out_dir / "budget.csv", point)
        atomic_write_text(out_dir / "budget.csv", frame_csv(merged))
        atomic_write_text(out_dir / "budget_runs.csv", frame_csv(_merged(out_dir / "budget_runs.csv", point_runs)))
        figure_budget(merged, out_dir)

    budget_study(args.family, profile, given(args.resource, list(BUDGET_RESOURCES)), methods, out_dir / "work",
                 on_point=publish)
    points = pd.read_csv(out_dir / "budget.csv")
    for suffix in ("png", "pdf"):
        print(out_dir / f"budget.{suffix}")
    print(out_dir / "budget.csv")
    print(format_table(list(points.columns), [[cell_text(v) for v in row] for row in points.itertuples(index=False)]),
          end="")
    return 0


def _merged(path: Path, fresh: pd.DataFrame) -> pd.DataFrame:
    """``fresh`` rows with the rows already in ``path`` of every other point (family, resource, value), so that
    points finished one by one, and resources studied in separate invocations (one per core), accumulate in one
    file; a file with other columns is replaced, not merged."""
    import pandas as pd

    if not path.exists():
        return fresh
    earlier = pd.read_csv(path)
    if list(earlier.columns) != list(fresh.columns):
        return fresh
    key = ["family", "resource", "value"]
    done = set(fresh[key].itertuples(index=False, name=None))
    kept = earlier[[point not in done for point in earlier[key].itertuples(index=False, name=None)]]
    merged = pd.concat([kept, fresh], ignore_index=True) if len(kept) else fresh
    order = merged["resource"].map(BUDGET_RESOURCES.index)
    return merged.assign(_order=order).sort_values(["family", "_order", "value"], kind="stable").drop(
        columns="_order").reset_index(drop=True)



def register(commands: argparse._SubParsersAction) -> None:
    sub = commands.add_parser(
        "budget-study", help="which resource buys task inference per core-minute (one resource at a time)",
        description="Around a profile (default: mini), vary one resource at a time (training tasks, encoder "
                    "steps, BRAC steps, trajectories per task, context size, the data draw), train every method "
                    "of the grid on FAMILY at each point on the point's own data, and measure the references' "
                    "gap and the mean over all methods of decodability, usage of the code and gain over "
                    f"task-blind, with the core-minutes each point cost. Writes {BUDGET_DIR}/budget.csv, "
                    "budget_runs.csv and budget.png / .pdf; a killed study resumes from work/.")
    sub.add_argument("family", choices=list(FAMILIES), metavar="FAMILY", help=f"one of: {', '.join(FAMILIES)}")
    sub.add_argument("--resource", choices=BUDGET_RESOURCES, action="append",
                     help="only this resource (repeatable; default: every one)")
    sub.add_argument("--method", action="append",
                     help="only this method of the grid (repeatable; default: params.yaml's methods; the two "
                          "references are required)")
    with_pilot_profile(sub, "the profile the study varies around")
    sub.add_argument("--out-dir", type=text_value, help=f"output directory (default: {BUDGET_DIR})")
    sub.set_defaults(run=cmd_budget_study)
