"""The variance study's commands: ``variance-study`` measures where a claim's noise comes from, and
``variance-report`` splits it and sizes the profile by it (docs/studies/variance-study.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import given, progress_line, text_value
from benchmark.studies.commands.common import cell_text, with_pilot_profile
from benchmark.tasks.families import FAMILIES

VARIANCE_DIR = Path("results/variance")
"""Where ``variance-study`` writes ``episodes-<family>.csv`` (every evaluated episode of the study) and
``cpu-<family>.csv`` (what each store, run and added evaluation cost), with its stores and runs below ``work/``
(kept, so a killed study resumes)."""
TUNING_DRAW = 0
"""The root seed the studies measure on; the published mini reports on another (docs/decisions/0023)."""


def cmd_variance_study(args: argparse.Namespace) -> int:
    import dataclasses

    import pandas as pd

    from benchmark.analysis.csv_format import frame_csv
    from benchmark.learning.registry import METHODS
    from benchmark.pipeline.config import load_params
    from benchmark.studies.variance import METHODS as STUDY_METHODS
    from benchmark.studies.variance import variance_study

    profile = load_params(args.params).selected(args.profile)
    if args.draw == profile.seed:
        raise ConfigError("--draw", f"the tuning draw must differ from the profile's published root seed "
                          f"{profile.seed}, so that the sizes it chooses are reported on a draw it never saw",
                          got=args.draw)
    methods = given(args.method, list(STUDY_METHODS))
    for name in methods:
        if name not in METHODS:
            raise ConfigError("--method", "unknown method", got=name, allowed=list(METHODS))
    profile = dataclasses.replace(profile, seed=args.draw)
    out_dir = Path(given(args.out_dir, VARIANCE_DIR))
    episodes_path, cpu_path = out_dir / f"episodes-{args.family}.csv", out_dir / f"cpu-{args.family}.csv"

    def publish(episodes: pd.DataFrame, cpu: pd.DataFrame) -> None:
        atomic_write_text(episodes_path, frame_csv(episodes))
        atomic_write_text(cpu_path, frame_csv(cpu))

    # What an earlier run published resumes the study on any machine (work/ holds the rest on this one).
    published = (pd.read_csv(episodes_path), pd.read_csv(cpu_path)) \
        if episodes_path.exists() and cpu_path.exists() else None
    variance_study(args.family, profile, methods, out_dir / "work", progress=progress_line, on_unit=publish,
                   published=published)
    print(episodes_path)
    print(cpu_path)
    return 0


RERUN_WALL_HOURS = 2.5
"""The mini rerun's wall-clock cap on this machine class's 2 cores (docs/decisions/0025-variance-allocation.md):
the allocation's budget is the current sizes' cost scaled by the cap over the cost model's prediction of mini."""


