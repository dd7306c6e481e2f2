"""The cost model: each stage's core-hours and wall-clock for a profile on an executor, from units measured on this
machine (`benchmark.cost.measure`, ``python -m benchmark cost --measure``). docs/performance.md, "The
cost model", states what it counts and what it leaves out.

A stage is a list of jobs (a collection batch, a run, an inference unit), each a sum of measured unit costs times
the profile's counts; its wall-clock is DVC's work for the stage, the process start-up, a spawned pool's worker
start-up, and the longest-first schedule of its jobs on the executor's workers. DVC runs the stages one after
another, so the profile's wall-clock is their sum. Light: no torch, so that a prediction runs anywhere in a
second.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmark.common.errors import ConfigError
from benchmark.pipeline.config import Params
from benchmark.tasks.families import HORIZON
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET

UNITS_DIR = Path("results/cost")
"""Where ``cost --measure`` writes ``units-<profile>.json``."""
UNITS_FORMAT = 2
"""The units file's layout version (`read_units` refuses another). 2: the analysis layer's start-up, which every
light stage pays."""
EXECUTORS = ("local", "ray", "slurm")
LIGHT_STAGES = ("method-sources", "aggregate", "tables", "statistics", "fig2", "fig3", "fig4", "fig5", "fig6",
                "aggregate-figure", "inference-figure", "signal", "report")
"""dvc.yaml's stages that read results and train nothing: each costs its process start-up (their work is
seconds). The disentanglement stage reads results too, but fits trees per run: about 18 CPU s a run at the
paper's shapes, so it is costed from its own unit (`disentanglement_jobs`)."""


@dataclass(frozen=True)
class StageCost:
    """One stage (a per-family stage summed over the families): its jobs, core-hours and wall-clock hours."""

    stage: str
    jobs: int
    core_hours: float
    wall_hours: float


@dataclass(frozen=True)
class Part:
    """One DVC stage's share of a `StageCost` row: its jobs' seconds on ``workers``, the stage's own start-up
    (DVC's work and the stage process's imports), and each spawned pool worker's start-up (0 without a pool)."""

    jobs: list[float]
    workers: int
    startup: float
    worker_start: float = 0.0

    def used_workers(self) -> int:
        return min(self.workers, len(self.jobs)) if self.worker_start else 0

    def core_seconds(self) -> float:
        return sum(self.jobs) + self.startup + self.used_workers() * self.worker_start

    def wall_seconds(self) -> float:
        # The workers start side by side, so their imports delay every worker's first job alike.
        return makespan(self.jobs, self.workers) + self.startup + self.worker_start


def units_path(profile_name: str) -> Path:
    return UNITS_DIR / f"units-{profile_name}.json"


def read_units(path: str | os.PathLike[str], profile_name: str) -> dict[str, Any]:
    """A units file, refused in one line if it is missing, of another layout or measured for another profile."""
    source = str(path)
    try:
        units = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("units", f"no measured units: run `python -m benchmark cost --measure --profile "
                          f"{profile_name}` first", source=source) from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError("units", f"cannot be read ({exc.__class__.__name__})", source=source) from None
    if not isinstance(units, dict) or units.get("format") != UNITS_FORMAT:
        raise ConfigError("format", f"must be {UNITS_FORMAT} (measure again: `python -m benchmark cost --measure "
                          f"--profile {profile_name}`)", got=units.get("format") if isinstance(units, dict)
                          else units, source=source)
    if units.get("profile") != profile_name:
        raise ConfigError("profile", "the units were measured at another profile's shapes",
                          got=units.get("profile"), allowed=[profile_name], source=source)
    return units


FAMILY_UNITS = ("collect", "eval_step_s", "store_mb_per_transition")
"""The units measured per family that every prediction reads; the others (``env_build_s``, ``eval_call_s``,
``inference_probe_s``, ``load_s_per_mb``, ``rollout_episode_s``, ``rollout_cold_s``) came later and read as 0 or
an estimate where an older file lacks them, but must be mappings where present."""
LATER_FAMILY_UNITS = ("env_build_s", "eval_call_s", "inference_probe_s", "load_s_per_mb", "rollout_episode_s",
                      "rollout_cold_s")


