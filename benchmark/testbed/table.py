"""The identifiability table: one row per (testbed, method, seed), and the synthetic testbed's rows."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import pandas as pd

from benchmark.testbed.mdp import SyntheticTestbed
from benchmark.testbed.scoring import IdentifiabilityScores, evaluate_encoder
from benchmark.testbed.training import TestbedTraining, has_encoder_phase, train_encoder

TESTBED_NAME = "synthetic"
"""The ``testbed`` column of the synthetic testbed's rows."""

SYNTHETIC_SEEDS = 3
"""Seeds of the synthetic rows in every profile."""

TABLE_COLUMNS = ("testbed", "method", "seed", "indicator_auroc", "mig", "dci_d", "dci_c", "dci_i", "sap",
                 "indicator_changed", "indicator_unchanged", "zl_min_spread_ratio", "between_spread",
                 "within_spread", "n_tasks", "factors", "note")
"""The identifiability table: ``between_spread`` / ``within_spread`` list every latent dimension's spreads
(space-separated, in z's order), ``zl_min_spread_ratio`` is the smallest between / within over the used gated
dimensions (`IdentifiabilityScores.min_spread_ratio`), ``factors`` the varying factors scored, ``note`` why
a row has no scores."""

NO_ENCODER_PHASE = "n/a: trains its representation through the critic (no encoder phase to score)"


def _spread_text(values: Sequence[float]) -> str:
    return " ".join(f"{v:.4g}" for v in values)


def score_row(name: str, seed: int, scores: IdentifiabilityScores, testbed: str = TESTBED_NAME,
              n_tasks: int | None = None, factors: Sequence[str] = ()) -> dict[str, object]:
    """One row of the identifiability table."""
    return {"testbed": testbed, "method": name, "seed": seed, "indicator_auroc": scores.indicator_auroc,
            "mig": scores.mig, "dci_d": scores.dci_d, "dci_c": scores.dci_c, "dci_i": scores.dci_i,
            "sap": scores.sap, "indicator_changed": scores.indicator_changed,
            "indicator_unchanged": scores.indicator_unchanged, "zl_min_spread_ratio": scores.min_spread_ratio(),
            "between_spread": _spread_text(scores.between), "within_spread": _spread_text(scores.within),
            "n_tasks": n_tasks, "factors": ";".join(factors), "note": ""}


def unscored_row(name: str, seed: int, testbed: str, note: str = NO_ENCODER_PHASE) -> dict[str, object]:
    """A row for a method that cannot be scored (Offline PEARL): every score NaN, ``note`` says why."""
    row: dict[str, object] = dict.fromkeys(TABLE_COLUMNS, math.nan)
    return row | {"testbed": testbed, "method": name, "seed": seed, "between_spread": "", "within_spread": "",
                  "factors": "", "note": note}


def identifiability_table(methods: Sequence[str], seeds: Sequence[int],
                          training: TestbedTraining = TestbedTraining(),
                          testbed: SyntheticTestbed | None = None,
                          progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Train and score every method x seed on the synthetic testbed (methods at their registered defaults,
    networks at ``training.hidden_sizes``); a method without an encoder phase gets `unscored_row`."""
    testbed = testbed or SyntheticTestbed()
    rows = []
    for name in methods:
        for seed in seeds:
            if not has_encoder_phase(name):
                rows.append(unscored_row(name, seed, TESTBED_NAME))
                continue
            encoder = train_encoder(name, testbed, seed, training)
            scores = evaluate_encoder(encoder, testbed, training.eval_contexts, training.context_size)
            rows.append(score_row(name, seed, scores, n_tasks=testbed.n_tasks,
                                  factors=[f"theta{k}" for k in range(testbed.config.n_factors)]))
            if progress is not None:
                progress(f"{name} seed {seed}: auroc {scores.indicator_auroc:.3f} mig {scores.mig:.3f} "
                         f"dci_d {scores.dci_d:.3f} sap {scores.sap:.3f} zl ratio {scores.min_spread_ratio():.2f}")
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
