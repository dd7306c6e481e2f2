"""Commands of the training layer: ``train`` and ``evaluate`` one run, ``run-cell`` a whole grid cell,
``inference`` (each run's decodability and usage of its code), ``codes`` (every run's codes, published), and
``method-sources``, the cell stage's record of
each method's own files."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchmark.common.errors import ConfigError
from benchmark.common.executors import add_executor_arguments
from benchmark.pipeline.commands.common import (
    family_name,
    given,
    gpu_share,
    manifest_path,
    non_negative_int,
    results_dir,
    selected_profile,
    store_dir,
    tasks_dir,
    text_value,
    with_profile,
)
from benchmark.pipeline.config import check_method_configs
from benchmark.tasks.families import FAMILIES, get_family
from benchmark.tasks.manifest import PROBE_PREFIX, read_manifest


def _trainers(args: argparse.Namespace, with_group: bool = False):
    """The `MetaTrainer` of the run the arguments name (shared by `train` and `evaluate`); ``with_group``: of
    every run of its stacked group (``metatrain.seed_batch``), which is trained as one."""
    from benchmark.common.run_files import run_directory
    from benchmark.learning.registry import METHODS, parse_method_config
    from benchmark.pipeline.grid import seed_groups
    from benchmark.pipeline.runs import build_trainer

    params, name, profile = selected_profile(args)  # loads params.yaml's plug-ins, so their methods are known
    if args.method not in METHODS:
        raise ConfigError("--method", "unknown method (registered ones, plug-ins included)", got=args.method,
                          allowed=list(METHODS))
    family = get_family(args.family, where="--family").name
    if not 0 <= args.seed < profile.seeds:
        raise ConfigError("--seed", f"profile '{name}' has seeds 0..{profile.seeds - 1}", got=args.seed)
    method_config = parse_method_config(args.method, profile.method_configs.get(args.method),
                                        where=f"profiles.{name}.method_configs.{args.method}",
                                        source=params.source, family=family)
    tasks = read_manifest(manifest_path(tasks_dir(args, name), family))
    store = store_dir(args, name) / family
    group = next(g for g in seed_groups(profile.seeds, profile.metatrain.seed_batch) if args.seed in g)
    runs_root = given(args.runs_dir, results_dir(name) / "runs")
    trainers = [build_trainer(args.method, method_config, tasks, store, profile.metatrain, profile.seed, seed,
                              run_directory(runs_root, family, args.method, seed), profile.curve_sets)
                for seed in (group if with_group else (args.seed,))]
    return trainers, tasks, store


def cmd_train(args: argparse.Namespace) -> int:
    from benchmark.common.progress import progress_bar
    from benchmark.learning.stacked_seeds import StackedSeedsTrainer

    runs, _, _ = _trainers(args, with_group=True)
    trainer = runs[0] if len(runs) == 1 else StackedSeedsTrainer(runs)
    trainer.try_resume(log=_note)  # where it resumes, and every checkpoint it passes over: one line each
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
    load_trained(trainer, log=_note)  # a damaged checkpoint passed over, one line
    scores = evaluate_run(trainer, tasks, store, log=_note)  # the run's files it had to restore, one line
    summary = ", ".join(f"{s} {v['last']:.1f}" for s, v in scores.items() if not s.startswith(PROBE_PREFIX))
    print(f"{trainer.run_dir}: {summary}")
    return 0


def _note(line: str) -> None:
    """A fallback or repair of `train` and `evaluate`: one line on stderr, beside the progress bar."""
    print(line, file=sys.stderr)


def cmd_run_cell(args: argparse.Namespace) -> int:
    from benchmark.common.executors import executor_from_args
    from benchmark.common.progress import progress
    from benchmark.pipeline.grid import cell_specs, run_one

    params, name, profile = selected_profile(args)
    check_method_configs(params)
    methods = given(args.method, params.methods)
    for method in methods:
        if method not in params.methods:
            raise ConfigError("--method", "not a method of the grid (params.yaml 'methods')", got=method,
                              allowed=params.methods)
    with executor_from_args(args, profile.workers, gpus_per_task=gpu_share(profile.metatrain.device)) as executor:
        specs = cell_specs(params, name, args.family, methods, workers=getattr(executor, "workers", 1),
                           tensorboard_dir=str(Path(args.tensorboard).resolve()) if args.tensorboard else None)
        for _index, outcome in progress(executor.imap_unordered(run_one, specs), total=len(specs),
                                        desc=f"{args.family} runs"):
            *notes, result = outcome.splitlines()  # what a unit fell back to or repaired, then its result
            for line in notes:
                print(line, file=sys.stderr)
            print(result)
    return 0


def cmd_inference(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis.csv_format import frame_csv
    from benchmark.analysis.factor_readout import PREDICTION_COLUMNS
    from benchmark.common.executors import executor_from_args
    from benchmark.common.progress import progress
    from benchmark.common.table_records import write_recorded_table
    from benchmark.pipeline.inference import measure_unit, run_columns
    from benchmark.tasks.families import get_family

    params, name, profile = selected_profile(args)
    families = given(args.family, list(params.families))
    units = [(str(args.params), name, str(results_dir(name)), family, method)
             for family in families for method in params.methods]
    rows, predictions = [], []
    with executor_from_args(args, profile.workers, gpus_per_task=gpu_share(profile.metatrain.device)) as executor:
        for _index, (unit_rows, unit_predictions) in progress(executor.imap_unordered(measure_unit, units),
                                                              total=len(units), desc="runs measured (family x method)"):
            rows += unit_rows
            predictions += unit_predictions
    factors = list(dict.fromkeys(n for f in families for n in get_family(f, where="family").factor_names))
    # Units finish in any order; the files list them in the grid's order, so their bytes do not depend on it.
    order = {unit[3:]: i for i, unit in enumerate(units)}

    def in_grid_order(frame: pd.DataFrame, within: list[str]) -> pd.DataFrame:
        frame = frame.assign(_unit=[order[key] for key in zip(frame["family"], frame["method"], strict=True)])
        return frame.sort_values(["_unit", *within], kind="mergesort").drop(columns="_unit").reset_index(drop=True)

    frame = in_grid_order(pd.DataFrame(rows, columns=["family", "method", "seed", *run_columns(factors)]), ["seed"])
    predicted = in_grid_order(pd.DataFrame(predictions, columns=["family", "method", "seed", *PREDICTION_COLUMNS]),
                              ["seed"])
    out = results_dir(name) / "inference.csv"
    write_recorded_table(out, frame_csv(frame))
    write_recorded_table(results_dir(name) / "inference_predictions.csv", frame_csv(predicted))
    print(out)
    return 0


def cmd_codes(args: argparse.Namespace) -> int:
    from benchmark.common.executors import executor_from_args
    from benchmark.common.io import atomic_write_bytes
    from benchmark.common.progress import progress
    from benchmark.pipeline.published_codes import archive_arrays, archive_bytes, codes_unit

    params, name, profile = selected_profile(args)
    families = given(args.family, list(params.families))
    root = results_dir(name)
    units = [(str(args.params), name, str(root), family, method) for family in families for method in params.methods]
    runs: dict[str, dict[tuple[str, int], dict]] = {family: {} for family in families}
    with executor_from_args(args, profile.workers, gpus_per_task=gpu_share(profile.metatrain.device)) as executor:
        for _index, (family, method, seeds) in progress(executor.imap_unordered(codes_unit, units),
                                                        total=len(units), desc="runs read (family x method)"):
            runs[family] |= {(method, seed): arrays for seed, arrays in seeds.items()}
    out = root / "codes"
    out.mkdir(parents=True, exist_ok=True)
    for family in families:
        # The archive sorts its members by name, so its bytes do not depend on the order the units finished in.
        data = archive_bytes(archive_arrays(read_manifest(manifest_path(root / "tasks", family)), runs[family]))
        atomic_write_bytes(out / f"{family}.npz", data)
        print(out / f"{family}.npz")
    return 0


def finished_runs_reader(sub: argparse.ArgumentParser, run) -> None:
    """A command that reads every finished run of the grid (``inference``, ``codes``): the profile, a family
    filter and an executor."""
    with_profile(sub)
    sub.add_argument("--family", type=family_name, action="append",
                     help="only this family (repeatable; default: every family in params.yaml)")
    add_executor_arguments(sub)
    sub.set_defaults(run=run)


def cmd_method_sources(args: argparse.Namespace) -> int:
    from benchmark.pipeline.method_sources import write_method_sources

    params, name, _ = selected_profile(args)
    print(write_method_sources(results_dir(name) / "method_sources.json", params.methods))
    return 0


def _with_run(sub: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The arguments that name one run: method, family, seed, and where its inputs and outputs lie. The method
    is checked once params.yaml is read (`_trainers`), because its plug-ins register methods too."""
    from benchmark.learning.registry import METHODS

    with_profile(sub)
    sub.add_argument("--method", required=True, metavar="METHOD",
                     help=f"a registered method: one of {', '.join(METHODS)}, or one of params.yaml's plug-ins")
    sub.add_argument("--family", type=family_name, required=True, help=f"one of: {', '.join(FAMILIES)}")
    sub.add_argument("--seed", type=non_negative_int, default=0,
                     help="seed index, 0..seeds-1; with metatrain.seed_batch > 1, `train` trains the seed's "
                          "whole stacked group (default: %(default)s)")
    sub.add_argument("--tasks-dir", type=text_value, help="manifest directory (default: results/<profile>/tasks)")
    sub.add_argument("--store-dir", type=text_value, help="dataset root (default: results/<profile>/datasets)")
    sub.add_argument("--runs-dir", type=text_value, help="runs root (default: results/<profile>/runs)")
    return sub