def _check_numbers(node: Any, where: str, source: str) -> None:
    """Every number of a units file is a duration, a size, a count or a load: finite and not negative."""
    if isinstance(node, dict):
        for key, value in node.items():
            _check_numbers(value, f"{where}.{key}" if where else str(key), source)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _check_numbers(value, f"{where}[{i}]", source)
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        if not math.isfinite(node) or node < 0:
            raise ConfigError(where, "must be a finite, non-negative number (measure again)", got=node,
                              source=source)


def check_units(units: dict[str, Any], families: Sequence[str], methods: Sequence[str], source: str) -> None:
    """Refuse, in one line naming the entry, a units file that would predict nonsense: a number that is NaN or
    negative, a per-family table that is not a mapping or lacks one of ``families``, a method of ``methods``
    without its units (each was a traceback or a NaN or negative core-hour figure with exit 0)."""
    _check_numbers(units, "", source)
    measure = "measure again with `python -m benchmark cost --measure`"
    for key in (*FAMILY_UNITS, *LATER_FAMILY_UNITS, "methods"):
        if (key in units or key in FAMILY_UNITS or key == "methods") and not isinstance(units.get(key), dict):
            raise ConfigError(key, "must be a mapping (" + ("family" if key != "methods" else "method")
                              + " -> units)", got=units.get(key), source=source)
    for key in FAMILY_UNITS:
        for family in families:
            if family not in units[key]:
                raise ConfigError(f"{key}.{family}", f"is missing: {measure}", source=source)
    for name in methods:
        if not isinstance(units["methods"].get(name), dict):
            raise ConfigError(f"methods.{name}", f"is missing or not a mapping: {measure}",
                              got=units["methods"].get(name), source=source)


BUSY_LOAD = 0.5
"""Load beyond the measuring process itself (1-minute load average) above which a units file is marked as
measured on a busy machine."""


def measurement_note(units: dict[str, Any]) -> str | None:
    """A line saying that the units were measured beside other work, or None (quiet, or a file that predates the
    load record). The measuring process itself counts one; contention makes a unit read high, by 27-38 % in mini's
    quiet stages (docs/performance.md, "Checking the model against measured runs")."""
    machine = units.get("machine", {})
    load, cores = machine.get("load_average_max"), machine.get("cores")
    if load is None or load - 1.0 <= BUSY_LOAD:
        return None
    return (f"note: the units were measured beside other work (1-minute load average up to {load:.2f} on {cores} "
            f"cores, the measurement's own process included), so they may read high; measure again on a quiet "
            f"machine for a firmer prediction")


def makespan(jobs: Sequence[float], workers: int) -> float:
    """Seconds for ``jobs`` on ``workers`` when the longest is always started first on the least busy worker."""
    loads = [0.0] * max(1, min(workers, len(jobs)) if jobs else 1)
    for job in sorted(jobs, reverse=True):
        loads[loads.index(min(loads))] += job
    return max(loads)


def _family_tasks(params: Params, profile_name: str, family: str) -> list[Any]:
    from benchmark.tasks.families import get_family
    from benchmark.tasks.splits import build_family_tasks
    profile = params.selected(profile_name)
    return build_family_tasks(get_family(family, where="family"), profile.splits, seed=profile.seed)


