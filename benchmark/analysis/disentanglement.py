"""Disentanglement scores of task codes against the true task factors: MIG, DCI and SAP.

The paper only shows pictures of its codes (Figs. 2 and 6); these numbers say how far each dimension of a
method's task code z follows one causal factor (velocity, direction, mass, damping, friction, inertia). No
maintained package computes them on arrays (``shared/reference/ecosystem.md`` E), so they are implemented
here with numpy and scikit-learn, following disentanglement_lib's definitions.

Input: `RunCodes`, one per run, read from the run's ``codes.npz`` (`benchmark.analysis.run_codes`): one row per
evaluated episode with the code z inferred from that episode's context trajectory and the true factor
values of its task. Scores are computed per run on the rows of the chosen sets (by default the three test
sets recombination, ID and OOD pooled, where every factor of the family varies), on all latent dimensions
by default (``code_dims="policy"``: only those the policy sees).

Definitions, on a code matrix ``z`` [M, L] and a factor matrix ``v`` [M, F]:

- Constant factors are skipped by every metric (a factor that does not vary in the rows carries no
  information to recover: its entropy is 0 and its R² undefined). The rows record which factors were used.
- **MIG** (Chen et al. 2018; disentanglement_lib ``mig.py``): every code dimension is discretised into
  `DisentanglementConfig.bins` (default **5**) equal-width histogram bins over its own range; a factor with
  at most ``bins`` distinct values is used as categorical (its values are the classes), otherwise it is
  binned the same way. ``I[l, k]`` = plug-in mutual information (nats, ``sklearn.metrics.mutual_info_score``)
  between code bin and factor class; ``H[k]`` = entropy of the factor's classes (nats).
  ``MIG = mean_k (I_(1)[k] − I_(2)[k]) / H[k]`` with ``I_(1) >= I_(2)`` the two largest values of column k
  (``I_(2) = 0`` for a one-dimensional code). Why 5 bins and not disentanglement_lib's 20: the plug-in
  estimate between unrelated variables is biased upwards by about ``(bins − 1)(classes − 1) / 2N`` nats, and
  N here is the number of distinct *tasks* (episodes of one task repeat its factors): with the paper
  profile's 60 test tasks that bias is ~0.13 nats at 5 bins (8 % of H) but ~3 nats at 20 bins, which would
  swamp the gap. Even so, an exact identity code reaches ~0.8, not 1, at 60 continuous-valued tasks (bin
  edges and the remaining bias); compare methods with each other, on the same tasks, not with 1.
- **DCI** (Eastwood & Williams 2018; disentanglement_lib ``dci.py``): the rows are split into train and
  test by task (``groups``: every episode of a task on the same side, a seeded permutation of the sorted
  task ids, `DisentanglementConfig.test_fraction` of them, at least one, held out). For each factor a
  regressor (gradient boosting by default, `REGRESSORS`) predicts it from z on the training rows; its
  impurity importances form column k of the importance matrix ``R`` [L, F] (each column sums to 1).
  *Disentanglement* ``D = Σ_l ρ_l (1 − H_F(P_l·))`` with ``P_lk = R_lk / Σ_k R_lk``, ``H_F`` the entropy in
  base F and ``ρ_l = Σ_k R_lk / Σ R`` (NaN with one factor: there is nothing to disentangle from).
  *Completeness* ``C = Σ_k w_k (1 − H_L(Q_·k))`` with ``Q_lk = R_lk / Σ_l R_lk``, base L and
  ``w_k = Σ_l R_lk / Σ R`` (NaN with one code dimension). *Informativeness* = the mean over factors of the
  regressor's R² on the held-out tasks (1 is perfect, 0 is no better than the test mean, negative is worse;
  NaN for a factor that is constant on the test tasks, and NaN altogether when fewer than 3 tasks leave no
  split: then the importances are fitted on every row). Code dimensions are put into a canonical order
  (lexicographic by their values) before fitting, so the scores do not depend on the order of dimensions.
- **SAP** (Kumar et al. 2018; disentanglement_lib ``sap_score.py``, continuous factors): ``S[l, k]`` = R² of
  a linear fit of factor k on code dimension l alone, which is the squared Pearson correlation (0 for a
  constant dimension), on every row. ``SAP = mean_k (S_(1)[k] − S_(2)[k])`` over the code dimensions.

All three are invariant to permuting (and, except SAP's linear fit, to monotone rescaling of) the code
dimensions. Everything is deterministic: the split and the regressors are seeded by
`DisentanglementConfig.seed`, the same for every run, so all methods of a family are scored on the same
held-out tasks.
"""

