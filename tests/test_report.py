"""The report's learning-signal check and claim rows, on hand-made scores."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from benchmark.analysis.report import learning_signal_frame


def test_the_signal_check_sets_the_methods_spread_against_seed_noise():
    # Two methods x two seeds on one family; one setting each, so a run's score is its only row.
    runs = pd.DataFrame({"method": ["catal", "catal", "focal", "focal"], "family": "hopper-params",
                         "setting": "id", "seed": [0, 1, 0, 1], "score": [110.0, 130.0, 50.0, 54.0]})
    frame = learning_signal_frame(runs, {"hopper-params": 12.0}, {"hopper-params": 80.0}, {"hopper-params": 10.0},
                                  ["hopper-params"])
    row = frame.iloc[0]
    assert (row.random_train, row.data, row.random, row.methods_mean) == (12.0, 80.0, 10.0, 86.0)  # (120+52)/2
    assert (row.worst_method, row.worst, row.best_method, row.best) == ("focal", 52.0, "catal", 120.0)
    # seed std: catal sqrt(200) = 14.142, focal sqrt(8) = 2.828; median 8.485; spread 68 / 8.485 = 8.014
    assert row.seed_std == pytest.approx(8.4853, abs=1e-4)
    assert row.spread_over_noise == pytest.approx(8.0139, abs=1e-4)


def test_one_seed_has_no_noise_estimate():
    runs = pd.DataFrame({"method": ["catal", "focal"], "family": "ant-dir", "setting": "ood", "seed": [0, 0],
                         "score": [1.0, 2.0]})
    row = learning_signal_frame(runs, {}, {}, {}, ["ant-dir"]).iloc[0]
    assert math.isnan(row.seed_std) and math.isnan(row.spread_over_noise) and math.isnan(row.random)


def test_sign_agreement_counts_only_the_papers_claims():
    from benchmark.analysis.report import _sign_agreements

    claims = pd.DataFrame({"source": ["paper", "paper", "paper", "beyond", "paper"],
                           "difference": [3.0, -1.0, 2.0, 5.0, math.nan]})
    assert _sign_agreements(claims) == "2 of 3 claims"
