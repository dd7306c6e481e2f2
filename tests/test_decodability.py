"""The decodability probe on constructed codes: the factors themselves, a constant, and a code that tells tasks
apart without ordering them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmark.analysis.decodability import leave_task_out_r2, mean_decodability


def _tasks(n_tasks: int = 12, per_task: int = 4, seed: int = 0):
    rng = np.random.default_rng(seed)
    factors = rng.uniform(-1, 1, size=(n_tasks, 2))
    tasks = np.repeat(np.arange(n_tasks), per_task)
    return factors[tasks], tasks, rng


def test_a_code_equal_to_the_factors_decodes_fully():
    factors, tasks, rng = _tasks()
    codes = np.column_stack([factors, rng.normal(size=len(tasks))])  # plus a dimension of noise
    assert leave_task_out_r2(codes, factors, tasks) == pytest.approx([1.0, 1.0], abs=0.05)
    rotated = factors @ np.array([[0.6, -0.8], [0.8, 0.6]])  # any linear read-out counts, whatever the axes
    assert mean_decodability(rotated, factors, tasks) > 0.95


def test_a_constant_code_and_a_code_that_only_separates_tasks_decode_nothing():
    factors, tasks, rng = _tasks()
    assert np.all(leave_task_out_r2(np.zeros((len(tasks), 3)), factors, tasks) <= 0.0)
    labels = rng.normal(size=(12, 3))[tasks]  # one random code per task: separable, but not by the factors
    assert mean_decodability(labels, factors, tasks) < 0.1


def test_a_factor_with_fewer_than_three_values_has_no_score():
    factors, tasks, _ = _tasks()
    factors[:, 1] = np.where(tasks < 6, 0.0, 1.0)
    r2 = leave_task_out_r2(factors, factors, tasks)
    assert math.isfinite(r2[0]) and math.isnan(r2[1])
    assert math.isnan(mean_decodability(factors[:, 1:], factors[:, 1:], tasks))
    with pytest.raises(ValueError, match="finite"):
        leave_task_out_r2(np.full((len(tasks), 1), np.nan), factors, tasks)