def register(commands: argparse._SubParsersAction) -> None:
    sub = _with_run(commands.add_parser(
        "train", help="pretrain a method's encoder, then meta-train BRAC (resumes from a checkpoint)",
        description="Train one method on one family with one seed: encoder pretraining (the method's own "
                    "losses), behaviour cloning, then BRAC meta-training with a periodic evaluation on the test "
                    "sets (the learning curve). Writes checkpoint.pt, losses.csv and curve.csv in "
                    "<runs-dir>/<family>/<method>/seed<k>/ and resumes a killed run from its last checkpoint."))
    sub.set_defaults(run=cmd_train)

    sub = _with_run(commands.add_parser(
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
    sub.add_argument("--family", type=family_name, required=True, help=f"one of: {', '.join(FAMILIES)}")
    sub.add_argument("--tensorboard", type=text_value, metavar="DIR",
                     help="also log every run's losses and evaluations as TensorBoard events below DIR, on one "
                          "step axis (the training iteration); runs already up to date are written from their "
                          "files (off by default; never changes a result)")
    add_executor_arguments(sub)
    sub.set_defaults(run=cmd_run_cell)

    finished_runs_reader(commands.add_parser(
        "inference", help="each run's decodability of the true factors from its code, and how much its policy "
                          "uses the code: results/<profile>/inference.csv",
        description="For every run of the grid: the R² of each true factor from the code the policy sees, by a "
                    "ridge and a kernel ridge probe fitted on the training tasks' offline contexts and scored on "
                    "the test tasks (and leave-one-task-out within the training tasks), each against a "
                    "task-permutation null; and the test score with the run's own codes, with a fixed "
                    "derangement of the test tasks' codes, and with the mean code (docs/protocol.md, \"Where "
                    "task inference breaks\"). Reads finished runs; trains nothing."), cmd_inference)
    finished_runs_reader(commands.add_parser(
        "codes", help="publish every run's task codes: results/<profile>/codes/<family>.npz",
        description="For every run of the grid: the codes the inference stage's read-out reads (the training and "
                    "test tasks' offline contexts, as that stage cuts and caps them) and the run's own codes.npz "
                    "(its evaluation episodes' and test contexts' codes), one archive per family, so that the "
                    "read-out and the disentanglement scores can be recomputed without the runs "
                    "(benchmark/pipeline/published_codes.py). Reads finished runs; trains nothing."), cmd_codes)

    text = ("write results/<profile>/method_sources.json: each method's own source files and their digest (the "
            "cell stage's plug-in dep)")
    sub = with_profile(commands.add_parser("method-sources", help=text,
                                           description=text[0].upper() + text[1:] + "."))
    sub.set_defaults(run=cmd_method_sources)
