"""Commands of the synthetic identifiability testbed: ``identifiability`` (the pipeline's stage),
``testbed-select`` (every method's testbed setting, chosen on the tuning instances) and ``testbed-sweep``
(config variants on chosen testbed instances and seeds)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from benchmark.common.errors import CatalBenchError, ConfigError, UsageError
from benchmark.common.executors import Executor, add_executor_arguments
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import (
    add_families_argument,
    given,
    gpu_share,
    manifest_path,
    positive_int,
    results_dir,
    selected_profile,
    store_dir,
    tasks_dir,
    text_value,
    with_profile,
)

SELECTION_DIR = Path("results/testbed-selection")
"""Where ``testbed-select`` writes ``trials.csv`` and ``chosen.json``, and the ``identifiability`` stage reads
them (a dvc dependency of the stage)."""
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


def check_scored_rows(table) -> None:
    """Refuse to write a scored row (no ``note``) with a NaN that the scores' definitions do not explain: NaN
    would read as a measurement. By definition (`benchmark.analysis.disentanglement`) DCI disentanglement is
    NaN with one varying factor, completeness with one latent dimension, and informativeness wherever a
    factor is constant on the held-out tasks (every small probe set); Î's AUROC is NaN without an indicator.
    MIG and SAP are NaN only when no factor varies, and any score is NaN when the codes are not finite: both
    are refused. Rows with a note (a method without an encoder phase) are NaN by design."""
    import math

    for row in table.itertuples(index=False):
        if row.note:
            continue
        n_factors = len(row.factors.split(";")) if row.factors else 0
        n_dims = len(str(row.between_spread).split())
        explained = {"dci_i"} | ({"dci_d"} if n_factors < 2 else set()) | ({"dci_c"} if n_dims < 2 else set())
        bad = [column for column in ("mig", "sap", "dci_d", "dci_c", "dci_i")
               if not math.isfinite(getattr(row, column)) and column not in explained]
        if bad:
            why = ("no factor varies among the scored tasks (a probe needs at least two values of a factor)"
                   if n_factors == 0 else "its codes are not finite")
            raise CatalBenchError(f"identifiability: {row.method} seed {row.seed} on {row.testbed} scored "
                                  f"{', '.join(bad)} as NaN: {why}")


def cmd_identifiability(args: argparse.Namespace) -> int:
    import pandas as pd
    import torch

    from benchmark.analysis.statistics import frame_csv
    from benchmark.common.executors import executor_from_args
    from benchmark.learning.registry import method
    from benchmark.pipeline.identifiability import family_unit_row, profile_training, synthetic_unit_row
    from benchmark.pipeline.testbed_selection import read_selection
    from benchmark.testbed.instances import HELD_OUT_INSTANCES
    from benchmark.testbed.table import SYNTHETIC_SEEDS, TABLE_COLUMNS

    if args.no_synthetic and args.no_families:
        raise UsageError("identifiability: --no-synthetic and --no-families together leave no rows to score")
    params, name, profile = selected_profile(args)
    methods = given(args.method, list(params.methods))
    for method_name in methods:
        method(method_name)  # an unknown name fails before any training
    torch.set_num_threads(profile.metatrain.torch_threads)
    frames = []
    threads = profile.metatrain.torch_threads
    with executor_from_args(args, profile.workers, gpus_per_task=gpu_share(profile.metatrain.device)) as executor:
        if not args.no_synthetic:
            selection = read_selection(Path(args.selection_dir))
            tuning = selection.tuning_rows
            frames.append(tuning[tuning["method"].isin(methods)])
            training = profile_training(profile)
            units = [(m, instance, seed, training, dict(selection.settings.get(m, {})), threads)
                     for m in methods for instance in HELD_OUT_INSTANCES for seed in range(SYNTHETIC_SEEDS)]
            frames.append(pd.DataFrame(_rows_in_order(executor, synthetic_unit_row, units, "testbed rows"),
                                       columns=list(TABLE_COLUMNS)))
        families = [] if args.no_families else given(args.family, list(params.families))
        units = [(str(args.params), name, family, str(manifest_path(tasks_dir(args, name), family)),
                  str(store_dir(args, name) / family), m, seed)
                 for family in families for m in methods for seed in range(profile.seeds)]
        if units:
            frames.append(pd.DataFrame(_rows_in_order(executor, family_unit_row, units, "family rows"),
                                       columns=list(TABLE_COLUMNS)))
    table = pd.concat(frames, ignore_index=True)
    check_scored_rows(table)
    out = Path(given(args.out, results_dir(name) / "identifiability.csv"))
    atomic_write_text(out, frame_csv(table))
    print(out)
    return 0


def _rows_in_order(executor: Executor, function: Callable[[Any], dict[str, object]], units: Sequence[Any],
                   desc: str) -> list[dict[str, object]]:
    """Every unit's row, computed by the executor's workers, in the units' order (so that the file's bytes do
    not depend on which finished first); one line per scored row as it finishes."""
    from benchmark.common.progress import progress

    rows: dict[int, dict[str, object]] = {}
    for index, row in progress(executor.imap_unordered(function, units), total=len(units), desc=desc):
        rows[index] = row
        if not row["note"]:
            _progress(f"{row['testbed']} {row['method']} seed {row['seed']}: auroc {row['indicator_auroc']:.3f} "
                      f"mig {row['mig']:.3f} dci_d {row['dci_d']:.3f}")
    return [rows[i] for i in range(len(units))]


def cmd_testbed_sweep(args: argparse.Namespace) -> int:
    import dataclasses

    import torch

    from benchmark.analysis.statistics import frame_csv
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
    from benchmark.pipeline.testbed_selection import run_selection, write_selection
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


def register(commands: argparse._SubParsersAction) -> None:
    sub = with_profile(commands.add_parser(
        "identifiability",
        help="write results/<profile>/identifiability.csv: do the task codes recover known factors?",
        description="Train every method's encoder, at its setting chosen on the tuning instances "
                    "(results/testbed-selection), on the held-out instances of the synthetic identifiability "
                    "testbed (2 seeds each, the profile's identifiability_steps encoder steps, 64 x 64 networks), "
                    "copy the selection's tuning rows beside them, and pretrain it on "
                    "each family's offline data at the profile's size (encoder phase only), then score Î's "
                    "AUROC, MIG, DCI and SAP against the true factors (the testbed's, and the probe tasks' from "
                    "the manifest) and every latent dimension's spread between and within tasks. Methods "
                    "trained through the critic (Offline PEARL) get a row marked n/a."))
    sub.add_argument("--method", action="append",
                     help="only this method (repeatable; default: params.yaml's 'methods')")
    add_families_argument(sub)
    sub.add_argument("--no-synthetic", action="store_true", help="leave out the synthetic testbed's rows")
    sub.add_argument("--no-families", action="store_true",
                     help="only the synthetic testbed's rows (no family's data needed)")
    sub.add_argument("--tasks-dir", type=text_value, help="task manifests (default: results/<profile>/tasks)")
    sub.add_argument("--store-dir", type=text_value, help="dataset stores (default: results/<profile>/datasets)")
    sub.add_argument("--selection-dir", type=text_value, default=str(SELECTION_DIR),
                     help="the testbed selection: chosen settings and tuning rows (default: %(default)s)")
    sub.add_argument("--out", type=text_value, help="output CSV (default: results/<profile>/identifiability.csv)")
    add_executor_arguments(sub)
    sub.set_defaults(run=cmd_identifiability)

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
