"""The read-out a policy needs: a probe fitted on the training tasks' codes and scored on test tasks it never saw,
per factor, against chance.

`benchmark.analysis.decodability` scores a code by leave-one-task-out R² within one set of tasks. A policy is
trained on the training tasks and acts on the test tasks, so what it can read from a code is what a read-out fitted
on the training tasks predicts on the test tasks (`transfer_r2`). Three things make such a figure readable:

- **The floor.** A code that carries nothing predicts the training tasks' mean on every test task; within one set,
  leave-one-task-out, it predicts the other tasks' mean, and that scores exactly ``1 − (n/(n−1))²``
  (`constant_code_floor`: −0.190 at 12 tasks, −0.138 at 16), not 0. A difference of two such figures is measured
  from the floor, so a "generalisation gap" of a code that carries nothing is not 0 by construction either.
- **Chance.** The task-level permutation null (`permutation_null`): each task's factors given to another task (all
  rows of a task move together, so the code's own size and its per-task clustering are kept), the probe fitted and
  scored again. A figure is read against the null's median, with the permutation p-value.
- **The penalty.** Ridge's penalty, and the kernel ridge's penalty and bandwidth, are chosen by leave-task-out
  cross-validation within the training tasks only (`choose_by_task_cv`), never on the tasks scored: the test
  tasks stay unseen by every choice. The kernel ridge (a Gaussian kernel on standardised codes) is the non-linear
  read-out; unlike k nearest neighbours, it does not reduce to the nearest single other task when every context of
  a task has the same code.

Out-of-fold predictions are returned beside each R², so that intervals can be drawn by resampling tasks
(`bootstrap_r2`) without fitting again. Every function is deterministic for a given ``rng``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

PENALTIES = (1e-3, 1e-2, 1e-1, 1.0, 10.0)
"""Ridge penalties tried per row of the fitting set (``alpha · n_rows`` on standardised codes)."""
BANDWIDTHS = (0.5, 1.0, 2.0)
"""Kernel ridge bandwidths tried, in units of the median distance between the fitting set's standardised codes."""

Predictor = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``(codes_fit [N, L], factors_fit [N, F], codes_query [Q, L]) -> predicted factors [Q, F]``."""


def constant_code_floor(n_tasks: int) -> float:
    """The leave-one-task-out R² of a code that carries nothing, with the same number of rows per task: each
    task is predicted by the mean of the others, whose error is n/(n−1) times its deviation from the mean of all."""
    if n_tasks < 2:
        return math.nan
    return 1.0 - (n_tasks / (n_tasks - 1)) ** 2


def _standardise(fit: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    mean, scale = fit.mean(axis=0), fit.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    return [(x - mean) / scale for x in (fit, *others)]


def _squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.maximum((a * a).sum(axis=1)[:, None] + (b * b).sum(axis=1)[None, :] - 2.0 * a @ b.T, 0.0)


def ridge_hats(x: np.ndarray, query: np.ndarray, alphas: Sequence[float]) -> np.ndarray:
    """``[C, Q, N]``: per penalty, ridge regression on codes standardised on the fitting rows, with an intercept
    (the fitting targets' mean), as the matrix that maps the fitting targets to the query rows' predictions."""
    x, query = _standardise(x, query)
    n = len(x)
    centred = x.T @ (np.eye(n) - 1.0 / n)
    return np.stack([query @ np.linalg.solve(x.T @ x + alpha * n * np.eye(x.shape[1]), centred) + 1.0 / n
                     for alpha in alphas])


def kernel_hats(x: np.ndarray, query: np.ndarray, alphas: Sequence[float], bandwidths: Sequence[float]
                ) -> np.ndarray:
    """``[C, Q, N]``, C = penalties x bandwidths (in that order): kernel ridge with a Gaussian kernel of width
    ``bandwidth`` x the median distance between the fitting rows' standardised codes (1 where every code is
    equal), with an intercept. The distances are computed once for every candidate."""
    x, query = _standardise(x, query)
    n = len(x)
    fit_distances, query_distances = _squared_distances(x, x), _squared_distances(query, x)
    positive = fit_distances[fit_distances > 1e-12]
    scale = math.sqrt(float(np.median(positive))) if positive.size else 1.0
    hats = []
    for alpha in alphas:
        for bandwidth in bandwidths:
            spread = 2.0 * (bandwidth * scale) ** 2
            fit_kernel = np.exp(-fit_distances / spread) + alpha * n * np.eye(n)
            # query_kernel · fit_kernel⁻¹ · (I − 11ᵀ/n) + 1/n, solved for the query's few rows, not for n.
            weights = np.linalg.solve(fit_kernel, np.exp(-query_distances / spread).T).T
            hats.append(weights - weights.sum(axis=1, keepdims=True) / n + 1.0 / n)
    return np.stack(hats)


def ridge(alpha: float) -> Predictor:
    """One ridge candidate (`ridge_hats`) as a predictor."""
    return lambda x, v, query: ridge_hats(x, query, [alpha])[0] @ v


def kernel_ridge(alpha: float, bandwidth: float) -> Predictor:
    """One kernel ridge candidate (`kernel_hats`) as a predictor."""
    return lambda x, v, query: kernel_hats(x, query, [alpha], [bandwidth])[0] @ v


def r2_per_factor(factors: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Per factor, 1 − SSE / SST over the rows, against the factor's spread over those rows (NaN without spread)."""
    total = ((factors - factors.mean(axis=0)) ** 2).sum(axis=0)
    error = ((factors - predicted) ** 2).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(total > 0, 1.0 - error / np.where(total > 0, total, 1.0), math.nan)