def run_seconds(units: dict[str, Any], params: Params, profile_name: str, method: str, family: str,
                tasks: Sequence[Any]) -> float:
    """One run: its phases' steps, checkpoints, learning-curve evaluations, final evaluation and offline codes."""
    profile = params.selected(profile_name)
    config = profile.metatrain
    measured = units["methods"][method]
    steps = sum(n * measured["step_s"].get(phase, 0.0) for phase, n in measured["phase_lengths"].items())
    iterations = sum(measured["phase_lengths"].values())
    checkpoints = iterations / config.checkpoint_every + len(measured["phase_lengths"])
    curve_slots = sum(t.set in profile.curve_sets for t in tasks) * config.eval_episodes
    final_slots = sum(t.set != TRAIN_SET for t in tasks) * config.eval_episodes
    curve_points = math.ceil(config.meta_steps / config.eval_every)
    evaluations = curve_points * evaluation_seconds(units, family, curve_slots) + evaluation_seconds(
        units, family, final_slots)
    # The codes of every evaluated task's offline data, one context per trajectory (an upper bound where episodes
    # end early and short trajectories are joined); a units file from before this was measured charges nothing.
    contexts = sum(t.set != TRAIN_SET for t in tasks) * profile.collect.n_trajectories
    codes = contexts * measured.get("context_code_s", 0.0)
    # An environment per evaluation slot, built once: the curve's evaluator and the final one share them.
    environments = final_slots * env_build_seconds(units, family)
    # The data it reads: the training and the curve's tasks when it is built, the evaluated tasks at the end.
    loading = load_seconds(units, profile, family, trainer_task_count(profile, tasks)
                           + sum(t.set != TRAIN_SET for t in tasks))
    return steps + checkpoints * measured["checkpoint_s"] + evaluations + codes + environments + loading


def trainer_task_count(profile: Any, tasks: Sequence[Any]) -> int:
    """Tasks whose data a trainer loads when it is built (`benchmark.pipeline.runs.build_trainer`): the training
    tasks and the learning curve's."""
    return sum(t.set == TRAIN_SET or t.set in profile.curve_sets for t in tasks)


def load_seconds(units: dict[str, Any], profile: Any, family: str, tasks: int) -> float:
    """Loading ``tasks`` of ``family``'s datasets, each at most the profile's trajectories of a full horizon (0 for
    a units file measured before the loading was)."""
    per_mb = units.get("load_s_per_mb", {}).get(family, 0.0)
    return per_mb * tasks * profile.collect.n_trajectories * HORIZON * units["store_mb_per_transition"][family]


def env_build_seconds(units: dict[str, Any], family: str) -> float:
    """One environment's construction (0 for a units file measured before it was)."""
    return units.get("env_build_s", {}).get(family, 0.0)


def evaluation_seconds(units: dict[str, Any], family: str, slots: int) -> float:
    """One evaluation of ``slots`` episodes in lock-step, each costed at the full horizon (an upper bound where
    episodes end early): a policy forward per lock-step and an environment step per episode. A units file
    without the forward's cost (measured before it was fitted) charges environment steps alone, which then
    include a share of the forward measured at a few episodes: an overestimate at many."""
    return HORIZON * (units.get("eval_call_s", {}).get(family, 0.0) + slots * units["eval_step_s"][family])


def collection_jobs(units: dict[str, Any], params: Params, profile_name: str, family: str,
                    n_tasks: int) -> list[float]:
    """Seconds of each collection batch of ``family``: the measured batch's fit at the profile's step counts."""
    collect = params.selected(profile_name).collect
    measured = units["collect"][family]
    batch = (measured["fixed_s"] + collect.warmup_steps * measured["warmup_step_s"]
             + (collect.sac_steps - collect.warmup_steps) * measured["sac_step_s"])
    # The timed batch built its tasks' environments, so they are in its fixed cost.
    if collect.collector == "shared":
        return [batch]
    sizes = [min(collect.batch_tasks, n_tasks - start) for start in range(0, n_tasks, collect.batch_tasks)]
    return [batch * size / measured["batch_tasks"] for size in sizes]


def rollout_jobs(units: dict[str, Any], profile: Any, family: str, n_tasks: int) -> list[float]:
    """Seconds of the random and the zero-action rollout stages of ``family``: each episode as measured (its
    environment and as many steps as the policy keeps it alive). A units file from before the episode was
    measured charges full-horizon episodes at the collector's warm-up step (a lock-step of its batch's tasks)."""
    episodes = n_tasks * profile.rollout.episodes_per_task
    measured = units.get("rollout_episode_s", {}).get(family)
    if measured is not None:
        return [episodes * measured[policy] for policy in sorted(measured)]
    collect = units["collect"][family]
    return [episodes * (HORIZON * collect["warmup_step_s"] / collect["batch_tasks"]
                        + env_build_seconds(units, family))] * 2


