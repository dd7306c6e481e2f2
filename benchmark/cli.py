"""Command-line entry points: ``python -m benchmark <command>`` (also installed as ``catal-bench``).

Each command is one function; `main` parses arguments, runs it, and turns user errors
(`benchmark.errors.CatalBenchError`) into one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from benchmark import __version__
from benchmark.config import Params, ProfileConfig, load_params
from benchmark.console import format_table
from benchmark.errors import CatalBenchError, ConfigError
from benchmark.families import FAMILIES, HORIZON, get_family
from benchmark.io import atomic_write_text
from benchmark.tasks import PROBE_PREFIX, TEST_SETS, TRAIN_SET, Task, check_set_name, read_manifest, write_manifest

DEFAULT_PARAMS = "params.yaml"


def _profile(args: argparse.Namespace) -> tuple[Params, str, ProfileConfig]:
    params = load_params(args.params)
    name = args.profile or params.profile
    return params, name, params.selected(name)


def _manifest_path(directory: str | Path, family: str) -> Path:
    return Path(directory) / f"{family}.csv"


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
        tasks = read_manifest(_manifest_path(args.manifest_dir, spec.name))
    else:
        from benchmark.splits import build_family_tasks

        _, _, profile = _profile(args)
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
    from benchmark.splits import build_family_tasks

    params, name, profile = _profile(args)
    out_dir = Path(args.out_dir or f"results/{name}/tasks")
    families = args.family or list(params.families)
    for family in families:
        tasks = build_family_tasks(get_family(family, where="--family"), profile.splits, profile.seed)
        write_manifest(_manifest_path(out_dir, family), tasks)
        counts = ", ".join(f"{s} {sum(t.set == s for t in tasks)}" for s in _set_order(tasks))
        print(f"{_manifest_path(out_dir, family)}: {len(tasks)} tasks ({counts})")
    return 0


def cmd_rollout(args: argparse.Namespace) -> int:
    from benchmark.rollout import random_rollouts, results_csv

    params, name, profile = _profile(args)
    tasks_dir = Path(args.tasks_dir or f"results/{name}/tasks")
    tasks: list[Task] = []
    for family in args.family or params.families:
        tasks += read_manifest(_manifest_path(tasks_dir, family))
    episodes = args.episodes or profile.rollout.episodes_per_task
    results = random_rollouts(tasks, profile.seed, episodes)
    out = Path(args.out or f"results/{name}/random_rollouts.csv")
    atomic_write_text(out, results_csv(results))
    print(f"{out}: {len(results)} random-policy episodes over {len(tasks)} tasks")
    return 0


def cmd_collect(args: argparse.Namespace) -> int:
    import dataclasses

    from benchmark.collect import collect

    params, name, profile = _profile(args)
    tasks_dir = Path(args.tasks_dir or f"results/{name}/tasks")
    config = profile.collect
    if args.workers is not None:
        config = dataclasses.replace(config, workers=args.workers)
    for family in args.family or params.families:
        tasks = read_manifest(_manifest_path(tasks_dir, family))
        store = Path(args.store_dir or f"results/{name}/datasets") / family
        manifest = collect(tasks, config, profile.seed, store)
        returns = [entry["mean_return"] for entry in manifest["tasks"].values()]
        print(f"{store}: {len(manifest['tasks'])} task datasets, mean trajectory return "
              f"{sum(returns) / len(returns):.1f}")
    return 0


def _trainer(args: argparse.Namespace):
    """The `MetaTrainer` of the run the arguments name (shared by `train` and `evaluate`)."""
    from benchmark.methods import parse_method_config
    from benchmark.runs import build_trainer, run_directory

    params, name, profile = _profile(args)
    family = get_family(args.family, where="--family").name
    if not 0 <= args.seed < profile.seeds:
        raise ConfigError("--seed", f"profile '{name}' has seeds 0..{profile.seeds - 1}", got=args.seed)
    method_config = parse_method_config(args.method, profile.methods.get(args.method),
                                        where=f"profiles.{name}.methods.{args.method}", source=params.source)
    tasks = read_manifest(_manifest_path(args.tasks_dir or f"results/{name}/tasks", family))
    store = Path(args.store_dir or f"results/{name}/datasets") / family
    run_dir = run_directory(args.runs_dir or f"results/{name}/runs", family, args.method, args.seed)
    trainer = build_trainer(args.method, method_config, tasks, store, profile.metatrain, profile.seed, args.seed,
                            run_dir, profile.curve_sets)
    return trainer, tasks, store


def cmd_train(args: argparse.Namespace) -> int:
    from benchmark.progress import progress_bar

    trainer, _, _ = _trainer(args)
    trainer.try_resume()
    label = f"{args.method} {args.family} seed{args.seed}"
    with progress_bar(total=trainer.total_iterations, initial=trainer.iteration, desc=label, unit="it") as bar:
        trainer.train(on_iteration=lambda i: bar.update(i - bar.n))
    print(f"{trainer.run_dir}: trained ({trainer.total_iterations} iterations)")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from benchmark.runs import evaluate_run, load_trained

    trainer, tasks, store = _trainer(args)
    load_trained(trainer, log=lambda _: None)
    scores = evaluate_run(trainer, tasks, store)
    summary = ", ".join(f"{s} {v['last']:.1f}" for s, v in scores.items() if not s.startswith(PROBE_PREFIX))
    print(f"{trainer.run_dir}: {summary}")
    return 0


_PROFILE_LINE = re.compile(r"^profile:[ \t]*\S+[ \t]*$", re.MULTILINE)


def cmd_use_profile(args: argparse.Namespace) -> int:
    """Rewrite only the ``profile:`` line, keeping the file's comments and layout."""
    params = load_params(args.params)
    if args.name not in params.profiles:
        raise ConfigError("profile", "unknown profile", got=args.name, allowed=sorted(params.profiles),
                          source=args.params)
    text = Path(args.params).read_text(encoding="utf-8")
    if not _PROFILE_LINE.search(text):
        raise ConfigError("profile", "no top-level 'profile: NAME' line to rewrite", source=args.params)
    if params.profile != args.name:
        atomic_write_text(args.params, _PROFILE_LINE.sub(f"profile: {args.name}", text, count=1))
        print(f"{args.params}: profile {params.profile} -> {args.name}")
    return 0


