"""Commands of the tasks layer: ``families``, ``tasks``, ``build-tasks`` and ``rollout``."""

from __future__ import annotations

import argparse

from benchmark.common.console import format_table
from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import (
    add_families_argument,
    family_name,
    given,
    manifest_path,
    positive_int,
    results_dir,
    selected_profile,
    set_order,
    tasks_dir,
    text_value,
    with_profile,
)
from benchmark.tasks.families import FAMILIES, HORIZON, get_family
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET, Task, check_set_name, read_manifest, write_manifest


def cmd_families(args: argparse.Namespace) -> int:
    rows = []
    for spec in FAMILIES.values():
        for factor in spec.factors:
            rows.append([spec.name, spec.env_id, factor.name, factor.kind, factor.default, str(factor.train),
                         " U ".join(str(iv) for iv in factor.ood), factor.unit])
    print(f"Every episode lasts {HORIZON} steps. Physics factors multiply the default model values.\n")
    print(format_table(["family", "env", "factor", "kind", "default", "train", "ood", "unit"], rows), end="")
    return 0


def cmd_tasks(args: argparse.Namespace) -> int:
    spec = get_family(args.family, where="--family")
    if args.set != "all":
        check_set_name(args.set, "--set")
    if args.manifest_dir:
        tasks = read_manifest(manifest_path(args.manifest_dir, spec.name))
    else:
        from benchmark.tasks.splits import build_family_tasks

        _, _, profile = selected_profile(args)
        tasks = build_family_tasks(spec, profile.splits, profile.seed)
    selected = [t for t in tasks if args.set == "all" or t.set == args.set]
    if not selected:
        known = sorted({t.set for t in tasks})
        raise ConfigError("--set", f"no tasks of family '{spec.name}' in this set", got=args.set, allowed=known)
    headers = ["task_id", "set", *spec.factor_names]
    rows = [[t.task_id, t.set, *(t.factors[n] for n in spec.factor_names)] for t in selected]
    if args.format == "csv":
        print(",".join(headers))
        for row in rows:
            print(",".join(str(v) for v in row))
    else:
        print(format_table(headers, rows), end="")
    return 0


def cmd_build_tasks(args: argparse.Namespace) -> int:
    from benchmark.tasks.splits import build_family_tasks

    params, name, profile = selected_profile(args)
    out_dir = given(args.out_dir, results_dir(name) / "tasks")
    for family in given(args.family, params.families):
        tasks = build_family_tasks(get_family(family, where="--family"), profile.splits, profile.seed)
        write_manifest(manifest_path(out_dir, family), tasks)
        counts = ", ".join(f"{s} {sum(t.set == s for t in tasks)}" for s in set_order(tasks))
        print(f"{manifest_path(out_dir, family)}: {len(tasks)} tasks ({counts})")
    return 0


def cmd_rollout(args: argparse.Namespace) -> int:
    from benchmark.tasks.rollout import fixed_policy_rollouts, results_csv

    params, name, profile = selected_profile(args)
    tasks: list[Task] = []
    for family in given(args.family, params.families):
        tasks += read_manifest(manifest_path(tasks_dir(args, name), family))
    episodes = given(args.episodes, profile.rollout.episodes_per_task)
    results = fixed_policy_rollouts(tasks, profile.seed, episodes, args.policy)
    out = given(args.out, results_dir(name) / f"{args.policy}_rollouts.csv")
    atomic_write_text(out, results_csv(results))
    print(f"{out}: {len(results)} {args.policy}-policy episodes over {len(tasks)} tasks")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    sub = commands.add_parser("families", help="list the task families and their causal factors",
                              description="List every task family, its factors, their ranges and units.")
    sub.set_defaults(run=cmd_families)

    sub = with_profile(commands.add_parser(
        "tasks", help="print a task set as a table",
        description="Print the tasks of one family and set, generated from the profile's splits "
                    "(or read from built manifests with --manifest-dir)."))
    sub.add_argument("--family", type=family_name, required=True, help=f"one of: {', '.join(FAMILIES)}")
    sub.add_argument("--set", default="all",
                     help=f"{TRAIN_SET}, {', '.join(TEST_SETS)}, probe-<name>, or all (default: %(default)s)")
    sub.add_argument("--manifest-dir", type=text_value,
                     help="read tasks from <dir>/<family>.csv instead of generating them")
    sub.add_argument("--format", choices=("table", "csv"), default="table", help="output format")
    sub.set_defaults(run=cmd_tasks)

    sub = with_profile(commands.add_parser(
        "build-tasks", help="write the task manifests of a profile",
        description="Generate every family's train / recombination / ID / OOD / probe tasks and write one "
                    "manifest per family to <out-dir>/<family>.csv (the pipeline's 'tasks' stage)."))
    sub.add_argument("--out-dir", type=text_value, help="output directory (default: results/<profile>/tasks)")
    add_families_argument(sub)
    sub.set_defaults(run=cmd_build_tasks)

    sub = with_profile(commands.add_parser(
        "rollout", help="roll a random (or zero-action) policy through every task's environment",
        description="Run uniformly random actions (or zero actions) in every task of the profile and write the "
                    "returns (a sanity check of each environment and a reference return)."))
    sub.add_argument("--policy", choices=("random", "zero"), default="random",
                     help="uniform random actions (default) or the zero action every step")
    sub.add_argument("--tasks-dir", type=text_value, help="manifest directory (default: results/<profile>/tasks)")
    sub.add_argument("--episodes", type=positive_int,
                     help="episodes per task (default: the profile's rollout setting)")
    add_families_argument(sub, default="every family")
    sub.add_argument("--out", type=text_value,
                     help="output CSV (default: results/<profile>/<policy>_rollouts.csv)")
    sub.set_defaults(run=cmd_rollout)
