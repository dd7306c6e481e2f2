"""The cost model (`benchmark.cost.model`): the schedule, how predictions follow the profile's counts, the
refusals of a bad units file, and the measurement itself on one family."""

from __future__ import annotations

import copy
import dataclasses
import json
import subprocess
import sys

import pytest
from repo_paths import REPO

from benchmark.common.errors import ConfigError
from benchmark.cost.model import (
    UNITS_FORMAT,
    _family_tasks,
    at_speed,
    check_units,
    evaluation_seconds,
    makespan,
    measurement_note,
    predict,
    read_units,
    resources,
    varying_factor_count,
)
from benchmark.pipeline.config import load_params
from benchmark.tasks.families import HORIZON
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET

FAMILIES = ("halfcheetah-vel", "ant-dir", "hopper-params", "walker-params", "dmc-cheetah-vel")


def flat_units(profile: str = "smoke", step: float = 1e-3) -> dict:
    """Units in which every step of everything costs ``step`` seconds and nothing else costs anything."""
    params = load_params(REPO / "params.yaml")
    phases = {"pearl": ["behaviour", "meta"], "task-blind": ["behaviour", "meta"], "oracle": ["behaviour", "meta"],
              "corro": ["generator:generator", "encoder", "behaviour", "meta"]}
    config = params.selected(profile).metatrain
    lengths = {"generator:generator": 20, "encoder": config.pretrain_steps, "behaviour": config.behaviour_steps,
               "meta": config.meta_steps}
    methods = {}
    for name in params.methods:
        names = phases.get(name, ["encoder", "behaviour", "meta"])
        methods[name] = {"step_s": dict.fromkeys(names, step), "phase_lengths": {p: lengths[p] for p in names},
                         "checkpoint_s": 0.0, "checkpoint_mb": 1.0, "eval_step_s": step, "peak_mb": 500.0}
    return {"format": UNITS_FORMAT, "profile": profile, "machine": {"cpu": "x", "cpu_capability": "y"},
            "startup_s": {"light": 0.0, "heavy": 0.0, "dvc": 0.0, "analysis": 0.0},
            "collect": {f: {"collector": "per-task", "batch_tasks": 4, "sac_step_s": step, "warmup_step_s": step,
                            "fixed_s": 0.0, "peak_mb": 400.0} for f in FAMILIES},
            "methods": methods, "eval_step_s": dict.fromkeys(FAMILIES, step),
            "testbed_step_s": {"focal": {"per_step_s": step, "fixed_s": 0.0}}, "synthetic_seeds": 2,
            "store_mb_per_transition": dict.fromkeys(FAMILIES, 1e-4)}


def by_stage(stages) -> dict:
    return {s.stage: s for s in stages}


def test_the_longest_job_first_schedule():
    assert makespan([3.0, 3.0, 2.0, 2.0, 2.0], 2) == 7.0  # longest first: 3+2+2 | 3+2 (the optimum, 6, is not)
    assert makespan([5.0], 4) == 5.0 and makespan([1.0] * 8, 8) == 1.0 and makespan([], 3) == 0.0
    assert makespan([4.0, 3.0, 3.0], 2) == 6.0


def test_predictions_follow_the_profile_counts_and_the_executor():
    params = load_params(REPO / "params.yaml")
    units = flat_units()
    base = by_stage(predict(params, "smoke", units, "local", 2))
    # Twice the BRAC steps: the cells' step cost grows by the meta phase's share exactly.
    doubled = copy.deepcopy(units)
    for m in doubled["methods"].values():
        m["phase_lengths"]["meta"] *= 2
    more = by_stage(predict(params, "smoke", doubled, "local", 2))
    runs = len(params.methods) * len(params.families) * params.selected("smoke").seeds
    extra = runs * params.selected("smoke").metatrain.meta_steps * 1e-3 / 3600
    assert more["cells"].core_hours == pytest.approx(base["cells"].core_hours + extra)
    # Workers change the wall-clock, never the core-hours; one slurm job per run makes the cells as long as a run.
    one = by_stage(predict(params, "smoke", units, "local", 1))
    assert one["cells"].core_hours == pytest.approx(base["cells"].core_hours)
    assert one["cells"].wall_hours == pytest.approx(one["cells"].core_hours)
    assert base["cells"].wall_hours < one["cells"].wall_hours
    array = by_stage(predict(params, "smoke", units, "slurm"))
    assert array["cells"].wall_hours < base["cells"].wall_hours and array["cells"].jobs == runs
    # The identifiability stage: the synthetic testbed at the profile's steps, 2 seeds, plus every pretraining.
    testbed = 2 * params.selected("smoke").identifiability_steps * 1e-3 / 3600
    assert base["identifiability"].core_hours > testbed
    assert resources(units, params, "smoke")["run_peak_mb"] == 500.0


