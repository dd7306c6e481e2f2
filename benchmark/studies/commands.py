"""The studies' commands: measurements behind protocol and method settings, run by hand, never by ``dvc repro``.

- ``reference-pilot``: does a family need task inference at a given size? (reference policies only);
- ``method-pilot``: the methods' encoders under the protocol (the collector's channel, PEARL's TD-to-KL balance,
  encoder convergence);
- ``budget-study``: which resource buys task inference per core-minute;
- ``variance-study``: where a claim's noise comes from (training seed, evaluation draw, test tasks, data draw);
- ``paper-pilot``: the data at the paper's SAC budget;
- ``testbed-select``: every method's testbed setting, chosen on the tuning instances with the same budget (the
  ``identifiability`` stage reads its files);
- ``testbed-sweep``: config variants on chosen testbed instances and seeds.

Each study's computation is its own module in `benchmark.studies`; its command here owns the files.
docs/studies/ has a page per study."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from benchmark.common.errors import ConfigError, UsageError
from benchmark.common.executors import add_executor_arguments
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import (
    DEFAULT_PARAMS,
    SELECTION_DIR,
    given,
    positive_int,
    selected_profile,
    text_value,
    with_profile,
)
from benchmark.tasks.families import FAMILIES

if TYPE_CHECKING:
    import pandas as pd

PILOT_DIR = Path("results/pilots/reference-pilot")
"""Where ``reference-pilot`` writes: ``<family>-<overrides>[-<sizes>].csv`` (the sizes that differ from the
defaults), with the store and runs below ``work/`` under the same name (kept, so a killed pilot resumes)."""

SELECTION_WORK_DIR = Path("work/testbed-selection")
"""Where ``testbed-select`` keeps one file per scored unit, for resuming."""
SWEEP_DIR = Path("results/pilots/testbed-sweep")
"""Where ``testbed-sweep`` writes by default: ``<method>.csv`` and, with ``--factor-map``,
``<method>-factor-map.csv``."""


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _seed_list(text: str) -> list[int]:
    """``--seeds`` / ``--testbed-seeds``: comma-separated non-negative integers."""
    try:
        seeds = [int(part) for part in text.split(",")]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ConfigError("seeds", "comma-separated distinct non-negative integers, e.g. 10,11,12", got=text)
    return seeds


def _env_overrides(items: list[str]) -> dict[str, object]:
    """``--env-kwargs KEY=VALUE ...``: each value read as JSON (``0``, ``false``, ``"text"``), else as a string."""
    overrides: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError("--env-kwargs", "each item is KEY=VALUE", got=item)
        try:
            overrides[key] = json.loads(text)
        except json.JSONDecodeError:
            overrides[key] = text
    return overrides


def cmd_reference_pilot(args: argparse.Namespace) -> int:
    from benchmark.analysis.csv_format import frame_csv
    from benchmark.common.console import format_table
    from benchmark.studies.reference_pilot import (
        MEAN_ROWS,
        PilotSizes,
        fixed_policies_below_data,
        overrides_label,
        reference_pilot,
        sizes_label,
    )

    overrides = _env_overrides(args.env_kwargs)
    try:
        sizes = PilotSizes(sac_steps=args.sac_steps, updates_per_step=args.updates_per_step,
                           meta_steps=args.meta_steps, seeds=args.seeds, trajectories=args.trajectories,
                           behaviour_steps=args.behaviour_steps, eval_episodes=args.eval_episodes)
    except ValueError as exc:
        raise ConfigError("reference-pilot", str(exc)) from None
    if sizes.seeds < 2:
        raise ConfigError("--seeds", "at least 2, for a seed spread", got=sizes.seeds)
    stem = "-".join(filter(None, [args.family, overrides_label(overrides), sizes_label(sizes)]))
    out_dir = Path(given(args.out_dir, PILOT_DIR))
    frame = reference_pilot(args.family, sizes, out_dir / "work" / stem, overrides)
    out = out_dir / f"{stem}.csv"
    atomic_write_text(out, frame_csv(frame))
    print(out)
    means = frame[frame["tasks"].isin(MEAN_ROWS)]
    summary = means.groupby("policy", sort=False)["return"].agg(["mean", "std", "count"])
    rows = [[policy, f"{mean:.1f}", "" if count < 2 else f"{std:.1f}", count]
            for policy, (mean, std, count) in summary.iterrows()]
    print(format_table(["policy", "mean", "seed std", "n"], rows), end="")
    for policy, (below, tasks) in fixed_policies_below_data(frame).items():
        print(f"{policy}: the data beats it by 2x the noise of the difference on {below} of {tasks} training tasks")
    return 0


METHOD_PILOT_DIR = Path("results/pilots/method-pilot")
"""Where ``method-pilot`` writes ``<study>-<family>[-<profile>].csv`` and its summary beside it (the profile is
named unless it is mini), with the stores and runs below ``work/<family>-<profile>/``, which the studies share
(an arm of the same label, collector and identity is trained once)."""
METHOD_PILOT_STUDIES = ("collector-channel", "pearl-balance", "encoder-convergence")
"""`benchmark.studies.method_pilot.STUDY_NAMES`, named here so that ``--help`` does not import torch (a test
keeps the two equal)."""


def cmd_method_pilot(args: argparse.Namespace) -> int:
    from benchmark.analysis.csv_format import frame_csv
    from benchmark.common.console import format_table
    from benchmark.pipeline.config import load_params
    from benchmark.studies import method_pilot

    profile_name = args.profile
    profile = load_params(args.params).selected(profile_name)
    if args.seeds < 2:
        raise ConfigError("--seeds", "at least 2, for a seed spread", got=args.seeds)
    stem = "-".join([args.study, args.family, *([] if profile_name == "mini" else [profile_name])])
    out_dir = Path(given(args.out_dir, METHOD_PILOT_DIR))
    work = out_dir / "work" / f"{args.family}-{profile_name}"  # shared by the studies: one store per collector
    if args.study == method_pilot.CONVERGENCE_STUDY:
        frame = method_pilot.encoder_convergence(args.family, profile, args.seeds, work)
        summary = method_pilot.summarise_convergence(frame)
    else:
        frame = method_pilot.run_arms(args.study, args.family, profile, args.seeds, work)
        summary = method_pilot.summarise_arms(frame)
    out = out_dir / f"{stem}.csv"
    atomic_write_text(out, frame_csv(frame))
    atomic_write_text(out_dir / f"{stem}-summary.csv", frame_csv(summary))
    print(out)
    print(format_table(list(summary.columns), [[_cell(v) for v in row] for row in summary.itertuples(index=False)]),
          end="")
    return 0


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
    print(format_table(list(points.columns), [[_cell(v) for v in row] for row in points.itertuples(index=False)]),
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
    variance_study(args.family, profile, methods, out_dir / "work", progress=_progress, on_unit=publish,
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
    print(format_table(list(table.columns), [[_cell(v) for v in row] for row in table.itertuples(index=False)]),
          end="")
    print(format_table(list(allocation.columns),
                       [[_cell(v) for v in row] for row in allocation.itertuples(index=False)]), end="")
    return 0


PAPER_PILOT_DIR = Path("results/paper-pilot")
"""Where ``paper-pilot`` writes ``data.csv`` and ``data.png`` / ``.pdf``, with each finished unit below ``work/``."""


def cmd_paper_pilot(args: argparse.Namespace) -> int:
    import torch

    from benchmark.analysis.csv_format import frame_csv
    from benchmark.analysis.figures.paper_pilot import figure_paper_pilot
    from benchmark.common.console import format_table
    from benchmark.common.executors import executor_from_args
    from benchmark.pipeline.config import load_params
    from benchmark.studies.paper_pilot import END_WINDOWS, final_points, paper_pilot

    profile = load_params(args.params).selected("paper")
    collect = profile.collect
    steps = given(args.steps, collect.sac_steps)
    if steps <= collect.warmup_steps:
        raise ConfigError("--steps", f"must exceed the paper profile's {collect.warmup_steps} warm-up steps",
                          got=steps)
    torch.set_num_threads(collect.torch_threads)
    out_dir = Path(given(args.out_dir, PAPER_PILOT_DIR))
    with executor_from_args(args, default_workers=1) as executor:
        rows = paper_pilot(out_dir / "work", collect.sac, steps, collect.warmup_steps, args.window, profile.seed,
                           executor=executor)
    atomic_write_text(out_dir / "data.csv", frame_csv(rows))
    for path in figure_paper_pilot(rows, out_dir):
        print(path)
    print(out_dir / "data.csv")
    ends = final_points(rows)
    print(f"where each curve ends (the mean of its last {END_WINDOWS} windows of {args.window} steps):")
    print(format_table(["family", "task", "collector", "env steps", "return", "target speed"],
                       [[r.family, r.label, r.collector, int(r.env_steps), round(r.mean_return, 1),
                         "-" if math.isnan(r.target_speed) else round(r.target_speed, 3)]
                        for r in ends.itertuples()]), end="")
    return 0


def cmd_testbed_sweep(args: argparse.Namespace) -> int:
    import dataclasses

    import torch

    from benchmark.analysis.csv_format import frame_csv
    from benchmark.common.console import format_table
    from benchmark.learning.registry import method, parse_method_config
    from benchmark.testbed.sweep import Variant, sweep, variant_means
    from benchmark.testbed.training import TestbedTraining, config_for_testbed

    method(args.method)  # an unknown name fails before any training
    if args.steps < 1:
        raise ConfigError("--steps", "must be at least 1", got=args.steps)
    training = TestbedTraining(steps=args.steps, log_every=0)
    base = config_for_testbed(args.method, training)
    variants = []
    for text in given(args.variant, ["{}"]):  # every variant checked before any training starts
        try:
            overrides = json.loads(text)
        except json.JSONDecodeError as exc:
            raise UsageError(f"testbed-sweep: --variant {text!r} is not JSON ({exc.msg})") from None
        if not isinstance(overrides, dict):
            raise UsageError(f"testbed-sweep: --variant {text!r} must be a JSON object of config fields")
        parsed = parse_method_config(args.method, overrides, where="--variant")  # types, ranges, allowed fields
        config = dataclasses.replace(base, **{k: getattr(parsed, k) for k in overrides})
        variants.append(Variant(json.dumps(overrides, sort_keys=True), config))
    torch.set_num_threads(1)
    scores, factor_map = sweep(args.method, variants, _seed_list(args.testbed_seeds), _seed_list(args.seeds),
                               training, factor_map=args.factor_map, progress=_progress)
    out = Path(given(args.out, SWEEP_DIR / f"{args.method}.csv"))
    atomic_write_text(out, frame_csv(scores))
    print(out)
    if args.factor_map:
        map_out = out.with_name(f"{out.stem}-factor-map.csv")
        atomic_write_text(map_out, frame_csv(factor_map))
        print(map_out)
    means = variant_means(scores)
    print(format_table(list(means.columns), means.round(3).values.tolist()), end="")
    return 0


def cmd_testbed_select(args: argparse.Namespace) -> int:
    import torch

    from benchmark.common.console import format_table
    from benchmark.learning.registry import method
    from benchmark.studies.testbed_selection import run_selection, write_selection
    from benchmark.testbed.training import TestbedTraining, has_encoder_phase

    params, _, _ = selected_profile(args)
    methods = given(args.method, [m for m in params.methods if not method(m).reference])
    for name in methods:
        method(name)  # an unknown name fails before any training
    methods = [m for m in methods if has_encoder_phase(m)]
    torch.set_num_threads(1)
    out_dir = Path(args.out_dir)
    table, result = run_selection(methods, TestbedTraining(steps=args.steps, log_every=0),
                                  Path(given(args.work_dir, SELECTION_WORK_DIR)), _progress)
    write_selection(out_dir, table, result)
    print(out_dir)
    chosen = result["methods"]
    print(format_table(["method", "chosen overrides (of the testbed defaults)"],
                       [[m, json.dumps(chosen[m]["chosen"], sort_keys=True)] for m in methods]), end="")
    return 0


def _cell(value: object) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def _with_pilot_profile(sub: argparse.ArgumentParser, what: str) -> None:
    """``--params`` and ``--profile`` of a command measured around a profile: mini unless named (not the params
    file's selected profile, which is smoke)."""
    sub.add_argument("--params", type=text_value, default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
    sub.add_argument("--profile", type=text_value, default="mini", help=f"{what} (default: %(default)s)")


def register(commands: argparse._SubParsersAction) -> None:
    sub = commands.add_parser(
        "reference-pilot", help="does a family need task inference at a given size? (reference policies only)",
        description="On a reduced split of FAMILY (8 training, 4 + 4 + 4 test tasks), collect a shared-collector "
                    "dataset, train the task-blind and oracle reference policies on the suite's BRAC, and write "
                    "their test returns per seed beside the random, zero-action and data returns of the "
                    f"training tasks to {PILOT_DIR}/<family>-<overrides>[-<sizes>].csv (the sizes that differ "
                    "from the defaults). No method under test runs. A killed pilot resumes: the store and runs "
                    "are kept below work/.")
    sub.add_argument("family", choices=list(FAMILIES), metavar="FAMILY", help=f"one of: {', '.join(FAMILIES)}")
    sub.add_argument("--sac-steps", type=int, default=3000,
                     help="environment steps per task (default: %(default)s)")
    sub.add_argument("--updates-per-step", type=int, default=4,
                     help="shared SAC updates per environment step (default: %(default)s)")
    sub.add_argument("--meta-steps", type=int, default=1500, help="BRAC iterations (default: %(default)s)")
    sub.add_argument("--seeds", type=int, default=3, help="seeds per reference policy (default: %(default)s)")
    sub.add_argument("--trajectories", type=int, default=10,
                     help="trajectories kept per task (default: %(default)s)")
    sub.add_argument("--behaviour-steps", type=int, default=500,
                     help="behaviour-cloning steps before BRAC (default: %(default)s)")
    sub.add_argument("--eval-episodes", type=int, default=2,
                     help="evaluation episodes per test task (default: %(default)s)")
    sub.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE",
                     help="override the family's environment keyword arguments: a candidate protocol, e.g. "
                          "healthy_reward=0 terminate_when_unhealthy=false")
    sub.add_argument("--out-dir", type=text_value, help=f"output directory (default: {PILOT_DIR})")
    sub.set_defaults(run=cmd_reference_pilot)

    sub = commands.add_parser(
        "method-pilot", help="the methods' encoders under the protocol: the collector's channel, PEARL's TD-to-KL "
                             "balance, each encoder's convergence",
        description="Train the methods of STUDY on FAMILY at the profile's training sizes, on the profile's split "
                    "without probe sets and its collection config (default profile: mini). collector-channel: "
                    "Table 1's methods and the references on the shared collector's data and on per-task SAC "
                    "agents' data of the same environment steps; pearl-balance: PEARL's KL weight / 25 against "
                    "the shared BRAC's reward scale 5; encoder-convergence: each method's losses and decodability "
                    "along a run with 8x the encoder budget (4x the BRAC steps where the encoder trains through "
                    f"the critic). Writes {METHOD_PILOT_DIR}/<study>-<family>[-<profile>].csv and a -summary.csv; "
                    "a killed pilot resumes from work/.")
    sub.add_argument("study", choices=METHOD_PILOT_STUDIES, metavar="STUDY",
                     help=f"one of: {', '.join(METHOD_PILOT_STUDIES)}")
    sub.add_argument("family", choices=list(FAMILIES), metavar="FAMILY", help=f"one of: {', '.join(FAMILIES)}")
    _with_pilot_profile(sub, "the profile whose split, collection and training sizes the pilot runs")
    sub.add_argument("--seeds", type=positive_int, default=3, help="seeds per arm (default: %(default)s)")
    sub.add_argument("--out-dir", type=text_value, help=f"output directory (default: {METHOD_PILOT_DIR})")
    sub.set_defaults(run=cmd_method_pilot)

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
    _with_pilot_profile(sub, "the profile the study varies around")
    sub.add_argument("--out-dir", type=text_value, help=f"output directory (default: {BUDGET_DIR})")
    sub.set_defaults(run=cmd_budget_study)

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
    _with_pilot_profile(sub, "the profile whose sizes the study measures")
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
    _with_pilot_profile(sub, "the profile whose sizes and units price the levers")
    sub.add_argument("--out-dir", type=text_value, help=f"the study's directory (default: {VARIANCE_DIR})")
    sub.set_defaults(run=cmd_variance_report)

    sub = commands.add_parser(
        "paper-pilot", help="does the paper profile's data carry behaviour? per-task SAC at its budget on 5 tasks",
        description="Collect ant-dir's two opposite directions, walker-params at its two extremes and one "
                    "halfcheetah-vel task with the paper profile's per-task SAC at its steps, and with the shared "
                    "collector at the same environment steps; write the learning curve of the data's return per "
                    "task (ant-dir: its speed along the target) to "
                    f"{PAPER_PILOT_DIR}/data.csv with a figure. Its six units (a family under a collector) run on "
                    "the executor, one at a time unless --workers says more; a killed pilot resumes by unit.")
    sub.add_argument("--params", type=text_value, default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
    sub.add_argument("--steps", type=positive_int, help="environment steps per task (default: the paper profile's)")
    sub.add_argument("--window", type=positive_int, default=5000,
                     help="environment steps per point of the learning curve (default: %(default)s)")
    sub.add_argument("--out-dir", type=text_value, help=f"output directory (default: {PAPER_PILOT_DIR})")
    add_executor_arguments(sub)
    sub.set_defaults(run=cmd_paper_pilot)

    sub = with_profile(commands.add_parser(
        "testbed-select", help="choose every method's testbed setting on the tuning instances (same budget each)",
        description="Train each method's trials (the same number for every method: a grid over two of its "
                    "settings, its defaults among them; benchmark/testbed/selection.py) on every tuning "
                    "instance of the synthetic testbed with every tuning seed, and choose the trial with the "
                    "highest mean MIG. Writes trials.csv (every unit's scores) and chosen.json to --out-dir; the "
                    "identifiability stage reads both. The held-out instances are never trained on here. A "
                    "killed selection resumes from --work-dir."))
    sub.add_argument("--method", action="append",
                     help="only this method (repeatable; default: params.yaml's methods; Offline PEARL and the "
                          "references have no encoder phase and are left out)")
    sub.add_argument("--steps", type=positive_int, default=2000,
                     help="encoder steps per trial (default: %(default)s, the testbed's size)")
    sub.add_argument("--out-dir", type=text_value, default=str(SELECTION_DIR),
                     help="where trials.csv and chosen.json go (default: %(default)s)")
    sub.add_argument("--work-dir", type=text_value,
                     help=f"one file per scored unit, for resuming (default: {SELECTION_WORK_DIR})")
    sub.set_defaults(run=cmd_testbed_select)

    sub = commands.add_parser(
        "testbed-sweep", help="train one method's config variants on the synthetic testbed and score each",
        description="Train METHOD under each --variant (JSON config overrides, checked as params.yaml's "
                    "method_configs are) on every testbed instance of --testbed-seeds and every seed of "
                    "--seeds, and score it as the identifiability stage does (Î AUROC, MIG, DCI, SAP, the "
                    "smallest z_l spread ratio). --testbed-seeds are data seeds of the plain design; the "
                    "pipeline reports on the held-out instances (benchmark/testbed/instances.py), so explore on "
                    "others. --factor-map also writes each latent dimension's squared correlation with each "
                    "true factor and Î's AUROC per factor.")
    sub.add_argument("--method", default="catal", help="the method to sweep (default: %(default)s)")
    sub.add_argument("--variant", action="append", metavar="JSON",
                     help="config overrides of one variant, e.g. '{\"lambda_cons\": 20}' (repeatable; default: "
                          "the method's defaults, '{}')")
    sub.add_argument("--seeds", default="10,11,12",
                     help="method seeds, comma-separated (default: %(default)s, which the pipeline does not "
                          "publish)")
    sub.add_argument("--testbed-seeds", default="0",
                     help="testbed instances (the data seed of the same design), comma-separated; the pipeline "
                          "publishes 0 (default: %(default)s)")
    sub.add_argument("--steps", type=int, default=2000, help="encoder steps (default: %(default)s)")
    sub.add_argument("--factor-map", action="store_true", help="also write where each factor went")
    sub.add_argument("--out", type=text_value, help=f"output CSV (default: {SWEEP_DIR}/<method>.csv)")
    sub.set_defaults(run=cmd_testbed_sweep)
