"""The identifiability table: one row per (testbed, method, seed), and the synthetic testbed's rows.

The synthetic rows are each method at its chosen testbed setting (`benchmark.testbed.selection`) on every
held-out instance (`benchmark.testbed.instances.HELD_OUT_INSTANCES`), trained here, and the selection's own
measurements of that setting on the tuning instances, copied from its trials (role ``tuning``), so that
the two can be compared and the held-out rows are what a verdict reads."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

import pandas as pd

from benchmark.testbed.instances import HELD_OUT_INSTANCES, TestbedInstance
from benchmark.testbed.mdp import SyntheticTestbed
from benchmark.testbed.scoring import IdentifiabilityScores, evaluate_encoder
from benchmark.testbed.training import TestbedTraining, config_for_testbed, has_encoder_phase, train_encoder

SYNTHETIC_SEEDS = 2
"""Method seeds per held-out instance in every profile (3 instances x 2 seeds: 6 paired rows per method)."""

PROBE_ROLE = "probe"
"""The ``role`` of a real family's rows (its probe tasks)."""

TABLE_COLUMNS = ("testbed", "role", "method", "seed", "indicator_auroc", "code_difference_auroc", "mig", "dci_d",
                 "dci_c", "dci_i", "sap", "indicator_changed", "indicator_unchanged", "zl_min_spread_ratio",
                 "between_spread", "within_spread", "n_tasks", "factors", "note")
"""The identifiability table: ``testbed`` is a family or a synthetic instance (``synthetic/<design>-<seed>``),
``role`` is ``tuning`` or ``held-out`` for the synthetic rows and ``probe`` for a family's; ``between_spread``
/ ``within_spread`` list every latent dimension's spreads (space-separated, in z's order),
``zl_min_spread_ratio`` is the smallest between / within over the used gated dimensions
(`IdentifiabilityScores.min_spread_ratio`), ``factors`` the varying factors scored, ``note`` why a row has
no scores."""

NO_ENCODER_PHASE = "n/a: trains its representation through the critic (no encoder phase to score)"


def _spread_text(values: Sequence[float]) -> str:
    return " ".join(f"{v:.4g}" for v in values)


def score_row(name: str, seed: int, scores: IdentifiabilityScores, testbed: str, role: str = PROBE_ROLE,
              n_tasks: int | None = None, factors: Sequence[str] = ()) -> dict[str, object]:
    """One row of the identifiability table."""
    return {"testbed": testbed, "role": role, "method": name, "seed": seed,
            "indicator_auroc": scores.indicator_auroc, "code_difference_auroc": scores.code_difference_auroc,
            "mig": scores.mig, "dci_d": scores.dci_d, "dci_c": scores.dci_c, "dci_i": scores.dci_i,
            "sap": scores.sap, "indicator_changed": scores.indicator_changed,
            "indicator_unchanged": scores.indicator_unchanged, "zl_min_spread_ratio": scores.min_spread_ratio(),
            "between_spread": _spread_text(scores.between), "within_spread": _spread_text(scores.within),
            "n_tasks": n_tasks, "factors": ";".join(factors), "note": ""}


def unscored_row(name: str, seed: int, testbed: str, role: str = PROBE_ROLE,
                 note: str = NO_ENCODER_PHASE) -> dict[str, object]:
    """A row for a method that cannot be scored (Offline PEARL): every score NaN, ``note`` says why."""
    row: dict[str, object] = dict.fromkeys(TABLE_COLUMNS, math.nan)
    return row | {"testbed": testbed, "role": role, "method": name, "seed": seed, "between_spread": "",
                  "within_spread": "", "factors": "", "note": note}


def testbed_row(name: str, instance: TestbedInstance, seed: int, training: TestbedTraining,
                overrides: Mapping[str, object]) -> dict[str, object]:
    """Train method ``name`` with ``overrides`` on its testbed config (`config_for_testbed`) on ``instance`` with
    ``seed`` and score it: one row of the table (`unscored_row` for a method without an encoder phase)."""
    if not has_encoder_phase(name):
        return unscored_row(name, seed, instance.name, instance.role)
    testbed = SyntheticTestbed(instance.config)
    config = dataclasses.replace(config_for_testbed(name, training), **overrides)
    encoder = train_encoder(name, testbed, seed, training, config=config)
    scores = evaluate_encoder(encoder, testbed, training.eval_contexts, training.context_size)
    return score_row(name, seed, scores, instance.name, instance.role, n_tasks=testbed.n_tasks,
                     factors=[f"theta{k}" for k in range(testbed.config.n_factors)])


def identifiability_table(methods: Sequence[str], seeds: Sequence[int], training: TestbedTraining = TestbedTraining(),
                          settings: Mapping[str, Mapping[str, object]] | None = None,
                          instances: Sequence[TestbedInstance] = HELD_OUT_INSTANCES,
                          progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Train and score every method x instance x seed on the synthetic testbed, each method with its chosen
    setting ``settings[method]`` (overrides of `config_for_testbed`; none given: its registered defaults)."""
    settings = settings or {}
    rows = []
    for name in methods:
        for instance in instances:
            for seed in seeds:
                row = testbed_row(name, instance, seed, training, settings.get(name, {}))
                rows.append(row)
                if progress is not None and not row["note"]:
                    progress(f"{name} {instance.name} seed {seed}: auroc {row['indicator_auroc']:.3f} "
                             f"|δ| auroc {row['code_difference_auroc']:.3f} mig {row['mig']:.3f} "
                             f"dci_d {row['dci_d']:.3f} sap {row['sap']:.3f}")
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