from __future__ import annotations

import math
import os
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from sklearn.ensemble import GradientBoostingRegressor, RandomForestRegressor
from sklearn.metrics import mutual_info_score, r2_score

from benchmark.analysis.csv_format import frame_csv
from benchmark.analysis.decodability import mean_decodability
from benchmark.analysis.run_codes import RunCodes
from benchmark.analysis.tables import family_short_name, method_label, sort_frame
from benchmark.common.errors import ConfigError
from benchmark.common.table_records import write_recorded_table
from benchmark.tasks.manifest import TEST_SETS

SCORE_COLUMNS = ("mig", "dci_disentanglement", "dci_completeness", "dci_informativeness", "sap", "decodability")
"""The scores, in the order of every table. ``decodability`` is the leave-one-task-out linear R² of the factors
(`benchmark.analysis.decodability`): what a linear read-out of the codes recovers on tasks it has not seen."""
SCORE_LABELS = {"mig": "MIG", "dci_disentanglement": "DCI-D", "dci_completeness": "DCI-C",
                "dci_informativeness": "DCI-I", "sap": "SAP", "decodability": "R² (unseen tasks)"}
BASELINE_COLUMNS = ("random_mig", "random_dci_disentanglement", "random_sap", "random_decodability")
"""The same scores of a random code of the run's size, on the same rows: what chance gives. A random code's DCI
disentanglement grows with its size (about 0.17, 0.33 and 0.54 for 5, 8 and 20 dimensions), so methods with
different code sizes are compared against their own baselines."""
RUN_SCORE_COLUMNS = ("method", "family", "seed", "sets", "code_dims", "n_rows", "n_tasks", "n_codes",
                     "factors", *SCORE_COLUMNS, *BASELINE_COLUMNS)
"""Columns of `disentanglement_scores` (one row per run)."""
SUMMARY_COLUMNS = ("method", "family", "sets", "code_dims", "n_seeds", "factors",
                   *(f"{s}_{stat}" for s in (*SCORE_COLUMNS, *BASELINE_COLUMNS) for stat in ("mean", "std")))
"""Columns of `summarise_scores` (one row per method and family)."""

REGRESSORS = ("gradient-boosting", "random-forest")
"""Importance models for DCI: disentanglement_lib's gradient boosting (100 trees of depth 3, learning rate
0.1), or Eastwood & Williams' random forest (100 trees, all features per split)."""


