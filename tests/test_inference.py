"""The inference stage on constructed cases: a code equal to the factors decodes, a constant code decodes nothing
and its policy loses nothing when the codes are swapped; and the report's words follow the numbers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch
from tiny_data import TINY_COLLECT

from benchmark.analysis.inference import break_points, relative_columns
from benchmark.analysis.testability import TESTABILITY_COLUMNS
from benchmark.data.collect import collect
from benchmark.learning.config import BRACConfig, MetaTrainConfig
from benchmark.learning.registry import parse_method_config
from benchmark.pipeline.inference import SwappedCodes, derangement, measure_run
from benchmark.pipeline.runs import build_trainer, evaluate_run
from benchmark.tasks.config import SplitConfig
from benchmark.tasks.families import get_family
from benchmark.tasks.splits import build_family_tasks

TRAIN = MetaTrainConfig(pretrain_steps=4, behaviour_steps=4, meta_steps=8, meta_batch_tasks=3, context_size=8,
                        batch_per_task=8, eval_every=8, eval_episodes=1, checkpoint_every=8, log_every=4,
                        brac=BRACConfig(hidden_sizes=(16, 16)))


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    """Hopper with 4 training and 3 + 3 + 3 test tasks of tiny SAC data (one context per task)."""
    store = tmp_path_factory.mktemp("inference") / "store"
    tasks = build_family_tasks(get_family("hopper-params"),
                               SplitConfig(n_train=4, n_recombination=3, n_id=3, n_ood=3, probes={}), seed=0)
    collect(tasks, TINY_COLLECT, seed=0, store=store, log=lambda _: None)
    return tasks, store


def _measured(method, family, tmp_path):
    tasks, store = family
    trainer = build_trainer(method, parse_method_config(method), tasks, store, TRAIN, 0, 0, tmp_path / method,
                            ["id"])
    trainer.train()
    evaluate_run(trainer, tasks, store, log=lambda _: None)
    return measure_run(trainer, tasks, store)


def test_the_factors_decode_and_a_constant_code_decodes_nothing_and_is_not_used(family, tmp_path):
    oracle, blind = _measured("oracle", family, tmp_path), _measured("task-blind", family, tmp_path)
    # The oracle's code is the factors on the axis the probes read them (normalised, mass on a log scale).
    assert oracle["r2_ridge_test_mean"] == pytest.approx(1.0, abs=0.02)
    assert blind["r2_ridge_test_mean"] <= 0.0 and blind["r2_knn_test_mean"] <= 0.0
    # With one context per task, 5 neighbours average over 5 of the 8 other tasks: a weak read-out, above none.
    assert oracle["r2_knn_test_mean"] > blind["r2_knn_test_mean"]
    # Every task's constant code swapped for another's, or for the mean, is the same code: nothing is lost.
    assert blind["score_own"] == pytest.approx(blind["score_deranged"]) == pytest.approx(blind["score_mean"])
    assert all(math.isfinite(v) for v in oracle.values())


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


def _table(methods_rows):
    rows = []
    for method, scores, r2 in methods_rows:
        for seed, (own, deranged) in enumerate(scores):
            rows.append({"family": "hopper-params", "method": method, "seed": seed, "score_own": own,
                         "score_deranged": deranged, "score_mean": deranged, "r2_ridge_test_mean": r2,
                         "r2_knn_test_mean": r2, "r2_ridge_train_mean": r2, "r2_knn_train_mean": r2})
    return pd.DataFrame(rows)


def _cells(family, testable=("recombination", "id", "ood")):
    """``stats_testability.csv`` rows of ``family``: the named settings testable, the rest not."""
    return pd.DataFrame([(family, s, s in testable, "" if s in testable else "below the bar", 1.0, 1.0)
                         for s in ("recombination", "id", "ood")], columns=list(TESTABILITY_COLUMNS))


def test_the_words_name_the_link_that_breaks():
    references = [("task-blind", [(100.0, 100.0), (102.0, 102.0), (98.0, 98.0)], -0.1),
                  ("oracle", [(130.0, 110.0), (132.0, 111.0), (128.0, 109.0)], 0.9)]
    family = _table(references)["family"].iloc[0]
    every = _cells(family)
    carried_unused = _table([*references, ("focal", [(101.0, 101.0), (99.0, 99.0), (100.0, 100.0)], 0.8)])
    line = break_points(carried_unused, ["focal"], every)[0]
    assert "the codes carry the task but the policies barely use them" in line
    assert "every test setting's cell can test a claim" in line
    not_carried = _table([*references, ("focal", [(101.0, 101.0), (99.0, 99.0), (100.0, 100.0)], 0.1)])
    assert "the codes do not carry the task" in break_points(not_carried, ["focal"], every)[0]
    holds = _table([*references, ("focal", [(125.0, 105.0), (127.0, 106.0), (126.0, 104.0)], 0.8)])
    assert "the chain holds" in break_points(holds, ["focal"], every)[0]
    # The one testability rule decides, not this table's own gains: the same runs read differently by the cells.
    only_ood = break_points(holds, ["focal"], _cells(family, ("ood",)))[0]
    assert "the chain holds" in only_ood and "only the OOD cell can test a claim" in only_ood
    none = break_points(holds, ["focal"], _cells(family, ()))[0]
    assert "no test setting's cell can test a claim, so no method can show task inference here" in none
    relative = relative_columns(holds).set_index(["method", "seed"])
    # Gains in the references' pooled seed std (2 here), decodability over the oracle's.
    assert relative.loc[("focal", 0), "gain"] == pytest.approx((125.0 - 100.0) / 2.0)
    assert relative.loc[("focal", 0), "r2_ridge_test_mean_vs_oracle"] == pytest.approx(0.8 / 0.9)
    assert np.isfinite(relative["usage_deranged"]).all()
