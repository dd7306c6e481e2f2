"""The synthetic identifiability testbed: its generative model, and CATAL's mechanism trained end to end on it."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import torch
from repo_paths import REPO

from benchmark.pipeline.identifiability import family_rows, profile_training
from benchmark.testbed.instances import HELD_OUT_INSTANCES
from benchmark.testbed.mdp import SyntheticTestbed, SyntheticTestbedConfig
from benchmark.testbed.scoring import evaluate_encoder, factor_assignment, latent_spreads
from benchmark.testbed.table import TABLE_COLUMNS, identifiability_table
from benchmark.testbed.training import TestbedTraining, config_for_testbed, train_encoder

SMALL = TestbedTraining(steps=1000, hidden_sizes=(64, 64), log_every=0)
"""Small enough for about 20 s per training on one core; the curves in docs/protocol.md use 2000 steps."""


@pytest.fixture(scope="module")
def testbed() -> SyntheticTestbed:
    return SyntheticTestbed()


def test_each_factor_moves_only_its_own_output(testbed: SyntheticTestbed) -> None:
    obs, actions = torch.randn(50, testbed.obs_dim), torch.rand(50, testbed.action_dim) * 2 - 1
    base = torch.zeros(50, testbed.config.n_factors)
    next_obs, rewards = testbed.outcome(obs, actions, base)
    outputs = torch.cat([next_obs, rewards], dim=-1)
    for k in range(testbed.config.n_factors):
        moved = base.clone()
        moved[:, k] = 1.0
        changed = (torch.cat(testbed.outcome(obs, actions, moved), dim=-1) - outputs).abs()
        assert (changed[:, k] > 0.2).all(), "g is strictly monotone, hence invertible, in its own factor"
        assert torch.allclose(changed[:, [j for j in range(changed.shape[1]) if j != k]], torch.zeros(1))


def test_tasks_are_sparse_interventions_of_a_base_task() -> None:
    testbed = SyntheticTestbed(SyntheticTestbedConfig(max_changed_factors=2))
    changed = (testbed.factors != 0).sum(dim=1)
    assert testbed.n_tasks == 1 + 4 * 2 + 6 * 4 and int(changed.max()) == 2
    assert SyntheticTestbed(SyntheticTestbedConfig(max_changed_factors=None)).n_tasks == 81


def test_meta_batches_hold_distinct_tasks_when_the_method_asks(testbed: SyntheticTestbed) -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        batch = testbed.sample(rng, 16, 8, with_replacement=False)
        assert batch.task_index.unique().numel() == 16
        assert torch.equal(batch.rewards, batch.rewards)  # a TransitionBatch, validated on construction


def test_factor_assignment_recovers_a_permuted_scaled_code() -> None:
    factors = np.random.default_rng(1).normal(size=(200, 3))
    codes = np.stack([-2 * factors[:, 2], 0.5 * factors[:, 0], factors[:, 1] + 3], axis=1)
    assert factor_assignment(codes, factors).tolist() == [1, 2, 0]


def test_spreads_separate_task_and_transition_variation() -> None:
    task_part = torch.arange(5.0)[:, None, None].expand(5, 100, 1)
    noise = torch.randn(5, 100, 1, generator=torch.Generator().manual_seed(0))
    between, within = latent_spreads(torch.cat([task_part, 0.1 * noise], dim=-1))
    assert between[0] > 1.5 and within[0] == 0 and within[1] == pytest.approx(0.1, rel=0.2)


def test_pearl_is_refused_because_the_testbed_has_no_critic(testbed: SyntheticTestbed) -> None:
    with pytest.raises(ValueError, match="critic"):
        train_encoder("pearl", testbed, seed=0, training=SMALL)


@pytest.fixture(scope="module")
def catal_scores(testbed: SyntheticTestbed):
    return evaluate_encoder(train_encoder("catal", testbed, seed=0, training=SMALL), testbed)


def test_catal_indicator_tracks_changed_factors(catal_scores) -> None:
    """Measured at these sizes (seed 0, 1000 steps, the selected weights): AUROC 0.77, mean Î 0.88 changed
    against 0.68 unchanged (docs/decisions/0018-testbed-selection.md has the held-out figures: AUROC 0.75)."""
    assert catal_scores.indicator_auroc > 0.65
    assert catal_scores.indicator_changed > catal_scores.indicator_unchanged + 0.1


def test_catal_z_l_carries_the_task_not_the_transition(catal_scores) -> None:
    used = catal_scores.used_indicated_dims()
    assert len(used) >= 3, f"z_l collapsed: between-task spreads {catal_scores.between}"
    # Measured 1.62 at the selected weights (prior 0.3, no guard); 2.58 at the first ones (prior 0.6, guard
    # 0.3). Above 1, each used z_l dimension spreads more between tasks than within one.
    assert catal_scores.min_spread_ratio() > 1.3


def test_catal_disentangles_more_than_its_base_framework(testbed: SyntheticTestbed, catal_scores) -> None:
    """CATAL-ICR (no indicator, no consistency, no remapping): measured at these sizes, on the published
    instance, MIG 0.32, DCI-D 0.52 against CATAL's 0.36 and 0.93. (Held out, CATAL-ICR's MIG is CATAL's or
    above: docs/decisions/0018-testbed-selection.md; this checks the mechanism runs, not the paper's claim.)"""
    icr = evaluate_encoder(train_encoder("catal-icr", testbed, seed=0, training=SMALL), testbed)
    assert catal_scores.dci_d > icr.dci_d + 0.15
    assert catal_scores.mig > icr.mig + 0.03


