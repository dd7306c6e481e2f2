"""Where task inference breaks: ``inference.csv`` read link by link, per family.

The rows (one per family x grid entry x seed) come from `benchmark.pipeline.inference.measure_run`. Here they
gain what needs the whole table (`relative_columns`):

- ``r2_*_mean_vs_oracle``: a run's mean decodability over the oracle's of the same family, seed, probe and
  contexts. The oracle's code is the normalised true factors, so its R² is what the probe can reach at all
  (below 1 where a factor lives on a log scale or a probe extrapolates);
- ``usage_deranged`` / ``usage_mean``: the score lost when the policy gets another task's code or the mean
  code, in units of the references' pooled seed std of the family (``noise``);
- ``gain``: the run's score over the mean task-blind score of the family, in the same units.

`break_points` then says per family, in words generated from those numbers, which link fails, from the mean
over the learning methods (never one method's rank): no cell of the family can test task inference (the suite's
one testability rule, `benchmark.analysis.testability`, whose cells the sentence summarises), the codes do not
carry the task (mean decodability under
`CARRIES_TASK` of the oracle's), the policies do not use the code (the deranged code costs less than
`NOISE_MULTIPLE` x the noise), or the code is carried and used but does not pay (no gain over task-blind by that
much); else the chain holds. Names of the references are passed in: this layer never imports the registry.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from benchmark.analysis.signal import NOISE_MULTIPLE
from benchmark.analysis.testability import family_testability, testable_settings
from benchmark.analysis.verdicts import pooled_seed_std

ID_COLUMNS = ("family", "method", "seed")
SCORE_COLUMNS = ("score_own", "score_deranged", "score_mean")
RELATIVE_COLUMNS = ("noise", "gain", "usage_deranged", "usage_mean", "r2_ridge_test_mean_vs_oracle",
                    "r2_knn_test_mean_vs_oracle", "r2_ridge_train_mean_vs_oracle", "r2_knn_train_mean_vs_oracle")
CARRIES_TASK = 0.5
"""A code carries the task when its mean test decodability reaches this fraction of the oracle's."""


def references_noise(frame: pd.DataFrame, family: str, task_blind: str, oracle: str) -> float:
    """The two references' pooled seed std of the run score on ``family`` (NaN without 2 seeds of each)."""
    rows = frame[frame["family"] == family]
    return pooled_seed_std(*(rows.loc[rows["method"] == m, "score_own"] for m in (task_blind, oracle)))


def relative_columns(frame: pd.DataFrame, task_blind: str = "task-blind", oracle: str = "oracle") -> pd.DataFrame:
    """``frame`` plus `RELATIVE_COLUMNS` (module docstring)."""
    out = frame.copy()
    noise = {f: references_noise(frame, f, task_blind, oracle) for f in frame["family"].unique()}
    blind = frame[frame["method"] == task_blind].groupby("family")["score_own"].mean()
    out["noise"] = out["family"].map(noise)
    with np.errstate(divide="ignore", invalid="ignore"):
        out["gain"] = (out["score_own"] - out["family"].map(blind)) / out["noise"]
        out["usage_deranged"] = (out["score_own"] - out["score_deranged"]) / out["noise"]
        out["usage_mean"] = (out["score_own"] - out["score_mean"]) / out["noise"]
    reference = frame[frame["method"] == oracle].set_index(["family", "seed"])
    for probe in ("ridge", "knn"):
        for contexts in ("test", "train"):
            column = f"r2_{probe}_{contexts}_mean"
            own = pd.Series([reference[column].get((f, s), math.nan) if len(reference) else math.nan
                             for f, s in zip(frame["family"], frame["seed"], strict=True)], index=frame.index)
            out[f"{column}_vs_oracle"] = out[column] / own.where(own > 0)
    return out


def method_means(frame: pd.DataFrame) -> pd.DataFrame:
    """Per family and method, the mean over seeds of every measured and relative column."""
    numeric = [c for c in frame.columns if c not in ID_COLUMNS and pd.api.types.is_numeric_dtype(frame[c])]
    return frame.groupby(["family", "method"], sort=False)[numeric].mean().reset_index()


def break_points(frame: pd.DataFrame, learners: Sequence[str], testability: pd.DataFrame,
                 short_names: Mapping[str, str] | None = None, task_blind: str = "task-blind",
                 oracle: str = "oracle") -> list[str]:
    """One sentence per family of ``inference.csv``'s rows: which link of task inference fails there, from the
    mean over ``learners``. ``testability`` is ``stats_testability.csv``: a family none of whose test settings'
    cells can test a claim is said to be so, and every other sentence names which cells can."""
    means = method_means(relative_columns(frame, task_blind, oracle))
    lines = []
    for family in frame["family"].unique():
        name = (short_names or {}).get(family, family)
        rows = means[means["family"] == family].set_index("method")
        if oracle not in rows.index or task_blind not in rows.index:
            lines.append(f"{name}: the reference policies did not run, so no link can be judged.")
            continue
        learned = rows.loc[[m for m in learners if m in rows.index]]
        oracle_gain = float(rows.loc[oracle, "gain"])
        decodable = float(learned["r2_ridge_test_mean_vs_oracle"].mean())
        nonlinear = float(learned["r2_knn_test_mean_vs_oracle"].mean())
        used = float(learned["usage_deranged"].mean())
        gain = float(learned["gain"].mean())
        facts = (f"oracle gain {oracle_gain:.1f}, methods' mean decodability {decodable:.2f} (linear) / "
                 f"{nonlinear:.2f} (k-NN) of the oracle's, cost of a deranged code {used:.1f}, gain {gain:.1f}; "
                 "gains and costs in the references' seed std")
        cells = family_testability(testability, family)
        if not testable_settings(testability, family):
            verdict = f"{cells}, so no method can show task inference here"
        elif not max(decodable, nonlinear) >= CARRIES_TASK:
            verdict = "the codes do not carry the task: the encoder link breaks"
        elif not used >= NOISE_MULTIPLE:
            verdict = "the codes carry the task but the policies barely use them: the policy link breaks"
        elif not gain >= NOISE_MULTIPLE:
            verdict = "the codes carry the task and the policies use them, but it does not pay over task-blind"
        else:
            verdict = "the chain holds: the codes carry the task, the policies use them, and it pays"
        if testable_settings(testability, family):
            verdict = f"{verdict}; {cells}"
        lines.append(f"{name}: {verdict} ({facts}).")
    return lines
