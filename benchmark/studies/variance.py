"""The variance study, part 1: the runs. Where a claim's noise comes from, measured on the tuning draw.

A claim compares two methods' scores in one cell (a family's test set). Across seeds its paired difference
moves for four reasons, and each reason is a lever with its own price:

- **the training seed** (initial weights, batches): more seeds;
- **the evaluation draw** (start states, the offline contexts the code is inferred from): more episodes;
- **the test-task sample** (which tasks form a set): more test tasks, which costs evaluation and their data;
- **the data draw** (the collector's trajectories): every seed of a family trains on one dataset, so no
  number of seeds averages it; the dear lever is a re-collection, the cheap one a bootstrap of the
  trajectories.

On each family the study trains every method of ``METHODS`` on three data versions of the profile's tasks
(`VERSIONS`: the collection itself, a bootstrap of its trajectories per task, and a re-collection with another
collection seed), for that version's number of seeds. Seed k of every version starts from the same weights and
is evaluated with the same evaluation draws, so that versions compare at common random numbers, and every
method of a seed shares them, so that the claims' differences stay paired. Each run is evaluated:

- ``final``: the profile's own evaluation (what the pipeline scores);
- ``redraw-j`` (j = 1 .. `EVAL_REDRAWS`): the same checkpoint on the same tasks, with new evaluation seeds;
- ``fresh``: the same checkpoint on freshly drawn test tasks of every set (`FRESH_TASKS_PER_SET` each, drawn as
  the split draws its sets, beside the same training tasks), whose data the same collector process makes;
- ``curve-<step>``: the learning curve's evaluations (the same draws at every checkpoint), which say whether
  a run's score swings between checkpoints (the scoring rule).

Every episode's return is one row of `EPISODE_COLUMNS`; `benchmark.analysis.variance` splits their variance.
A killed study resumes: stores and runs are kept below ``work_dir``, and each run's rows are one file there.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.common import seeding
from benchmark.common.io import atomic_write_text, csv_text
from benchmark.data.collect import collect
from benchmark.data.store import (
    TaskDataset,
    load_task_dataset,
    read_store_manifest,
    write_store_manifest,
    write_task_dataset,
)
from benchmark.learning.evaluation import Evaluator
from benchmark.pipeline.config import ProfileConfig
from benchmark.pipeline.runs import build_trainer, evaluate_run, is_evaluated, load_data, load_trained
from benchmark.studies.method_pilot import REFERENCE_POLICIES, TABLE1_METHODS, pilot_method_config
from benchmark.tasks.families import get_family
from benchmark.tasks.manifest import TRAIN_SET, Task, make_task
from benchmark.tasks.splits import build_family_tasks, draw_test_sets

METHODS = (*TABLE1_METHODS, *REFERENCE_POLICIES)
"""Table 1's methods and the two references: the claims of Table 1 pair CATAL with each baseline, and the
references carry the method-independent evidence the allocation may use."""
VERSIONS = {"original": 3, "bootstrap": 2, "recollected": 2}
"""Data version -> seeds trained on it. The original carries the seed and evaluation components with 2 df per
contrast; the two others carry one data contrast each against the original's seeds 0 and 1."""
EVAL_REDRAWS = 2
FRESH_TASKS_PER_SET = 8
"""Fresh test tasks per set: enough to split a set's task-to-task variance from the runs' own, and at most the
11 level combinations that a 16-task training set leaves for recombination (3 factors at 3 levels)."""
FRESH_INDEX_OFFSET = 100
"""Fresh tasks are numbered from here, so that their ids never meet the profile's own test tasks (an evaluation
shares built environments by task id)."""
EPISODE_COLUMNS = ("family", "version", "method", "seed", "evaluation", "set", "task_id", "episode", "return")
CPU_COLUMNS = ("family", "version", "method", "seed", "part", "cpu_seconds")
"""Measured CPU seconds of each store (``method`` empty) and of each run's training and of each added
evaluation: the study's own price list beside the cost model's units."""
RUN_ROWS = "variance_episodes.csv"
RUN_CPU = "variance_cpu.json"


