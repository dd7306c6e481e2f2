"""One run's decodability, factor by factor: what a read-out fitted on the training tasks' codes predicts on the
test tasks, against chance, with an interval over test tasks (`benchmark.analysis.readout` holds the probes).

For each probe (``ridge``, ``kernel``) and factor, `measure_readout` gives (`readout_columns`):

- ``r2_<probe>_test_<factor>``: fitted on every training task, scored on all test tasks (`TEST_SETS` together),
  and per set (``r2_<probe>_<set>_<factor>``, 4 tasks each at mini: read them as rough);
- ``r2_<probe>_train_<factor>``: leave-one-task-out within the training tasks, the in-distribution figure;
- ``..._lo`` / ``..._hi`` of the test figure: the 95 % percentile interval over test tasks resampled whole;
- ``null_<probe>_<test|train>_<factor>`` and ``p_<probe>_<test|train>_<factor>``: the task-level permutation
  null (the training tasks' factors exchanged between tasks, the probe chosen and fitted again) at the code's own
  size: its median, and the permutation p-value;
- ``floor_test_<factor>``, ``floor_train``: what a code that carries nothing scores, on the same tasks (the
  training tasks' mean predicted on every test task; `constant_code_floor` within the training tasks).

Targets are the oracle's axis (`FactorSpec.normalised`), except a direction, which is the unit vector
(cos θ, sin θ), scored as one factor (`benchmark.analysis.readout.vector_r2`): directions near 2π sit next to 0.

`prediction_rows` keeps the out-of-fold predictions per task (`PREDICTION_COLUMNS`: rows, mean prediction and
the predictions' sum of squared deviations about it), from which every R² and interval here can be recomputed
exactly without the codes: a task's squared error is ``rows · (truth − mean)² + ss``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from benchmark.analysis.readout import PROBES, constant_code_floor, grouped_r2, permute_tasks, probe_fit
from benchmark.tasks.manifest import TEST_SETS, Task

DIRECTION_FACTOR = "direction"
"""A factor that is an angle: its target is (cos θ, sin θ)."""
NULL_REPS = 199
BOOTSTRAP_REPS = 1000
MAX_CONTEXTS_PER_TASK = 24
"""Contexts per task the read-out uses, evenly spaced over a task's disjoint contexts: mini's 20 trajectories give
about 22, all kept; the paper's 200 would make the kernel's matrices 4000 x 12 000 per candidate (GBs), where 24
codes of one task already pin its mean and spread."""
SCOPES = ("test", *TEST_SETS, "train")
PREDICTION_COLUMNS = ("probe", "scope", "set", "task_id", "target", "truth", "rows", "mean", "ss")


def targets(tasks: Sequence[Task], rows: Sequence[int]) -> tuple[np.ndarray, list[list[int]], list[str]]:
    """Each row's targets ``[M, T]``, the target columns of each factor (in the family's order), and each column's
    name (the factor's, or ``direction_cos`` / ``direction_sin``)."""
    spec = tasks[rows[0]].spec
    columns: list[np.ndarray] = []
    groups: list[list[int]] = []
    names: list[str] = []
    for factor in spec.factors:
        values = np.array([tasks[r].factors[factor.name] for r in rows], dtype=np.float64)
        if factor.name == DIRECTION_FACTOR:
            groups.append([len(columns), len(columns) + 1])
            columns += [np.cos(values), np.sin(values)]
            names += [f"{factor.name}_cos", f"{factor.name}_sin"]
        else:
            groups.append([len(columns)])
            columns.append(np.array([factor.normalised(v) for v in values]))
            names.append(factor.name)
    return np.stack(columns, axis=1), groups, names


def readout_columns(factor_names: Sequence[str]) -> list[str]:
    """The columns `measure_readout` fills for these factors, in order."""
    out = []
    for probe in PROBES:
        for name in factor_names:
            out += [f"r2_{probe}_{scope}_{name}" for scope in SCOPES]
            out += [f"r2_{probe}_test_{name}_lo", f"r2_{probe}_test_{name}_hi"]
            out += [f"{kind}_{probe}_{scope}_{name}" for scope in ("test", "train") for kind in ("null", "p")]
    return out + [f"floor_test_{name}" for name in factor_names] + ["floor_train"]


def _floor(train_targets: np.ndarray, test_targets: np.ndarray, groups: Sequence[Sequence[int]]) -> np.ndarray:
    constant = np.broadcast_to(train_targets.mean(axis=0), test_targets.shape)
    return grouped_r2(test_targets, constant, groups)


def _task_bootstrap(truth: np.ndarray, predicted: np.ndarray, tasks: np.ndarray, groups: Sequence[Sequence[int]],
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    names = np.unique(tasks)
    rows = [np.flatnonzero(tasks == name) for name in names]
    draws = np.empty((BOOTSTRAP_REPS, len(groups)))
    for r in range(BOOTSTRAP_REPS):
        chosen = np.concatenate([rows[i] for i in rng.integers(0, len(names), len(names))])
        draws[r] = grouped_r2(truth[chosen], predicted[chosen], groups)
    low, high = np.full(len(groups), math.nan), np.full(len(groups), math.nan)
    for k in range(len(groups)):
        finite = draws[np.isfinite(draws[:, k]), k]
        if finite.size:
            low[k], high[k] = np.quantile(finite, 0.025), np.quantile(finite, 0.975)
    return low, high


def _prediction_rows(probe: str, scope: str, tasks: Sequence[Task], rows: np.ndarray, truth: np.ndarray,
                     predicted: np.ndarray, names: Sequence[str]) -> list[tuple[object, ...]]:
    out = []
    for row in np.unique(rows):
        mine = rows == row
        for k, name in enumerate(names):
            values = predicted[mine, k]
            out.append((probe, scope, tasks[row].set, tasks[row].task_id, name, float(truth[mine, k][0]),
                        int(mine.sum()), float(values.mean()), float(((values - values.mean()) ** 2).sum())))
    return out


def capped_rows(rows: np.ndarray, cap: int = MAX_CONTEXTS_PER_TASK) -> np.ndarray:
    """Indices of at most ``cap`` codes per task row, evenly spaced over that task's codes, in their order."""
    rows = np.asarray(rows)
    keep = []
    for row in np.unique(rows):
        mine = np.flatnonzero(rows == row)
        keep.append(mine if len(mine) <= cap else mine[np.linspace(0, len(mine) - 1, cap).round().astype(int)])
    return np.sort(np.concatenate(keep))


def measure_readout(train_codes: np.ndarray, train_rows: np.ndarray, train_tasks: Sequence[Task],
                    test_codes: np.ndarray, test_rows: np.ndarray, test_tasks: Sequence[Task],
                    rng: np.random.Generator) -> tuple[dict[str, float], list[tuple[object, ...]]]:
    """`readout_columns` of one run's codes (the training tasks' and the test tasks' offline contexts, each code's
    task row in its task list; at most `MAX_CONTEXTS_PER_TASK` of each task are read), and its
    `PREDICTION_COLUMNS` rows."""
    kept_train, kept_test = capped_rows(train_rows), capped_rows(test_rows)
    train_codes, train_rows = np.asarray(train_codes)[kept_train], np.asarray(train_rows)[kept_train]
    test_codes, test_rows = np.asarray(test_codes)[kept_test], np.asarray(test_rows)[kept_test]
    train_truth, groups, names = targets(train_tasks, train_rows)
    test_truth, _, _ = targets(test_tasks, test_rows)
    factor_names = [f.name for f in train_tasks[0].spec.factors]
    train_ids = np.array([train_tasks[r].task_id for r in train_rows])
    test_ids = np.array([test_tasks[r].task_id for r in test_rows])
    test_sets = np.array([test_tasks[r].set for r in test_rows])
    out: dict[str, float] = {}
    predictions: list[tuple[object, ...]] = []
    for probe in PROBES:
        fit = probe_fit(train_codes, train_ids, test_codes, probe)
        transfer, within = fit.predict(train_truth, groups)
        figures = {"test": grouped_r2(test_truth, transfer, groups), "train": grouped_r2(train_truth, within, groups)}
        for set_name in TEST_SETS:
            mine = test_sets == set_name
            figures[set_name] = grouped_r2(test_truth[mine], transfer[mine], groups) if mine.any() else \
                np.full(len(groups), math.nan)
        low, high = _task_bootstrap(test_truth, transfer, test_ids, groups, rng)
        null_test, null_train = np.empty((NULL_REPS, len(groups))), np.empty((NULL_REPS, len(groups)))
        for r in range(NULL_REPS):
            permuted = permute_tasks(train_truth, train_ids, rng)
            null_transfer, null_within = fit.predict(permuted, groups)
            null_test[r] = grouped_r2(test_truth, null_transfer, groups)
            null_train[r] = grouped_r2(permuted, null_within, groups)
        for k, name in enumerate(factor_names):
            out |= {f"r2_{probe}_{scope}_{name}": float(figures[scope][k]) for scope in SCOPES}
            out[f"r2_{probe}_test_{name}_lo"], out[f"r2_{probe}_test_{name}_hi"] = float(low[k]), float(high[k])
            for scope, null in (("test", null_test), ("train", null_train)):
                observed = figures[scope][k]
                finite = null[np.isfinite(null[:, k]), k]
                out[f"null_{probe}_{scope}_{name}"] = float(np.median(finite)) if finite.size else math.nan
                out[f"p_{probe}_{scope}_{name}"] = (float((1 + np.sum(null[:, k] >= observed)) / (1 + NULL_REPS))
                                                    if np.isfinite(observed) else math.nan)
        predictions += _prediction_rows(probe, "test", test_tasks, test_rows, test_truth, transfer, names)
        predictions += _prediction_rows(probe, "train", train_tasks, train_rows, train_truth, within, names)
    floor = _floor(train_truth, test_truth, groups)
    out |= {f"floor_test_{name}": float(floor[k]) for k, name in enumerate(factor_names)}
    out["floor_train"] = constant_code_floor(len(np.unique(train_ids)))
    return out, predictions
