"""The paper profile's shapes, through the whole pipeline: a change that breaks them fails here, not weeks into a
GPU run.

`make paper-shapes` runs the ``paper-shapes`` profile (params.yaml: ``paper`` with its step counts cut) on the whole
grid. This is its reduced version, within the test budget: one family, one method of each kind (an encoder trained
through the critic, a pretrained encoder: CATAL, a reference policy), one seed (paper: 5), SAC cut to 10
updates per task and the synthetic testbed to 10 steps. What it keeps is what can break at the paper's
size: 20 training tasks, of which meta-batches of 16 tasks x 64 transitions are drawn, and the probe set; 200
trajectories per task; 2 x 256 networks; 3 evaluation episodes per task. The family is walker, whose random-policy
episodes end when it falls, after 20 steps on average: 200 trajectories then cost up to about 7k environment
steps per task (at 5k, the slowest of an earlier draw's 47 tasks had completed 143 episodes; 8k leaves a
margin), where the 200-step families need 40k (docs/performance.md, "The paper profile at its shapes").

What it cuts, because no array is shaped by it: each test set holds 2 tasks (paper: 20; smoke's hold 2 too), and
a run evaluates its learning curve once, at its last step. Simulating the test tasks' episodes was most of the
test's time: their collection, the curve's and the final evaluations, and the inference stage's usage evaluations.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import torch
from dvc_project import dvc, make_project

from benchmark.data.store import load_task_dataset, read_store_manifest
from benchmark.tasks.manifest import TEST_SETS, read_manifest

pytestmark = pytest.mark.slow(seconds=170)

PROFILE = "paper-shapes"
FAMILY = "walker-params"
METHODS = ["pearl", "catal", "oracle"]
TEST_TASKS_PER_SET = 2


def reduced(params: dict) -> None:
    params["profile"] = PROFILE
    params["families"] = [FAMILY]
    params["methods"] = METHODS
    profile = params["profiles"][PROFILE]
    profile["seeds"] = 1
    profile["identifiability_steps"] = 10
    profile["collect"].update(sac_steps=8010, warmup_steps=8000)
    profile["splits"].update({f"n_{name}": TEST_TASKS_PER_SET for name in TEST_SETS})
    profile["metatrain"]["eval_every"] = profile["metatrain"]["meta_steps"]


def test_the_paper_profile_runs_at_its_shapes_through_the_report(tmp_path):
    project = make_project(tmp_path, reduced)
    dvc(project, "repro")
    results = project / "results" / PROFILE

    tasks = read_manifest(results / "tasks" / f"{FAMILY}.csv")
    counts = {name: sum(t.set == name for t in tasks) for name in ("train", "recombination", "id", "ood")}
    assert counts == {"train": 20, **dict.fromkeys(TEST_SETS, TEST_TASKS_PER_SET)}
    assert sum(t.set == "probe-mass-scale" for t in tasks) == 3

    store = results / "datasets" / FAMILY
    assert sorted(read_store_manifest(store)["tasks"]) == sorted(t.task_id for t in tasks)
    for task in tasks:  # every task's data: 200 whole trajectories, each ending where its episode ended
        data = load_task_dataset(store, task)
        bounds = data.episode_bounds()
        assert len(bounds) == 200
        assert all(0 < stop - start <= 200 for start, stop in bounds)

    for method in METHODS:
        run = results / "runs" / FAMILY / method / "seed0"
        identity = json.loads((run / "run.json").read_text())["identity"]["metatrain"]
        assert (identity["meta_batch_tasks"], identity["batch_per_task"], identity["context_size"]) == (16, 64, 64)
        brac = torch.load(run / "checkpoint.pt", weights_only=False)["brac"]
        widths = {v.shape[0] for k, v in brac.items() if k.startswith("actor.net.") and k.endswith("bias")}
        assert 256 in widths, widths

    scores = pd.read_csv(results / "scores.csv")
    # The test tasks and 3 probe tasks, 3 episodes each, for every method and seed.
    test_tasks = len(TEST_SETS) * TEST_TASKS_PER_SET
    assert len(scores) == len(METHODS) * (test_tasks + 3) * 3 and np.isfinite(scores["return"]).all()
    report = (results / "REPORT.md").read_text()
    assert f"# Replication report: profile `{PROFILE}`" in report and "## Where task inference breaks" in report
    assert (project / "paper_figures" / PROFILE / "fig5.png").stat().st_size > 0