def test_the_testbed_is_costed_as_the_stages_unit_per_held_out_instance():
    params = load_params(REPO / "params.yaml")
    together = flat_units()
    together["testbed_step_s"]["focal"]["per_step_s"] = 1.0  # the testbed, the stage's longest job
    split = copy.deepcopy(together)
    split["testbed_instances"] = 3
    one, three = (by_stage(predict(params, "smoke", u, "slurm")) for u in (together, split))
    assert three["identifiability"].jobs == one["identifiability"].jobs + 2 * 2  # 2 seeds, 2 more units each
    assert three["identifiability"].core_hours == pytest.approx(one["identifiability"].core_hours, abs=1e-9)
    assert three["identifiability"].wall_hours < one["identifiability"].wall_hours


def test_a_run_and_its_inference_pay_one_encoding_per_offline_trajectory_of_the_tasks_they_read():
    params = load_params(REPO / "params.yaml")
    profile = params.selected("smoke")
    units = flat_units()
    before = by_stage(predict(params, "smoke", units, "local", 1))
    for measured in units["methods"].values():
        measured["context_code_s"] = 1e-3
    after = by_stage(predict(params, "smoke", units, "local", 1))
    tasks = [t for f in params.families for t in _family_tasks(params, "smoke", f)]
    per_context = profile.collect.n_trajectories * 1e-3 * len(params.methods) * profile.seeds
    evaluated = sum(t.set != TRAIN_SET for t in tasks)
    assert (after["cells"].core_hours - before["cells"].core_hours) * 3600 == pytest.approx(evaluated * per_context)
    # The inference stage encodes the test and the training tasks' contexts, in a unit per family x method.
    probed = sum(t.set in TEST_SETS or t.set == TRAIN_SET for t in tasks)
    assert (after["inference"].core_hours - before["inference"].core_hours) * 3600 == pytest.approx(
        probed * per_context)
    assert after["inference"].jobs == len(params.families) * len(params.methods)
    # The codes stage encodes the same contexts again, to publish them, in the same units.
    assert (after["codes"].core_hours - before["codes"].core_hours) * 3600 == pytest.approx(probed * per_context)
    assert after["codes"].jobs == after["inference"].jobs


def test_environments_data_loading_and_the_inference_probes_are_charged_where_the_stages_pay_them():
    params = load_params(REPO / "params.yaml")
    profile = params.selected("smoke")
    units = flat_units()
    before = by_stage(predict(params, "smoke", units, "local", 1))
    units["env_build_s"] = dict.fromkeys(FAMILIES, 1e-2)
    units["inference_probe_s"] = dict.fromkeys(FAMILIES, 0.5)
    after = by_stage(predict(params, "smoke", units, "local", 1))

    def added(stage: str) -> float:
        return (after[stage].core_hours - before[stage].core_hours) * 3600

    tasks = [t for f in params.families for t in _family_tasks(params, "smoke", f)]
    runs = len(params.methods) * profile.seeds
    episodes = profile.metatrain.eval_episodes
    # A run builds one environment per slot of its final evaluation (the curve's evaluator shares them).
    assert added("cells") == pytest.approx(sum(t.set != TRAIN_SET for t in tasks) * episodes * 1e-2 * runs)
    # A rollout builds one per episode, for the random and the zero-action policy. A collection batch's are in
    # its timed fixed cost already.
    assert added("rollouts") == pytest.approx(2 * len(tasks) * profile.rollout.episodes_per_task * 1e-2)
    assert added("collect") == 0.0
    # A measured rollout episode (its environment and its steps, as long as it lasts) replaces that estimate.
    units["rollout_episode_s"] = {f: {"random": 0.25, "zero": 0.5} for f in FAMILIES}
    rollouts = len(tasks) * profile.rollout.episodes_per_task
    assert by_stage(predict(params, "smoke", units, "local", 1))["rollouts"].core_hours * 3600 == pytest.approx(
        rollouts * 0.75)
    # Each of a family's two rollout stages is a process whose first episode pays its cold start once.
    units["rollout_cold_s"] = dict.fromkeys(FAMILIES, 2.0)
    assert by_stage(predict(params, "smoke", units, "local", 1))["rollouts"].core_hours * 3600 == pytest.approx(
        rollouts * 0.75 + 2 * len(params.families) * 2.0)
    del units["rollout_episode_s"], units["rollout_cold_s"]
    # An inference seed builds its test slots' environments and probes its codes once.
    tested = sum(t.set in TEST_SETS for t in tasks)
    assert added("inference") == pytest.approx(runs * (tested * episodes * 1e-2 + len(params.families) * 0.5))
    # Loading data, per MB of a task's full store (flat_units: 1e-4 MB per transition): a run reads its trainer's
    # training and curve tasks, then its evaluated ones; an inference seed the trainer's, then the test tasks'.
    units["load_s_per_mb"] = dict.fromkeys(FAMILIES, 2.0)
    loading = by_stage(predict(params, "smoke", units, "local", 1))
    per_task = profile.collect.n_trajectories * HORIZON * 1e-4 * 2.0
    trainer = sum(t.set == TRAIN_SET or t.set in profile.curve_sets for t in tasks)
    assert (loading["cells"].core_hours - after["cells"].core_hours) * 3600 == pytest.approx(
        runs * per_task * (trainer + sum(t.set != TRAIN_SET for t in tasks)))
    for stage in ("inference", "codes"):
        assert (loading[stage].core_hours - after[stage].core_hours) * 3600 == pytest.approx(
            runs * per_task * (trainer + tested))


