"""The read-out a policy needs, on constructed codes whose right answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.analysis import readout as R


def _tasks(n_tasks: int, rows: int, n_factors: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row its task's name and its task's factors (uniform on [-1, 1]), ``rows`` rows a task."""
    rng = np.random.default_rng(seed)
    factors = rng.uniform(-1, 1, (n_tasks, n_factors))
    tasks = np.repeat([f"t{i:02d}" for i in range(n_tasks)], rows)
    return tasks, np.repeat(factors, rows, axis=0)


@pytest.mark.parametrize(("n_tasks", "floor"), [(12, -0.190), (16, -0.138)])
def test_a_code_that_carries_nothing_scores_exactly_the_floor(n_tasks: int, floor: float) -> None:
    tasks, factors = _tasks(n_tasks, 5, 3, seed=n_tasks)
    constant = np.zeros((len(tasks), 4))
    assert round(R.constant_code_floor(n_tasks), 3) == floor
    readout = R.within_set_r2(constant, factors, tasks)
    assert readout.r2 == pytest.approx([R.constant_code_floor(n_tasks)] * 3, abs=1e-9)


def test_a_code_of_one_factor_of_three_reads_that_factor_and_not_the_others() -> None:
    tasks, factors = _tasks(12, 3, 3, seed=1)
    test_tasks, test_factors = _tasks(8, 3, 3, seed=2)
    rng = np.random.default_rng(3)
    # The code: factor 0 through a fixed linear map, plus context noise; nothing of factors 1 and 2.
    def code(v: np.ndarray) -> np.ndarray:
        return v[:, :1] @ np.array([[1.0, -0.5, 2.0]]) + 0.05 * rng.normal(size=(len(v), 3))

    within = R.within_set_r2(code(factors), factors, tasks)
    transfer = R.transfer_r2(code(factors), factors, tasks, code(test_factors), test_factors)
    for figures in (within.r2, transfer.r2):
        assert figures[0] > 0.95
        assert figures[1] < 0.1 and figures[2] < 0.1
    # Chance by permuting tasks: factor 0 far above its null, the others not.
    null = R.permutation_null(lambda v: R.within_set_r2(code(factors), v, tasks).r2, factors, tasks, 19,
                              np.random.default_rng(4))
    assert null.p_value[0] == pytest.approx(1 / 20) and null.p_value[1] > 0.1 and null.p_value[2] > 0.1
    assert null.null_median[0] < 0.2


