"""Do these sizes carry signal? Per family, the reference returns beside the methods', from the stage files only.

Comparing learned returns with a random policy alone lets trivial behaviour pass (with Ant-v5's survive bonus a
still Ant scored as much as the paper's best method; docs/decisions/ has the record). So each family is set against five references:

- ``random`` and ``zero_action``: the mean return of uniform random actions and of the zero action
  (``random_rollouts/`` and ``zero_rollouts/``), on the **training** tasks;
- ``data``: the mean return of the training tasks' kept offline trajectories (each store's ``manifest.json``);
  these three share one set of tasks, so "the data carries behaviour" compares like with like;
- ``task_blind`` and ``oracle``: the two reference policies' mean score on the **test** tasks (recombination,
  ID and OOD; a run's score is its mean over them), from ``scores.csv``, beside ``methods_mean``, the mean
  over the paper's methods of their mean score there.

``seed_std`` is the seed noise: the median, over every grid entry with two seeds or more (methods and both
references), of the standard deviation of its runs' scores. ``spread_over_noise`` is (best - worst method mean)
/ ``seed_std`` over the paper's methods. ``reference_noise`` is the two references' own pooled seed std: the
unit in which the data is judged against the random and zero-action policies (`carries_behaviour`), so that no
method's spread enters a testability condition. `signal_flags` says in words what the numbers mean, for the
report; whether knowing the task pays is the statistics stage's per-cell rule (`benchmark.analysis.testability`).
Names of the references are passed in: this layer never imports the method registry.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from benchmark.analysis.tables import run_scores
from benchmark.analysis.verdicts import pooled_seed_std
from benchmark.common.io import csv_text
from benchmark.common.table_records import check_recorded_table, write_recorded_table
from benchmark.data.store import read_store_manifest
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET

SIGNAL_COLUMNS = ("family", "random", "zero_action", "data", "task_blind", "oracle", "methods_mean", "seed_std",
                  "spread_over_noise", "reference_noise")
NOISE_MULTIPLE = 2.0
"""A difference counts only when it is at least this many seed standard deviations (docs/protocol.md, "Signal check")."""
ROLLOUT_DIRS = {"random": "random_rollouts", "zero_action": "zero_rollouts"}
"""The column each fixed-policy rollout directory of a profile's results fills."""


def rollout_mean(path: str | os.PathLike[str], sets: Sequence[str]) -> float:
    """Mean return of a rollout CSV (``task_id, episode, return, ...``) over its tasks of ``sets``."""
    frame = pd.read_csv(path)
    task_sets = frame["task_id"].str.split("/").str[1]
    chosen = frame.loc[task_sets.isin(list(sets)), "return"]
    return float(chosen.mean()) if len(chosen) else math.nan


def training_data_return(store: str | os.PathLike[str]) -> float:
    """The mean, over the training tasks, of each one's kept trajectories' mean return (its manifest entry);
    NaN for a store not collected yet."""
    returns = [e["mean_return"] for e in read_store_manifest(store)["tasks"].values() if e["set"] == TRAIN_SET]
    return sum(returns) / len(returns) if returns else math.nan