def test_a_pool_pays_each_spawned_workers_start_and_one_worker_runs_in_the_stage_process():
    params = load_params(REPO / "params.yaml")
    units = flat_units()
    units["startup_s"] |= {"heavy": 2.0, "dvc_stage": 0.25}
    families = len(params.families)
    one, two = (by_stage(predict(params, "smoke", units, "local", n)) for n in (1, 2))
    # One worker: each family's cell stage pays DVC's stage work and its own process's start, nothing more.
    base = by_stage(predict(params, "smoke", flat_units(), "local", 1))
    assert (one["cells"].core_hours - base["cells"].core_hours) * 3600 == pytest.approx(families * 2.25)
    # Two: each stage also spawns two workers, which import side by side before their first runs.
    assert (two["cells"].core_hours - one["cells"].core_hours) * 3600 == pytest.approx(families * 2 * 2.0)
    assert (two["cells"].wall_hours - by_stage(predict(params, "smoke", flat_units(), "local", 2))[
        "cells"].wall_hours) * 3600 == pytest.approx(families * (2.25 + 2.0))
    # What a collection worker's first batch pays on top of the rest: once per worker of a pool, once in the
    # stage's process without one.
    units["collect"] = {f: {**c, "cold_s": 5.0} for f, c in units["collect"].items()}
    cold_one, cold_two = (by_stage(predict(params, "smoke", units, "local", n)) for n in (1, 2))
    assert (cold_one["collect"].core_hours - one["collect"].core_hours) * 3600 == pytest.approx(families * 5.0)
    assert (cold_two["collect"].core_hours - two["collect"].core_hours) * 3600 == pytest.approx(families * 2 * 5.0)
    assert (cold_two["collect"].wall_hours - two["collect"].wall_hours) * 3600 == pytest.approx(families * 5.0)
    units["collect"] = flat_units()["collect"]
    # A Slurm job is a process of its own: each pays the start, and no pool is spawned.
    array = by_stage(predict(params, "smoke", units, "slurm"))
    runs = len(params.methods) * families * params.selected("smoke").seeds
    assert (array["cells"].core_hours - base["cells"].core_hours) * 3600 == pytest.approx(
        families * 2.25 + runs * 2.0)


def test_the_disentanglement_stage_is_costed_per_run_from_the_code_sizes_rows_and_factors():
    params = load_params(REPO / "params.yaml")
    profile = params.selected("smoke")
    units = flat_units()
    older = by_stage(predict(params, "smoke", units, "local", 2))
    assert older["disentanglement"].jobs == 0  # measured before the scoring was: its start-up alone
    sizes = {m: 8 for m in params.methods}
    units["disentanglement"] = {"tasks": 6, "rows_per_task": 10, "factors": 3, "fixed_s": 1.0, "per_dim_s": 0.5,
                                "code_dims": {f: sizes for f in FAMILIES}}
    stage = by_stage(predict(params, "smoke", units, "local", 2))["disentanglement"]
    assert stage.jobs == len(params.methods) * len(params.families) * profile.seeds
    rows = profile.metatrain.eval_episodes + profile.collect.n_trajectories  # codes.npz's rows per test task
    expected = 0.0
    for family in params.families:
        test = [t for t in _family_tasks(params, "smoke", family) if t.set in TEST_SETS]
        expected += (1.0 + 0.5 * 8) * len(test) * rows / 60 * varying_factor_count(test) / 3
    assert stage.core_hours == pytest.approx(expected * len(params.methods) * profile.seeds / 3600)
    # It runs in the dvc machine's own pool: a cluster's workers do not shorten it.
    assert by_stage(predict(params, "smoke", units, "ray", 64))["disentanglement"] == stage