def varying_factor_count(tasks: Sequence[Any]) -> int:
    """How many of the tasks' factors take more than one value among them (the scores skip constant ones)."""
    names = tasks[0].spec.factor_names if tasks else ()
    return sum(len({t.factors[n] for t in tasks}) > 1 for n in names)


def code_rows_per_task(profile: Any) -> int:
    """Rows of a run's ``codes.npz`` per evaluated task: its evaluation episodes, then one offline context per
    trajectory (an upper bound where episodes end early and short trajectories are joined)."""
    return profile.metatrain.eval_episodes + profile.collect.n_trajectories


def disentanglement_jobs(units: dict[str, Any], params: Params, profile_name: str, family: str,
                         tasks: Sequence[Any]) -> list[float]:
    """Seconds of scoring each of ``family``'s runs: the measured scoring's fit in the code's size, scaled by the
    family's rows (every offline trajectory a context, an upper bound where episodes end early) and varying
    factors over the measured ones. [] for a units file measured before the scoring was."""
    measured = units.get("disentanglement")
    if measured is None:
        return []
    profile = params.selected(profile_name)
    test = [t for t in tasks if t.set in TEST_SETS]
    rows = len(test) * code_rows_per_task(profile)
    scale = (rows / (measured["tasks"] * measured["rows_per_task"])
             * varying_factor_count(test) / max(1, measured["factors"]))
    dims = measured["code_dims"][family]
    return [(measured["fixed_s"] + measured["per_dim_s"] * dims[m]) * scale for m in params.methods
            for _ in range(profile.seeds)]


