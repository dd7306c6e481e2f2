"""The inference stage on constructed cases: a code equal to the factors decodes, a constant code scores its floor
and its policy loses nothing when the codes are swapped; and the report's words follow the numbers: a code of the
one factor that pays carries the task, a used and paying code that no probe reads is flagged, every link gets a
three-way verdict with its interval."""

from __future__ import annotations

import io
import math

import numpy as np
import pandas as pd
import pytest
import torch
from tiny_data import TINY_COLLECT

from benchmark.analysis.factor_readout import PREDICTION_COLUMNS
from benchmark.analysis.inference import break_points, factor_weights, relative_columns
from benchmark.analysis.testability import TESTABILITY_COLUMNS
from benchmark.data.collect import collect
from benchmark.learning.config import BRACConfig, MetaTrainConfig
from benchmark.learning.registry import parse_method_config
from benchmark.pipeline.inference import SwappedCodes, derangement, measure_run, run_columns
from benchmark.pipeline.published_codes import (
    archive_arrays,
    archive_bytes,
    archive_runs,
    readout_of,
    run_arrays,
)
from benchmark.pipeline.runs import build_trainer, evaluate_run
from benchmark.tasks.config import SplitConfig
from benchmark.tasks.families import get_family
from benchmark.tasks.splits import build_family_tasks

TRAIN = MetaTrainConfig(pretrain_steps=4, behaviour_steps=4, meta_steps=8, meta_batch_tasks=3, context_size=8,
                        batch_per_task=8, eval_every=8, eval_episodes=1, checkpoint_every=8, log_every=4,
                        brac=BRACConfig(hidden_sizes=(16, 16)))


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    """Hopper with 10 training and 3 + 3 + 3 test tasks of tiny SAC data (one context per task): a linear read-out
    of 4 factors fitted on the training tasks needs more tasks than factors in every leave-one-task-out fold."""
    store = tmp_path_factory.mktemp("inference") / "store"
    tasks = build_family_tasks(get_family("hopper-params"),
                               SplitConfig(n_train=10, n_recombination=3, n_id=3, n_ood=3, probes={}), seed=0)
    collect(tasks, TINY_COLLECT, seed=0, store=store, log=lambda _: None)
    return tasks, store


def _measured(method, family, tmp_path):
    tasks, store = family
    trainer = build_trainer(method, parse_method_config(method), tasks, store, TRAIN, 0, 0, tmp_path / method,
                            ["id"])
    trainer.train()
    evaluate_run(trainer, tasks, store, log=lambda _: None)
    return measure_run(trainer, tasks, store)


def test_the_factors_decode_a_constant_code_scores_its_floor_and_only_the_oracle_is_centred(family, tmp_path):
    (oracle, oracle_rows), (blind, blind_rows) = (_measured(m, family, tmp_path) for m in ("oracle", "task-blind"))
    names = get_family("hopper-params").factor_names
    for name in names:
        # The oracle's code is the factors on the axis the probes read them (normalised, mass on a log scale):
        # a linear read-out fitted on the training tasks transfers to the 9 test tasks.
        assert oracle[f"r2_ridge_test_{name}"] == pytest.approx(1.0, abs=0.02)
        assert oracle[f"p_ridge_test_{name}"] < 0.2
        # A constant code predicts the training tasks' mean on every test task: exactly the floor.
        for probe in ("ridge", "kernel"):
            assert blind[f"r2_{probe}_test_{name}"] == pytest.approx(blind[f"floor_test_{name}"], abs=1e-9)
        assert math.isfinite(oracle[f"score_centred_{name}"]) and math.isnan(blind[f"score_centred_{name}"])
    assert blind["floor_train"] == pytest.approx(1 - (10 / 9) ** 2)
    # Every task's constant code swapped for another's, or for the mean, is the same code: nothing is lost.
    assert blind["score_own"] == pytest.approx(blind["score_deranged"]) == pytest.approx(blind["score_mean"])
    assert set(oracle) == set(run_columns(names))
    # The published per-task predictions give back every R² exactly, without the codes.
    predictions = pd.DataFrame(oracle_rows, columns=list(PREDICTION_COLUMNS))
    for probe, scope in (("ridge", "test"), ("kernel", "train")):
        for name in names:
            rows = predictions[(predictions["probe"] == probe) & (predictions["scope"] == scope)
                               & (predictions["target"] == name)]
            error = (rows["rows"] * (rows["truth"] - rows["mean"]) ** 2 + rows["ss"]).sum()
            spread = (rows["rows"] * (rows["truth"] - np.average(rows["truth"], weights=rows["rows"])) ** 2).sum()
            assert 1 - error / spread == pytest.approx(oracle[f"r2_{probe}_{scope}_{name}"], abs=1e-9)