def test_an_evaluation_pays_one_policy_forward_per_lock_step_whatever_its_episodes():
    units = flat_units(step=1e-4)
    older = evaluation_seconds(units, "ant-dir", 12)  # a file without the forward's cost: episodes alone
    assert older == pytest.approx(HORIZON * 12 * 1e-4)
    units["eval_call_s"] = dict.fromkeys(FAMILIES, 2e-3)
    few, many = evaluation_seconds(units, "ant-dir", 12), evaluation_seconds(units, "ant-dir", 189)
    assert few == pytest.approx(HORIZON * (2e-3 + 12 * 1e-4))
    assert many - few == pytest.approx(HORIZON * (189 - 12) * 1e-4)  # the forward is not paid again per episode


def test_the_evaluation_fit_separates_the_forward_from_the_environment_steps():
    from benchmark.cost.measure import _evaluation_fit

    forward, env_step = 2e-3, 1e-4
    points = [(calls * forward + steps * env_step, calls, steps) for calls, steps in ((200, 700), (200, 2900))]
    assert _evaluation_fit(points) == pytest.approx((forward, env_step))
    # A noisy pair (the larger evaluation timed faster per episode than the forward allows): environment steps
    # alone, an upper bound, rather than a negative cost.
    assert _evaluation_fit([(1.0, 200, 800), (0.5, 200, 3200)]) == (0.0, 0.5 / 3200)


def test_a_bad_units_file_is_refused_in_one_line(tmp_path):
    with pytest.raises(ConfigError, match="run `python -m benchmark cost --measure --profile mini` first"):
        read_units(tmp_path / "absent.json", "mini")
    path = tmp_path / "units.json"
    path.write_text(json.dumps(flat_units()))
    with pytest.raises(ConfigError, match=r"profile: the units were measured at another profile's shapes \(got 'smoke'\)"):
        read_units(path, "mini")
    path.write_text(json.dumps({**flat_units(), "format": 0}))
    with pytest.raises(ConfigError, match=r"format: must be 2 \(measure again: .*\(got 0\)"):
        read_units(path, "smoke")
    path.write_text("{")
    with pytest.raises(ConfigError, match="cannot be read"):
        read_units(path, "smoke")