def study_profile(profile: ProfileConfig) -> ProfileConfig:
    """The profile without probe sets (no figure reads them here) and with one collection worker; training and
    evaluation sizes are the profile's own, learning curve included."""
    return dataclasses.replace(profile, splits=dataclasses.replace(profile.splits, probes={}),
                               collect=dataclasses.replace(profile.collect, workers=1))


def fresh_test_tasks(family: str, profile: ProfileConfig, train: Sequence[Task]) -> list[Task]:
    """`FRESH_TASKS_PER_SET` new tasks of every test set, drawn as `benchmark.tasks.splits` draws each set but
    from the study's own stream, beside the same training tasks."""
    spec = get_family(family, where="family")
    seed = seeding.int_seed(profile.seed, "variance", "fresh-tasks")
    splits = dataclasses.replace(profile.splits, n_recombination=FRESH_TASKS_PER_SET, n_id=FRESH_TASKS_PER_SET,
                                 n_ood=FRESH_TASKS_PER_SET)
    drawn = draw_test_sets(spec, splits, seed, train)
    return [make_task(family, t.set, FRESH_INDEX_OFFSET + int(t.task_id.rsplit("/", 1)[1]), dict(t.factors))
            for t in drawn]


def bootstrap_store(source: Path, store: Path, tasks: Sequence[Task], seed: int) -> None:
    """Every task's trajectories resampled with replacement (as many as it holds), written as a store beside
    ``source``: the data draw's cheap stand-in. Each task's file is written once and kept."""
    manifest = read_store_manifest(store)
    source_manifest = read_store_manifest(source)
    if set(manifest["tasks"]) >= {t.task_id for t in tasks}:
        return
    store.mkdir(parents=True, exist_ok=True)
    entries = {}
    for task in tasks:
        data = load_task_dataset(source, task)
        bounds = data.episode_bounds()
        picks = seeding.rng(seed, "variance", "bootstrap", task.task_id).integers(0, len(bounds), len(bounds))
        rows = np.concatenate([np.arange(*bounds[k]) for k in picks])
        arrays = {name: np.ascontiguousarray(values[rows]) for name, values in data.arrays.items()}
        entries[task.task_id] = write_task_dataset(store, TaskDataset(task=task, arrays=arrays))
    write_store_manifest(store, {"format": source_manifest["format"], "versions": source_manifest["versions"],
                                 "collector": {**source_manifest["collector"], "bootstrap_of": str(source)},
                                 "tasks": dict(sorted(entries.items()))})


def _timed(work: Callable[[], object]) -> float:
    start = time.process_time()
    work()
    return time.process_time() - start


@dataclasses.dataclass(frozen=True)
class FamilyData:
    """One family's tasks and stores: the profile's tasks, the fresh test tasks, a store per version, each built
    the first time a run needs it (`ensure`), so that a study resumed from its published rows builds only the
    stores its remaining runs read."""

    family: str
    tasks: list[Task]
    fresh: list[Task]
    stores: dict[str, Path]
    builders: dict[str, Callable[[], object]]
    progress: Callable[[str], None]

    def ensure(self, version: str) -> Path:
        """``version``'s store (or ``fresh-tasks``), built once with its CPU seconds recorded beside it."""
        if version == "bootstrap":
            self.ensure("original")
        store = self.stores[version]
        record = store / RUN_CPU
        if not record.exists():
            self.progress(f"variance {self.family}: building the {version} store (minutes)")
            store.mkdir(parents=True, exist_ok=True)
            atomic_write_text(record, json.dumps({"cpu_seconds": _timed(self.builders[version])}) + "\n")
        return store

    def recorded(self, version: str) -> dict[str, object]:
        """The `CPU_COLUMNS` row of a built store."""
        seconds = json.loads((self.stores[version] / RUN_CPU).read_text(encoding="utf-8"))["cpu_seconds"]
        return {"family": self.family, "version": version, "method": "", "seed": -1, "part": "store",
                "cpu_seconds": seconds}


