"""The synthetic testbed's studies' commands: every method's testbed setting chosen on the tuning instances with the
same budget (``testbed-select``; the ``identifiability`` stage reads its files), and config sweeps on chosen
instances and seeds (``testbed-sweep``). docs/studies/testbed-selection.md and testbed-sweep.md."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from benchmark.common.errors import ConfigError, UsageError
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.commands.common import (
    SELECTION_DIR,
    given,
    positive_int,
    progress_line,
    selected_profile,
    text_value,
    with_profile,
)

SELECTION_WORK_DIR = Path("work/testbed-selection")
"""Where ``testbed-select`` keeps one file per scored unit, for resuming."""
SWEEP_DIR = Path("results/pilots/testbed-sweep")
"""Where ``testbed-sweep`` writes by default: ``<method>.csv`` and, with ``--factor-map``,
``<method>-factor-map.csv``."""


def _seed_list(text: str) -> list[int]:
    """``--seeds`` / ``--testbed-seeds``: comma-separated non-negative integers."""
    try:
        seeds = [int(part) for part in text.split(",")]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ConfigError("seeds", "comma-separated distinct non-negative integers, e.g. 10,11,12", got=text)
    return seeds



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
                               training, factor_map=args.factor_map, progress=progress_line)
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
                                  Path(given(args.work_dir, SELECTION_WORK_DIR)), progress_line)
    write_selection(out_dir, table, result)
    print(out_dir)
    chosen = result["methods"]
    print(format_table(["method", "chosen overrides (of the testbed defaults)"],
                       [[m, json.dumps(chosen[m]["chosen"], sort_keys=True)] for m in methods]), end="")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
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