def leave_task_out_predictions(codes: np.ndarray, factors: np.ndarray, tasks: np.ndarray,
                               predictor: Predictor) -> np.ndarray:
    """Every row predicted by ``predictor`` fitted on the other tasks' rows."""
    predicted = np.empty_like(factors, dtype=np.float64)
    for task in np.unique(tasks):
        held = tasks == task
        predicted[held] = predictor(codes[~held], factors[~held], codes[held])
    return predicted


def choose_by_task_cv(codes: np.ndarray, factors: np.ndarray, tasks: np.ndarray,
                      candidates: Sequence[Predictor]) -> Predictor:
    """The candidate with the smallest leave-one-task-out squared error over ``codes``' tasks (the first on ties):
    the nested choice, made within the fitting tasks only."""
    errors = [float(((leave_task_out_predictions(codes, factors, tasks, c) - factors) ** 2).sum())
              for c in candidates]
    return candidates[int(np.argmin(errors))]


PROBES: dict[str, Callable[[], list[Predictor]]] = {
    "ridge": lambda: [ridge(a) for a in PENALTIES],
    "kernel": lambda: [kernel_ridge(a, b) for a in PENALTIES for b in BANDWIDTHS],
}
"""Each probe's candidates for `choose_by_task_cv`."""
PROBE_HATS: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "ridge": lambda x, query: ridge_hats(x, query, PENALTIES),
    "kernel": lambda x, query: kernel_hats(x, query, PENALTIES, BANDWIDTHS),
}
"""The same candidates, in the same order, as ``[C, Q, N]`` maps computed together (`ProbeFit`)."""


@dataclass(frozen=True)
class Readout:
    """A probe's figures on one scored set: per factor R² (`r2_per_factor`), and the rows' predictions."""

    r2: np.ndarray
    predicted: np.ndarray


def transfer_r2(train_codes: np.ndarray, train_factors: np.ndarray, train_tasks: np.ndarray,
                test_codes: np.ndarray, test_factors: np.ndarray, probe: str = "ridge") -> Readout:
    """The read-out a policy needs: ``probe``'s setting chosen by leave-task-out CV within the training tasks,
    fitted on all of them, scored on the test rows against their own spread."""
    chosen = choose_by_task_cv(train_codes, train_factors, train_tasks, PROBES[probe]())
    predicted = chosen(train_codes, train_factors, test_codes)
    return Readout(r2_per_factor(test_factors, predicted), predicted)


def within_set_r2(codes: np.ndarray, factors: np.ndarray, tasks: np.ndarray, probe: str = "ridge") -> Readout:
    """Leave-one-task-out within one set, each fold's setting chosen by CV within that fold's fitting tasks (the
    in-distribution figure; its floor is `constant_code_floor`)."""
    candidates = PROBES[probe]()
    predicted = np.empty_like(factors, dtype=np.float64)
    for task in np.unique(tasks):
        held = tasks == task
        chosen = choose_by_task_cv(codes[~held], factors[~held], tasks[~held], candidates)
        predicted[held] = chosen(codes[~held], factors[~held], codes[held])
    return Readout(r2_per_factor(factors, predicted), predicted)


def leave_task_out_hats(probe: str, codes: np.ndarray, tasks: np.ndarray) -> np.ndarray:
    """``[C, N, N]``: per candidate of ``probe``, each task's rows predicted from the other tasks' rows (zero
    weight on their own). Every probe here is linear in the fitting targets, so its predictions are such a matrix
    times the targets: computed once, it serves every factor and every permutation of the targets."""
    hats = None
    for task in np.unique(tasks):
        held = tasks == task
        fold = PROBE_HATS[probe](codes[~held], codes[held])
        if hats is None:
            hats = np.zeros((len(fold), len(codes), len(codes)))
        hats[:, np.flatnonzero(held)[:, None], np.flatnonzero(~held)[None, :]] = fold
    assert hats is not None
    return hats