def test_the_first_reading_collapses_z_l(testbed: SyntheticTestbed) -> None:
    """delta per pair of transitions, unnormalised and detached (the suite's first reading): Î sits at its
    prior and does not tell changed from unchanged factors, as was measured on HalfCheetah."""
    config = dataclasses.replace(config_for_testbed("catal", SMALL), indicator_delta="transition",
                                 indicator_scale="none", indicator_gradient=False)
    scores = evaluate_encoder(train_encoder("catal", testbed, seed=0, training=SMALL, config=config), testbed)
    assert abs(scores.indicator_changed - scores.indicator_unchanged) < 0.05  # measured 0.14 against 0.14
    assert scores.indicator_auroc < 0.65  # measured 0.61: the ranking of values that differ by 2e-4


def test_catal_icr_has_no_indicator_to_score(testbed: SyntheticTestbed) -> None:
    training = dataclasses.replace(SMALL, steps=50)
    scores = evaluate_encoder(train_encoder("catal-icr", testbed, seed=0, training=training), testbed)
    assert math.isnan(scores.indicator_auroc) and scores.indicated_dims == ()
    assert math.isfinite(scores.mig) and math.isfinite(scores.dci_d)


# ------------------------------------------------------------------------------ the pipeline's table


def test_pearl_gets_an_unscored_row_in_the_table(testbed: SyntheticTestbed) -> None:
    frame = identifiability_table(["pearl"], [0], dataclasses.replace(SMALL, steps=5),
                                  instances=HELD_OUT_INSTANCES[:1])
    assert list(frame.columns) == list(TABLE_COLUMNS) and len(frame) == 1
    row = frame.iloc[0]
    assert row["testbed"] == "synthetic/plain-200" and row["role"] == "held-out"
    assert row["method"] == "pearl" and "critic" in row["note"]
    assert math.isnan(row["mig"]) and math.isnan(row["indicator_auroc"])