def test_the_kernel_probe_reads_a_non_linear_code_the_linear_one_cannot() -> None:
    tasks, factors = _tasks(20, 4, 1, seed=5)
    # A spiral of 1.5 turns: the code determines the factor, but no linear read-out can follow it.
    radius, angle = 1 + factors, 3 * np.pi * factors
    spiral = np.concatenate([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    linear, kernel = (R.within_set_r2(spiral, factors, tasks, probe).r2[0] for probe in ("ridge", "kernel"))
    assert linear < 0.1 and kernel > 0.9


def test_the_penalty_is_chosen_without_the_scored_tasks() -> None:
    """Changing a test task's codes changes no choice: the transfer prediction of the other test tasks stays."""
    tasks, factors = _tasks(12, 3, 2, seed=6)
    test_tasks, test_factors = _tasks(4, 3, 2, seed=7)
    codes, test_codes = factors + 0.3, test_factors + 0.3
    first = R.transfer_r2(codes, factors, tasks, test_codes, test_factors, "kernel").predicted
    moved = test_codes.copy()
    moved[:3] += 5.0
    second = R.transfer_r2(codes, factors, tasks, moved, test_factors, "kernel").predicted
    assert second[3:] == pytest.approx(first[3:])


def test_the_task_bootstrap_brackets_the_figure_and_narrows_with_a_better_code() -> None:
    tasks, factors = _tasks(12, 4, 1, seed=8)
    rng = np.random.default_rng(9)
    noisy = factors[:, 0] + rng.normal(0, 0.4, len(factors))
    observed = R.r2_per_factor(factors, noisy[:, None])[0]
    low, high = R.bootstrap_r2(factors, noisy[:, None], tasks, 400, np.random.default_rng(10))
    assert low[0] < observed < high[0]
    sharp = factors[:, 0] + rng.normal(0, 0.05, len(factors))
    low_sharp, high_sharp = R.bootstrap_r2(factors, sharp[:, None], tasks, 400, np.random.default_rng(10))
    assert high_sharp[0] - low_sharp[0] < high[0] - low[0]


def test_directions_near_two_pi_are_next_to_zero_as_unit_vectors() -> None:
    angles = np.array([0.05, 6.23, 3.1, 1.6, 4.7])  # 0.05 and 6.23 rad are 0.1 rad apart
    targets = R.direction_targets(angles)
    assert angles[1] - angles[0] > 6 and np.linalg.norm(targets[0] - targets[1]) < 0.11
    assert R.vector_r2(targets, targets) == 1.0
    # Predicting the mean direction vector everywhere scores 0, as any R².
    assert R.vector_r2(targets, np.broadcast_to(targets.mean(axis=0), targets.shape)) == pytest.approx(0.0)


def _ant_tasks(set_name: str, directions: list[float]) -> list:
    from benchmark.tasks.manifest import make_task

    return [make_task("ant-dir", set_name, i, {"direction": d, "mass": 1.0 + 0.1 * (i % 3), "friction": 1.0})
            for i, d in enumerate(directions)]


def test_a_direction_is_read_as_the_unit_vector_so_directions_near_two_pi_sit_next_to_zero() -> None:
    from benchmark.analysis.factor_readout import measure_readout

    train = _ant_tasks("train", list(np.linspace(0.0, 4.7, 12)))
    test = _ant_tasks("ood", [4.9, 5.4, 5.9, 6.2])
    rows_train, rows_test = np.repeat(np.arange(12), 3), np.repeat(np.arange(4), 3)
    rng = np.random.default_rng(11)

    def heading(tasks: list, rows: np.ndarray) -> np.ndarray:
        theta = np.array([tasks[r].factors["direction"] for r in rows])
        return np.stack([np.cos(theta), np.sin(theta)], axis=1) + 0.01 * rng.normal(size=(len(rows), 2))

    figures, predictions = measure_readout(heading(train, rows_train), rows_train, train, heading(test, rows_test),
                                           rows_test, test, np.random.default_rng(12))
    # A code that is the heading reads the OOD directions (4.9 to 6.2 rad, next to 0) linearly, as one factor.
    assert figures["r2_ridge_test_direction"] > 0.95 and figures["r2_ridge_ood_direction"] > 0.95
    assert {"direction_cos", "direction_sin"} <= {p[4] for p in predictions}
    # A factor that does not vary over the tasks has no R², and no null.
    assert np.isnan(figures["r2_kernel_test_friction"]) and np.isnan(figures["null_kernel_test_friction"])


def test_the_hat_matrices_are_the_probes_themselves() -> None:
    """Every probe is linear in its targets: its hat matrix times the targets is its prediction, for each
    candidate, so the permutation null and every factor reuse one fit."""
    tasks, factors = _tasks(8, 3, 2, seed=13)
    codes = np.concatenate([factors, np.random.default_rng(14).normal(size=(len(factors), 2))], axis=1)
    query = codes[:5] + 0.1
    for probe, candidates in R.PROBES.items():
        hats = R.PROBE_HATS[probe](codes, query)
        for hat, candidate in zip(hats, candidates(), strict=True):
            assert hat @ factors == pytest.approx(candidate(codes, factors, query))


def test_the_read_out_keeps_at_most_its_cap_of_codes_per_task_evenly_spaced() -> None:
    from benchmark.analysis.factor_readout import MAX_CONTEXTS_PER_TASK, capped_rows

    rows = np.repeat([0, 1, 2], [5, 200, MAX_CONTEXTS_PER_TASK])
    kept = capped_rows(rows)
    assert [int((rows[kept] == r).sum()) for r in (0, 1, 2)] == [5, MAX_CONTEXTS_PER_TASK, MAX_CONTEXTS_PER_TASK]
    second = kept[rows[kept] == 1]
    assert second[0] == 5 and second[-1] == 204 and (np.diff(second) > 0).all()
