"""Config variants of one method trained on chosen testbed instances and seeds, and where each factor went.

A setting chosen by measurement is chosen on instances and seeds the pipeline does not publish (it publishes
instance 0, seeds 0-2) and checked on the published ones. For every (variant, instance, seed) `sweep` trains
the method (`benchmark.testbed.training.train_encoder`) and scores it as the pipeline does
(`benchmark.testbed.scoring.evaluate_encoder`); with ``factor_map`` it also records, per latent dimension,
the squared correlation of its held-out task codes with each true factor, its between- and within-task
spreads, and, for the gated dimensions, which factor the scorer assigned it and Î's AUROC on that factor.
The factors are used only to score, after training.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from sklearn.metrics import roc_auc_score

from benchmark.analysis.disentanglement import squared_correlations
from benchmark.learning.task_encoder import TaskEncoder
from benchmark.testbed.mdp import SyntheticTestbed, SyntheticTestbedConfig
from benchmark.testbed.scoring import (
    IdentifiabilityScores,
    evaluate_encoder,
    held_out_codes,
    testbed_pair_indicators,
)
from benchmark.testbed.training import TestbedTraining, train_encoder

SCORE_COLUMNS = ("method", "variant", "testbed_seed", "seed", "indicator_auroc", "mig", "dci_d", "dci_c", "dci_i",
                 "sap", "zl_min_spread_ratio")
"""One row per trained encoder; ``variant`` is the overrides as JSON (``{}``: the method's defaults)."""

FACTOR_MAP_COLUMNS = ("method", "variant", "testbed_seed", "seed", "dim", "factor", "r2", "between", "within",
                      "assigned", "factor_indicator_auroc")
"""One row per (encoder, latent dimension, factor): ``assigned`` is True where the scorer matched this gated
dimension to this factor, and ``factor_indicator_auroc`` is then Î's AUROC for that factor (NaN elsewhere)."""


@dataclass(frozen=True)
class Variant:
    """One config of the swept method: its overrides as written (the row label) and the resulting config."""

    label: str
    config: Any


def factor_map_rows(encoder: TaskEncoder, testbed: SyntheticTestbed, scores: IdentifiabilityScores,
                    key: dict[str, object]) -> list[dict[str, object]]:
    """The per-dimension, per-factor rows of one trained encoder (module docstring); ``key`` prefixes each."""
    codes, tasks = held_out_codes(encoder, testbed)
    r2 = squared_correlations(codes, testbed.factors.numpy()[tasks])  # [latent dims, factors]
    assigned: dict[tuple[int, int], float] = {}
    if scores.indicated_dims:
        values, changed, assignment = testbed_pair_indicators(encoder, testbed, codes)
        gated = np.asarray(scores.indicated_dims)[assignment]
        for factor, dim in enumerate(gated):
            assigned[(int(dim), factor)] = float(roc_auc_score(changed[:, factor], values[:, factor]))
    return [key | {"dim": dim, "factor": f"theta{factor}", "r2": float(r2[dim, factor]),
                   "between": scores.between[dim], "within": scores.within[dim],
                   "assigned": (dim, factor) in assigned,
                   "factor_indicator_auroc": assigned.get((dim, factor), float("nan"))}
            for dim in range(r2.shape[0]) for factor in range(r2.shape[1])]


def sweep(method: str, variants: Sequence[Variant], testbed_seeds: Sequence[int], seeds: Sequence[int],
          training: TestbedTraining, factor_map: bool = False,
          progress: Callable[[str], None] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(scores, factor map) of ``method`` under every variant, testbed instance and seed (module docstring);
    the factor map is empty unless ``factor_map``."""
    score_rows: list[dict[str, object]] = []
    map_rows: list[dict[str, object]] = []
    for testbed_seed in testbed_seeds:
        testbed = SyntheticTestbed(dataclasses.replace(SyntheticTestbedConfig(), seed=testbed_seed))
        for variant in variants:
            for seed in seeds:
                encoder = train_encoder(method, testbed, seed, training, config=variant.config)
                scores = evaluate_encoder(encoder, testbed, training.eval_contexts, training.context_size)
                key: dict[str, object] = {"method": method, "variant": variant.label, "testbed_seed": testbed_seed,
                                          "seed": seed}
                score_rows.append(key | {"indicator_auroc": scores.indicator_auroc, "mig": scores.mig,
                                         "dci_d": scores.dci_d, "dci_c": scores.dci_c, "dci_i": scores.dci_i,
                                         "sap": scores.sap, "zl_min_spread_ratio": scores.min_spread_ratio()})
                if factor_map:
                    map_rows += factor_map_rows(encoder, testbed, scores, key)
                if progress is not None:
                    progress(f"{variant.label} instance {testbed_seed} seed {seed}: auroc "
                             f"{scores.indicator_auroc:.3f} mig {scores.mig:.3f} dci_d {scores.dci_d:.3f} "
                             f"zl ratio {scores.min_spread_ratio():.2f}")
    return (pd.DataFrame(score_rows, columns=list(SCORE_COLUMNS)),
            pd.DataFrame(map_rows, columns=list(FACTOR_MAP_COLUMNS)))


def variant_means(scores: pd.DataFrame) -> pd.DataFrame:
    """Per variant and instance, the mean of each score over seeds (the smallest spread ratio: its minimum)."""
    grouped = scores.groupby(["variant", "testbed_seed"], sort=False)
    means = grouped[["indicator_auroc", "mig", "dci_d", "sap"]].mean()
    means["zl_min_spread_ratio"] = grouped["zl_min_spread_ratio"].min()
    return means.reset_index()