@dataclass(frozen=True)
class DisentanglementConfig:
    """Every choice the scores depend on (module docstring for the definitions).

    Attributes:
        sets: the evaluated sets whose rows are pooled (default: the three test sets, where all factors vary).
        code_dims: ``all`` latent dimensions, or only those the ``policy`` sees (CATAL drops z_s).
        bins: histogram bins of MIG's discretisation (disentanglement_lib: 20).
        regressor: DCI's importance model, one of `REGRESSORS`.
        n_estimators: trees of that model.
        test_fraction: share of tasks held out for DCI's informativeness.
        seed: seed of the split and of the regressors.
    """

    sets: tuple[str, ...] = TEST_SETS
    code_dims: Literal["all", "policy"] = "all"
    bins: int = 5
    regressor: str = "gradient-boosting"
    n_estimators: int = 100
    test_fraction: float = 0.3
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.sets:
            raise ConfigError("disentanglement.sets", "must name at least one set")
        if self.code_dims not in ("all", "policy"):
            raise ConfigError("disentanglement.code_dims", "unknown value", got=self.code_dims,
                              allowed=("all", "policy"))
        if self.bins < 2:
            raise ConfigError("disentanglement.bins", "must be at least 2", got=self.bins)
        if self.regressor not in REGRESSORS:
            raise ConfigError("disentanglement.regressor", "unknown regressor", got=self.regressor,
                              allowed=REGRESSORS)
        if self.n_estimators < 1:
            raise ConfigError("disentanglement.n_estimators", "must be a positive integer", got=self.n_estimators)
        if not 0.0 < self.test_fraction < 1.0:
            raise ConfigError("disentanglement.test_fraction", "must lie in (0, 1)", got=self.test_fraction)

    def describe(self) -> str:
        """One paragraph for reports."""
        sets = " + ".join(self.sets)
        dims = "all latent dimensions" if self.code_dims == "all" else "the latent dimensions the policy sees"
        return (f"Codes of the {sets} episodes, {dims}; constant factors skipped. MIG with {self.bins} "
                f"equal-width bins per code dimension (factors with at most {self.bins} values as classes), "
                f"normalised by factor entropy. DCI with {self.regressor} ({self.n_estimators} trees, seed "
                f"{self.seed}) importances; informativeness = mean test R² on {self.test_fraction:g} of the "
                "tasks held out. SAP with squared correlations (R² of one-dimension linear fits).")


# --------------------------------------------------------------------------------------------------------------
# Arrays


def _arrays(codes: np.ndarray, factors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    z = np.asarray(codes, dtype=np.float64)
    v = np.asarray(factors, dtype=np.float64)
    if z.ndim == 1:
        z = z[:, None]
    if v.ndim == 1:
        v = v[:, None]
    if z.ndim != 2 or v.ndim != 2 or len(z) != len(v):
        raise ValueError(f"codes [M, L] and factors [M, F] must have the same rows (got {z.shape}, {v.shape})")
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(v))):
        raise ValueError("codes and factors must be finite")
    return z, v


def varying_factors(factors: np.ndarray) -> np.ndarray:
    """Boolean mask of the factor columns that take more than one value (the others are skipped)."""
    v = np.asarray(factors, dtype=np.float64)
    v = v[:, None] if v.ndim == 1 else v
    return np.array([np.unique(v[:, k]).size > 1 for k in range(v.shape[1])], dtype=bool)


def histogram_discretise(values: np.ndarray, bins: int) -> np.ndarray:
    """Per column, the index (0 .. bins−1) of the equal-width bin over the column's range (`np.histogram`'s
    edges; the maximum falls in the last bin, a constant column in one bin)."""
    x = np.asarray(values, dtype=np.float64)
    x = x[:, None] if x.ndim == 1 else x
    out = np.empty(x.shape, dtype=np.int64)
    for j in range(x.shape[1]):
        edges = np.histogram_bin_edges(x[:, j], bins=bins)
        out[:, j] = np.digitize(x[:, j], edges[1:-1], right=False)
    return out


def discretise_factors(factors: np.ndarray, bins: int) -> np.ndarray:
    """Factor classes for MIG: a column with at most ``bins`` distinct values keeps them as classes (ranked),
    a column with more is binned like the codes (`histogram_discretise`)."""
    v = np.asarray(factors, dtype=np.float64)
    v = v[:, None] if v.ndim == 1 else v
    out = np.empty(v.shape, dtype=np.int64)
    for k in range(v.shape[1]):
        values, inverse = np.unique(v[:, k], return_inverse=True)
        out[:, k] = inverse if values.size <= bins else histogram_discretise(v[:, k], bins)[:, 0]
    return out


def mutual_information_matrix(codes: np.ndarray, factors: np.ndarray, bins: int = 5) -> np.ndarray:
    """``I[l, k]``: plug-in mutual information (nats) of discretised code dimension l and factor k.

    sklearn's `mutual_info_score` is given each pair's contingency table, counted here: from the labels it would
    build the same table, as a sparse matrix, per pair, which cost ten times the formula at these sizes. The table
    holds the classes that occur, in sorted order, as sklearn's does, so every figure is the same to the bit."""
    z, v = _arrays(codes, factors)
    zd, vd = _class_indices(histogram_discretise(z, bins)), _class_indices(discretise_factors(v, bins))
    return np.array([[mutual_info_score(None, None, contingency=_contingency(vd[k], zd[l]))
                      for k in range(v.shape[1])] for l in range(z.shape[1])],
                    dtype=np.float64).reshape(z.shape[1], v.shape[1])


