"""The ``identifiability`` stage's command: the synthetic testbed's held-out rows at the settings the testbed
selection chose (`benchmark.pipeline.selection_files`), and every family's probe rows. The selection itself
(``testbed-select``) and config sweeps (``testbed-sweep``) are studies (`benchmark.studies.commands`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from benchmark.common.errors import CatalBenchError, UsageError
from benchmark.common.executors import Executor, add_executor_arguments
from benchmark.common.table_records import write_recorded_table
from benchmark.pipeline.commands.common import (
    SELECTION_DIR,
    add_families_argument,
    given,
    gpu_share,
    manifest_path,
    progress_line,
    results_dir,
    selected_profile,
    store_dir,
    tasks_dir,
    text_value,
    with_profile,
)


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

    from benchmark.analysis.csv_format import frame_csv
    from benchmark.common.executors import executor_from_args
    from benchmark.learning.registry import method
    from benchmark.pipeline.identifiability import family_unit_row, profile_training, synthetic_unit_row
    from benchmark.pipeline.selection_files import read_selection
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
            units = [(m, instance, seed, training, dict(selection.settings.get(m, {})), threads, params.plugins,
                      params.source) for m in methods for instance in HELD_OUT_INSTANCES
                     for seed in range(SYNTHETIC_SEEDS)]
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
    write_recorded_table(out, frame_csv(table))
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
            progress_line(f"{row['testbed']} {row['method']} seed {row['seed']}: auroc {row['indicator_auroc']:.3f} "
                      f"mig {row['mig']:.3f} dci_d {row['dci_d']:.3f}")
    return [rows[i] for i in range(len(units))]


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
