"""The testbed as a distribution: its design variables, the tuning / held-out split, the selection procedure
that gives every method the same budget, and the code-difference AUROC that Î is compared with."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest
import torch

from benchmark.common.errors import CatalBenchError
from benchmark.pipeline.selection_files import read_selection
from benchmark.studies.testbed_selection import run_selection, write_selection
from benchmark.testbed.instances import (
    DESIGNS,
    HELD_OUT_INSTANCES,
    TUNING_INSTANCES,
    TUNING_SEEDS,
    instance_named,
)
from benchmark.testbed.mdp import SyntheticTestbed, SyntheticTestbedConfig
from benchmark.testbed.scoring import code_difference_auroc
from benchmark.testbed.selection import SPACES, TRIALS, choose, trial_label, trials
from benchmark.testbed.table import TABLE_COLUMNS
from benchmark.testbed.training import TestbedTraining, config_for_testbed

TINY = TestbedTraining(steps=2, log_every=0)


# ------------------------------------------------------------------------------ the design's variables


def test_a_rotated_instance_mixes_every_output_and_stays_invertible() -> None:
    testbed = SyntheticTestbed(SyntheticTestbedConfig(output_mixing="rotation"))
    q = testbed.output_rotation
    assert torch.allclose(q @ q.t(), torch.eye(4), atol=1e-6) and float(torch.det(q)) == pytest.approx(1.0)
    obs, actions = torch.randn(50, 3), torch.rand(50, 2) * 2 - 1
    base = torch.zeros(50, 4)
    outputs = torch.cat(testbed.outcome(obs, actions, base), dim=-1)
    for k in range(4):
        moved = base.clone()
        moved[:, k] = 1.0
        changed = (torch.cat(testbed.outcome(obs, actions, moved), dim=-1) - outputs).abs()
        assert (changed.mean(dim=0) > 1e-3).sum() >= 2, "a rotated factor moves more than its own output"
        assert (changed.norm(dim=-1) > 0.2).all(), "a rotation keeps the factor's effect: g stays invertible"


def test_the_plain_design_is_the_published_testbed_and_the_sets_are_disjoint() -> None:
    assert DESIGNS["plain"] == SyntheticTestbedConfig()
    assert SyntheticTestbed(DESIGNS["plain"]).output_rotation is None
    tuning, held_out = {i.data_seed for i in TUNING_INSTANCES}, {i.data_seed for i in HELD_OUT_INSTANCES}
    assert not tuning & held_out
    for instances in (TUNING_INSTANCES, HELD_OUT_INSTANCES):
        assert {i.design for i in instances} == set(DESIGNS), "each set covers every design"
    assert {i.role for i in TUNING_INSTANCES} == {"tuning"} and {i.role for i in HELD_OUT_INSTANCES} == {"held-out"}
    assert instance_named("synthetic/noisy-202").config.noise_std == 0.15
    with pytest.raises(KeyError, match="synthetic/plain-0"):
        instance_named("synthetic/plain-7")


# ------------------------------------------------------------------------------ the selection procedure


@pytest.mark.parametrize("method", sorted(SPACES))
def test_every_method_gets_the_same_number_of_trials_its_defaults_first(method: str) -> None:
    defaults = dataclasses.asdict(config_for_testbed(method, TINY))
    points = trials(method, defaults)
    assert len(points) == TRIALS and points[0] == {}
    assert len({trial_label(p) for p in points}) == TRIALS
    for point in points:
        assert set(point) <= set(defaults), "every trial overrides fields of the method's own config"


def test_the_choice_is_the_best_mean_with_ties_to_the_earlier_trial_and_nan_as_worst() -> None:
    order = ["{}", '{"a": 1}', '{"a": 2}']
    scores = pd.DataFrame({"variant": ["{}", "{}", '{"a": 1}', '{"a": 1}', '{"a": 2}', '{"a": 2}'],
                           "mig": [0.2, 0.4, 0.1, 0.5, 0.3, 0.3]})
    assert choose(scores, order) == "{}", "0.3 = 0.3 = 0.3: the earlier trial, the defaults"
    scores.loc[5, "mig"] = 0.31
    assert choose(scores, order) == '{"a": 2}'
    scores.loc[4:5, "mig"] = math.nan
    assert choose(scores, order) == "{}"


def test_a_killed_selection_resumes_and_the_stage_reads_the_winner(tmp_path) -> None:
    lines: list[str] = []
    instances, seeds = TUNING_INSTANCES[:1], TUNING_SEEDS[:1]
    table, result = run_selection(["focal"], TINY, tmp_path / "work", lines.append, instances, seeds)
    assert len(lines) == TRIALS and len(table) == TRIALS and list(table.columns) == ["trial", *TABLE_COLUMNS]
    units = sorted((tmp_path / "work" / "focal").iterdir())
    units[3].unlink()  # killed before its last units were written
    units[5].unlink()
    lines.clear()
    again, result_again = run_selection(["focal"], TINY, tmp_path / "work", lines.append, instances, seeds)
    assert len(lines) == 2, "only the two missing units train again"
    pd.testing.assert_frame_equal(again, table)
    assert result_again == result and result["tuning_instances"] == ["synthetic/plain-0"]

    out = tmp_path / "selection"
    write_selection(out, table, result)
    selection = read_selection(out)
    chosen = result["methods"]["focal"]["chosen"]
    setting = result["methods"]["focal"]["setting"]
    assert set(setting) == set(SPACES["focal"]) and setting.items() >= chosen.items()
    assert selection.settings == {"focal": setting}
    assert len(selection.tuning_rows) == 1 and set(selection.tuning_rows["role"]) == {"tuning"}
    winner = table[table["trial"] == trial_label(chosen)].drop(columns="trial").reset_index(drop=True)
    assert selection.tuning_rows["mig"].tolist() == pytest.approx(winner["mig"].tolist(), rel=1e-5)  # as CSV


def test_a_selection_per_method_adds_up_and_another_procedure_is_refused(tmp_path) -> None:
    instances, seeds = TUNING_INSTANCES[:1], TUNING_SEEDS[:1]
    out = tmp_path / "selection"
    for method in ("focal", "csro"):
        table, result = run_selection([method], TINY, tmp_path / "work", lambda _: None, instances, seeds)
        write_selection(out, table, result)
    chosen = json.loads((out / "chosen.json").read_text())
    assert set(chosen["methods"]) == {"focal", "csro"}
    assert set(pd.read_csv(out / "trials.csv")["method"]) == {"focal", "csro"}
    longer = dataclasses.replace(TINY, steps=3)
    table, result = run_selection(["focal"], longer, tmp_path / "work3", lambda _: None, instances, seeds)
    with pytest.raises(CatalBenchError, match="made by another procedure"):
        write_selection(out, table, result)


def test_a_missing_or_foreign_selection_is_one_error_naming_the_file(tmp_path) -> None:
    with pytest.raises(CatalBenchError, match=r"chosen.json: missing; run `python -m benchmark testbed-select`"):
        read_selection(tmp_path)
    (tmp_path / "chosen.json").write_text('{"methods": {"focal": {}}}')
    (tmp_path / "trials.csv").write_text("trial,method\n")
    with pytest.raises(CatalBenchError, match=r"chosen.json: not a selection file"):
        read_selection(tmp_path)


def test_a_unit_from_another_selection_is_refused(tmp_path) -> None:
    instances, seeds = TUNING_INSTANCES[:1], TUNING_SEEDS[:1]
    run_selection(["focal"], TINY, tmp_path, lambda _: None, instances, seeds)
    with pytest.raises(CatalBenchError, match=r"a unit of another selection \(it differs in steps\)"):
        run_selection(["focal"], dataclasses.replace(TINY, steps=3), tmp_path, lambda _: None, instances, seeds)
    # A unit trained by other code (or another config) is refused too, never reused.
    unit = next((tmp_path / "focal").iterdir())
    unit.write_text(unit.read_text().replace('"code": "', '"code": "0'))
    with pytest.raises(CatalBenchError, match=r"it differs in code\)"):
        run_selection(["focal"], TINY, tmp_path, lambda _: None, instances, seeds)


# ------------------------------------------------------------------------------ what Î adds over |δ|


def test_the_code_difference_auroc_is_one_for_the_factors_and_chance_for_a_constant_code() -> None:
    rng = np.random.default_rng(0)
    factors = np.array([[a, b] for a in (-1.0, 0.0, 1.0) for b in (-1.0, 0.0, 1.0)])
    tasks = np.arange(len(factors))
    means = torch.tensor(factors[:, None, :] + 0.05 * rng.normal(size=(9, 64, 2)), dtype=torch.float32)
    assert code_difference_auroc(means, factors, [0, 1], means.mean(1).numpy(), tasks) == 1.0
    swapped = means[..., [1, 0]]  # the assignment finds each factor's dimension
    assert code_difference_auroc(swapped, factors, [0, 1], swapped.mean(1).numpy(), tasks) == 1.0
    noise = torch.tensor(0.05 * rng.normal(size=(9, 64, 2)), dtype=torch.float32)
    assert abs(code_difference_auroc(noise, factors, [0, 1], noise.mean(1).numpy(), tasks) - 0.5) < 0.15
    assert math.isnan(code_difference_auroc(means, factors, [], means.mean(1).numpy(), tasks))


def test_the_catal_variants_run_everywhere_at_the_published_selection() -> None:
    """CATAL's weights have no published values: the registry takes each variant's from the committed
    selection, and the two cannot drift apart."""
    from repo_paths import REPO

    from benchmark.learning.registry import TESTBED_SELECTED, method
    from benchmark.pipeline.commands.common import SELECTION_DIR

    published = read_selection(REPO / SELECTION_DIR).settings
    for name, setting in TESTBED_SELECTED.items():
        assert published[name] == setting, name
        config = method(name).default_config()
        assert all(getattr(config, field) == value for field, value in setting.items())
    assert set(TESTBED_SELECTED) == {m for m in SPACES if m.startswith("catal")}