@pytest.fixture(scope="module")
def tiny_probe_family(tmp_path_factory):
    """Hopper tasks with a 3-task mass probe, tiny real SAC data (a few seconds)."""
    from tiny_data import TINY_COLLECT

    from benchmark.data.collect import collect
    from benchmark.tasks.config import ProbeConfig, SplitConfig
    from benchmark.tasks.families import get_family
    from benchmark.tasks.splits import build_family_tasks

    store = tmp_path_factory.mktemp("store")
    probes = {"mass-scale": ProbeConfig(families=("all",), values={"mass": (0.5, 1.0, 1.5)})}
    tasks = build_family_tasks(get_family("hopper-params"),
                               SplitConfig(n_train=3, n_recombination=1, n_id=1, n_ood=1, probes=probes), seed=0)
    collect(tasks, TINY_COLLECT, seed=0, store=store, log=lambda _: None)
    return tasks, store


def test_family_rows_pretrain_on_the_family_and_score_its_probe_tasks(params, tiny_probe_family) -> None:
    tasks, store = tiny_probe_family
    profile = params.selected("smoke")
    profile = dataclasses.replace(profile, metatrain=dataclasses.replace(profile.metatrain, pretrain_steps=5,
                                                                         meta_batch_tasks=3, context_size=16))
    rows = family_rows("hopper-params", ["catal", "pearl"], tasks, store, profile, "smoke", "params.yaml", [0])
    catal_row, pearl_row = rows
    assert catal_row["testbed"] == "hopper-params" and catal_row["n_tasks"] == 3
    assert catal_row["factors"] == "mass"  # only the probe's varying factor is scored
    assert math.isfinite(catal_row["mig"]) and math.isfinite(catal_row["indicator_changed"])
    # every pair of the probe differs in mass: one class of labels, so no AUROC (NaN), as documented
    assert math.isnan(catal_row["indicator_auroc"]) and math.isnan(catal_row["indicator_unchanged"])
    assert len(catal_row["between_spread"].split()) == 8
    assert pearl_row["note"] and math.isnan(pearl_row["mig"])


def test_the_synthetic_testbed_keeps_its_own_size_unless_the_profile_sets_one() -> None:
    from benchmark.learning.config import MetaTrainConfig
    from benchmark.pipeline.config import ProfileConfig, load_params

    # Independent of the profile's pretraining length: the testbed is its own benchmark.
    assert profile_training(ProfileConfig(metatrain=MetaTrainConfig(pretrain_steps=500))).steps == 2000
    assert profile_training(ProfileConfig(identifiability_steps=20)).steps == 20
    params = load_params("params.yaml")
    assert {name: p.identifiability_steps for name, p in params.profiles.items()} == {
        "smoke": 20, "mini": 2000, "paper": 2000, "paper-shapes": 100}


def test_the_sweep_command_scores_each_variant_and_maps_every_latent_dimension_to_the_factors(tmp_path):
    """``testbed-sweep`` (docs/protocol.md, "CATAL's readings"), at 20 steps on a held-out instance."""
    out = tmp_path / "sweep.csv"
    result = subprocess.run([sys.executable, "-m", "benchmark", "testbed-sweep", "--seeds", "3", "--testbed-seeds",
                             "1", "--steps", "20", "--variant", '{"lambda_cons": 5}', "--variant", "{}",
                             "--factor-map", "--out", str(out)], capture_output=True, text=True, check=True, cwd=REPO)
    assert str(out) in result.stdout
    scores = pd.read_csv(out)
    assert list(scores["variant"]) == ['{"lambda_cons": 5}', "{}"]
    assert set(scores["testbed_seed"]) == {1} and set(scores["seed"]) == {3}
    assert scores[["indicator_auroc", "mig", "dci_d"]].notna().all().all()
    factor_map = pd.read_csv(tmp_path / "sweep-factor-map.csv")
    one = factor_map[factor_map["variant"] == "{}"]
    assert len(one) == 8 * 4  # every latent dimension x every factor
    assigned = one[one["assigned"]]
    assert sorted(assigned["factor"]) == ["theta0", "theta1", "theta2", "theta3"]  # one gated dimension each
    assert assigned["factor_indicator_auroc"].between(0, 1).all()
    assert one.loc[~one["assigned"], "factor_indicator_auroc"].isna().all()


