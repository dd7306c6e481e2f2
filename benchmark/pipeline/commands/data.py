"""Commands of the data layer: ``collect``, ``export-minari`` and ``import-minari``."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from benchmark.common.executors import add_executor_arguments
from benchmark.pipeline.commands.common import (
    add_families_argument,
    given,
    gpu_share,
    manifest_path,
    selected_profile,
    store_dir,
    tasks_dir,
    text_value,
    with_profile,
)
from benchmark.tasks.manifest import read_manifest


def cmd_collect(args: argparse.Namespace) -> int:
    import dataclasses

    from benchmark.common.executors import executor_from_args
    from benchmark.data.collect import collect

    params, name, profile = selected_profile(args)
    config = profile.collect
    if args.workers is not None:
        config = dataclasses.replace(config, workers=args.workers)
    with executor_from_args(args, config.workers, gpus_per_task=gpu_share(config.device)) as executor:
        for family in given(args.family, params.families):
            tasks = read_manifest(manifest_path(tasks_dir(args, name), family))
            store = store_dir(args, name) / family
            manifest = collect(tasks, config, profile.seed, store, executor=executor, force=args.force)
            returns = [entry["mean_return"] for entry in manifest["tasks"].values()]
            print(f"{store}: {len(manifest['tasks'])} task datasets, mean trajectory return "
                  f"{sum(returns) / len(returns):.1f}")
    return 0


def cmd_export_minari(args: argparse.Namespace) -> int:
    import warnings

    from benchmark.data.minari_io import export_minari

    params, name, _ = selected_profile(args)
    with warnings.catch_warnings():  # Minari asks for a code permalink and an e-mail on every dataset
        warnings.simplefilter("ignore", UserWarning)
        for family in given(args.family, params.families):
            tasks = read_manifest(manifest_path(tasks_dir(args, name), family))
            ids = export_minari(store_dir(args, name) / family, tasks, args.out, log=lambda _: None)
            print(f"{args.out}: {len(ids)} Minari datasets of {family} (catal_bench/{family}/...)")
    return 0


def cmd_import_minari(args: argparse.Namespace) -> int:
    from benchmark.data.minari_io import import_minari

    params, name, _ = selected_profile(args)
    for family in given(args.family, params.families):
        tasks = read_manifest(manifest_path(tasks_dir(args, name), family))
        store = store_dir(args, name) / family
        manifest = import_minari(tasks, args.minari_dir, store, log=lambda _: None)
        print(f"{store}: {len(manifest['tasks'])} task datasets read from {args.minari_dir}")
    return 0


def _add_store_arguments(sub: argparse.ArgumentParser) -> None:
    sub.add_argument("--tasks-dir", type=text_value,
                     help="manifest directory (default: results/<profile>/tasks)")
    sub.add_argument("--store-dir", type=text_value,
                     help="dataset root, one store per family below it (default: results/<profile>/datasets)")
    add_families_argument(sub, default="every family")


def register(commands: argparse._SubParsersAction) -> None:
    sub = with_profile(commands.add_parser(
        "collect", help="collect the offline datasets (SAC per task, then n_trajectories kept)",
        description="Train SAC on every task of the profile and keep n_trajectories trajectories per task in "
                    "<store-dir>/<family>/. Resumes a killed run: finished tasks are skipped."))
    _add_store_arguments(sub)
    sub.add_argument("--force", action="store_true",
                     help="collect into a store that import-minari wrote, replacing its imported data (without "
                          "it, such a store is refused)")
    add_executor_arguments(sub)
    sub.set_defaults(run=cmd_collect)

    for command, function, text in (
            ("export-minari", cmd_export_minari, "write a family's offline datasets as Minari datasets, one per "
                                                 "task (catal_bench/<family>/<set>-<index>-v0)"),
            ("import-minari", cmd_import_minari, "read Minari datasets written by export-minari into a store")):
        sub = with_profile(commands.add_parser(command, help=text, description=text[0].upper() + text[1:] + "."))
        _add_store_arguments(sub)
        if command == "export-minari":
            default = os.environ.get("MINARI_DATASETS_PATH", str(Path.home() / ".minari" / "datasets"))
            sub.add_argument("--out", type=text_value, default=default,
                             help="Minari's datasets root (default: $MINARI_DATASETS_PATH or ~/.minari/datasets)")
        else:
            sub.add_argument("--minari-dir", type=text_value, required=True,
                             help="the Minari datasets root to read from")
        sub.set_defaults(run=function)
