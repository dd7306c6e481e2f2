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
from collections.abc import Sequence

import numpy as np

from benchmark.analysis.readout import leave_task_out_predictions, ridge

RIDGE_ALPHA = 0.01
"""The ridge penalty on standardised codes, per row of the fold's training set (``alpha * n_rows``): enough to
keep collinear or near-constant code dimensions from blowing up the read-out, and it shrinks a perfect
read-out by 1 % (at 1 it halves every coefficient)."""


def leave_task_out_r2(codes: np.ndarray, factors: np.ndarray, tasks: Sequence[object] | np.ndarray,
                      alpha: float = RIDGE_ALPHA) -> np.ndarray:
    """Per factor, the leave-one-task-out ridge R² of ``factors [M, F]`` from ``codes [M, L]`` (module
    docstring); ``tasks [M]`` names each row's task. The probe is `benchmark.analysis.readout.ridge` at a fixed
    penalty (the inference stage's read-out chooses its penalty by CV instead)."""
    z, v, groups = _rows(codes, factors, tasks)
    predicted = leave_task_out_predictions(z, v, groups, ridge(alpha))
    return _r2(v, predicted, np.unique(groups).size)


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