def _class_indices(labels: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """Per column of ``labels``: each row's index among the column's sorted distinct labels, and their count."""
    out = []
    for column in labels.T:
        distinct, index = np.unique(column, return_inverse=True)
        out.append((index, distinct.size))
    return out


def _contingency(rows: tuple[np.ndarray, int], columns: tuple[np.ndarray, int]) -> np.ndarray:
    """Counts ``[R, C]`` of each pair of classes (`_class_indices` of the two labellings)."""
    (r, n_rows), (c, n_columns) = rows, columns
    return np.bincount(r * n_columns + c, minlength=n_rows * n_columns).reshape(n_rows, n_columns)


def _entropy(labels: np.ndarray) -> float:
    _, counts = np.unique(labels, return_counts=True)
    p = counts / counts.sum()
    return float(-(p * np.log(p)).sum())


def _top_two_gaps(matrix: np.ndarray) -> np.ndarray:
    """Per column: largest minus second largest entry (the largest itself for a one-row matrix)."""
    ordered = -np.sort(-matrix, axis=0)
    second = ordered[1] if matrix.shape[0] > 1 else np.zeros(matrix.shape[1])
    return ordered[0] - second


def mig(codes: np.ndarray, factors: np.ndarray, bins: int = 5) -> float:
    """Mutual information gap (module docstring); NaN when no factor varies."""
    z, v = _arrays(codes, factors)
    v = v[:, varying_factors(v)]
    if v.shape[1] == 0:
        return math.nan
    info = mutual_information_matrix(z, v, bins)
    entropy = np.array([_entropy(c) for c in discretise_factors(v, bins).T])
    return float(np.mean(_top_two_gaps(info) / entropy))


def sap(codes: np.ndarray, factors: np.ndarray) -> float:
    """Separated attribute predictability for continuous factors (module docstring); NaN when no factor varies."""
    z, v = _arrays(codes, factors)
    v = v[:, varying_factors(v)]
    if v.shape[1] == 0:
        return math.nan
    return float(np.mean(_top_two_gaps(squared_correlations(z, v))))


def squared_correlations(codes: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """``S[l, k]`` = squared Pearson correlation of code dimension l and factor k (0 where either is constant)."""
    z, v = _arrays(codes, factors)
    zc, vc = z - z.mean(axis=0), v - v.mean(axis=0)
    cov = zc.T @ vc / len(z)
    var = np.outer((zc ** 2).mean(axis=0), (vc ** 2).mean(axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        score = np.where(var > 0, cov ** 2 / np.where(var > 0, var, 1.0), 0.0)
    return np.clip(score, 0.0, 1.0)


@dataclass(frozen=True)
class DCIResult:
    """DCI scores and what they were computed from.

    Attributes:
        disentanglement, completeness, informativeness: the scores (module docstring).
        importance: ``R`` [L, F'] over the varying factors, in the caller's order of code dimensions.
        test_r2: per varying factor, the held-out R² (NaN where undefined).
        factors_used: indices of the varying factors in the caller's factor columns.
        n_train, n_test: rows on each side of the split (``n_test = 0``: no split).
    """

    disentanglement: float
    completeness: float
    informativeness: float
    importance: np.ndarray
    test_r2: np.ndarray
    factors_used: tuple[int, ...]
    n_train: int
    n_test: int


def split_by_group(groups: np.ndarray, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Boolean (train, test) row masks keeping every group on one side.

    The sorted distinct groups are permuted by ``default_rng(seed)`` and the first
    ``max(1, round(test_fraction · G))`` are held out, but at least 2 when G >= 4: a factor is constant within
    a task, so one held-out task leaves the test R² undefined. With fewer than 3 groups nothing is held out
    (train is every row, test is empty), since two training groups are the least a regressor can generalise
    from.
    """
    groups = np.asarray(groups).astype(str)
    distinct = np.unique(groups)
    if distinct.size < 3:
        return np.ones(len(groups), dtype=bool), np.zeros(len(groups), dtype=bool)
    least = 2 if distinct.size >= 4 else 1
    n_test = min(max(least, round(test_fraction * distinct.size)), distinct.size - 2)
    held_out = distinct[np.random.default_rng(seed).permutation(distinct.size)[:n_test]]
    test = np.isin(groups, held_out)
    return ~test, test


def _regressor(name: str, n_estimators: int, seed: int):
    if name == "gradient-boosting":
        return GradientBoostingRegressor(n_estimators=n_estimators, max_depth=3, learning_rate=0.1, subsample=1.0,
                                         random_state=seed)
    if name == "random-forest":
        return RandomForestRegressor(n_estimators=n_estimators, max_features=1.0, random_state=seed, n_jobs=1)
    raise ConfigError("disentanglement.regressor", "unknown regressor", got=name, allowed=REGRESSORS)


def canonical_order(codes: np.ndarray) -> np.ndarray:
    """A column order that depends only on the columns' values (lexicographic by rows), so that a permutation of
    the code dimensions yields the same ordered matrix."""
    z = np.asarray(codes, dtype=np.float64)
    return np.lexsort(z[::-1]) if z.shape[1] > 1 else np.arange(z.shape[1])


def _normalised_entropy(p: np.ndarray, base: int) -> np.ndarray:
    """Entropy along the last axis in base ``base`` of rows that sum to 1 (0 log 0 = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
    return -terms.sum(axis=-1) / math.log(base)


def dci_from_importance(importance: np.ndarray) -> tuple[float, float]:
    """(disentanglement, completeness) of an importance matrix ``R`` [L, F] (module docstring).

    Disentanglement is NaN for F < 2, completeness NaN for L < 2; both are 0 when every importance is 0.
    """
    r = np.abs(np.asarray(importance, dtype=np.float64))
    n_codes, n_factors = r.shape
    total = r.sum()
    if total <= 0:
        return (0.0 if n_factors > 1 else math.nan), (0.0 if n_codes > 1 else math.nan)
    disentanglement = completeness = math.nan
    if n_factors > 1:
        row = r.sum(axis=1)
        p = np.divide(r, row[:, None], out=np.full_like(r, 1.0 / n_factors), where=row[:, None] > 0)
        disentanglement = float(np.sum(row / total * (1.0 - _normalised_entropy(p, n_factors))))
    if n_codes > 1:
        column = r.sum(axis=0)
        q = np.divide(r, column[None, :], out=np.full_like(r, 1.0 / n_codes), where=column[None, :] > 0)
        completeness = float(np.sum(column / total * (1.0 - _normalised_entropy(q.T, n_codes))))
    return disentanglement, completeness


def dci(codes: np.ndarray, factors: np.ndarray, groups: Sequence[object] | np.ndarray | None = None,
        regressor: str = "gradient-boosting", n_estimators: int = 100, test_fraction: float = 0.3,
        seed: int = 0) -> DCIResult:
    """DCI disentanglement, completeness and informativeness (module docstring).

    Args:
        codes: z [M, L].
        factors: true factors [M, F]; constant columns are skipped.
        groups: [M] task ids for the split (rows of one task stay together); ``None``: every row its own group.
        regressor: one of `REGRESSORS`.
        n_estimators: trees per regressor.
        test_fraction: share of groups held out.
        seed: split and regressor seed.
    """
    z, v = _arrays(codes, factors)
    used = np.flatnonzero(varying_factors(v))
    v = v[:, used]
    n_codes = z.shape[1]
    if v.shape[1] == 0:
        return DCIResult(math.nan, math.nan, math.nan, np.zeros((n_codes, 0)), np.zeros(0), (), len(z), 0)
    group_ids = np.arange(len(z)) if groups is None else np.asarray(groups)
    if len(group_ids) != len(z):
        raise ValueError(f"groups must have one entry per row (got {len(group_ids)} for {len(z)} rows)")
    train, test = split_by_group(group_ids, test_fraction, seed)
    order = canonical_order(z[train])
    importance = np.zeros((n_codes, v.shape[1]))
    test_r2 = np.full(v.shape[1], math.nan)
    for k in range(v.shape[1]):
        if np.unique(v[train, k]).size < 2:
            continue  # nothing to learn on the training tasks: no importance, R² undefined
        model = _regressor(regressor, n_estimators, seed)
        model.fit(z[train][:, order], v[train, k])
        importance[order, k] = np.abs(model.feature_importances_)
        if test.any() and np.unique(v[test, k]).size > 1:
            test_r2[k] = r2_score(v[test, k], model.predict(z[test][:, order]))
    disentanglement, completeness = dci_from_importance(importance)
    informativeness = float(np.mean(test_r2[np.isfinite(test_r2)])) if np.isfinite(test_r2).any() else math.nan
    return DCIResult(disentanglement, completeness, informativeness, importance, test_r2, tuple(int(i) for i in used),
                     int(train.sum()), int(test.sum()))


def score_codes(codes: np.ndarray, factors: np.ndarray, groups: Sequence[object] | np.ndarray | None = None,
                config: DisentanglementConfig | None = None) -> dict[str, float]:
    """Every score of `SCORE_COLUMNS` for one code matrix (NaN for all when no factor varies)."""
    from sklearn import config_context

    config = config or DisentanglementConfig()
    z, v = _arrays(codes, factors)  # refuses non-finite values, so sklearn need not check them again
    if len(z) < 2:
        return dict.fromkeys(SCORE_COLUMNS, math.nan)
    # The fits are tiny (a few hundred rows, 100 trees per factor), so sklearn's per-call input and parameter
    # validation costs more than the trees; skipping it changes no number.
    with config_context(assume_finite=True, skip_parameter_validation=True):
        result = dci(z, v, groups, config.regressor, config.n_estimators, config.test_fraction, config.seed)
        return {"mig": mig(z, v, config.bins), "dci_disentanglement": result.disentanglement,
                "dci_completeness": result.completeness, "dci_informativeness": result.informativeness,
                "sap": sap(z, v),
                "decodability": mean_decodability(z, v, np.arange(len(z)) if groups is None else groups)}


# --------------------------------------------------------------------------------------------------------------
# Tables


def score_run(run: RunCodes, config: DisentanglementConfig | None = None) -> dict[str, object]:
    """One row of `disentanglement_scores`: the run's scores on the rows of ``config.sets``."""
    config = config or DisentanglementConfig()
    rows = run.select(config.sets)
    z, v = rows.codes(config.code_dims), rows.factors
    used = varying_factors(v) if len(v) else np.zeros(len(run.factor_names), dtype=bool)
    scores = score_codes(z, v, rows.task_id, config) if len(z) else dict.fromkeys(SCORE_COLUMNS, math.nan)
    baseline = (score_codes(random_task_codes(rows.task_id, z.shape[1], (config.seed, run.method, run.family,
                                                                          run.seed)), v, rows.task_id, config)
                if len(z) else dict.fromkeys(SCORE_COLUMNS, math.nan))
    return {"method": run.method, "family": run.family, "seed": run.seed, "sets": "+".join(config.sets),
            "code_dims": config.code_dims, "n_rows": len(z), "n_tasks": int(np.unique(rows.task_id).size),
            "n_codes": int(z.shape[1]), "factors": ";".join(n for n, u in zip(run.factor_names, used) if u),
            **{k: float(scores[k]) for k in SCORE_COLUMNS},
            **{f"random_{k}": float(baseline[k]) for k in ("mig", "dci_disentanglement", "sap", "decodability")}}


def random_task_codes(task_ids: np.ndarray, dims: int, key: tuple[object, ...]) -> np.ndarray:
    """One standard-normal code of ``dims`` dimensions per task, repeated on the task's rows: a code that
    separates tasks but knows nothing of their factors. Seeded by ``key``, so the baseline is reproducible."""
    rng = np.random.default_rng(zlib.crc32(repr(key).encode()))
    tasks, index = np.unique(np.asarray(task_ids), return_inverse=True)
    return rng.standard_normal((len(tasks), dims))[index]


def disentanglement_scores(runs: Iterable[RunCodes], config: DisentanglementConfig | None = None) -> pd.DataFrame:
    """Per run (method, family, seed): `RUN_SCORE_COLUMNS`, rows in report order (family, method, seed)."""
    config = config or DisentanglementConfig()
    frame = pd.DataFrame([score_run(run, config) for run in runs], columns=list(RUN_SCORE_COLUMNS))
    frame["seed"] = frame["seed"].astype(np.int64)
    return sort_frame(frame, extra=("seed",))


def summarise_scores(scores: pd.DataFrame, ddof: int = 1) -> pd.DataFrame:
    """Per (method, family): number of seeds, and mean and sample std (ddof 1; NaN for one seed) of each score
    over seeds (NaN scores of a seed are left out of its mean). `SUMMARY_COLUMNS`, report order."""
    rows = []
    for (method, family), group in scores.groupby(["method", "family"], sort=True):
        row: dict[str, object] = {"method": method, "family": family,
                                  "sets": ",".join(sorted(set(group["sets"].astype(str)))),
                                  "code_dims": ",".join(sorted(set(group["code_dims"].astype(str)))),
                                  "n_seeds": int(group["seed"].nunique()),
                                  "factors": ",".join(sorted(set(group["factors"].astype(str))))}
        for column in (*SCORE_COLUMNS, *BASELINE_COLUMNS):
            values = group[column].astype(float).dropna()
            row[f"{column}_mean"] = float(values.mean()) if len(values) else math.nan
            row[f"{column}_std"] = float(values.std(ddof=ddof)) if len(values) > ddof else math.nan
        rows.append(row)
    return sort_frame(pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS)))


def disentanglement_table(runs: Iterable[RunCodes], config: DisentanglementConfig | None = None) -> pd.DataFrame:
    """`summarise_scores` of `disentanglement_scores`: the per (method, family) table."""
    return summarise_scores(disentanglement_scores(runs, config))


def disentanglement_csv(frame: pd.DataFrame) -> str:
    """Either frame as deterministic CSV text (`benchmark.analysis.csv_format.frame_csv`: ``%.6g``, ``nan``, "\\n")."""
    return frame_csv(frame)


def write_disentanglement(frame: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write `disentanglement_csv` of ``frame`` to ``path`` atomically."""
    target = Path(path)
    write_recorded_table(target, disentanglement_csv(frame))
    return target


def _cell(mean: float, std: float, digits: int) -> str:
    if math.isnan(mean):
        return "–"
    text = f"{mean:.{digits}f}"
    text = text[1:] if text.startswith("-") and float(text) == 0 else text
    return text + ("" if math.isnan(std) else f" ± {std:.{digits}f}")


def disentanglement_markdown(summary: pd.DataFrame, digits: int = 2, labels: Mapping[str, str] | None = None) -> str:
    """The summary as a Markdown table: a row per (family, method), "mean ± std over seeds" per score (no ± with
    one seed, "–" where a score is undefined), then a random code's MIG, DCI-D, SAP and R² at the same size."""
    baseline_labels = {"random_mig": "random MIG", "random_dci_disentanglement": "random DCI-D",
                       "random_sap": "random SAP", "random_decodability": "random R²"}
    columns = (*SCORE_COLUMNS, *BASELINE_COLUMNS)
    header = ["Family", "Method", "Seeds", *(SCORE_LABELS.get(s) or baseline_labels[s] for s in columns)]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for row in sort_frame(summary).itertuples(index=False):
        cells = [family_short_name(row.family), method_label(row.method, labels), str(row.n_seeds)]
        cells += [_cell(float(getattr(row, f"{s}_mean")), float(getattr(row, f"{s}_std")), digits)
                  for s in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
