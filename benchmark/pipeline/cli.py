"""Command-line entry points: ``python -m benchmark <command>`` (also installed as ``catal-bench``).

Each command is one function; `main` parses arguments, runs it, and turns user errors
(`benchmark.common.errors.CatalBenchError`) into one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import typing
from collections.abc import Sequence
from pathlib import Path

from benchmark import __version__
from benchmark.common.console import format_table
from benchmark.common.errors import CatalBenchError, ConfigError, UsageError
from benchmark.common.executors import add_executor_arguments
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.config import Params, ProfileConfig, check_method_configs, load_params
from benchmark.tasks.families import FAMILIES, HORIZON, get_family
from benchmark.tasks.manifest import (
    PROBE_PREFIX,
    TEST_SETS,
    TRAIN_SET,
    Task,
    check_set_name,
    read_manifest,
    write_manifest,
)

DEFAULT_PARAMS = "params.yaml"


class _OneLineParser(argparse.ArgumentParser):
    """argparse with a usage mistake as one line (``error: <command>: <what>; see --help``), not a usage block.

    Subcommand parsers inherit the class, so every command behaves the same."""

    def error(self, message: str) -> typing.NoReturn:
        raise UsageError(f"{self.prog}: {message}; see {self.prog} --help")


def _family_name(value: str) -> str:
    """``--family``'s type: a known family, checked while parsing, so every command refuses an unknown one
    the same way (argparse lets a `ConfigError` through; it would swallow a ValueError into a usage block)."""
    if value not in FAMILIES:
        raise ConfigError("--family", "unknown family", got=value, allowed=sorted(FAMILIES))
    return value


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
        from benchmark.tasks.splits import build_family_tasks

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
    from benchmark.tasks.splits import build_family_tasks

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
    from benchmark.tasks.rollout import fixed_policy_rollouts, results_csv

    params, name, profile = _profile(args)
    tasks_dir = Path(args.tasks_dir or f"results/{name}/tasks")
    tasks: list[Task] = []
    for family in args.family or params.families:
        tasks += read_manifest(_manifest_path(tasks_dir, family))
    episodes = args.episodes or profile.rollout.episodes_per_task
    results = fixed_policy_rollouts(tasks, profile.seed, episodes, args.policy)
    out = Path(args.out or f"results/{name}/{args.policy}_rollouts.csv")
    atomic_write_text(out, results_csv(results))
    print(f"{out}: {len(results)} {args.policy}-policy episodes over {len(tasks)} tasks")
    return 0


GPU_SHARE = 0.25
"""The share of a GPU a Ray unit reserves by default when the profile trains on one: the suite's networks
are small, so four units share a device (``--gpus-per-task`` overrides it)."""


def gpu_share(device: str) -> float:
    return GPU_SHARE if device.startswith("cuda") else 0.0


def cmd_collect(args: argparse.Namespace) -> int:
    import dataclasses

    from benchmark.common.executors import executor_from_args
    from benchmark.data.collect import collect

    params, name, profile = _profile(args)
    tasks_dir = Path(args.tasks_dir or f"results/{name}/tasks")
    config = profile.collect
    if args.workers is not None:
        config = dataclasses.replace(config, workers=args.workers)
    with executor_from_args(args, config.workers, gpus_per_task=gpu_share(config.device)) as executor:
        for family in args.family or params.families:
            tasks = read_manifest(_manifest_path(tasks_dir, family))
            store = Path(args.store_dir or f"results/{name}/datasets") / family
            manifest = collect(tasks, config, profile.seed, store, executor=executor)
            returns = [entry["mean_return"] for entry in manifest["tasks"].values()]
            print(f"{store}: {len(manifest['tasks'])} task datasets, mean trajectory return "
                  f"{sum(returns) / len(returns):.1f}")
    return 0


def _trainers(args: argparse.Namespace, with_group: bool = False):
    """The `MetaTrainer` of the run the arguments name (shared by `train` and `evaluate`); ``with_group``: of
    every run of its stacked group (``metatrain.seed_batch``), which is trained as one."""
    from benchmark.common.run_files import run_directory
    from benchmark.learning.registry import parse_method_config
    from benchmark.pipeline.grid import seed_groups
    from benchmark.pipeline.runs import build_trainer

    params, name, profile = _profile(args)
    family = get_family(args.family, where="--family").name
    if not 0 <= args.seed < profile.seeds:
        raise ConfigError("--seed", f"profile '{name}' has seeds 0..{profile.seeds - 1}", got=args.seed)
    method_config = parse_method_config(args.method, profile.method_configs.get(args.method),
                                        where=f"profiles.{name}.method_configs.{args.method}", source=params.source,
                                        family=family)
    tasks = read_manifest(_manifest_path(args.tasks_dir or f"results/{name}/tasks", family))
    store = Path(args.store_dir or f"results/{name}/datasets") / family
    group = next(g for g in seed_groups(profile.seeds, profile.metatrain.seed_batch) if args.seed in g)
    trainers = [build_trainer(args.method, method_config, tasks, store, profile.metatrain, profile.seed, seed,
                              run_directory(args.runs_dir or f"results/{name}/runs", family, args.method, seed),
                              profile.curve_sets)
                for seed in (group if with_group else (args.seed,))]
    return trainers, tasks, store


def cmd_train(args: argparse.Namespace) -> int:
    from benchmark.common.progress import progress_bar
    from benchmark.learning.stacked_seeds import StackedSeedsTrainer

    runs, _, _ = _trainers(args, with_group=True)
    trainer = runs[0] if len(runs) == 1 else StackedSeedsTrainer(runs)
    trainer.try_resume()
    seeds = [run.identity["seed_index"] for run in runs]
    label = f"{args.method} {args.family} seed{args.seed}" if len(runs) == 1 else \
        f"{args.method} {args.family} seeds {seeds[0]}-{seeds[-1]} (stacked)"
    with progress_bar(total=trainer.total_iterations, initial=trainer.iteration, desc=label, unit="it") as bar:
        trainer.train(on_iteration=lambda i: bar.update(i - bar.n))
    for run in runs:
        print(f"{run.run_dir}: trained ({trainer.total_iterations} iterations)")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from benchmark.pipeline.runs import evaluate_run, load_trained

    (trainer,), tasks, store = _trainers(args)
    load_trained(trainer, log=lambda _: None)
    scores = evaluate_run(trainer, tasks, store)
    summary = ", ".join(f"{s} {v['last']:.1f}" for s, v in scores.items() if not s.startswith(PROBE_PREFIX))
    print(f"{trainer.run_dir}: {summary}")
    return 0


def cmd_run_cell(args: argparse.Namespace) -> int:
    from benchmark.common.executors import executor_from_args
    from benchmark.common.progress import progress
    from benchmark.pipeline.grid import cell_specs, run_one

    params, name, profile = _profile(args)
    check_method_configs(params)
    methods = args.method or params.methods
    for method in methods:
        if method not in params.methods:
            raise ConfigError("--method", "not a method of the grid (params.yaml 'methods')", got=method,
                              allowed=params.methods)
    with executor_from_args(args, profile.workers, gpus_per_task=gpu_share(profile.metatrain.device)) as executor:
        specs = cell_specs(params, name, args.family, methods, workers=getattr(executor, "workers", 1),
                           tensorboard_dir=str(Path(args.tensorboard).resolve()) if args.tensorboard else None)
        for _index, outcome in progress(executor.imap_unordered(run_one, specs), total=len(specs),
                                        desc=f"{args.family} runs"):
            print(outcome)
    return 0


def cmd_aggregate(args: argparse.Namespace) -> int:
    from benchmark.analysis.aggregate import write_aggregates

    params, name, profile = _profile(args)
    root = Path(f"results/{name}")
    for path in write_aggregates(root / "runs", root, params.families, params.methods, profile.seeds):
        print(path)
    return 0


def cmd_export_minari(args: argparse.Namespace) -> int:
    import warnings

    from benchmark.data.minari_io import export_minari

    params, name, _ = _profile(args)
    with warnings.catch_warnings():  # Minari asks for a code permalink and an e-mail on every dataset
        warnings.simplefilter("ignore", UserWarning)
        for family in args.family or params.families:
            tasks = read_manifest(_manifest_path(args.tasks_dir or f"results/{name}/tasks", family))
            store = Path(args.store_dir or f"results/{name}/datasets") / family
            ids = export_minari(store, tasks, args.out, log=lambda _: None)
            print(f"{args.out}: {len(ids)} Minari datasets of {family} (catal_bench/{family}/...)")
    return 0


def cmd_import_minari(args: argparse.Namespace) -> int:
    from benchmark.data.minari_io import import_minari

    params, name, _ = _profile(args)
    for family in args.family or params.families:
        tasks = read_manifest(_manifest_path(args.tasks_dir or f"results/{name}/tasks", family))
        store = Path(args.store_dir or f"results/{name}/datasets") / family
        manifest = import_minari(tasks, args.minari_dir, store, log=lambda _: None)
        print(f"{store}: {len(manifest['tasks'])} task datasets read from {args.minari_dir}")
    return 0


def cmd_method_sources(args: argparse.Namespace) -> int:
    from benchmark.pipeline.method_sources import write_method_sources

    params, name, _ = _profile(args)
    print(write_method_sources(Path(f"results/{name}/method_sources.json"), params.methods))
    return 0


def cmd_signal(args: argparse.Namespace) -> int:
    from benchmark.analysis.signal import signal_flags, write_signal
    from benchmark.learning.registry import method

    params, name, _ = _profile(args)
    # A grid without the reference policies gets empty task_blind / oracle columns, and flags saying so.
    methods = [m for m in params.methods if not method(m).reference]
    path, signal = write_signal(Path(f"results/{name}"), params.families, methods)
    print(path)
    for line in signal_flags(signal):
        print(f"- {line}")
    return 0


def _run_scores(name: str):
    import pandas as pd

    from benchmark.analysis.tables import run_scores

    path = Path(f"results/{name}/scores.csv")
    if not path.exists():
        raise ConfigError("scores", "not found; run the aggregate stage first", source=str(path))
    episodes = pd.read_csv(path)
    return run_scores(episodes[episodes["setting"].isin(TEST_SETS)], source=str(path))


def cmd_tables(args: argparse.Namespace) -> int:
    from benchmark.analysis.tables import SCORE_RULE, TABLES, build_table, write_table
    from benchmark.learning.registry import method, reference_names

    params, name, _ = _profile(args)
    scores = _run_scores(name)
    labels = {m: method(m).label for m in params.methods}
    for spec in TABLES.values():
        table = build_table(scores, spec.extended(params.methods, reference_names()), SCORE_RULE, labels=labels)
        for path in write_table(table, Path(f"results/{name}/tables")):
            print(path)
    return 0


def _random_policy_scores(name: str, families, task_sets: Sequence[str] = TEST_SETS) -> dict[str, float]:
    """Per family, the random policy's mean return over its tasks of ``task_sets`` (over the test tasks: the 0
    of min-max normalisation)."""
    import pandas as pd

    low = {}
    for family in families:
        frame = pd.read_csv(f"results/{name}/random_rollouts/{family}.csv")
        sets = frame["task_id"].str.split("/").str[1]
        low[family] = float(frame.loc[sets.isin(task_sets), "return"].mean())
    return low


def cmd_statistics(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis.claims import FIG3_SETS, REFERENCE_POLICIES
    from benchmark.analysis.statistics import (
        Normalisation,
        StatisticsConfig,
        compute_statistics,
        iqm_metrics,
        write_statistics,
    )
    from benchmark.analysis.tables import run_scores

    params, name, profile = _profile(args)
    path = Path(f"results/{name}/scores.csv")
    episodes = _episode_scores(name)
    # The test settings, plus Fig. 3's probe sets: its claims are return comparisons like the tables'.
    scores = run_scores(episodes[episodes["setting"].isin((*TEST_SETS, *FIG3_SETS))], source=str(path))
    settings = sorted(set(scores["setting"]))
    random_policy = {(family, setting): value for setting in settings
                     for family, value in _random_policy_scores(name, params.families, [setting]).items()
                     if not pd.isna(value)}
    with_references = set(REFERENCE_POLICIES) <= set(scores["method"])
    normalisation = (Normalisation(kind="reference-policies",
                                   random_policy=_random_policy_scores(name, params.families)) if with_references
                     else Normalisation(low=_random_policy_scores(name, params.families)))
    config = StatisticsConfig(seed=profile.seed, normalisation=normalisation, random_policy=random_policy)
    result = compute_statistics(scores, config)
    for path in write_statistics(result, Path(f"results/{name}/statistics")):
        print(path)
    metrics = Path(f"results/{name}/aggregate_metrics.json")
    atomic_write_text(metrics, json.dumps(iqm_metrics(result), indent=1, sort_keys=True) + "\n")
    print(metrics)
    return 0


def _run_codes(params, name: str, profile):
    from benchmark.analysis.disentanglement import load_codes
    from benchmark.common.run_files import CODES_NAME, run_directory

    return load_codes({(method, family, seed): run_directory(f"results/{name}/runs", family, method, seed) / CODES_NAME
                       for method in params.methods for family in params.families for seed in range(profile.seeds)})


def _episode_scores(name: str):
    import pandas as pd

    path = Path(f"results/{name}/scores.csv")
    if not path.exists():
        raise ConfigError("scores", "not found; run the aggregate stage first", source=str(path))
    return pd.read_csv(path)


def cmd_figure(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis import figures

    params, name, profile = _profile(args)
    out = Path(f"paper_figures/{name}")
    if args.name == "fig2":
        paths = figures.figure2(_run_codes(params, name, profile), out)
    elif args.name == "fig3":
        paths = figures.figure3(_episode_scores(name), out)
    elif args.name == "fig4":
        from benchmark.learning.framework import (
            describe_method,  # drawn from the code: the one figure with torch
        )

        paths = figures.figure4(figures.FrameworkSpec.from_dict(describe_method("catal")), out)
    elif args.name == "fig5":
        curves = pd.read_csv(f"results/{name}/curves.csv").rename(columns={"setting": "set"})
        paths = figures.figure5(curves, out)
    elif args.name == "aggregate":
        statistics = Path(f"results/{name}/statistics")
        paths = figures.figure_aggregate(pd.read_csv(statistics / "stats_iqm.csv"),
                                         pd.read_csv(statistics / "stats_normalised_runs.csv"), out)
    else:
        paths = figures.figure6(_run_codes(params, name, profile), out)
    for path in paths:
        print(path)
    return 0


def cmd_disentanglement(args: argparse.Namespace) -> int:
    from benchmark.analysis.disentanglement import (
        DisentanglementConfig,
        disentanglement_scores,
        write_disentanglement,
    )
    from benchmark.analysis.figure_claims import figure_claims, judge_figure_claims
    from benchmark.analysis.statistics import frame_csv

    params, name, profile = _profile(args)
    codes = _run_codes(params, name, profile)
    root = Path(f"results/{name}")
    write_disentanglement(disentanglement_scores(codes, DisentanglementConfig(seed=profile.seed)),
                          root / "disentanglement.csv")
    claims = judge_figure_claims(figure_claims(codes, params.families))
    atomic_write_text(root / "figure_claims.csv", frame_csv(claims))
    print(root / "disentanglement.csv")
    print(root / "figure_claims.csv")
    return 0


def cmd_identifiability(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis.statistics import frame_csv
    from benchmark.learning.registry import method
    from benchmark.pipeline import identifiability as ident

    params, name, profile = _profile(args)
    methods = args.method or list(params.methods)
    for method_name in methods:
        method(method_name)  # an unknown name fails before any training
    families = args.family or list(params.families)

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    import torch

    torch.set_num_threads(profile.metatrain.torch_threads)
    frames = [] if args.no_synthetic else [ident.identifiability_table(
        methods, range(ident.SYNTHETIC_SEEDS), ident.profile_training(profile), progress=progress)]
    tasks_dir = Path(args.tasks_dir or f"results/{name}/tasks")
    store_dir = Path(args.store_dir or f"results/{name}/datasets")
    for family in families:
        rows = ident.family_rows(family, methods, read_manifest(_manifest_path(tasks_dir, family)),
                                 store_dir / family, profile, name, params.source, range(profile.seeds), progress)
        frames.append(pd.DataFrame(rows, columns=list(ident.TABLE_COLUMNS)))
    out = Path(args.out or f"results/{name}/identifiability.csv")
    atomic_write_text(out, frame_csv(pd.concat(frames, ignore_index=True)))
    print(out)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis.report import StatisticsOutputs, report_markdown
    from benchmark.analysis.tables import SCORE_RULE
    from benchmark.common.provenance import library_versions

    params, name, profile = _profile(args)
    root = Path(f"results/{name}")
    tables = {spec: (root / "tables" / f"{spec}.md").read_text(encoding="utf-8") for spec in ("table1", "table2")}
    def read(file: str) -> pd.DataFrame:
        return pd.read_csv(root / "statistics" / file, keep_default_na=False, na_values=["nan"])

    statistics = StatisticsOutputs(claims=read("claims.csv"), aggregate=read("stats_aggregate.csv"),
                                   improvement=read("stats_improvement.csv"), iqm=read("stats_iqm.csv"),
                                   seeds=read("stats_seeds.csv"))
    disentanglement = pd.read_csv(root / "disentanglement.csv", keep_default_na=False, na_values=["nan"])
    figure_claims = pd.read_csv(root / "figure_claims.csv", keep_default_na=False, na_values=["nan"])
    versions = pd.read_csv(root / "scores.csv", nrows=1).filter(like="_version").iloc[0]
    versions = {k.removesuffix("_version"): str(v) for k, v in versions.items()} or library_versions()
    signal = pd.read_csv(root / "signal.csv", keep_default_na=False, na_values=["nan"])
    identifiability = pd.read_csv(root / "identifiability.csv", keep_default_na=False, na_values=["nan", ""])
    text = report_markdown(name, profile, params.families, params.methods, tables, statistics, versions,
                           SCORE_RULE, disentanglement, figure_claims, signal, identifiability)
    atomic_write_text(root / "REPORT.md", text)
    print(root / "REPORT.md")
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


def cmd_with_profile(args: argparse.Namespace) -> int:
    """Run a command (``dvc repro ...``) with ``profile:`` set to PROFILE, then restore the file's own
    profile, even after a failure, Ctrl-C or SIGTERM: choosing a profile leaves no tracked file changed.
    ``--publish-lock`` copies the run's dvc.lock to ``results/<profile>/dvc.lock`` once it succeeds."""
    import shutil
    import signal
    import subprocess

    command = list(args.command)
    if "--" in command:
        # argparse.REMAINDER keeps the options written between PROFILE and "--" (make replicate writes
        # `with-profile mini --publish-lock -- dvc repro`): read them here.
        cut = command.index("--")
        for option in command[:cut]:
            if option != "--publish-lock":
                raise UsageError(f"with-profile: unknown option {option!r} before --; allowed there: "
                                 "--publish-lock (--params FILE goes before PROFILE)")
            args.publish_lock = True
        command = command[cut + 1:]
    if not command:
        raise UsageError("with-profile: give the command to run after --, e.g. -- dvc repro")
    previous = load_params(args.params).profile
    path = Path(args.params)
    original = path.read_text(encoding="utf-8")

    def stop(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    handler = signal.signal(signal.SIGTERM, stop)
    try:
        cmd_use_profile(argparse.Namespace(params=args.params, name=args.name))
        code = subprocess.run(command, check=False).returncode
        if code == 0 and args.publish_lock:
            target = Path(f"results/{args.name}/dvc.lock")
            shutil.copyfile("dvc.lock", target)
            print(f"{target}: the lock of this run")
        return code
    except KeyboardInterrupt:
        return 130
    finally:
        if path.read_text(encoding="utf-8") != original:
            atomic_write_text(path, original)
            print(f"{args.params}: profile back to {previous}")
        signal.signal(signal.SIGTERM, handler)


def _set_order(tasks: Sequence[Task]) -> list[str]:
    present = {t.set for t in tasks}
    ordered = [s for s in (TRAIN_SET, *TEST_SETS) if s in present]
    return ordered + sorted(s for s in present if s.startswith(PROBE_PREFIX))


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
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
    sub.add_argument("--family", type=_family_name, required=True, help=f"one of: {', '.join(FAMILIES)}")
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
    sub.add_argument("--family", type=_family_name, action="append", help="only this family (repeatable; default: every family in params.yaml)")
    sub.set_defaults(run=cmd_build_tasks)

    sub = with_profile(commands.add_parser(
        "rollout", help="roll a random (or zero-action) policy through every task's environment",
        description="Run uniformly random actions (or zero actions) in every task of the profile and write the "
                    "returns (a sanity check of each environment and a reference return)."))
    sub.add_argument("--policy", choices=("random", "zero"), default="random",
                     help="uniform random actions (default) or the zero action every step")
    sub.add_argument("--tasks-dir", help="manifest directory (default: results/<profile>/tasks)")
    sub.add_argument("--episodes", type=int, help="episodes per task (default: the profile's rollout setting)")
    sub.add_argument("--family", type=_family_name, action="append",
                     help="only this family (repeatable; default: every family)")
    sub.add_argument("--out", help="output CSV (default: results/<profile>/<policy>_rollouts.csv)")
    sub.set_defaults(run=cmd_rollout)

    sub = with_profile(commands.add_parser(
        "collect", help="collect the offline datasets (SAC per task, then n_trajectories kept)",
        description="Train SAC on every task of the profile and keep n_trajectories trajectories per task in "
                    "<store-dir>/<family>/. Resumes a killed run: finished tasks are skipped."))
    sub.add_argument("--tasks-dir", help="manifest directory (default: results/<profile>/tasks)")
    sub.add_argument("--store-dir", help="dataset root; one store per family below it "
                                         "(default: results/<profile>/datasets)")
    sub.add_argument("--family", type=_family_name, action="append", help="only this family (repeatable; default: every family)")
    add_executor_arguments(sub)
    sub.set_defaults(run=cmd_collect)

    def with_run(sub: argparse.ArgumentParser) -> argparse.ArgumentParser:
        from benchmark.learning.registry import METHODS

        with_profile(sub)
        sub.add_argument("--method", required=True, choices=list(METHODS), metavar="METHOD",
                         help=f"one of: {', '.join(METHODS)}")
        sub.add_argument("--family", type=_family_name, required=True, help=f"one of: {', '.join(FAMILIES)}")
        sub.add_argument("--seed", type=int, default=0,
                         help="seed index, 0..seeds-1; with metatrain.seed_batch > 1, `train` trains the seed's "
                              "whole stacked group (default: %(default)s)")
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

    sub = with_profile(commands.add_parser(
        "run-cell", help="train and evaluate every run of one grid cell (every method and seed on a family)",
        description="The grid's unit of work (one DVC stage per family): pretrain, meta-train and evaluate "
                    "every method of the grid on one family for every seed of the profile, runs in parallel "
                    "processes. Runs already evaluated under the same method, config, sizes and code are "
                    "skipped; killed runs resume from their checkpoints."))
    sub.add_argument("--method", action="append",
                     help="only this method of params.yaml's 'methods' (repeatable; default: every method)")
    sub.add_argument("--family", type=_family_name, required=True, help=f"one of: {', '.join(FAMILIES)}")
    sub.add_argument("--tensorboard", metavar="DIR",
                     help="also log every run's losses and evaluations as TensorBoard events below DIR (off by "
                          "default; never changes a result)")
    add_executor_arguments(sub)
    sub.set_defaults(run=cmd_run_cell)

    for command, function, text in (
            ("aggregate", cmd_aggregate, "gather every run into results/<profile>/scores.csv and curves.csv"),
            ("tables", cmd_tables, "write Tables 1-2 (Markdown, LaTeX, CSV) to results/<profile>/tables/"),
            ("statistics", cmd_statistics, "write stats.md and its CSVs to results/<profile>/statistics/"),
            ("disentanglement", cmd_disentanglement,
             "write results/<profile>/disentanglement.csv (MIG, DCI, SAP) and figure_claims.csv"),
            ("method-sources", cmd_method_sources, "write results/<profile>/method_sources.json: each method's own "
                                                   "source files and their digest (the cell stage's plug-in dep)"),
            ("signal", cmd_signal, "write results/<profile>/signal.csv: per family the random, zero-action, "
                                   "data, task-blind and oracle returns beside the methods' and the seed noise"),
            ("report", cmd_report, "write results/<profile>/REPORT.md: the paper beside ours, claim by claim")):
        sub = with_profile(commands.add_parser(command, help=text, description=text[0].upper() + text[1:] + "."))
        sub.set_defaults(run=function)

    for command, function, text in (
            ("export-minari", cmd_export_minari, "write a family's offline datasets as Minari datasets, one per "
                                                 "task (catal_bench/<family>/<set>-<index>-v0)"),
            ("import-minari", cmd_import_minari, "read Minari datasets written by export-minari into a store")):
        sub = with_profile(commands.add_parser(command, help=text, description=text[0].upper() + text[1:] + "."))
        sub.add_argument("--family", type=_family_name, action="append",
                         help="only this family (repeatable; default: every family)")
        sub.add_argument("--tasks-dir", help="manifest directory (default: results/<profile>/tasks)")
        sub.add_argument("--store-dir", help="dataset root, one store per family (default: results/<profile>/datasets)")
        if command == "export-minari":
            sub.add_argument("--out", default=os.environ.get("MINARI_DATASETS_PATH", str(Path.home() / ".minari" /
                                                                                      "datasets")),
                             help="Minari's datasets root (default: $MINARI_DATASETS_PATH or ~/.minari/datasets)")
        else:
            sub.add_argument("--minari-dir", required=True, help="the Minari datasets root to read from")
        sub.set_defaults(run=function)

    sub = with_profile(commands.add_parser(
        "identifiability", help="write results/<profile>/identifiability.csv: do the task codes recover known factors?",
        description="Train every method's encoder on the synthetic identifiability testbed (3 seeds, the "
                    "profile's encoder-phase length capped at 2000 steps, 64 x 64 networks) and pretrain it on "
                    "each family's offline data at the profile's size (encoder phase only), then score Î's "
                    "AUROC, MIG, DCI and SAP against the true factors (the testbed's, and the probe tasks' from "
                    "the manifest) and every latent dimension's spread between and within tasks. Methods "
                    "trained through the critic (Offline PEARL) get a row marked n/a."))
    sub.add_argument("--method", action="append",
                     help="only this method (repeatable; default: params.yaml's 'methods')")
    sub.add_argument("--family", type=_family_name, action="append",
                     help="only this family (repeatable; default: every family in params.yaml)")
    sub.add_argument("--no-synthetic", action="store_true", help="leave out the synthetic testbed's rows")
    sub.add_argument("--tasks-dir", help="task manifests (default: results/<profile>/tasks)")
    sub.add_argument("--store-dir", help="dataset stores (default: results/<profile>/datasets)")
    sub.add_argument("--out", help="output CSV (default: results/<profile>/identifiability.csv)")
    sub.set_defaults(run=cmd_identifiability)

    sub = with_profile(commands.add_parser(
        "figure", help="draw one of the paper's figures into paper_figures/<profile>/ (PNG and PDF)",
        description="Draw Fig. 2 (task-code embeddings), 3 (returns vs number of varying factors), 4 (the "
                    "framework, from the code), 5 (recombination learning curves) or 6 (t-SNE by mass)."))
    sub.add_argument("name", choices=("fig2", "fig3", "fig4", "fig5", "fig6", "aggregate"), help="which figure")
    sub.set_defaults(run=cmd_figure)

    sub = commands.add_parser("use-profile", help="select the profile that dvc repro runs",
                              description="Set the 'profile:' line of the params file.")
    sub.add_argument("name", help="profile name (smoke, mini, paper, or one you defined)")
    sub.add_argument("--params", default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
    sub.set_defaults(run=cmd_use_profile)

    sub = commands.add_parser(
        "with-profile", help="run a command (dvc repro ...) under a profile, then restore params.yaml",
        description="Select PROFILE in the params file, run the command after --, and put the file's own "
                    "profile back afterwards, whatever happens (the make targets run dvc this way).")
    sub.add_argument("name", help="profile name (smoke, mini, paper, or one you defined)")
    sub.add_argument("--params", default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
    sub.add_argument("--publish-lock", action="store_true",
                     help="after success, copy dvc.lock to results/<profile>/dvc.lock (a published profile's lock)")
    sub.add_argument("command", nargs=argparse.REMAINDER, help="-- and the command, e.g. -- dvc repro")
    sub.set_defaults(run=cmd_with_profile)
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
