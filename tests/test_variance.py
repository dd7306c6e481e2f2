"""The variance study: its split of a claim's variance recovers known components, its allocation spends the budget
where the variance is, and its runs resume without retraining."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from benchmark.analysis import variance as V

TRUTH = {"evaluation": 4.0, "seed": 9.0, "tasks": 16.0, "data": 25.0}
"""Variances put into CATAL's score (PEARL's is constant), so that they are the paired difference's."""


def _episodes(family: str, rng: np.random.Generator, seeds=(6, 6, 6), fresh_tasks: int = 8) -> pd.DataFrame:
    """One set's episodes of CATAL and PEARL, with the components of `TRUTH` in CATAL's: a data effect per
    version, a seed effect per run, an evaluation effect per draw, a task effect per fresh task shared by runs."""
    rows = []
    task_effect = rng.normal(0, np.sqrt(TRUTH["tasks"]), fresh_tasks)
    original = rng.normal(0, np.sqrt(TRUTH["data"]))
    for version, n_seeds in zip(("original", "bootstrap", "recollected"), seeds, strict=True):
        # The bootstrap keeps the original's draw: a stand-in that adds nothing.
        data = rng.normal(0, np.sqrt(TRUTH["data"])) if version == "recollected" else original
        for seed in range(n_seeds):
            run = rng.normal(0, np.sqrt(TRUTH["seed"]))
            for method in ("catal", "pearl"):
                base = 100.0 + (data + run if method == "catal" else 0.0)
                for evaluation in V.EVAL_DRAWS:
                    noise = rng.normal(0, np.sqrt(TRUTH["evaluation"])) if method == "catal" else 0.0
                    rows.append((family, version, method, seed, evaluation, "id", "t0", 0, base + noise))
                for step in (1, 2, 3):
                    rows.append((family, version, method, seed, f"curve-{step}", "id", "t0", 0, base))
                for t in range(fresh_tasks):
                    own = task_effect[t] + rng.normal(0, 1.0) if method == "catal" else 0.0
                    rows.append((family, version, method, seed, "fresh", "id", f"f{t}", 0, base + own))
    return pd.DataFrame(rows, columns=["family", "version", "method", "seed", "evaluation", "set", "task_id",
                                       "episode", "return"])


def test_the_split_recovers_known_components_on_average():
    rng = np.random.default_rng(0)
    episodes = pd.concat([_episodes(f"f{i}", rng) for i in range(150)], ignore_index=True)
    table, _ = V.components(episodes, contrasts=(("catal", "pearl"),))
    means = table.groupby("component")["variance"].mean()
    assert means["evaluation"] == pytest.approx(TRUTH["evaluation"], rel=0.1)
    assert means["seed"] == pytest.approx(TRUTH["seed"], rel=0.15)
    assert means["tasks"] == pytest.approx(TRUTH["tasks"], rel=0.15)
    assert means["data"] == pytest.approx(TRUTH["data"], rel=0.25)
    # The bootstrap version here is the original's draw: it adds no data variance.
    assert abs(means["bootstrap"]) < 0.15 * TRUTH["data"]
    one = table[table["family"] == "f0"].set_index("component")
    assert (one["low"] <= one["high"]).all()