def test_the_published_codes_give_back_the_read_out_without_the_run(family, tmp_path):
    tasks, store = family
    trainer = build_trainer("focal", parse_method_config("focal"), tasks, store, TRAIN, 0, 0, tmp_path / "focal",
                            ["id"])
    trainer.train()
    evaluate_run(trainer, tasks, store, log=lambda _: None)
    measured, predictions = measure_run(trainer, tasks, store)
    written = archive_bytes(archive_arrays(tasks, {("focal", 1): run_arrays(trainer, tasks, store)}))
    with np.load(io.BytesIO(written)) as archive:
        arrays = dict(archive)
    with np.load(trainer.run_dir / "codes.npz") as recorded:
        assert all(np.array_equal(arrays[f"focal.1.run.{name}"], recorded[name]) for name in recorded.files)
    assert archive_runs(arrays) == [("focal", 1)]
    # The seed in the key is only a name: the read-out's stream is the run's own evaluation seed, stored with it.
    readout, rows = readout_of(arrays, "hopper-params", "focal", 1)
    assert readout.keys() <= measured.keys() and len(readout) > 10
    assert all(readout[k] == measured[k] or (math.isnan(readout[k]) and math.isnan(measured[k])) for k in readout)
    assert rows == predictions


def test_the_derangement_gives_each_task_another_task_of_its_own_set(family):
    tasks, _ = family
    test = [t for t in tasks if t.set != "train"]
    donors = derangement(test)
    assert all(donors[i] != i and test[donors[i]].set == test[i].set for i in range(len(test)))
    assert sorted(donors) == list(range(len(test)))  # a permutation: every code is handed on once


def test_swapped_codes_change_only_what_the_policy_sees():
    class Encoder(torch.nn.Module):
        latent_dim = 2

        def policy_input(self, codes):
            return codes * 10

    inner = Encoder()
    swapped = SwappedCodes(inner, lambda codes: codes.flip(0))
    codes = torch.tensor([[1.0, 2.0], [3.0, 4.0]])
    assert torch.equal(swapped.policy_input(codes), torch.tensor([[30.0, 40.0], [10.0, 20.0]]))
    assert swapped.latent_dim == 2 and swapped.training is inner.training


FACTORS = ("velocity", "mass", "friction")


def _table(methods_rows, worth=(30.0, 0.0, 0.0)):
    """halfcheetah-vel rows: per method its (own, deranged) score per seed and its test R² per factor; the oracle
    loses ``worth[k]`` when entry k of its code is centred."""
    rows = []
    for method, scores, r2 in methods_rows:
        for seed, (own, deranged) in enumerate(scores):
            row = {"family": "halfcheetah-vel", "method": method, "seed": seed, "score_own": own,
                   "score_deranged": deranged, "score_mean": deranged, "floor_train": -0.138}
            for k, name in enumerate(FACTORS):
                row[f"score_centred_{name}"] = own - worth[k] + (seed - 1) * 0.5 if method == "oracle" else math.nan
                for probe in ("ridge", "kernel"):
                    row[f"r2_{probe}_test_{name}"] = r2[k] + 0.02 * (seed - 1)
            rows.append(row)
    return pd.DataFrame(rows)