def signal_frame(results_root: str | os.PathLike[str], families: Sequence[str], methods: Sequence[str],
                 task_blind: str = "task-blind", oracle: str = "oracle") -> pd.DataFrame:
    """The signal table of one profile's results (`SIGNAL_COLUMNS`), one row per family.

    Args:
        results_root: ``results/<profile>``.
        families: the grid's families, in table order.
        methods: the paper's methods of the grid (not the references), whose mean and spread are reported.
        task_blind, oracle: the grid names of the two reference policies.
    """
    root = Path(results_root)
    scores_path = root / "scores.csv"
    check_recorded_table(scores_path, "aggregate")
    episodes = pd.read_csv(scores_path, keep_default_na=False)
    episodes = episodes[episodes["setting"].isin(TEST_SETS)]
    per_run = run_scores(episodes, str(scores_path))
    # A run's score: its mean over the test sets.
    per_seed = per_run.groupby(["family", "method", "seed"])["score"].mean()
    rows = []
    for family in families:
        row: dict[str, object] = {"family": family}
        for column, directory in ROLLOUT_DIRS.items():
            path = root / directory / f"{family}.csv"
            row[column] = rollout_mean(path, [TRAIN_SET]) if path.exists() else math.nan
        store = root / "datasets" / family
        row["data"] = training_data_return(store)
        runs = per_seed.loc[family] if family in per_seed.index.get_level_values("family") else pd.Series(dtype=float)
        by_entry = runs.groupby(level="method")
        means = by_entry.mean()
        row["task_blind"] = float(means.get(task_blind, math.nan))
        row["oracle"] = float(means.get(oracle, math.nan))
        method_means = means[means.index.isin(list(methods))]
        row["methods_mean"] = float(method_means.mean()) if len(method_means) else math.nan
        stds = by_entry.std(ddof=1).dropna()
        row["seed_std"] = float(stds.median()) if len(stds) else math.nan
        spread = float(method_means.max() - method_means.min()) if len(method_means) else math.nan
        row["spread_over_noise"] = spread / row["seed_std"] if row["seed_std"] and row["seed_std"] > 0 else math.nan
        row["reference_noise"] = pooled_seed_std(*(runs.loc[m] if m in means.index else []
                                                   for m in (task_blind, oracle)))
        rows.append(row)
    return pd.DataFrame(rows, columns=list(SIGNAL_COLUMNS))


def _beats(high: float, low: float, noise: float) -> bool:
    """``high`` exceeds ``low`` by at least `NOISE_MULTIPLE` seed standard deviations (False if unknown)."""
    return bool(high - low >= NOISE_MULTIPLE * noise) if not any(map(math.isnan, (high, low, noise))) else False


def carries_behaviour(row: Any) -> bool:
    """A `signal_frame` row's offline data beats both the random and the zero-action policy by `NOISE_MULTIPLE`
    x the references' own seed noise (``reference_noise``): decided without the methods under test, like every
    condition of `benchmark.analysis.testability.cell_testability`, which reads it."""
    return (_beats(row.data, row.random, row.reference_noise)
            and _beats(row.data, row.zero_action, row.reference_noise))


def signal_flags(signal: pd.DataFrame, short_names: Mapping[str, str] | None = None) -> list[str]:
    """What the signal table says, in words: one line per problem and the families it concerns.

    Each line names the families where:
    - the offline data does not beat both the random and the zero-action policy by `NOISE_MULTIPLE` x the
      references' seed noise (the data carries no behaviour worth learning from);
    - the methods' mean does not beat task-blind by `NOISE_MULTIPLE` x the seed noise (the methods show no task
      inference on average over the test settings);
    - the methods' spread is below that many seed standard deviations (their differences are noise).
    Whether knowing the task pays is decided per cell, by the statistics stage's one rule
    (`benchmark.analysis.testability`), not here. An empty list: nothing to flag.
    """
    def name(family: str) -> str:
        return (short_names or {}).get(family, family)

    checks = (
        (carries_behaviour,
         f"the offline data does not beat both the random and the zero-action policy by {NOISE_MULTIPLE:g}x the "
         "references' seed noise: it carries little behaviour to learn from"),
        (lambda r: _beats(r.methods_mean, r.task_blind, r.seed_std),
         f"the methods' mean does not beat task-blind by {NOISE_MULTIPLE:g}x the seed noise: no method shows "
         "task inference there on average"),
        (lambda r: not math.isnan(r.spread_over_noise) and r.spread_over_noise >= NOISE_MULTIPLE,
         f"the methods' spread is below {NOISE_MULTIPLE:g}x the seed noise (or there is one seed): their "
         "differences are not distinguishable from noise"),
    )
    lines = []
    for passes, meaning in checks:
        failing = [name(r.family) for r in signal.itertuples(index=False) if not passes(r)]
        if failing:
            lines.append(f"{', '.join(failing)}: {meaning}.")
    return lines


def write_signal(results_root: str | os.PathLike[str], families: Sequence[str], methods: Sequence[str],
                 task_blind: str = "task-blind", oracle: str = "oracle") -> tuple[Path, pd.DataFrame]:
    """Write ``<results_root>/signal.csv``; return its path and the table."""
    frame = signal_frame(results_root, families, methods, task_blind, oracle)
    path = Path(results_root) / "signal.csv"
    write_recorded_table(path, csv_text(list(frame.columns), frame.itertuples(index=False, name=None)))
    return path, frame