def predict(params: Params, profile_name: str, units: dict[str, Any], executor: str = "local",
            workers: int | None = None) -> list[StageCost]:
    """Every stage of dvc.yaml for ``profile_name`` on ``executor`` with ``workers`` (local: this machine's cores;
    ray: the cluster's cores; slurm: the array's concurrent jobs, by default one per job)."""
    if executor not in EXECUTORS:
        raise ConfigError("--executor", "unknown executor", got=executor, allowed=EXECUTORS)
    profile = params.selected(profile_name)
    start = units["startup_s"]
    # DVC's work per stage of the one `dvc repro` (measured since 2026-12-22; before, its start stood in for it).
    stage = start.get("dvc_stage", start["dvc"])
    light, heavy = stage + start["light"], stage + start["heavy"]
    analysis = stage + start["analysis"]  # a light stage imports pandas, matplotlib or SciPy
    per_job = start["heavy"] if executor == "slurm" else 0.0  # each array job is a fresh process
    cores = os.cpu_count() or 1

    def slots(configured: int, jobs: int) -> int:
        if executor == "slurm" and workers is None:
            return max(1, jobs)
        return workers or configured or cores

    stages: dict[str, list[Part]] = {}

    def add(name: str, jobs: list[float], n_workers: int, startup: float, on_executor: bool = False,
            worker_start: float = start["heavy"], cold: float = 0.0) -> None:
        """A stage's part; ``on_executor``: its jobs run on the executor (collection, cells, inference), the
        others in the stage's own process. A local or Ray pool of two or more workers spawns them, each paying
        ``worker_start`` (its imports) before its first job; one worker runs the jobs in the stage's process.
        ``cold``: what a process's first job pays on top of the others, once per process that runs jobs."""
        if on_executor:
            jobs = [j + per_job + (cold if executor == "slurm" else 0.0) for j in jobs]
        pooled = executor != "slurm" and min(n_workers, len(jobs)) > 1
        if executor != "slurm" and not pooled:
            startup += cold
        stages.setdefault(name, []).append(Part(jobs, n_workers, startup, worker_start + cold if pooled else 0.0))

    inference: list[float] = []
    published: list[float] = []
    scoring: list[float] = []
    add("tasks", [], 1, start["dvc"])  # DVC's own start, once for the whole `dvc repro`, before its first stage
    family_tasks = {family: _family_tasks(params, profile_name, family) for family in params.families}
    for family, tasks in family_tasks.items():
        add("tasks", [0.0], 1, light)
        # Two stages, the random and the zero-action rollouts, each a process whose first episode starts cold.
        rollout_cold = units.get("rollout_cold_s", {}).get(family, 0.0)
        add("rollouts", rollout_jobs(units, profile, family, len(tasks)), 1, 2 * (light + rollout_cold))
        jobs = collection_jobs(units, params, profile_name, family, len(tasks))
        add("collect", jobs, slots(profile.collect.workers, len(jobs)), heavy, on_executor=True,
            cold=units["collect"][family].get("cold_s", 0.0))
        runs = [run_seconds(units, params, profile_name, m, family, tasks) for m in params.methods
                for _ in range(profile.seeds)]
        add("cells", runs, slots(profile.workers, len(runs)), heavy, on_executor=True)
        test_slots = sum(t.set in TEST_SETS for t in tasks) * profile.metatrain.eval_episodes
        swapped = 2 * evaluation_seconds(units, family, test_slots)  # a deranged and a mean code
        # A unit is a method's every seed on the family (`benchmark.pipeline.inference.measure_unit`): per seed
        # the two swapped evaluations in environments of its own, the policy's codes of the test and training
        # tasks' offline contexts, the two probes of those codes, and the data it loads.
        contexts = sum(t.set in TEST_SETS or t.set == TRAIN_SET for t in tasks) * profile.collect.n_trajectories
        loaded = trainer_task_count(profile, tasks) + sum(t.set in TEST_SETS for t in tasks)  # then the test tasks'
        seed_fixed = (swapped + test_slots * env_build_seconds(units, family)
                      + units.get("inference_probe_s", {}).get(family, 0.0)
                      + load_seconds(units, profile, family, loaded))
        # The oracle also runs one evaluation per factor with that entry of its code centred.
        centred = len(tasks[0].spec.factor_names) * evaluation_seconds(units, family, test_slots)
        inference += [profile.seeds * (seed_fixed + contexts * units["methods"][m].get("context_code_s", 0.0)
                                       + (centred if m == "oracle" else 0.0))
                      for m in params.methods]
        # The codes stage's unit is the same (family, method) with only the loading and the read-out's codes.
        published += [profile.seeds * (load_seconds(units, profile, family, loaded)
                                       + contexts * units["methods"][m].get("context_code_s", 0.0))
                      for m in params.methods]
        scoring += disentanglement_jobs(units, params, profile_name, family, tasks)
    add("inference", inference, slots(0, len(inference)), heavy, on_executor=True)  # every family's units, one pool
    add("codes", published, slots(0, len(published)), heavy, on_executor=True)
    # dvc.yaml's disentanglement stage scores in a pool on the machine that runs dvc, whatever the executor.
    add("disentanglement", scoring, profile.workers or cores, analysis, worker_start=start["analysis"])
    # The identifiability stage's units: every method x seed pretrained on every family, and every method x
    # held-out instance x seed on the synthetic testbed. A testbed measurement times one seed on every held-out
    # instance, so each instance's unit is its share (a units file without the count: one unit for them all).
    identifiability: list[float] = []
    for method in params.methods:
        measured = units["methods"][method]
        encoder_phases = [p for p in measured["phase_lengths"] if p == "encoder" or p.startswith("generator:")]
        if "encoder" in encoder_phases:
            pretraining = sum(measured["phase_lengths"][p] * measured["step_s"].get(p, 0.0) for p in encoder_phases)
            for family, tasks in family_tasks.items():  # each builds a trainer
                loading = load_seconds(units, profile, family, trainer_task_count(profile, tasks))
                identifiability += [pretraining + loading] * profile.seeds
    instances = units.get("testbed_instances", 1)
    identifiability += [(m["per_step_s"] * profile.identifiability_steps + m["fixed_s"]) / instances
                        for name, m in units["testbed_step_s"].items() if name in params.methods
                        for _ in range(units["synthetic_seeds"] * instances)]
    add("identifiability", identifiability, slots(profile.workers, len(identifiability)), heavy, on_executor=True)
    for name in LIGHT_STAGES:
        add(name, [0.0], 1, analysis)
    return [StageCost(name, sum(len(p.jobs) for p in parts), sum(p.core_seconds() for p in parts) / 3600.0,
                      sum(p.wall_seconds() for p in parts) / 3600.0)
            for name, parts in _grouped(stages).items()]


