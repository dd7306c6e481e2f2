"""The cost model's units, measured on this machine at a profile's shapes (`benchmark.cost.model` reads them).

Every unit is timed on the suite's own components in CPU seconds (one torch thread per process: a core's time, which
another process on the machine does not inflate as it does the wall-clock), each measurement in a fresh process (so
its peak memory is its own), process start-up included:
- a batch of the profile's collector at four short step counts, whose differences give the cost of a warm-up
  step, of a step with SAC's updates and the batch's fixed cost, each batch run twice, so that what the first
  batch of a process pays on top is its own unit;
- a short run of every method at the profile's meta-batch and network sizes, timed iteration by iteration (the
  median per phase, so that checkpoints and the curve's evaluation do not count as steps), with a checkpoint's
  time and size, and the encoding of one offline context for the run's codes;
- per family, an evaluation's policy forward per lock-step and environment step per episode, fitted from two
  evaluations (`EVAL_EPISODES`), and the loading of the test tasks' data (checked against the store's manifest)
  per MB of the store;
- the synthetic testbed's cost per encoder step per method;
- the disentanglement scores of one run's codes at the profile's rows, at two code sizes, and every method's code
  size on every family;
- per family, the construction of one environment (an evaluation builds one per episode slot), an episode of
  each rollout policy (and what a process's first episode pays on top), and the inference stage's two probes of
  one seed's codes at the family's test and training rows;
- DVC's own work per stage of a ``dvc repro``, beyond its one start.

Per-step costs of the methods are measured on one family (the grid's first) and used for all: the families differ
in the first layer's width only. After every unit the machine's speed is read (`benchmark.cost.speed`),
and their median is recorded with the units, so that a prediction can be set to another moment's speed.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import multiprocessing
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from benchmark.common.quick_exit import skip_final_collection
from benchmark.cost.model import UNITS_FORMAT, code_rows_per_task, varying_factor_count
from benchmark.cost.speed import speed_reading
from benchmark.data.config import CollectConfig
from benchmark.pipeline.config import Params, ProfileConfig
from benchmark.tasks.families import HORIZON
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET, Task

ANALYSIS_IMPORTS = "import benchmark.analysis.report, benchmark.analysis.figures.fig5, benchmark.analysis.disentanglement"
"""What a light stage imports before its work (pandas, matplotlib, SciPy): about 2 CPU s, against 0.4 for a bare
``python -m benchmark``."""
STEPS_PER_PHASE = 30
"""Iterations of each phase in a method's timed run: enough for a stable median at every profile's sizes."""
COLLECT_POINTS = {"per-task": (400, 200), "shared": (200, 200)}
"""(warm-up steps W, SAC steps U) of the collector's timed batches: (W, W) and (2W, 2W), warm-up alone, then
(W, W+U) and (W, W+2U). The shared collector's U was 50 until its fits missed mini's collection by -55 % to
+14 % by family: a 50-step difference is 1.5-2.5 CPU s, which a busy core moves by as much. W grows with the
profile's warm-up (`collect_points`)."""
WARMUP_SHARE = 10
"""The collector's timed warm-up difference is at least this fraction (1/10) of the profile's warm-up steps."""
EVAL_EPISODES = (1, 4)
"""Episodes per test task of the two timed evaluations (4 test tasks: 4 and 16 episodes in lock-step), from which
a policy forward per lock-step and an environment step per episode are fitted. One evaluation of 4 episodes,
the earlier measurement, charged each episode a quarter of the forward, which at the paper's 189 episodes in
lock-step is paid once for them all."""
CODE_REPEATS = 10
"""Times the measurement's offline contexts (4 test tasks x 2 trajectories) are encoded, for a median per context."""
ENV_BUILDS = 5
"""Environments of different tasks built for the median construction time, after one untimed build (which pays
the simulator's imports)."""
PROBE_DIMS = 16
"""Code size of the timed inference probes: the policy's codes have 1 to 40 dimensions, and the k-nearest-neighbour
probe's distances, most of its time, grow with the rows squared far more than with the dimensions."""
DVC_STAGES = (1, 7)
"""Stages of the two timed ``dvc repro`` runs of a chain of trivial stages, whose difference is DVC's work per stage
(checking the stage, running its shell, hashing and caching its output, writing the lock)."""
SCORED_DIMS = (4, 16)
"""Code sizes of the two timed disentanglement scorings (the methods' codes have 1 to 40 dimensions): the trees of
DCI's fits grow with the code's dimensions, the rest of the scores hardly."""


