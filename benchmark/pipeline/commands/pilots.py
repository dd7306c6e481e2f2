"""Pilots behind protocol choices, run on reference policies only: ``reference-pilot``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import given, text_value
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
    from benchmark.analysis.statistics import frame_csv
    from benchmark.common.console import format_table
    from benchmark.pipeline.reference_pilot import (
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