def cmd_variance_report(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis.csv_format import frame_csv
    from benchmark.analysis.figures.variance import figure_variance
    from benchmark.analysis.variance import (
        OBJECTIVES,
        Sizes,
        allocate,
        claim_variance,
        components,
        detectable_difference,
    )
    from benchmark.common.console import format_table
    from benchmark.cost.model import family_cost, predict, read_units, units_path
    from benchmark.pipeline.config import load_params

    out_dir = Path(given(args.out_dir, VARIANCE_DIR))
    files = sorted(out_dir.glob("episodes-*.csv"))
    if not files:
        raise ConfigError("variance-report", f"no episodes-<family>.csv in {out_dir}: run variance-study first")
    episodes = pd.concat([pd.read_csv(f) for f in files], ignore_index=True)
    table, cells = components(episodes)
    atomic_write_text(out_dir / "components.csv", frame_csv(table))
    atomic_write_text(out_dir / "cells.csv", frame_csv(cells))
    figure_variance(table, out_dir)
    params = load_params(args.params)
    profile = params.selected(args.profile)
    units = read_units(units_path(args.profile), args.profile)
    stages = predict(params, args.profile, units)
    wall = sum(stage.wall_hours for stage in stages)
    scale = RERUN_WALL_HOURS / wall
    study = Sizes(profile.seeds, profile.splits.n_id, profile.metatrain.eval_episodes, False)
    rows = []
    for family, mine in table.groupby("family", sort=False):
        parts = dict(zip(mine["component"], mine["variance"], strict=True))
        cost_of = family_cost(units, params, args.profile, family)
        current_cost = cost_of(study)
        now = claim_variance(parts, study, study)
        detectable_now = detectable_difference(parts, study, study)
        for label, factor in (("2 cores, 2 h 30 min", scale), ("4x that (one GPU or a small Ray cluster)",
                                                                4 * scale)):
            for objective in OBJECTIVES:
                sizes, _, cost = allocate(parts, cost_of, current_cost * factor, study, objective=objective)
                variance = claim_variance(parts, sizes, study)
                rows.append({"family": family, "budget": label, "objective": objective,
                             "budget_core_min": current_cost * factor / 60, "seeds": sizes.seeds,
                             "tasks_per_set": sizes.tasks, "episodes": sizes.episodes,
                             "own_bootstrap": sizes.own_draw, "cost_core_min": cost / 60,
                             "variance": variance, "variance_now": now,
                             "detectable": detectable_difference(parts, sizes, study),
                             "detectable_now": detectable_now, "cost_now_core_min": current_cost / 60})
    allocation = pd.DataFrame(rows)
    atomic_write_text(out_dir / "allocation.csv", frame_csv(allocation))
    for name in ("components.csv", "cells.csv", "allocation.csv", "variance.png", "variance.pdf"):
        print(out_dir / name)
    print(format_table(list(table.columns), [[cell_text(v) for v in row] for row in table.itertuples(index=False)]),
          end="")
    print(format_table(list(allocation.columns),
                       [[cell_text(v) for v in row] for row in allocation.itertuples(index=False)]), end="")
    return 0



def register(commands: argparse._SubParsersAction) -> None:
    sub = commands.add_parser(
        "variance-study", help="where a claim's noise comes from: seeds, evaluation draw, test tasks, data draw",
        description="On the tuning draw (root seed --draw, never the profile's own), train Table 1's methods and "
                    "the two references on FAMILY at the profile's sizes on three data versions (the collection, "
                    "a bootstrap of its trajectories, a re-collection), and evaluate each run on its test tasks, "
                    "again with new evaluation seeds, and on freshly drawn test tasks of every set. Writes every "
                    f"episode to {VARIANCE_DIR}/episodes-<family>.csv and the CPU each part cost to "
                    "cpu-<family>.csv, after every run; a killed study resumes from work/. `variance-report` "
                    "splits the variance and sizes the profile (docs/studies/variance-study.md).")
    sub.add_argument("family", choices=list(FAMILIES), metavar="FAMILY", help=f"one of: {', '.join(FAMILIES)}")
    sub.add_argument("--method", action="append",
                     help="only this method (repeatable; default: Table 1's five and the two references)")
    sub.add_argument("--draw", type=int, default=TUNING_DRAW,
                     help="the tuning draw's root seed (default: %(default)s)")
    with_pilot_profile(sub, "the profile whose sizes the study measures")
    sub.add_argument("--out-dir", type=text_value, help=f"output directory (default: {VARIANCE_DIR})")
    sub.set_defaults(run=cmd_variance_study)

    sub = commands.add_parser(
        "variance-report", help="split a claim's variance into its sources and size the profile by it",
        description=f"Read {VARIANCE_DIR}/episodes-*.csv (variance-study) and write components.csv (per family, "
                    "each source's variance of a claim's paired difference with an approximate 95 % interval), "
                    "cells.csv (every cell's own estimates), variance.png / .pdf, and allocation.csv: the seeds, "
                    "test tasks per set, episodes per task and whether each seed carries its own data bootstrap "
                    "that minimise a claim's variance within the rerun's budget, priced by the cost model's units "
                    "(docs/studies/variance-study.md).")
    with_pilot_profile(sub, "the profile whose sizes and units price the levers")
    sub.add_argument("--out-dir", type=text_value, help=f"the study's directory (default: {VARIANCE_DIR})")
    sub.set_defaults(run=cmd_variance_report)
