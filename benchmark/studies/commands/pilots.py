"""The pilots' commands: does a family need task inference at a given size (``reference-pilot``), how do the
methods' encoders fare under the protocol (``method-pilot``), and does the paper profile's data carry behaviour
(``paper-pilot``). docs/studies/ has a page for each."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from benchmark.common.errors import ConfigError
from benchmark.common.executors import add_executor_arguments
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import DEFAULT_PARAMS, given, positive_int, text_value
from benchmark.studies.commands.common import cell_text, with_pilot_profile
from benchmark.tasks.families import FAMILIES

PILOT_DIR = Path("results/pilots/reference-pilot")
"""Where ``reference-pilot`` writes: ``<family>-<overrides>[-<sizes>].csv`` (the sizes that differ from the
defaults), with the store and runs below ``work/`` under the same name (kept, so a killed pilot resumes)."""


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
    print(format_table(list(summary.columns), [[cell_text(v) for v in row] for row in summary.itertuples(index=False)]),
          end="")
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
    with_pilot_profile(sub, "the profile whose split, collection and training sizes the pilot runs")
    sub.add_argument("--seeds", type=positive_int, default=3, help="seeds per arm (default: %(default)s)")
    sub.add_argument("--out-dir", type=text_value, help=f"output directory (default: {METHOD_PILOT_DIR})")
    sub.set_defaults(run=cmd_method_pilot)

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
