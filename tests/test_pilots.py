"""The reference-policy pilot: a command of the suite, resumable and deterministic, at a tiny size."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from benchmark.cli import main
from benchmark.studies.reference_pilot import candidate_family, fixed_policies_below_data, overrides_label
from benchmark.tasks.families import FAMILIES

TINY = ["--sac-steps", "250", "--updates-per-step", "1", "--meta-steps", "2", "--seeds", "2", "--trajectories", "1",
        "--behaviour-steps", "2", "--eval-episodes", "1"]


def test_the_pilot_writes_every_reference_and_resumes_to_the_same_file(tmp_path, capsys):
    assert main(["reference-pilot", "hopper-params", *TINY, "--out-dir", str(tmp_path)]) == 0
    out = tmp_path / ("hopper-params-default-sac_steps=250-updates_per_step=1-meta_steps=2-seeds=2-trajectories=1-"
                      "behaviour_steps=2-eval_episodes=1.csv")
    assert str(out) in capsys.readouterr().out
    frame = pd.read_csv(out, keep_default_na=False, na_values=["nan"])
    fixed = ["data", "random", "zero-action"]
    assert list(frame["policy"]) == [*fixed, *(p for p in fixed for _ in range(8)),
                                     "task-blind", "task-blind", "oracle", "oracle"]
    train_ids = list(frame["tasks"][3:11])
    assert list(frame["tasks"]) == ["train"] * 3 + train_ids * 3 + ["test"] * 4
    assert len(set(train_ids)) == 8 and all(i.startswith("hopper-params/train/") for i in train_ids)
    assert all(math.isfinite(v) for v in frame["return"])
    # One kept trajectory per task: the data has no spread; two rollouts of a fixed policy do.
    assert frame["episode_std"][3:11].isna().all() and frame["episode_std"][11:27].notna().all()
    assert list(frame["episodes"][3:27]) == [1] * 8 + [2] * 16
    counts = fixed_policies_below_data(frame)
    assert set(counts) == {"random", "zero-action"} and all(n == 8 for _, n in counts.values())
    first = out.read_bytes()
    # A second call finds the store and the trained runs in work/ and only re-evaluates them.
    assert main(["reference-pilot", "hopper-params", *TINY, "--out-dir", str(tmp_path)]) == 0
    assert out.read_bytes() == first


def test_a_candidate_protocol_changes_the_family_only_inside_the_pilot():
    before = FAMILIES["hopper-params"]
    with candidate_family("hopper-params", {"healthy_reward": 0.5}) as spec:
        assert FAMILIES["hopper-params"] is spec and spec.env_kwargs["healthy_reward"] == 0.5
    assert FAMILIES["hopper-params"] is before
    assert overrides_label({"b": False, "a": 0}) == "a=0-b=false" and overrides_label({}) == "default"


@pytest.mark.parametrize("argv,message", [
    (["hopper-params", "--env-kwargs", "healthy_reward"], "--env-kwargs: each item is KEY=VALUE"),
    (["hopper-params", "--seeds", "1"], "--seeds: at least 2"),
    (["hopper-params", "--meta-steps", "0"], "meta_steps must be at least 1"),
    (["no-such-family"], "invalid choice"),
])
def test_bad_pilot_arguments_are_refused_in_one_line(capsys, argv, message):
    assert main(["reference-pilot", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1


def test_a_fixed_policy_counts_as_beaten_only_by_twice_the_noise_of_the_difference():
    def rows(policy, means, std, n):
        return [{"policy": policy, "tasks": f"t{i}", "return": m, "episode_std": std, "episodes": n}
                for i, m in enumerate(means)]
    frame = pd.DataFrame(rows("data", [100.0, 100.0, 100.0], 10.0, 10) + rows("random", [0.0, 95.0, 92.0], 4.0, 2)
                         + rows("zero-action", [0.0, 0.0, 0.0], 0.0, 2))
    # Noise of the difference: sqrt(100 / 10 + 16 / 2) = 4.24, so a lead of 8.5 or more counts.
    assert fixed_policies_below_data(frame) == {"random": (1, 3), "zero-action": (3, 3)}


def test_a_pilot_at_other_sizes_gets_its_own_file_and_work_directory():
    from benchmark.studies.reference_pilot import PilotSizes, sizes_label

    assert sizes_label(PilotSizes()) == ""
    assert sizes_label(PilotSizes(sac_steps=12000, meta_steps=2500)) == "sac_steps=12000-meta_steps=2500"


def test_the_paper_pilots_learning_curve_reads_the_episodes_that_end_in_each_window():
    from benchmark.studies.paper_pilot import learning_curve

    # Three episodes of 4, 3 and 3 steps, rewards 1 / 2 / 3 per step; the last one cut by the budget.
    rewards = np.array([1, 1, 1, 1, 2, 2, 2, 3, 3, 3], dtype=np.float32)
    truncated = np.zeros(10, bool)
    truncated[[3, 6]] = True
    rows = learning_curve({"rewards": rewards, "terminated": np.zeros(10, bool), "truncated": truncated},
                          window=5, target_speed=True)
    assert rows[0] == {"env_steps": 5, "episodes": 1, "mean_return": 4.0, "target_speed": 1.0}
    assert rows[1] == {"env_steps": 10, "episodes": 1, "mean_return": 6.0, "target_speed": 2.0}


def test_where_a_paper_pilot_curve_ends_is_the_mean_of_its_last_windows():
    from benchmark.studies.paper_pilot import COLUMNS, final_points

    rows = pd.DataFrame([("ant-dir", "a/0", "direction 0", "shared", 1000 * (i + 1), 1, float(i), i / 10)
                         for i in range(6)], columns=list(COLUMNS))
    ends = final_points(rows, windows=4)
    assert len(ends) == 1 and ends.loc[0, "env_steps"] == 6000
    assert ends.loc[0, "mean_return"] == pytest.approx((2 + 3 + 4 + 5) / 4)
    assert ends.loc[0, "target_speed"] == pytest.approx(0.35)


def test_the_paper_pilot_collects_its_five_tasks_both_ways_and_resumes(tmp_path):
    from benchmark.analysis.figures.paper_pilot import figure_paper_pilot
    from benchmark.data.config import SACConfig
    from benchmark.studies.paper_pilot import COLLECTORS, paper_pilot, pilot_tasks

    tasks = pilot_tasks()
    assert [t.family for t, _ in tasks] == ["ant-dir", "ant-dir", "walker-params", "walker-params", "halfcheetah-vel"]
    assert [t.factors["direction"] for t, _ in tasks[:2]] == pytest.approx([0.0, np.pi])
    low, high = tasks[2][0].factors, tasks[3][0].factors
    assert all(low[name] < high[name] for name in low)
    config = SACConfig(hidden_sizes=(16, 16), batch_size=16)
    rows = paper_pilot(tmp_path, config, steps=450, warmup=400, window=200, progress=lambda _: None)
    assert set(rows["collector"]) == set(COLLECTORS) and rows["task_id"].nunique() == 5
    assert len(rows) == 5 * len(COLLECTORS) * 2  # two whole windows of 200 steps
    ant = rows[rows["family"] == "ant-dir"]
    assert ant["target_speed"].notna().all() and rows[rows["family"] != "ant-dir"]["target_speed"].isna().all()
    again = paper_pilot(tmp_path, config, steps=450, warmup=400, window=200,
                        progress=lambda line: pytest.fail(f"retrained: {line}"))
    pd.testing.assert_frame_equal(rows, again)
    assert all(p.stat().st_size > 0 for p in figure_paper_pilot(rows, tmp_path))


def test_the_paper_pilots_units_give_the_same_bytes_on_two_workers_as_in_one_process(tmp_path):
    from benchmark.analysis.csv_format import frame_csv
    from benchmark.common.executors import LocalExecutor
    from benchmark.data.config import SACConfig
    from benchmark.studies.paper_pilot import paper_pilot

    config = SACConfig(hidden_sizes=(16, 16), batch_size=16)
    sizes = {"steps": 250, "warmup": 200, "window": 100, "progress": lambda _: None}
    alone = paper_pilot(tmp_path / "alone", config, **sizes)
    pooled = paper_pilot(tmp_path / "pooled", config, executor=LocalExecutor(2), **sizes)
    assert frame_csv(pooled) == frame_csv(alone)
    for unit in sorted((tmp_path / "alone").iterdir()):
        assert (tmp_path / "pooled" / unit.name).read_bytes() == unit.read_bytes()


def test_the_paper_pilot_refuses_a_budget_inside_the_warm_up(capsys):
    assert main(["paper-pilot", "--steps", "100"]) == 2
    assert "--steps: must exceed the paper profile's 5000 warm-up steps (got 100)" in capsys.readouterr().err