def test_the_allocation_buys_the_lever_where_the_variance_is():
    study = V.Sizes(3, 4, 2, False)
    prices = V.linear_cost(seed=600.0, episode=5.0, task=10.0, fixed=400.0, study=study)
    budget = prices(study) * 1.5
    seeds_matter = {"evaluation": 1.0, "seed": 100.0, "tasks": 1.0, "data": 0.0, "bootstrap": 0.0}
    tasks_matter = {"evaluation": 1.0, "seed": 1.0, "tasks": 400.0, "data": 0.0, "bootstrap": 0.0}
    by_seeds, variance, cost = V.allocate(seeds_matter, prices, budget, study)
    assert by_seeds.seeds > study.seeds and cost <= budget
    assert variance < V.claim_variance(seeds_matter, study, study)
    by_tasks, _, _ = V.allocate(tasks_matter, prices, budget, study)
    assert by_tasks.tasks > study.tasks and by_tasks.seeds <= by_seeds.seeds
    # A data draw that a bootstrap stands in for averages over seeds when each seed carries its own.
    drawn = {"evaluation": 1.0, "seed": 1.0, "tasks": 1.0, "data": 50.0, "bootstrap": 50.0}
    assert V.allocate(drawn, prices, budget, study)[0].own_draw
    assert V.claim_variance(drawn, V.Sizes(6, 4, 2, True), study) < V.claim_variance(drawn, V.Sizes(6, 4, 2, False),
                                                                                      study)
    nothing = V.allocate(seeds_matter, prices, 1.0, study)
    assert nothing[0].seeds == 0
    # What decides claims is the paired test: more seeds lower the difference it detects through the t quantile
    # too, at t(0.95, S - 1) · sqrt(seed variance / S).
    import math

    from scipy import stats

    three = V.detectable_difference(seeds_matter, study, study)
    assert three == pytest.approx(stats.t.ppf(0.95, 2) * math.sqrt((100.0 + 1.0) / 3))
    by_test, detectable, _ = V.allocate(seeds_matter, prices, budget, study, objective="detectable")
    assert detectable < three and by_test.seeds >= by_seeds.seeds


@pytest.mark.slow(seconds=45)
def test_the_study_runs_every_evaluation_and_resumes_without_training_again(tmp_path, monkeypatch):
    import dataclasses

    from repo_paths import REPO

    from benchmark.pipeline.config import load_params
    from benchmark.studies import variance as study

    monkeypatch.setattr(study, "VERSIONS", {"original": 2, "bootstrap": 1, "recollected": 1})
    profile = load_params(REPO / "params.yaml").selected("smoke")
    profile = dataclasses.replace(profile, seed=3)
    episodes, cpu = study.variance_study("hopper-params", profile, ["task-blind", "oracle"], tmp_path,
                                         progress=lambda _: None)
    evaluations = set(episodes["evaluation"])
    assert {"final", "redraw-1", "redraw-2", "fresh"} <= evaluations and any(e.startswith("curve-") for e in evaluations)
    fresh = episodes[episodes["evaluation"] == "fresh"]
    assert fresh.groupby("set")["task_id"].nunique().eq(study.FRESH_TASKS_PER_SET).all()
    assert not set(fresh["task_id"]) & set(episodes.loc[episodes["evaluation"] == "final", "task_id"])
    # Methods of a seed share its evaluation draws; two seeds do not.
    redraw = episodes[episodes["evaluation"] == "redraw-1"].pivot_table(
        index=["version", "seed", "task_id", "episode"], columns="method", values="return")
    assert len(redraw) and redraw.notna().all().all()
    assert set(cpu["part"]) == {"store", "train", "redraws", "fresh"}
    again, again_cpu = study.variance_study("hopper-params", profile, ["task-blind", "oracle"], tmp_path,
                                            progress=lambda line: pytest.fail(f"trained again: {line}"))
    pd.testing.assert_frame_equal(again, episodes)
    pd.testing.assert_frame_equal(again_cpu, cpu)
    # On another machine, from the published files alone: nothing is trained and no store is built.
    import shutil

    shutil.rmtree(tmp_path / "hopper-params")
    elsewhere, elsewhere_cpu = study.variance_study(
        "hopper-params", profile, ["task-blind", "oracle"], tmp_path, published=(episodes, cpu),
        progress=lambda line: pytest.fail(f"worked again: {line}"))
    pd.testing.assert_frame_equal(elsewhere, episodes)
    pd.testing.assert_frame_equal(elsewhere_cpu, cpu)
    assert not (tmp_path / "hopper-params").exists()