def _cells(family, testable=("recombination", "id", "ood")):
    """``stats_testability.csv`` rows of ``family``: the named settings testable, the rest not."""
    return pd.DataFrame([(family, s, s in testable, "" if s in testable else "below the bar", 1.0, 1.0)
                         for s in ("recombination", "id", "ood")], columns=list(TESTABILITY_COLUMNS))


REFERENCES = [("task-blind", [(100.0, 100.0), (102.0, 102.0), (98.0, 98.0)], (-0.2, -0.2, -0.2)),
              ("oracle", [(130.0, 110.0), (132.0, 111.0), (128.0, 109.0)], (1.0, 1.0, 1.0))]
PAYS = [(125.0, 110.0), (127.0, 111.0), (126.0, 109.0)]
"""A learner's scores that use the code as much as the oracle's and gain about 13 seed std."""


def _sentence(learner_scores, learner_r2, testable=("recombination", "id", "ood"), worth=(30.0, 0.0, 0.0)):
    frame = _table([*REFERENCES, ("focal", learner_scores, learner_r2)], worth)
    return break_points(frame, ["focal"], _cells("halfcheetah-vel", testable))[0], frame


def test_a_code_of_the_one_factor_that_pays_carries_the_task_where_the_equal_mean_would_not():
    line, frame = _sentence(PAYS, (0.9, 0.0, 0.0))
    # An equal mean over the three factors would read 0.3, under the bar; weighted by what each factor is worth
    # to the oracle (velocity alone), it is 0.9 of the oracle's.
    assert "the chain holds" in line and "Decodability holds" in line
    relative = relative_columns(frame).set_index(["method", "seed"])
    assert relative.loc[("focal", 1), "decodability_kernel"] == pytest.approx(0.9)
    # The same code where mass holds the weight carries nothing of what pays.
    line = _sentence(PAYS, (0.9, 0.0, 0.0), worth=(0.0, 30.0, 0.0))[0]
    assert "Decodability breaks" in line


def test_a_used_and_paying_code_that_no_probe_reads_is_flagged_not_called_broken():
    line, _ = _sentence(PAYS, (0.05, 0.0, 0.0))
    assert "the probe misses what the policy uses" in line
    assert "usage holds" in line and "gain holds" in line


def test_every_link_is_judged_with_its_interval_and_none_stops_the_others():
    unused = [(101.0, 101.0), (99.0, 99.0), (100.0, 100.0)]
    line, _ = _sentence(unused, (0.9, 0.0, 0.0))
    assert "Decodability holds" in line and "usage breaks" in line and "gain breaks" in line
    assert "usage and gain break" in line
    # Seeds that straddle a bar leave the link open, with the interval printed.
    straddling = [(103.0, 103.0), (110.0, 110.0), (101.0, 101.0)]
    line, _ = _sentence(straddling, (0.9, 0.0, 0.0))
    assert "gain unresolved at these sizes: 2.3 [-1.7, 6.3] seed std" in line


def test_where_the_oracle_does_not_pay_there_is_no_decodability_verdict():
    line, _ = _sentence(PAYS, (0.9, 0.0, 0.0), worth=(0.0, 0.0, 0.0))
    assert "Decodability not judged (no factor clearly pays the oracle)" in line
    only_ood = _sentence(PAYS, (0.9, 0.0, 0.0), testable=("ood",))[0]
    assert "the chain holds" in only_ood and "only the OOD cell can test a claim" in only_ood
    none = _sentence(PAYS, (0.9, 0.0, 0.0), testable=())[0]
    assert "no test setting's cell can test a claim, so no method can show task inference here" in none


def test_the_weights_and_gains_are_in_the_references_seed_std():
    _, frame = _sentence(PAYS, (0.9, 0.0, 0.0))
    relative = relative_columns(frame).set_index(["method", "seed"])
    assert relative.loc[("focal", 0), "gain"] == pytest.approx((125.0 - 100.0) / 2.0)
    weights = factor_weights(frame, "halfcheetah-vel", 2.0)
    assert weights["velocity"][0] == pytest.approx(15.0) and weights["mass"][0] == pytest.approx(0.0)
    assert weights["velocity"][1] < 15.0 < weights["velocity"][2]