def test_testbed_instances_share_the_design_but_not_the_draws():
    first, second = SyntheticTestbed(SyntheticTestbedConfig(seed=0)), SyntheticTestbed(SyntheticTestbedConfig(seed=1))
    assert torch.equal(first.factors, second.factors)
    assert not torch.equal(first.action_mixing, second.action_mixing)
    assert not torch.equal(first.train.next_obs, second.train.next_obs)


@pytest.mark.parametrize("argv,message", [
    (["--variant", '{"lambda_cons": -1}'], "lambda_cons"),
    (["--variant", '{"no_such_field": 1}'], "no_such_field"),
    (["--variant", "[1]"], "JSON object"),
    (["--seeds", "1,x"], "seeds"),
    (["--method", "nope"], "nope"),
])
def test_the_sweep_refuses_a_bad_variant_in_one_line_before_training(capsys, argv, message):
    from benchmark.cli import main

    assert main(["testbed-sweep", "--steps", "1", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1


def test_a_nan_score_is_refused_rather_than_written():
    """A scored row must carry finite code scores; only rows with a note (no encoder phase) are NaN."""
    from benchmark.common.errors import CatalBenchError
    from benchmark.pipeline.commands.testbed import check_scored_rows
    from benchmark.testbed.scoring import IdentifiabilityScores
    from benchmark.testbed.table import score_row, unscored_row

    finite = IdentifiabilityScores(math.nan, 0.4, 0.5, 0.6, 0.7, 0.1, (1.0,), (0.5,), (), math.nan, math.nan)
    nan_mig = dataclasses.replace(finite, mig=math.nan)
    # One varying factor: DCI disentanglement is undefined, and a 3-task probe leaves no informativeness.
    one_factor = dataclasses.replace(finite, dci_d=math.nan, dci_i=math.nan)
    ok = pd.DataFrame([score_row("focal", 0, finite, "hopper-params", n_tasks=3, factors=["mass"]),
                       score_row("csro", 0, one_factor, "hopper-params", n_tasks=3, factors=["mass"]),
                       unscored_row("pearl", 0, "hopper-params")], columns=list(TABLE_COLUMNS))
    check_scored_rows(ok)  # Î's AUROC is NaN for a method without an indicator, by design
    unvarying = pd.DataFrame([score_row("catal", 1, nan_mig, "hopper-params", n_tasks=1)], columns=list(TABLE_COLUMNS))
    with pytest.raises(CatalBenchError, match=r"catal seed 1 on hopper-params scored mig as NaN: no factor varies"):
        check_scored_rows(unvarying)
    two_factors = dataclasses.replace(finite, dci_d=math.nan)
    diverged = pd.DataFrame([score_row("focal", 2, two_factors, "synthetic/plain-200", "held-out", 33,
                                       ["theta0", "theta1"])],
                            columns=list(TABLE_COLUMNS))
    with pytest.raises(CatalBenchError, match=r"scored dci_d as NaN: its codes are not finite"):
        check_scored_rows(diverged)


def test_the_stage_writes_the_same_bytes_on_one_worker_and_on_two(tmp_path, monkeypatch) -> None:
    """The stage's rows are an executor's units, each seeding its own training: the file does not depend on how
    many workers ran them or which finished first."""
    from benchmark.cli import main

    monkeypatch.chdir(REPO)
    outs = {}
    for workers in (1, 2):
        outs[workers] = tmp_path / f"workers{workers}.csv"
        assert main(["identifiability", "--profile", "smoke", "--no-families", "--method", "focal", "--method",
                     "catal-icr", "--workers", str(workers), "--out", str(outs[workers])]) == 0
    frame = pd.read_csv(outs[1])
    assert set(frame[frame["role"] == "held-out"]["method"]) == {"focal", "catal-icr"}
    assert outs[1].read_bytes() == outs[2].read_bytes()