def _set_order(tasks: Sequence[Task]) -> list[str]:
    present = {t.set for t in tasks}
    ordered = [s for s in (TRAIN_SET, *TEST_SETS) if s in present]
    return ordered + sorted(s for s in present if s.startswith(PROBE_PREFIX))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark",
        description="catal-bench: replicate CATAL and compare task-representation methods for offline meta-RL.",
    )
    parser.add_argument("--version", action="version", version=f"catal-bench {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def with_profile(sub: argparse.ArgumentParser) -> argparse.ArgumentParser:
        sub.add_argument("--params", default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
        sub.add_argument("--profile", help="profile to use (default: the params file's 'profile')")
        return sub

    sub = commands.add_parser("families", help="list the task families and their causal factors",
                              description="List every task family, its factors, their ranges and units.")
    sub.set_defaults(run=cmd_families)

    sub = with_profile(commands.add_parser(
        "tasks", help="print a task set as a table",
        description="Print the tasks of one family and set, generated from the profile's splits "
                    "(or read from built manifests with --manifest-dir)."))
    sub.add_argument("--family", required=True, help=f"one of: {', '.join(FAMILIES)}")
    sub.add_argument("--set", default="all",
                     help=f"{TRAIN_SET}, {', '.join(TEST_SETS)}, probe-<name>, or all (default: %(default)s)")
    sub.add_argument("--manifest-dir", help="read tasks from <dir>/<family>.csv instead of generating them")
    sub.add_argument("--format", choices=("table", "csv"), default="table", help="output format")
    sub.set_defaults(run=cmd_tasks)

    sub = with_profile(commands.add_parser(
        "build-tasks", help="write the task manifests of a profile",
        description="Generate every family's train / recombination / ID / OOD / probe tasks and write one "
                    "manifest per family to <out-dir>/<family>.csv (the pipeline's 'tasks' stage)."))
    sub.add_argument("--out-dir", help="output directory (default: results/<profile>/tasks)")
    sub.add_argument("--family", action="append", help="only this family (repeatable; default: every family in params.yaml)")
    sub.set_defaults(run=cmd_build_tasks)

    sub = with_profile(commands.add_parser(
        "rollout", help="roll a random policy through every task's environment",
        description="Run uniformly random actions in every task of the profile and write the returns "
                    "(a sanity check of each environment and the random-policy reference return)."))
    sub.add_argument("--tasks-dir", help="manifest directory (default: results/<profile>/tasks)")
    sub.add_argument("--episodes", type=int, help="episodes per task (default: the profile's rollout setting)")
    sub.add_argument("--family", action="append", help="only this family (repeatable; default: every family)")
    sub.add_argument("--out", help="output CSV (default: results/<profile>/random_rollouts.csv)")
    sub.set_defaults(run=cmd_rollout)

    sub = with_profile(commands.add_parser(
        "collect", help="collect the offline datasets (SAC per task, then n_trajectories kept)",
        description="Train SAC on every task of the profile and keep n_trajectories trajectories per task in "
                    "<store-dir>/<family>/. Resumes a killed run: finished tasks are skipped."))
    sub.add_argument("--tasks-dir", help="manifest directory (default: results/<profile>/tasks)")
    sub.add_argument("--store-dir", help="dataset root; one store per family below it "
                                         "(default: results/<profile>/datasets)")
    sub.add_argument("--family", action="append", help="only this family (repeatable; default: every family)")
    sub.add_argument("--workers", type=int, help="parallel processes (default: the profile's; 0 = one per core)")
    sub.set_defaults(run=cmd_collect)

    def with_run(sub: argparse.ArgumentParser) -> argparse.ArgumentParser:
        from benchmark.methods import METHODS

        with_profile(sub)
        sub.add_argument("--method", required=True, choices=list(METHODS), metavar="METHOD",
                         help=f"one of: {', '.join(METHODS)}")
        sub.add_argument("--family", required=True, help=f"one of: {', '.join(FAMILIES)}")
        sub.add_argument("--seed", type=int, default=0, help="seed index, 0..seeds-1 (default: %(default)s)")
        sub.add_argument("--tasks-dir", help="manifest directory (default: results/<profile>/tasks)")
        sub.add_argument("--store-dir", help="dataset root (default: results/<profile>/datasets)")
        sub.add_argument("--runs-dir", help="runs root (default: results/<profile>/runs)")
        return sub

    sub = with_run(commands.add_parser(
        "train", help="pretrain a method's encoder, then meta-train BRAC (resumes from a checkpoint)",
        description="Train one method on one family with one seed: encoder pretraining (the method's own "
                    "losses), behaviour cloning, then BRAC meta-training with a periodic evaluation on the test "
                    "sets (the learning curve). Writes checkpoint.pt, losses.csv and curve.csv in "
                    "<runs-dir>/<family>/<method>/seed<k>/ and resumes a killed run from its last checkpoint."))
    sub.set_defaults(run=cmd_train)

    sub = with_run(commands.add_parser(
        "evaluate", help="meta-test a trained run on every test and probe set",
        description="Evaluate a trained run: deterministic episodes on every non-training task, each "
                    "conditioned on a trajectory of that task's offline data. Writes returns.csv, codes.npz "
                    "and score.json next to the checkpoint."))
    sub.set_defaults(run=cmd_evaluate)

    sub = commands.add_parser("use-profile", help="select the profile that dvc repro runs",
                              description="Set the 'profile:' line of the params file.")
    sub.add_argument("name", help="profile name (smoke, mini, paper, or one you defined)")
    sub.add_argument("--params", default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
    sub.set_defaults(run=cmd_use_profile)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except CatalBenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
