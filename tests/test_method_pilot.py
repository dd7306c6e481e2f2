"""The method pilots: arms trained and scored on a pilot store, and an encoder probed along a long run."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
import torch
from tiny_data import TINY_COLLECT

from benchmark.cli import main
from benchmark.pipeline.config import ProfileConfig
from benchmark.pipeline.runs import build_trainer
from benchmark.studies import method_pilot
from benchmark.studies.commands.pilots import METHOD_PILOT_STUDIES
from benchmark.tasks.config import SplitConfig


@pytest.fixture
def tiny_profile(params) -> ProfileConfig:
    """The smoke profile's training sizes on 4 training and 1 + 1 + 1 test tasks of tiny SAC data."""
    smoke = params.selected("smoke")
    return dataclasses.replace(smoke, splits=SplitConfig(n_train=4, n_recombination=1, n_id=1, n_ood=1, probes={}),
                               collect=TINY_COLLECT)


def test_the_command_names_every_study_of_the_module():
    assert METHOD_PILOT_STUDIES == method_pilot.STUDY_NAMES


def test_a_probe_draws_nothing_so_a_probed_run_ends_where_the_plain_run_does(tmp_path, tiny_profile):
    profile = method_pilot.pilot_profile(tiny_profile)
    tasks = method_pilot.pilot_tasks("hopper-params", profile)
    store, _ = method_pilot.pilot_store("hopper-params", profile, "shared", tmp_path, tasks, progress=lambda _: None)
    train = [t for t in tasks if t.set == "train"]
    config = method_pilot.pilot_method_config("hopper-params", profile, "catal", {})
    trainers = [build_trainer("catal", config, tasks, store, profile.metatrain, 0, 0, tmp_path / name,
                              profile.curve_sets) for name in ("probed", "plain")]
    probed, plain = trainers
    scores = []
    probed.train(on_iteration=lambda _: scores.append(method_pilot.policy_code_decodability(
        probed.encoder, probed.train_data, train, profile.metatrain.context_size)))
    plain.train()
    assert len(scores) == probed.total_iterations and all(math.isfinite(s) for s in scores)
    for name in ("encoder", "brac"):
        ours, theirs = probed.state()[name], plain.state()[name]
        assert ours.keys() == theirs.keys()
        assert all(torch.equal(ours[k], theirs[k]) for k in ours)


def test_encoder_convergence_probes_each_budget_multiple_and_keeps_its_units(tmp_path, tiny_profile, monkeypatch):
    frame = method_pilot.encoder_convergence("hopper-params", tiny_profile, 1, tmp_path, methods=("focal", "pearl"),
                                             progress=lambda _: None)
    budget = {"encoder": tiny_profile.metatrain.pretrain_steps, "meta": tiny_profile.metatrain.meta_steps}
    # FOCAL's encoder is frozen after pretraining: probed there only. PEARL's trains through the critic.
    assert set(frame[frame["method"] == "focal"]["phase"]) == {"encoder"}
    assert set(frame[frame["method"] == "pearl"]["phase"]) == {"meta"}
    for (method, phase), group in frame.groupby(["method", "phase"]):
        multiples = method_pilot.ENCODER_PROBES if phase == "encoder" else method_pilot.META_PROBES
        assert sorted(set(group["budget_multiple"])) == sorted(multiples)
        assert set(group["step"]) == {round(budget[phase] * m) for m in multiples}
        for step, at in group.groupby("step"):
            quantities = set(at["quantity"])
            assert {"decodability_train", "decodability_test"} <= quantities
            assert any(q.startswith("loss:") for q in quantities) == (step > 0)
    assert frame["value"].map(math.isfinite).all()
    summary = method_pilot.summarise_convergence(frame)
    assert list(summary[["method", "phase"]].itertuples(index=False, name=None)) == [("focal", "encoder"),
                                                                                     ("pearl", "meta")]
    assert "loss:critic fall done at 1" in summary and "loss:representation/total at 1" in summary
    # A second call reads the finished units back instead of training.
    monkeypatch.setattr(method_pilot, "build_trainer", lambda *a, **k: pytest.fail("a finished unit was retrained"))
    again = method_pilot.encoder_convergence("hopper-params", tiny_profile, 1, tmp_path, methods=("focal", "pearl"),
                                             progress=lambda _: None)
    pd.testing.assert_frame_equal(again, frame)


def test_the_gain_over_task_blind_is_in_units_of_the_noise_of_the_difference():
    rows = [("shared", "task-blind", "task-blind", 1.0, s) for s in (0.0, 2.0)]
    rows += [("shared", "a", "a", 1.0, s) for s in (4.0, 6.0)]
    rows += [("per-task", "task-blind", "task-blind", 1.0, s) for s in (10.0, 10.0, 13.0)]
    rows += [("per-task", "a", "a", 1.0, s) for s in (10.0, 13.0, 13.0)]
    frame = pd.DataFrame([{"collector": c, "arm": a, "method": m, "reward_scale": r, "score": s,
                           "decodability_test": 0.5, "decodability_train": 0.7, "data_return": 1.0}
                          for c, a, m, r, s in rows])
    summary = method_pilot.summarise_arms(frame).set_index(["collector", "arm"])
    assert summary.loc[("shared", "a"), "gain_over_blind_in_noise"] == pytest.approx(4.0 / math.sqrt(2 / 2 + 2 / 2))
    assert summary.loc[("per-task", "a"), "gain_over_blind_in_noise"] == pytest.approx(1.0 / math.sqrt(3 / 3 + 3 / 3))
    assert summary.loc[("shared", "task-blind"), "gain_over_blind_in_noise"] == 0.0