def collect_points(collector: str, warmup_steps: int) -> tuple[int, int]:
    """(W, U) of the collector's timed batches for a profile with ``warmup_steps`` random steps per task: W is
    `COLLECT_POINTS`' or a tenth of the warm-up, whichever is larger. Where the warm-up is most of a batch
    (paper-shapes: 40k random steps, then 100 updates) its cost is most of the prediction, and a 400-step
    difference is 0.2-1.6 CPU s for 8 tasks, about as much as a busy core moves a batch by."""
    warmup, updates = COLLECT_POINTS[collector]
    return max(warmup, warmup_steps // WARMUP_SHARE), updates


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _family_tasks(family: str, profile: ProfileConfig) -> list[Task]:
    from benchmark.tasks.families import get_family
    from benchmark.tasks.splits import build_family_tasks
    return build_family_tasks(get_family(family, where="family"), profile.splits, seed=profile.seed)


def _collect_batch(family: str, profile: ProfileConfig, warmup: int, steps: int) -> dict[str, float]:
    """One batch of the profile's collector (per-task: ``batch_tasks`` tasks; shared: every task of the family)
    for ``steps`` environment steps, ``warmup`` of them random; keeping one trajectory per task. Run twice in
    this fresh process: ``seconds`` is the second, warm batch, as a collection worker runs every batch after its
    first; ``cold_s`` what the first paid on top (torch's and the simulator's first calls), once per worker."""
    from benchmark.data.collect import plan_jobs, run_job

    config = dataclasses.replace(profile.collect, sac_steps=steps, warmup_steps=warmup, n_trajectories=1, workers=1)
    tasks = _family_tasks(family, profile)
    times = []
    for _ in range(2):
        with tempfile.TemporaryDirectory() as store:
            job = plan_jobs(tasks, config, profile.seed, store)[0]
            start = time.process_time()
            run_job(job)
            times.append(time.process_time() - start)
    return {"seconds": times[1], "cold_s": max(0.0, times[0] - times[1]), "tasks": len(job.tasks),
            "peak_mb": _peak_mb()}


def _measurement_store(family: str, profile: ProfileConfig, store: str) -> tuple[list[Task], float]:
    """A small store of random-action data for the timed runs: ``meta_batch_tasks`` training tasks and four test
    tasks, two trajectories each (a step's cost does not depend on how much data a task has); with the store's
    MB per stored transition (of a family whose episodes do not end early, an upper bound elsewhere)."""
    from benchmark.data.collect import collect

    tasks = _family_tasks(family, profile)
    train = [t for t in tasks if t.set == TRAIN_SET][:profile.metatrain.meta_batch_tasks]
    test = [t for t in tasks if t.set in profile.curve_sets][:4]
    config = CollectConfig(collector="per-task", sac_steps=2 * HORIZON + 1, warmup_steps=2 * HORIZON, n_trajectories=2,
                           batch_tasks=8, workers=1, sac=profile.collect.sac)
    collect([*train, *test], config, seed=profile.seed, store=store, log=lambda _: None)
    stored = sum(path.stat().st_size for path in Path(store).glob("*.npz"))
    return [*train, *test], stored / 2**20 / (len(train) + len(test)) / (config.n_trajectories * HORIZON)


def _timed_run(family: str, profile: ProfileConfig, method: str, method_overrides: dict[str, object],
               store: str, tasks: Sequence[Task]) -> dict[str, Any]:
    """A method's short run at the profile's sizes: the median seconds per iteration of each phase, a checkpoint's
    seconds and bytes, the evaluation's seconds per environment step, and the phases' lengths at the profile's own
    step counts."""
    import torch

    from benchmark.data.store import read_store_manifest
    from benchmark.learning.evaluation import Evaluator
    from benchmark.learning.registry import parse_method_config
    from benchmark.learning.training import phase_schedule
    from benchmark.pipeline.runs import build_trainer, load_data

    own = parse_method_config(method, method_overrides, family=family)
    short_overrides = dict(method_overrides)
    if "generator_steps" in {f.name for f in dataclasses.fields(own)}:
        short_overrides["generator_steps"] = STEPS_PER_PHASE
    short = dataclasses.replace(profile.metatrain, pretrain_steps=STEPS_PER_PHASE, behaviour_steps=STEPS_PER_PHASE,
                                meta_steps=STEPS_PER_PHASE, eval_every=10 * STEPS_PER_PHASE,
                                checkpoint_every=10 * STEPS_PER_PHASE)
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = build_trainer(method, parse_method_config(method, short_overrides, family=family), tasks, store,
                                short, profile.seed, 0, run_dir, profile.curve_sets)
        lengths = {s.name: s.stop - s.start for s in phase_schedule(trainer.encoder, profile.metatrain)}
        if "generator_steps" in short_overrides:
            lengths = {name: (own.generator_steps if name.startswith("generator:") else n)
                       for name, n in lengths.items()}
        times: dict[str, list[float]] = {}
        last = [time.process_time()]

        def tick(iteration: int) -> None:
            now = time.process_time()
            times.setdefault(trainer.phase_at(iteration - 1).name, []).append(now - last[0])
            last[0] = time.process_time()

        trainer.train(on_iteration=tick)
        saves = []
        for _ in range(3):
            start = time.process_time()
            trainer.save_checkpoint()
            saves.append(time.process_time() - start)
        checkpoint_bytes = (Path(run_dir) / "checkpoint.pt").stat().st_size
        test = [t for t in tasks if t.set != TRAIN_SET]
        start = time.process_time()
        data = load_data(store, test, short.device, method)
        load_s = time.process_time() - start
        entries = read_store_manifest(store)["tasks"]
        loaded_mb = sum(entries[t.task_id]["bytes"] for t in test) / 2**20
        points = []
        for episodes in EVAL_EPISODES:
            evaluator = Evaluator(data, episodes, 0, short.context_size)  # its environments are built untimed
            start = time.process_time()
            result = evaluator.run(trainer.encoder, trainer.brac)
            points.append((time.process_time() - start, max(e.length for e in result.episodes),
                           sum(e.length for e in result.episodes)))
        # The codes of every test task's offline data in disjoint contexts (codes.npz's episode -1 rows): one
        # encoder call per context, 12-32 s of a paper-shapes run on halfcheetah-vel's 103 evaluated tasks.
        per_context = []
        for _ in range(CODE_REPEATS):
            start = time.process_time()
            contexts, _ = evaluator.offline_context_codes(trainer.encoder)
            per_context.append((time.process_time() - start) / max(1, len(contexts)))
    call_s, slot_step_s = _evaluation_fit(points)
    return {"step_s": {name: statistics.median(v) for name, v in times.items()}, "phase_lengths": lengths,
            "checkpoint_s": statistics.median(saves), "checkpoint_mb": checkpoint_bytes / 2**20,
            "eval_step_s": slot_step_s, "eval_call_s": call_s, "eval_slots": [len(test) * e for e in EVAL_EPISODES],
            "context_code_s": statistics.median(per_context), "load_s_per_mb": load_s / loaded_mb,
            "peak_mb": _peak_mb(), "torch_threads": torch.get_num_threads()}


def _evaluation_fit(points: Sequence[tuple[float, int, int]]) -> tuple[float, float]:
    """(seconds per lock-step, seconds per environment step) from two evaluations' (seconds, lock-steps,
    environment steps): an evaluation steps every live episode in lock-step with one batched policy forward,
    so its cost is a forward per lock-step plus an environment step per live episode. A noisy pair that makes
    either negative is read as environment steps alone (an upper bound)."""
    (t1, calls1, steps1), (t2, calls2, steps2) = points
    det = calls1 * steps2 - calls2 * steps1
    if det != 0:
        call_s, slot_step_s = (t1 * steps2 - t2 * steps1) / det, (calls1 * t2 - calls2 * t1) / det
        if call_s >= 0 and slot_step_s >= 0:
            return call_s, slot_step_s
    return 0.0, t2 / steps2


def _testbed_seconds(method: str, steps: int, settings: dict[str, object]) -> float:
    """One seed of ``method`` on every held-out testbed instance at ``steps`` encoder steps (and the stage's own
    curve cadence), timed."""
    from benchmark.testbed.table import identifiability_table
    from benchmark.testbed.training import TestbedTraining

    start = time.process_time()
    identifiability_table([method], [0], TestbedTraining(steps=steps), {method: settings})
    return time.process_time() - start


def _scoring_seconds(tasks: int, rows_per_task: int, dims: int, factors: int) -> float:
    """The CPU seconds of one run's disentanglement scores (`benchmark.analysis.disentanglement.score_run`: DCI's
    fits, MIG, SAP and the probe, of the codes and of a random code of their size) on ``tasks`` x
    ``rows_per_task`` codes of ``dims`` dimensions and ``factors`` factors. The codes are random: the trees'
    cost depends on the rows and columns they split, not on what the columns hold."""
    import numpy as np

    from benchmark.analysis.disentanglement import DisentanglementConfig, score_run
    from benchmark.analysis.run_codes import RunCodes

    rng = np.random.default_rng(0)
    task = np.repeat(np.arange(tasks), rows_per_task)
    run = RunCodes(method="timing", family="timing", seed=0, task_id=np.array([f"t{i}" for i in task]),
                   set=np.full(len(task), "id"), episode=np.zeros(len(task), dtype=np.int64),
                   z=rng.standard_normal((len(task), dims)).astype(np.float32), policy_dims=np.arange(dims),
                   factor_names=tuple(f"f{k}" for k in range(factors)),
                   factors=rng.uniform(0.5, 1.5, (tasks, factors))[task])
    start = time.process_time()
    score_run(run, DisentanglementConfig(sets=("id",)))
    return time.process_time() - start


def _code_sizes(families: Sequence[str], profile: ProfileConfig, methods: Sequence[str]) -> dict[str, dict[str, int]]:
    """Per family, each method's code size (the dimensions of ``codes.npz``'s z) at the profile's settings."""
    from benchmark.learning.registry import build_encoder, parse_method_config
    from benchmark.tasks.envs import make_env

    sizes = {}
    for family in families:
        env = make_env(_family_tasks(family, profile)[0])
        obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
        env.close()
        sizes[family] = {method: build_encoder(method, obs_dim, act_dim, parse_method_config(
            method, dict(profile.method_configs.get(method, {})), family=family)).latent_dim for method in methods}
    return sizes


def _env_build_seconds(family: str, profile: ProfileConfig) -> float:
    """The median CPU seconds of building one environment of ``family`` (`ENV_BUILDS` tasks, after one untimed)."""
    from benchmark.tasks.envs import make_env

    tasks = _family_tasks(family, profile)
    make_env(tasks[0]).close()
    times = []
    for task in tasks[1:1 + ENV_BUILDS]:
        start = time.process_time()
        env = make_env(task)
        times.append(time.process_time() - start)
        env.close()
    return statistics.median(times)


def _rollout_seconds(family: str, profile: ProfileConfig) -> tuple[dict[str, float], float]:
    """Per rollout policy, the median CPU seconds of one episode of the rollout stages (`ENV_BUILDS` tasks, after
    a first one): its environment's construction and its steps, as long as the policy keeps the episode alive
    (random actions topple walker and hopper in tens of steps). Then what the process's first episode paid on
    top of a warm one (its simulator's imports and first model compile), which each rollout stage pays once."""
    start = time.process_time()
    from benchmark.tasks.rollout import POLICIES, fixed_policy_episode

    tasks = _family_tasks(family, profile)
    fixed_policy_episode(tasks[0], profile.seed, 0, "random")
    first = time.process_time() - start
    seconds = {}
    for policy in POLICIES:
        times = []
        for task in tasks[1:1 + ENV_BUILDS]:
            start = time.process_time()
            fixed_policy_episode(task, profile.seed, 0, policy)
            times.append(time.process_time() - start)
        seconds[policy] = statistics.median(times)
    return seconds, max(0.0, first - seconds["random"])


def _probe_seconds(family: str, profile: ProfileConfig) -> float:
    """The CPU seconds of the inference stage's read-out (`benchmark.analysis.factor_readout.measure_readout`:
    both probes, their nulls and bootstraps) of one seed: fitted on the training tasks' codes and scored on the
    test tasks', one context per offline trajectory (an upper bound where episodes end early), in `PROBE_DIMS`
    dimensions. The codes are random: the read-out's cost is in its rows."""
    import numpy as np

    from benchmark.analysis.factor_readout import MAX_CONTEXTS_PER_TASK, measure_readout

    rng = np.random.default_rng(0)
    tasks = _family_tasks(family, profile)
    test = [t for t in tasks if t.set in TEST_SETS]
    train = [t for t in tasks if t.set == TRAIN_SET]
    # One context per trajectory, at most as many as the read-out keeps.
    contexts = min(profile.collect.n_trajectories, MAX_CONTEXTS_PER_TASK)
    test_rows = np.repeat(np.arange(len(test)), contexts)
    train_rows = np.repeat(np.arange(len(train)), contexts)
    start = time.process_time()
    measure_readout(rng.standard_normal((len(train_rows), PROBE_DIMS)), train_rows, train,
                    rng.standard_normal((len(test_rows), PROBE_DIMS)), test_rows, test, rng)
    return time.process_time() - start


def _dvc_repro_seconds(stages: int) -> float:
    """The CPU seconds of ``dvc repro`` (DVC and the stages' shells) of a chain of ``stages`` trivial stages, each
    writing a small cached output that the next depends on, in a new DVC project without git."""
    dvc = str(Path(sys.executable).parent / "dvc")
    lines = ["stages:"]
    for i in range(stages):
        lines += [f"  s{i}:", f"    cmd: echo {i} > out{i}", "    outs:", f"      - out{i}"]
        if i:
            lines += ["    deps:", f"      - out{i - 1}"]
    with tempfile.TemporaryDirectory() as project:
        env = {**os.environ, "DVC_NO_ANALYTICS": "1"}
        subprocess.run([dvc, "init", "--no-scm", "-q"], cwd=project, check=True, capture_output=True, env=env)
        Path(project, "dvc.yaml").write_text("\n".join(lines) + "\n", encoding="utf-8")
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([dvc, "repro", "-q"], cwd=project, check=True, capture_output=True, env=env)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def _dvc_stage_seconds(repeats: int = 3) -> float:
    """DVC's CPU seconds per stage of a ``dvc repro`` beyond its one start: the difference of two chains'
    (`DVC_STAGES`), each the median of ``repeats``."""
    few, many = (statistics.median(_dvc_repro_seconds(n) for _ in range(repeats)) for n in DVC_STAGES)
    return max(0.0, (many - few) / (DVC_STAGES[1] - DVC_STAGES[0]))


def _startup_seconds(command: Sequence[str], repeats: int = 3) -> float:
    """The median CPU seconds (user and system) of ``command``, a process start with its imports, over ``repeats``
    runs."""
    runs = []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(command, check=True, capture_output=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        runs.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return statistics.median(runs)


def _set_torch_threads(threads: int) -> None:
    """A measuring process's set-up: the stage's thread count, and the quick exit of every stage process
    (`benchmark.common.quick_exit`), which a unit's own timing never includes."""
    import torch
    torch.set_num_threads(threads)
    skip_final_collection()


def _in_fresh_process(threads: int, function: Callable[..., Any], *args: Any) -> Any:
    """``function(*args)`` in a new process with ``threads`` torch threads, as the stage it times sets them: its
    peak memory is its own, and its imports start cold as a stage's. (Left at torch's default of one thread per
    core, a testbed run on a busy 2-core machine spun for 34x the CPU seconds of one thread: 85 s against 2.5.)"""
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=context, initializer=_set_torch_threads,
                                                initargs=(threads,)) as pool:
        return pool.submit(function, *args).result()


def measure_units(params: Params, profile_name: str, families: Sequence[str], methods: Sequence[str],
                  selection_settings: dict[str, dict[str, object]],
                  progress: Callable[[str], None] = print, startup_repeats: int = 3) -> dict[str, Any]:
    """Every unit of the cost model at ``profile_name``'s shapes (module docstring), as the units file's content.
    Each start-up unit is the median of ``startup_repeats`` process starts (3: one start can catch a cold disk
    cache; the test suite takes 1, for it checks what is measured, not how precisely)."""
    from benchmark.common.provenance import cpu_capability
    from benchmark.testbed.instances import HELD_OUT_INSTANCES
    from benchmark.testbed.table import SYNTHETIC_SEEDS
    from benchmark.testbed.training import has_encoder_phase

    profile = params.selected(profile_name)
    collect_threads, run_threads = profile.collect.torch_threads, profile.metatrain.torch_threads
    bin_dir = Path(sys.executable).parent
    units: dict[str, Any] = {
        "format": UNITS_FORMAT, "profile": profile_name,
        "machine": {"cpu": platform.processor() or platform.machine(), "cpu_capability": cpu_capability(),
                    "python": platform.python_version()},
        "startup_s": {"light": _startup_seconds([sys.executable, "-m", "benchmark", "--help"], startup_repeats),
                      "heavy": _startup_seconds([sys.executable, "-c", "import benchmark.pipeline.runs"],
                                                startup_repeats),
                      "dvc": _startup_seconds([str(bin_dir / "dvc"), "--version"], startup_repeats),
                      "analysis": _startup_seconds([sys.executable, "-c", ANALYSIS_IMPORTS], startup_repeats),
                      "dvc_stage": _dvc_stage_seconds(startup_repeats)},
        "collect": {}, "methods": {}, "eval_step_s": {}, "eval_call_s": {}, "testbed_step_s": {},
        "store_mb_per_transition": {}, "env_build_s": {}, "inference_probe_s": {}, "load_s_per_mb": {},
        "rollout_episode_s": {}, "rollout_cold_s": {},
        "synthetic_seeds": SYNTHETIC_SEEDS, "testbed_instances": len(HELD_OUT_INSTANCES)}
    progress(f"cost: process start-up {units['startup_s']}")
    loads: list[float] = []
    speeds: list[float] = []

    def measured(threads: int, function: Callable[..., Any], *args: Any) -> Any:
        """One unit in a fresh process, with the machine's 1-minute load average and its speed noted after it: a
        unit measured beside other work reads high (contention slows the measuring process too, and its CPU
        time does not subtract it), so the units file says how busy the machine was, and how fast. After, not
        before: the average decays over about a minute, so a reading taken first still counts work that stopped
        just before."""
        result = _in_fresh_process(threads, function, *args)
        loads.append(os.getloadavg()[0])
        speeds.append(speed_reading())
        return result

    warmup, updates = collect_points(profile.collect.collector, profile.collect.warmup_steps)
    for family in families:
        # Warm-up alone at W and 2W steps, then W warm-up steps with U and 2U SAC steps: each cost is a difference
        # of two batches that differ in it alone. (Fitted from (W, W+U) and (2W, 2W+U), the warm-up's difference
        # carried the U updates' drift: 3.75 ms per halfcheetah lock-step, where the warm-up alone takes 0.42.)
        points = [(warmup, warmup), (2 * warmup, 2 * warmup), (warmup, warmup + updates),
                  (warmup, warmup + 2 * updates)]
        short, long, a, b = (measured(collect_threads, _collect_batch, family, profile, w, s) for w, s in points)
        # Differences of timed batches: a noisy machine can make one negative at small step counts; a cost is not.
        warm = max(0.0, (long["seconds"] - short["seconds"]) / warmup)
        step = max(0.0, (b["seconds"] - a["seconds"]) / updates)
        units["collect"][family] = {
            "collector": profile.collect.collector, "batch_tasks": a["tasks"], "sac_step_s": step,
            "warmup_step_s": warm, "fixed_s": max(0.0, short["seconds"] - warmup * warm),
            "cold_s": statistics.median(r["cold_s"] for r in (short, long, a, b)),
            "peak_mb": max(r["peak_mb"] for r in (short, long, a, b))}
        units["env_build_s"][family] = measured(1, _env_build_seconds, family, profile)
        units["rollout_episode_s"][family], units["rollout_cold_s"][family] = measured(
            1, _rollout_seconds, family, profile)
        units["inference_probe_s"][family] = measured(1, _probe_seconds, family, profile)
        progress(f"cost: {family} collection {units['collect'][family]}, an environment's construction "
                 f"{units['env_build_s'][family]:.3f} s, inference probes {units['inference_probe_s'][family]:.1f} s")
    with tempfile.TemporaryDirectory() as store:
        reference = families[0]
        tasks, units["store_mb_per_transition"][reference] = measured(
            collect_threads, _measurement_store, reference, profile, store)
        for method in methods:
            units["methods"][method] = measured(run_threads, _timed_run, reference, profile, method,
                                                dict(profile.method_configs.get(method, {})), store, tasks)
            progress(f"cost: {method} {units['methods'][method]['step_s']}")
    for family in families[1:]:
        with tempfile.TemporaryDirectory() as store:
            tasks, units["store_mb_per_transition"][family] = measured(
                collect_threads, _measurement_store, family, profile, store)
            timed = measured(run_threads, _timed_run, family, profile, "task-blind", {}, store, tasks)
            units["eval_step_s"][family], units["eval_call_s"][family] = timed["eval_step_s"], timed["eval_call_s"]
            units["load_s_per_mb"][family] = timed["load_s_per_mb"]
    first = units["methods"].get("task-blind", next(iter(units["methods"].values())))
    units["eval_step_s"][families[0]], units["eval_call_s"][families[0]] = first["eval_step_s"], first["eval_call_s"]
    units["load_s_per_mb"][families[0]] = first["load_s_per_mb"]
    # One run's disentanglement scores at the reference family's rows, and each method's code size on every family.
    test_tasks = [t for t in _family_tasks(families[0], profile) if t.set in TEST_SETS]
    rows_per_task = code_rows_per_task(profile)
    factors = varying_factor_count(test_tasks)
    small, large = (measured(1, _scoring_seconds, len(test_tasks), rows_per_task, d, factors) for d in SCORED_DIMS)
    per_dim = max(0.0, (large - small) / (SCORED_DIMS[1] - SCORED_DIMS[0]))
    units["disentanglement"] = {
        "tasks": len(test_tasks), "rows_per_task": rows_per_task, "factors": factors, "per_dim_s": per_dim,
        "fixed_s": max(0.0, small - SCORED_DIMS[0] * per_dim),
        "code_dims": _in_fresh_process(1, _code_sizes, families, profile, methods)}  # read, not timed
    progress(f"cost: disentanglement per run {small:.1f} s at {SCORED_DIMS[0]} dimensions, {large:.1f} s at "
             f"{SCORED_DIMS[1]}")
    steps = profile.identifiability_steps
    for method in methods:
        if not has_encoder_phase(method):
            continue
        few, more = max(1, steps // 20), max(2, steps // 5)
        settings = selection_settings.get(method, {})
        shorter = measured(run_threads, _testbed_seconds, method, few, settings)
        longer = measured(run_threads, _testbed_seconds, method, more, settings)
        per_step = max(0.0, (longer - shorter) / (more - few))
        units["testbed_step_s"][method] = {"per_step_s": per_step, "fixed_s": max(0.0, shorter - few * per_step)}
    progress(f"cost: testbed {units['testbed_step_s']}")
    units["machine"]["cores"] = os.cpu_count() or 1
    units["machine"]["load_average_max"] = round(max(loads, default=0.0), 2)
    units["machine"]["speed_s"] = round(statistics.median(speeds), 4)
    units["machine"]["speed_s_range"] = [round(min(speeds), 4), round(max(speeds), 4)]
    return units