def test_the_cost_command_prints_every_stage_without_torch(tmp_path):
    path = tmp_path / "units-smoke.json"
    path.write_text(json.dumps(flat_units()))
    code = ("import sys\nfrom benchmark.cli import main\n"
            f"code = main(['cost', '--profile', 'smoke', '--units', {str(path)!r}, '--executor', 'ray', '--workers', '64'])\n"
            "assert code == 0\nprint('torch' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True).stdout
    stages = ("collect", "cells", "inference", "disentanglement", "identifiability", "light stages", "total")
    for stage in stages:
        assert f"\n{stage} " in out
    assert "profile smoke on ray (64 workers)" in out and out.strip().endswith("False")


def test_units_measured_beside_other_work_say_so_when_a_prediction_is_printed(tmp_path):
    quiet, busy = flat_units(), flat_units()
    quiet["machine"].update(cores=2, load_average_max=1.3)  # the measuring process and a little noise
    busy["machine"].update(cores=2, load_average_max=2.9)  # two more processes on the two cores
    assert measurement_note(flat_units()) is None, "a file without the load record predates it: no claim"
    assert measurement_note(quiet) is None
    assert "load average up to 2.90 on 2 cores" in measurement_note(busy)
    path = tmp_path / "units-smoke.json"
    path.write_text(json.dumps(busy))
    code = ("from benchmark.cli import main\n"
            f"assert main(['cost', '--profile', 'smoke', '--units', {str(path)!r}]) == 0\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True).stdout
    notes = [line for line in out.splitlines() if line.startswith("note: ")]
    assert notes[0].startswith("note: the units were measured beside other work")
    assert notes[1].startswith("note: the units predate the disentanglement scoring's measurement")


@pytest.mark.parametrize(("edit", "message"), [
    (lambda u: u["eval_step_s"].update({"hopper-params": float("nan")}),
     "eval_step_s.hopper-params: must be a finite, non-negative number (measure again) (got nan)"),
    (lambda u: u["startup_s"].update(heavy=-1.0), "startup_s.heavy: must be a finite, non-negative number"),
    (lambda u: u["methods"].pop("focal"), "methods.focal: is missing or not a mapping"),
    (lambda u: u.update(collect=[1, 2]), "collect: must be a mapping (family -> units)"),
    (lambda u: u["eval_step_s"].pop("ant-dir"), "eval_step_s.ant-dir: is missing"),
    (lambda u: u.update(env_build_s=3.0), "env_build_s: must be a mapping (family -> units)"),
])
def test_a_units_file_that_would_predict_nonsense_is_refused_in_one_line(edit, message):
    params = load_params(REPO / "params.yaml")
    units = flat_units()
    check_units(units, params.families, params.methods, "units.json")  # the intact file passes
    edit(units)
    with pytest.raises(ConfigError) as info:
        check_units(units, params.families, params.methods, "units.json")
    assert message in str(info.value) and "units.json" in str(info.value)


def test_the_cost_command_refuses_a_negative_unit_instead_of_printing_negative_hours(tmp_path):
    units = flat_units()
    units["methods"]["focal"]["step_s"]["meta"] = -0.5
    path = tmp_path / "units-smoke.json"
    path.write_text(json.dumps(units))
    out = subprocess.run([sys.executable, "-m", "benchmark", "cost", "--profile", "smoke", "--units", str(path)],
                         capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 2 and out.stdout == "", out.stdout
    assert len(out.stderr.strip().splitlines()) == 1 and "methods.focal.step_s.meta: must be a finite" in out.stderr


def test_a_prediction_scales_to_the_speed_a_trace_recorded(tmp_path):
    """A trace whose median reading is twice the units' own doubles every stage's hours, and says so."""
    from benchmark.cost.speed import trace_speed

    params = load_params(REPO / "params.yaml")
    units = flat_units()
    units["machine"]["speed_s"] = 0.1
    stages = predict(params, "smoke", units, "local", 2)
    doubled = at_speed(stages, 2.0)
    assert [s.stage for s in doubled] == [s.stage for s in stages]
    assert all(d.wall_hours == pytest.approx(2 * s.wall_hours) and d.core_hours == pytest.approx(2 * s.core_hours)
               for d, s in zip(doubled, stages))
    trace = tmp_path / "speed.csv"
    readings = iter([0.3, 0.2, 0.1])
    trace_speed(trace, 0, count=3, reading=lambda: next(readings))  # median 0.2: twice the units' 0.1
    path = tmp_path / "units-smoke.json"
    path.write_text(json.dumps(units))
    out = subprocess.run([sys.executable, "-m", "benchmark", "cost", "--profile", "smoke", "--units", str(path),
                          "--workers", "2", "--speed", str(trace)], capture_output=True, text=True, cwd=REPO,
                         check=True).stdout
    assert "(3 readings): 2.00x the units' time (median reading 0.2000 s against 0.1000 s)" in out
    total = next(line for line in out.splitlines() if line.startswith("total "))
    assert float(total.split()[-1]) == pytest.approx(round(sum(s.wall_hours for s in doubled), 3), abs=1e-3)


def test_a_bad_speed_trace_or_a_units_file_without_a_speed_is_refused_in_one_line(tmp_path):
    from benchmark.cost.speed import read_trace, speed_ratio

    trace = tmp_path / "speed.csv"
    with pytest.raises(ConfigError, match="trace: cannot be read"):
        read_trace(trace)
    trace.write_text("when,seconds\n")
    with pytest.raises(ConfigError, match="header: must be the speed trace's"):
        read_trace(trace)
    trace.write_text("time,cpu_s\n")
    with pytest.raises(ConfigError, match="the trace has no readings"):
        read_trace(trace)
    trace.write_text("time,cpu_s\n2026-12-21T23:00:00,0.1\n2026-12-21T23:01:00,fast\n")
    with pytest.raises(ConfigError, match=r"cpu_s: line 3 must be a positive number of seconds \(got 'fast'\)"):
        read_trace(trace)
    with pytest.raises(ConfigError, match="machine.speed_s: the units file has no speed reading"):
        speed_ratio([0.1], None, "units-mini.json")


def test_the_speed_reading_is_positive_and_a_trace_appends_to_itself(tmp_path):
    from benchmark.cost.speed import read_trace, speed_reading, trace_speed

    assert speed_reading() > 0
    trace = tmp_path / "speed.csv"
    trace_speed(trace, 0, count=1)
    trace_speed(trace, 0, count=1)  # a restarted probe goes on in the same file, under one header
    assert len(read_trace(trace)) == 2 and trace.read_text().count("time,cpu_s") == 1


@pytest.mark.slow(seconds=80)
def test_measuring_the_units_on_one_family(tmp_path):
    """The real measurement at smoke's shapes, on one family with two methods (a pretrained encoder and a
    reference): every unit is positive and the prediction runs on it."""
    from benchmark.cost.measure import measure_units

    params = load_params(REPO / "params.yaml")
    params = dataclasses.replace(params, families=("hopper-params",), methods=("focal", "task-blind"))
    units = measure_units(params, "smoke", ["hopper-params"], ["focal", "task-blind"], {}, progress=lambda _: None,
                          startup_repeats=1)
    assert units["collect"]["hopper-params"]["batch_tasks"] == 4
    assert set(units["methods"]["focal"]["step_s"]) == {"encoder", "behaviour", "meta"}
    assert all(v > 0 for v in units["methods"]["focal"]["step_s"].values())
    assert units["methods"]["focal"]["phase_lengths"] == {"encoder": 20, "behaviour": 20, "meta": 40}
    assert units["eval_step_s"]["hopper-params"] > 0 and units["testbed_step_s"]["focal"]["per_step_s"] >= 0
    assert units["eval_call_s"]["hopper-params"] >= 0 and units["methods"]["focal"]["eval_slots"] == [4, 16]
    assert units["methods"]["focal"]["context_code_s"] > 0
    assert units["env_build_s"]["hopper-params"] > 0 and units["inference_probe_s"]["hopper-params"] > 0
    assert units["load_s_per_mb"]["hopper-params"] > 0 and units["collect"]["hopper-params"]["cold_s"] >= 0
    assert set(units["rollout_episode_s"]["hopper-params"]) == {"random", "zero"}
    assert units["rollout_cold_s"]["hopper-params"] > 0  # its simulator's imports and first compile
    assert units["startup_s"]["dvc_stage"] >= 0
    assert units["startup_s"]["heavy"] > units["startup_s"]["light"] > 0 and units["startup_s"]["analysis"] > 0
    assert units["machine"]["cores"] >= 1 and units["machine"]["load_average_max"] >= 0
    low, high = units["machine"]["speed_s_range"]
    assert 0 < low <= units["machine"]["speed_s"] <= high
    scoring = units["disentanglement"]
    assert scoring["code_dims"] == {"hopper-params": {"focal": 20, "task-blind": 1}}  # codes.npz's z at smoke
    assert scoring["fixed_s"] >= 0 and scoring["per_dim_s"] >= 0 and scoring["fixed_s"] + scoring["per_dim_s"] > 0
    stages = by_stage(predict(params, "smoke", units, "local", 2))
    assert stages["cells"].jobs == 2 and stages["cells"].core_hours > 0
    assert stages["disentanglement"].jobs == 2 * params.selected("smoke").seeds


def test_the_collectors_timed_warm_up_grows_with_the_profiles_warm_up():
    """A warm-up step is fitted from the difference of two timed batches; where the profile's warm-up is most of a
    batch (paper-shapes: 40k random steps, then 100 updates) the difference is a tenth of it, not 400 steps."""
    from benchmark.cost.measure import collect_points

    params = load_params(REPO / "params.yaml")
    points = {name: collect_points(params.profiles[name].collect.collector, params.profiles[name].collect.warmup_steps)
              for name in ("smoke", "mini", "paper", "paper-shapes")}
    assert points == {"smoke": (400, 200), "mini": (200, 200), "paper": (500, 200), "paper-shapes": (4000, 200)}


def test_each_measurement_runs_at_the_thread_count_its_stage_sets():
    """A measurement left at torch's default of one thread per core spins on a busy machine: a testbed run cost
    34x the CPU seconds of the identifiability stage's one thread."""
    import torch

    from benchmark.cost.measure import _in_fresh_process

    assert _in_fresh_process(1, torch.get_num_threads) == 1


def test_the_command_offers_the_model_executors():
    from benchmark.cost.commands import EXECUTOR_NAMES
    from benchmark.cost.model import EXECUTORS
    assert EXECUTOR_NAMES == EXECUTORS