def prepare_family(family: str, profile: ProfileConfig, work_dir: Path,
                   progress: Callable[[str], None]) -> FamilyData:
    """The family's tasks and how each store is made: the original and the re-collected collection, the
    bootstrap of the original, and the fresh test tasks' collection."""
    tasks = build_family_tasks(get_family(family, where="family"), profile.splits, seed=profile.seed)
    train = [t for t in tasks if t.set == TRAIN_SET]
    fresh = fresh_test_tasks(family, profile, train)
    root = work_dir / family / "stores"
    stores = {version: root / version for version in (*VERSIONS, "fresh-tasks")}
    recollect_seed = seeding.int_seed(profile.seed, "variance", "recollection")
    builders: dict[str, Callable[[], object]] = {
        "original": lambda: collect(tasks, profile.collect, seed=profile.seed, store=stores["original"],
                                    log=lambda _: None),
        "recollected": lambda: collect(tasks, profile.collect, seed=recollect_seed, store=stores["recollected"],
                                       log=lambda _: None),
        "bootstrap": lambda: bootstrap_store(stores["original"], stores["bootstrap"], tasks, profile.seed),
        # The fresh tasks' contexts come from the collector that made the evaluated tasks' data: one agent on
        # the training tasks and the (fresh) test tasks, at the profile's collection seed.
        "fresh-tasks": lambda: collect([*train, *fresh], profile.collect, seed=profile.seed,
                                       store=stores["fresh-tasks"], log=lambda _: None),
    }
    return FamilyData(family, tasks, fresh, stores, builders, progress)


def evaluation_seed(profile: ProfileConfig, family: str, seed: int, draw: int) -> int:
    """The evaluation seed of redraw ``draw`` of seed ``seed``: shared by every method and data version of the
    seed (paired claims), never by two seeds."""
    return seeding.int_seed(profile.seed, "variance", "evaluation", family, seed, draw)


def run_unit(family: str, profile: ProfileConfig, data: FamilyData, version: str, method: str, seed: int,
             work_dir: Path, progress: Callable[[str], None]) -> tuple[pd.DataFrame, dict[str, float]]:
    """Train (or resume) one run on ``version``'s data and evaluate it every way (`EPISODE_COLUMNS`); its rows
    and CPU seconds are kept in the run's directory, so that a finished unit is read back, not rerun."""
    run_dir = work_dir / family / "runs" / version / method / f"seed{seed}"
    rows_path, cpu_path = run_dir / RUN_ROWS, run_dir / RUN_CPU
    if rows_path.exists() and cpu_path.exists():
        return pd.read_csv(rows_path), json.loads(cpu_path.read_text(encoding="utf-8"))
    store = data.ensure(version)
    fresh_store = data.ensure("fresh-tasks")
    config = pilot_method_config(family, profile, method, {})
    trainer = build_trainer(method, config, data.tasks, store, profile.metatrain, profile.seed, seed, run_dir,
                            profile.curve_sets)
    cpu: dict[str, float] = {}
    if is_evaluated(trainer):
        load_trained(trainer, log=lambda _: None)
        cpu["train"] = float("nan")  # trained before this study recorded it
    else:
        def train() -> None:
            trainer.try_resume(log=lambda _: None)
            trainer.train()
            evaluate_run(trainer, data.tasks, store, log=progress)
        cpu["train"] = _timed(train)
    episodes = profile.metatrain.eval_episodes
    rows: list[tuple[object, ...]] = []
    returns = pd.read_csv(run_dir / "returns.csv")
    rows += [("final", r.set, r.task_id, r.episode, r["return"]) for _, r in returns.iterrows()]
    rows += [(f"curve-{step}", s, task, e, ret) for step, s, task, e, ret, _ in trainer.curve_rows]
    test = [t for t in data.tasks if t.set != TRAIN_SET]
    test_data = load_data(store, test, profile.metatrain.device, method)
    start = time.process_time()
    for draw in range(1, EVAL_REDRAWS + 1):
        evaluator = Evaluator(test_data, episodes, evaluation_seed(profile, family, seed, draw),
                              profile.metatrain.context_size, trainer.env_cache)
        rows += [(f"redraw-{draw}", e.set, e.task_id, e.episode, e.episode_return)
                 for e in evaluator.run(trainer.encoder, trainer.brac).episodes]
    cpu["redraws"] = time.process_time() - start
    start = time.process_time()
    fresh_data = load_data(fresh_store, data.fresh, profile.metatrain.device, method)
    evaluator = Evaluator(fresh_data, episodes, evaluation_seed(profile, family, seed, 0),
                          profile.metatrain.context_size, None)
    rows += [("fresh", e.set, e.task_id, e.episode, e.episode_return)
             for e in evaluator.run(trainer.encoder, trainer.brac).episodes]
    cpu["fresh"] = time.process_time() - start
    frame = pd.DataFrame([(family, version, method, seed, *row) for row in rows], columns=list(EPISODE_COLUMNS))
    atomic_write_text(rows_path, csv_text(list(EPISODE_COLUMNS), frame.itertuples(index=False, name=None)))
    atomic_write_text(cpu_path, json.dumps(cpu, sort_keys=True) + "\n")
    final = frame[frame["evaluation"] == "final"]["return"].mean()
    progress(f"variance {family} {version} {method} seed {seed}: final score {final:.1f}")
    return pd.read_csv(rows_path), cpu