@dataclass(frozen=True)
class ProbeFit:
    """A probe's candidates as linear maps of the training targets: ``cv_hats [C, N, N]`` (leave-one-task-out
    within the training tasks) and ``query_hats [C, Q, N]`` (fitted on every training task, onto the query rows).
    Each target group (a factor: one column, or two for a direction) takes the candidate with the smallest
    leave-task-out error on its own columns (`predict`), so the scored rows never touch a choice."""

    cv_hats: np.ndarray
    query_hats: np.ndarray

    def predict(self, targets: np.ndarray, groups: Sequence[Sequence[int]]) -> tuple[np.ndarray, np.ndarray]:
        """(the query rows' predictions ``[Q, T]``, the read-out the policy needs; the training rows'
        leave-one-task-out predictions ``[N, T]`` by the same choice, not nested again: the one choice among a
        handful of candidates is that figure's only optimism)."""
        out_of_fold = self.cv_hats @ targets  # [C, N, T]
        errors = ((out_of_fold - targets[None]) ** 2).sum(axis=1)
        transfer = np.empty((self.query_hats.shape[1], targets.shape[1]))
        within = np.empty_like(targets, dtype=np.float64)
        for columns in groups:
            choice = int(np.argmin(errors[:, list(columns)].sum(axis=1)))
            transfer[:, list(columns)] = self.query_hats[choice] @ targets[:, list(columns)]
            within[:, list(columns)] = out_of_fold[choice][:, list(columns)]
        return transfer, within


def probe_fit(fit_codes: np.ndarray, fit_tasks: np.ndarray, query_codes: np.ndarray, probe: str) -> ProbeFit:
    """`ProbeFit` of ``probe``'s candidates (`PROBE_HATS`) on the fitting rows, onto ``query_codes``."""
    return ProbeFit(leave_task_out_hats(probe, fit_codes, fit_tasks), PROBE_HATS[probe](fit_codes, query_codes))


def grouped_r2(targets: np.ndarray, predicted: np.ndarray, groups: Sequence[Sequence[int]]) -> np.ndarray:
    """Per group of target columns, 1 − Σ‖v − v̂‖² / Σ‖v − v̄‖² over the rows (`r2_per_factor` for one column,
    `vector_r2` for a direction's two); NaN for a group without spread."""
    out = np.full(len(groups), math.nan)
    for k, columns in enumerate(groups):
        v, p = targets[:, list(columns)], predicted[:, list(columns)]
        total = float(((v - v.mean(axis=0)) ** 2).sum())
        if total > 1e-12:
            out[k] = 1.0 - float(((v - p) ** 2).sum()) / total
    return out


def permute_tasks(factors: np.ndarray, tasks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The factors with whole tasks' rows exchanged: every row of task t gets the factors of task π(t), for one
    uniform permutation π of the tasks (the factors are constant within a task)."""
    names = np.unique(tasks)
    first = {name: np.flatnonzero(tasks == name)[0] for name in names}
    donors = dict(zip(names, rng.permutation(names), strict=True))
    return np.stack([factors[first[donors[t]]] for t in tasks])


@dataclass(frozen=True)
class NullComparison:
    """An observed per-factor figure beside its task-permutation null: the null's median, and the permutation
    p-value ``(1 + #{null >= observed}) / (1 + reps)``."""

    observed: np.ndarray
    null_median: np.ndarray
    p_value: np.ndarray


def permutation_null(statistic: Callable[[np.ndarray], np.ndarray], factors: np.ndarray, tasks: np.ndarray,
                     reps: int, rng: np.random.Generator) -> NullComparison:
    """``statistic(factors) -> [F]`` on the observed factors and on ``reps`` task-level permutations of them."""
    observed = np.asarray(statistic(factors), dtype=np.float64)
    null = np.stack([statistic(permute_tasks(factors, tasks, rng)) for _ in range(reps)])
    exceed = (null >= observed[None, :]).sum(axis=0)
    return NullComparison(observed, np.median(null, axis=0), (1.0 + exceed) / (1.0 + reps))


def bootstrap_r2(factors: np.ndarray, predicted: np.ndarray, tasks: np.ndarray, reps: int,
                 rng: np.random.Generator, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Per factor, the percentile interval of `r2_per_factor` over test tasks resampled with replacement (whole
    tasks, their rows together), from stored predictions: no probe is fitted again."""
    names = np.unique(tasks)
    rows = [np.flatnonzero(tasks == name) for name in names]
    draws = np.empty((reps, factors.shape[1]))
    for r in range(reps):
        chosen = np.concatenate([rows[i] for i in rng.integers(0, len(names), len(names))])
        draws[r] = r2_per_factor(factors[chosen], predicted[chosen])
    tail = (1.0 - level) / 2
    with np.errstate(invalid="ignore"):
        return np.nanquantile(draws, tail, axis=0), np.nanquantile(draws, 1.0 - tail, axis=0)


def direction_targets(angles: np.ndarray) -> np.ndarray:
    """An angle as the unit vector (cos θ, sin θ): directions near 2π sit next to 0, as they do physically, where
    the angle itself would put them at the far end of its axis."""
    theta = np.asarray(angles, dtype=np.float64)
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1)


def vector_r2(targets: np.ndarray, predicted: np.ndarray) -> float:
    """R² of a vector target (such as `direction_targets`) as one factor: 1 − Σ‖v − v̂‖² / Σ‖v − v̄‖²."""
    total = float(((targets - targets.mean(axis=0)) ** 2).sum())
    return 1.0 - float(((targets - predicted) ** 2).sum()) / total if total > 0 else math.nan