def at_speed(stages: Sequence[StageCost], ratio: float) -> list[StageCost]:
    """``stages`` on a machine ``ratio`` times slower than the one the units were measured on (`benchmark.cost.speed`): every
    unit is CPU-bound, so every hour scales alike."""
    return [dataclasses.replace(s, core_hours=s.core_hours * ratio, wall_hours=s.wall_hours * ratio) for s in stages]


def _grouped(stages: dict[str, list[Part]]) -> dict[str, list[Part]]:
    """The light stages as one row (each is a start-up), the others as they are."""
    grouped = {k: v for k, v in stages.items() if k not in LIGHT_STAGES}
    grouped["light stages"] = [part for k in LIGHT_STAGES for part in stages.get(k, [])]
    return grouped


def resources(units: dict[str, Any], params: Params, profile_name: str) -> dict[str, float]:
    """Peak memory per collection worker and per run, one checkpoint's size and the store's size (MB)."""
    profile = params.selected(profile_name)
    store_mb = sum(len(_family_tasks(params, profile_name, family)) * profile.collect.n_trajectories * HORIZON
                   * units["store_mb_per_transition"][family] for family in params.families)
    return {"collection_worker_peak_mb": max(c["peak_mb"] for c in units["collect"].values()),
            "run_peak_mb": max(m["peak_mb"] for m in units["methods"].values()),
            "checkpoint_mb": max(m["checkpoint_mb"] for m in units["methods"].values()),
            "store_mb_at_most": store_mb}


def sized_family_seconds(units: dict[str, Any], params: Params, profile_name: str, family: str, seeds: int,
                         tasks_per_set: int, episodes: int) -> float:
    """The core-seconds the whole pipeline spends on ``family`` (`predict` over that family alone) with ``seeds``
    seeds, ``tasks_per_set`` tasks in each test set and ``episodes`` evaluation episodes per test task, every other
    size the profile's: the variance study's price of its levers, with every stage that a size reaches (the
    evaluations, the environments and codes of more test tasks, the inference stage's evaluations)."""
    import dataclasses

    profile = params.selected(profile_name)
    sized = dataclasses.replace(
        profile, seeds=seeds,
        splits=dataclasses.replace(profile.splits, n_recombination=tasks_per_set, n_id=tasks_per_set,
                                   n_ood=tasks_per_set),
        metatrain=dataclasses.replace(profile.metatrain, eval_episodes=episodes))
    one = dataclasses.replace(params, families=(family,), profiles={**params.profiles, profile_name: sized})
    return 3600.0 * sum(stage.core_hours for stage in predict(one, profile_name, units))


def family_cost(units: dict[str, Any], params: Params, profile_name: str, family: str) -> Callable[[Any], float]:
    """`sized_family_seconds` of ``family`` as a function of `benchmark.analysis.variance.Sizes` (seeds, tasks,
    episodes), each size predicted once: the variance allocation's price of a candidate."""
    known: dict[tuple[int, int, int], float] = {}

    def cost_of(sizes: Any) -> float:
        key = (sizes.seeds, sizes.tasks, sizes.episodes)
        if key not in known:
            known[key] = sized_family_seconds(units, params, profile_name, family, *key)
        return known[key]
    return cost_of