def units(methods: Sequence[str]) -> list[tuple[str, int, str]]:
    """(version, seed, method) in the order the study trains them: seed by seed, so that a study stopped early
    holds whole seeds (every method paired) rather than whole methods."""
    return [(version, seed, method) for version, seeds in VERSIONS.items() for seed in range(seeds)
            for method in methods]


def variance_study(family: str, profile: ProfileConfig, methods: Sequence[str], work_dir: str | Path,
                   progress: Callable[[str], None] = print,
                   on_unit: Callable[[pd.DataFrame, pd.DataFrame], None] | None = None,
                   published: tuple[pd.DataFrame, pd.DataFrame] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every unit of ``family``: (`EPISODE_COLUMNS` rows, `CPU_COLUMNS` rows). ``on_unit(episodes, cpu)`` hears
    the rows so far after each unit, so that a study stopped part-way has published what it finished.
    ``published`` (the study's own episodes and CPU files, as published) lets a study resume on another machine:
    a unit found there is taken as it stands, and a store none of the remaining units reads is not built."""
    work_dir = Path(work_dir)
    profile = study_profile(profile)
    data = prepare_family(family, profile, work_dir, progress)
    done_rows, done_cpu = published if published is not None else (None, None)
    episodes, unit_cpu = [], []
    for version, seed, method in units(methods):
        key = (family, version, method, seed)
        rows = None
        if done_rows is not None and not (work_dir / family / "runs" / version / method / f"seed{seed}"
                                          / RUN_ROWS).exists():
            mine = done_rows[(done_rows[["family", "version", "method", "seed"]].apply(tuple, axis=1) == key)]
            rows = mine.reset_index(drop=True) if len(mine) else None
        if rows is not None and done_cpu is not None:
            frame = rows
            cpu_frame = done_cpu[(done_cpu["version"] == version) & (done_cpu["method"] == method)
                                 & (done_cpu["seed"] == seed)]
            cpu = dict(zip(cpu_frame["part"], cpu_frame["cpu_seconds"], strict=True))
        else:
            frame, cpu = run_unit(family, profile, data, version, method, seed, work_dir, progress)
        episodes.append(frame)
        unit_cpu += [{"family": family, "version": version, "method": method, "seed": seed, "part": part,
                      "cpu_seconds": seconds} for part, seconds in sorted(cpu.items())]
        if on_unit is not None:
            on_unit(pd.concat(episodes, ignore_index=True), _cpu_frame(data, done_cpu, unit_cpu))
    return pd.concat(episodes, ignore_index=True), _cpu_frame(data, done_cpu, unit_cpu)


def _cpu_frame(data: FamilyData, published: pd.DataFrame | None, unit_rows: list[dict[str, object]]
               ) -> pd.DataFrame:
    """The stores' CPU rows (built here, or as published), then the units'."""
    stores = []
    for version, store in data.stores.items():
        if (store / RUN_CPU).exists():
            stores.append(data.recorded(version))
        elif published is not None:
            stores += published[(published["part"] == "store") & (published["version"] == version)] \
                .to_dict("records")
    return pd.DataFrame([*stores, *unit_rows], columns=list(CPU_COLUMNS))
