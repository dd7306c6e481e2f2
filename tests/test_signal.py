"""The signal table and its flags, from hand-made stage files."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from benchmark.analysis.signal import SIGNAL_COLUMNS, signal_flags, signal_frame, write_signal
from benchmark.common.table_records import write_recorded_table
from benchmark.data.store import write_store_manifest

FAMILY = "hopper-params"


def write_results(root, scores: dict[str, list[float]], data_return: float = 50.0) -> None:
    """Rollouts (random 10 / zero 20 on train, other values on test), a store manifest, and per-seed scores
    (each run's score is the same on every test set)."""
    for directory, train, test in (("random_rollouts", 10.0, -99.0), ("zero_rollouts", 20.0, -99.0)):
        (root / directory).mkdir()
        pd.DataFrame({"task_id": [f"{FAMILY}/train/000", f"{FAMILY}/train/001", f"{FAMILY}/id/000"],
                      "episode": 0, "return": [train, train, test], "length": 200, "terminated": 0}
                     ).to_csv(root / directory / f"{FAMILY}.csv", index=False)
    (root / "datasets" / FAMILY).mkdir(parents=True)
    write_store_manifest(root / "datasets" / FAMILY, {"format": 1, "collector": {}, "versions": {}, "tasks": {
        f"{FAMILY}/train/000": {"set": "train", "mean_return": data_return},
        f"{FAMILY}/id/000": {"set": "id", "mean_return": -1000.0}}})
    rows = [(method, FAMILY, setting, seed, f"{FAMILY}/{setting}/000", 0, value)
            for method, values in scores.items() for seed, value in enumerate(values)
            for setting in ("recombination", "id", "ood")]
    rows.append(("focal", FAMILY, "train", 0, f"{FAMILY}/train/000", 0, 1e6))  # never scored
    # As the aggregate stage writes it: with its record (benchmark.common.table_records).
    write_recorded_table(root / "scores.csv", pd.DataFrame(
        rows, columns=["method", "family", "setting", "seed", "task_id", "episode", "return"]).to_csv(index=False))


def test_the_signal_table_reads_every_reference_from_its_file(tmp_path):
    write_results(tmp_path, {"focal": [30.0, 32.0], "catal": [40.0, 42.0], "task-blind": [20.0, 22.0],
                             "oracle": [60.0, 62.0]})
    path, frame = write_signal(tmp_path, [FAMILY], ["focal", "catal"])
    assert tuple(pd.read_csv(path).columns) == SIGNAL_COLUMNS
    row = frame.iloc[0]
    assert (row.random, row.zero_action, row.data) == (10.0, 20.0, 50.0)  # training tasks only
    assert (row.task_blind, row.oracle, row.methods_mean) == (21.0, 61.0, 36.0)
    assert row.seed_std == pytest.approx(math.sqrt(2))
    assert row.spread_over_noise == pytest.approx(10.0 / math.sqrt(2))
    assert row.reference_noise == pytest.approx(math.sqrt(2))  # the references' own: task-blind's and oracle's
    assert signal_flags(frame) == []


def test_flags_name_each_problem_in_words(tmp_path):
    # Data barely above standing still, oracle equal to task-blind, methods no better, no spread.
    write_results(tmp_path, {"focal": [20.0, 22.0], "catal": [20.5, 21.5], "task-blind": [20.0, 22.0],
                             "oracle": [21.0, 22.0]}, data_return=21.0)
    flags = signal_flags(signal_frame(tmp_path, [FAMILY], ["focal", "catal"]), {FAMILY: "hopper"})
    # Whether knowing the task pays is the testability rule's, per cell: no family flag speaks of it.
    assert len(flags) == 3 and all(line.startswith("hopper: ") for line in flags)
    assert "zero-action" in flags[0] and "references' seed noise" in flags[0]
    assert "no method shows task inference" in flags[1] and "noise" in flags[2]
    assert not any("oracle" in line for line in flags)


def test_one_seed_gives_no_noise_and_every_comparison_is_flagged(tmp_path):
    write_results(tmp_path, {"focal": [30.0], "task-blind": [20.0], "oracle": [60.0]})
    frame = signal_frame(tmp_path, [FAMILY], ["focal"])
    assert math.isnan(frame.iloc[0].seed_std) and math.isnan(frame.iloc[0].spread_over_noise)
    assert len(signal_flags(frame)) == 3
