"""Decodability: how much of the true task factors a linear read-out of the task codes recovers on tasks it
has not seen.

The probe is ridge regression from the codes to the factors, cross-validated by holding out whole tasks:
each task's codes are predicted by a probe fitted on every other task (leave one task out), so a code that
only separates the training tasks, without ordering them by their factors, scores nothing. Codes are
standardised on each fold's training rows, the factors centred on them. R² is computed per factor over the
out-of-fold predictions of every row, against the factor's spread over all rows: 1 is a perfect read-out,
0 is no better than the training tasks' mean, and it is negative for a read-out worse than that. A factor
that takes fewer than 3 distinct values (holding one task out then leaves nothing to order)
gets NaN.

This is a score of the codes, like MIG and DCI (`benchmark.analysis.disentanglement`), but of what a policy
could read from them linearly, whatever the axes: it is the link between "the code carries the task" and
"the policy can use it".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

RIDGE_ALPHA = 0.01
"""The ridge penalty on standardised codes, per row of the fold's training set (``alpha * n_rows``): enough to
keep collinear or near-constant code dimensions from blowing up the read-out, and it shrinks a perfect
read-out by 1 % (at 1 it halves every coefficient)."""


def leave_task_out_r2(codes: np.ndarray, factors: np.ndarray, tasks: Sequence[object] | np.ndarray,
                      alpha: float = RIDGE_ALPHA) -> np.ndarray:
    """Per factor, the leave-one-task-out ridge R² of ``factors [M, F]`` from ``codes [M, L]`` (module
    docstring); ``tasks [M]`` names each row's task."""
    def ridge(x: np.ndarray, train_v: np.ndarray, query: np.ndarray) -> np.ndarray:
        gram = x.T @ x + alpha * len(x) * np.eye(x.shape[1])
        target_mean = train_v.mean(axis=0)
        return query @ np.linalg.solve(gram, x.T @ (train_v - target_mean)) + target_mean

    return _out_of_fold_r2(codes, factors, tasks, ridge)


def _out_of_fold_r2(codes: np.ndarray, factors: np.ndarray, tasks: Sequence[object] | np.ndarray,
                    predict: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
    """The folds both probes share: each task's rows are predicted by ``predict(x, train_factors, query)`` from
    every other task's, with the codes standardised on those rows; then `_r2` over all rows."""
    z, v, groups = _rows(codes, factors, tasks)
    distinct = np.unique(groups)
    predicted = np.empty_like(v)
    for task in distinct:
        held = groups == task
        train_z = z[~held]
        mean, scale = train_z.mean(axis=0), train_z.std(axis=0)
        scale = np.where(scale > 0, scale, 1.0)
        predicted[held] = predict((train_z - mean) / scale, v[~held], (z[held] - mean) / scale)
    return _r2(v, predicted, distinct.size)


def _rows(codes: np.ndarray, factors: np.ndarray, tasks: Sequence[object] | np.ndarray
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Codes [M, L], factors [M, F] as float arrays and tasks [M] as strings, checked."""
    z = np.asarray(codes, dtype=np.float64)
    v = np.asarray(factors, dtype=np.float64)
    z = z[:, None] if z.ndim == 1 else z
    v = v[:, None] if v.ndim == 1 else v
    groups = np.asarray(tasks).astype(str)
    if z.ndim != 2 or v.ndim != 2 or not len(z) == len(v) == len(groups):
        raise ValueError(f"codes [M, L], factors [M, F] and tasks [M] must have the same rows "
                         f"(got {z.shape}, {v.shape}, {groups.shape})")
    if not (np.isfinite(z).all() and np.isfinite(v).all()):
        raise ValueError("codes and factors must be finite")
    return z, v, groups


def _r2(factors: np.ndarray, predicted: np.ndarray, n_tasks: int) -> np.ndarray:
    """Per factor, R² of the out-of-fold predictions against the factor's spread over all rows; NaN for a factor
    with fewer than 3 distinct values, or fewer than 3 tasks."""
    r2 = np.full(factors.shape[1], math.nan)
    for k in range(factors.shape[1]):
        total = float(((factors[:, k] - factors[:, k].mean()) ** 2).sum())
        if n_tasks < 3 or np.unique(factors[:, k]).size < 3 or total <= 0:
            continue
        r2[k] = 1.0 - float(((factors[:, k] - predicted[:, k]) ** 2).sum()) / total
    return r2


def mean_decodability(codes: np.ndarray, factors: np.ndarray, tasks: Sequence[object] | np.ndarray,
                      alpha: float = RIDGE_ALPHA) -> float:
    """The mean of `leave_task_out_r2` over the factors that have one (NaN when none has)."""
    r2 = leave_task_out_r2(codes, factors, tasks, alpha)
    return float(np.nanmean(r2)) if np.isfinite(r2).any() else math.nan


KNN_NEIGHBOURS = 5
"""Neighbours of the non-linear probe (`leave_task_out_knn_r2`): with about 10 contexts per task, 5 neighbours
average over at least one other task's contexts even where a task's own would be nearest."""


def leave_task_out_knn_r2(codes: np.ndarray, factors: np.ndarray, tasks: Sequence[object] | np.ndarray,
                          neighbours: int = KNN_NEIGHBOURS) -> np.ndarray:
    """Per factor, the leave-one-task-out R² of a k-nearest-neighbour read-out: each held-out row is predicted
    by the mean factors of its ``neighbours`` nearest rows of the other tasks (and of every row tied with the
    farthest of them), in codes standardised on those rows: a read-out that any smooth function of the code
    allows, where the ridge probe needs a linear one; the same folds, R² and NaN rule as `leave_task_out_r2`."""
    def nearest(x: np.ndarray, train_v: np.ndarray, query: np.ndarray) -> np.ndarray:
        distances = ((query[:, None, :] - x[None, :, :]) ** 2).sum(axis=-1)
        # Every row as near as the k-th nearest counts, so that ties (a constant code) average over all of
        # them instead of over whichever rows come first.
        k = min(neighbours, len(x)) - 1
        weights = (distances <= np.partition(distances, k, axis=1)[:, k][:, None]).astype(np.float64)
        return weights @ train_v / weights.sum(axis=1, keepdims=True)

    return _out_of_fold_r2(codes, factors, tasks, nearest)