def test_the_command_writes_each_arm_and_a_summary_and_rewrites_the_same_bytes(tmp_path, monkeypatch, capsys):
    arms = (method_pilot.Arm("task-blind", "task-blind", "shared"), method_pilot.Arm("oracle", "oracle", "shared"),
            method_pilot.Arm("task-blind", "task-blind", "per-task"))
    monkeypatch.setitem(method_pilot.STUDIES, "collector-channel", arms)
    argv = ["method-pilot", "collector-channel", "hopper-params", "--profile", "smoke", "--seeds", "2",
            "--out-dir", str(tmp_path)]
    assert main(argv) == 0
    out = tmp_path / "collector-channel-hopper-params-smoke.csv"
    assert str(out) in capsys.readouterr().out
    frame = pd.read_csv(out)
    assert list(frame.columns) == list(method_pilot.ARM_COLUMNS)
    assert list(zip(frame["collector"], frame["arm"], frame["seed"], strict=True)) == [
        ("shared", "task-blind", 0), ("shared", "task-blind", 1), ("shared", "oracle", 0), ("shared", "oracle", 1),
        ("per-task", "task-blind", 0), ("per-task", "task-blind", 1)]
    assert frame[["score", "decodability_test", "decodability_train", "data_return"]].map(np.isfinite).all().all()
    # The oracle's code is the task's factors: a linear read-out recovers them on unseen tasks.
    assert (frame[frame["arm"] == "oracle"]["decodability_test"] > 0.5).all()
    summary = pd.read_csv(tmp_path / "collector-channel-hopper-params-smoke-summary.csv")
    assert list(summary["arm"]) == ["task-blind", "oracle", "task-blind"]
    first = out.read_bytes()
    assert main(argv) == 0
    assert out.read_bytes() == first


def test_the_budget_study_measures_each_point_and_shares_the_profiles_own_point(tmp_path, tiny_profile,
                                                                                 monkeypatch, capsys):
    from benchmark.analysis.figures.budget import figure_budget
    from benchmark.studies import budget as budget_study
    from benchmark.studies.commands.budget import BUDGET_RESOURCES

    assert BUDGET_RESOURCES == tuple(budget_study.RESOURCES)
    monkeypatch.setitem(budget_study.RESOURCES, "meta_steps", ("metatrain.meta_steps", (40, 80)))
    monkeypatch.setitem(budget_study.RESOURCES, "context_size", ("metatrain.context_size", (32,)))
    heard = []
    points, runs = budget_study.budget_study("hopper-params", tiny_profile, ["meta_steps", "context_size"],
                                             ["focal", "task-blind", "oracle"], tmp_path, progress=lambda _: None,
                                             on_point=lambda row, frame: heard.append((row, frame)))
    assert [len(row) for row, _ in heard] == [1, 1, 1] and [len(frame) for _, frame in heard] == [3, 3, 3]
    assert list(points.columns) == list(budget_study.POINT_COLUMNS)
    assert list(zip(points["resource"], points["value"], strict=True)) == [
        ("meta_steps", 40), ("meta_steps", 80), ("context_size", 32)]
    # meta_steps 40 and context_size 32 are both the profile's own point: one set of runs, the same numbers.
    own = points[points["value"].isin([40, 32])].drop(columns=["resource", "value"]).reset_index(drop=True)
    pd.testing.assert_series_equal(own.iloc[0], own.iloc[1], check_names=False)
    assert (points["core_minutes"] > 0).all() and points["reference_gap"].map(math.isfinite).all()
    assert len(runs) == 3 * 3  # points x methods, one seed (the smoke profile's)
    assert len(list((tmp_path / "runs" / "hopper-params").iterdir())) == 2  # two distinct points trained
    assert all(p.stat().st_size > 0 for p in figure_budget(points, tmp_path))
    # The study measures against the references: without them the command refuses in one line.
    assert main(["budget-study", "hopper-params", "--method", "focal", "--out-dir", str(tmp_path)]) == 2
    assert "include task-blind" in capsys.readouterr().err
    # An unknown method is refused before any collection starts (it once began a mini-size collection).
    assert main(["budget-study", "hopper-params", "--method", "nope", "--method", "task-blind", "--method",
                 "oracle", "--out-dir", str(tmp_path / "unknown")]) == 2
    assert "--method: unknown method (got 'nope')" in capsys.readouterr().err
    assert not (tmp_path / "unknown").exists()


def test_budget_points_accumulate_in_one_file_point_by_point(tmp_path):
    """Points finished one by one, and resources studied by separate invocations, merge into budget.csv: a
    point studied again replaces its row, the others stay, in the study's resource order."""
    from benchmark.studies.commands.budget import _merged

    def rows(*points):
        return pd.DataFrame([{"family": "hopper-params", "resource": r, "value": v, "gain": g} for r, v, g in points])

    path = tmp_path / "budget.csv"
    rows(("meta_steps", 2500, 0.1), ("meta_steps", 5000, 0.2), ("n_train", 8, 0.3)).to_csv(path, index=False)
    merged = _merged(path, rows(("meta_steps", 5000, 0.9), ("n_train", 16, 0.4)))
    assert list(merged.itertuples(index=False, name=None)) == [
        ("hopper-params", "n_train", 8, 0.3), ("hopper-params", "n_train", 16, 0.4),
        ("hopper-params", "meta_steps", 2500, 0.1), ("hopper-params", "meta_steps", 5000, 0.9)]
    assert _merged(tmp_path / "absent.csv", rows(("n_train", 8, 0.3))).shape == (1, 4)
