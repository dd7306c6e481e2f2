"""Offline data collection: per task, train SAC and keep ``n_trajectories`` trajectories of its experience.

The paper's protocol (docs/protocol.md, "Offline data"): for each task an SAC agent is trained for ``sac_steps``
environment steps and ``n_trajectories`` whole trajectories are drawn uniformly from everything it
experienced. Tasks are trained ``batch_tasks`` at a time in one process with stacked weights
(`benchmark.data.sac_training.train_sac`), and batches run in ``workers`` parallel processes with one torch
thread each. With ``collector: shared`` one job per family trains one task-conditioned agent on all the
family's tasks (`benchmark.data.sac_training.train_shared_sac`); the trajectories of each task are still drawn
from that task's own experience, and the store's format is the same.

Resumable: each finished batch is written (files first, then the manifest, each atomically), and a new run
skips every task whose file the manifest vouches for under the same collector config and, for the shared
collector, the same batch (`batch_identity`: one agent learns from every task of the batch, so a task's data
depends on its batch-mates and on the ranges that normalise the agent's task input). A killed run loses at
most the batches in flight. Batches are formed from the task order and ``batch_tasks`` alone, so a resumed
run trains exactly the batches an uninterrupted run would have, and writes the same bytes.

A store that ``import-minari`` wrote holds data that this collector did not make and may not be able to make
again; collecting into it would replace every task, so that is refused unless asked for (``force``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.common import seeding
from benchmark.common.errors import ConfigError
from benchmark.common.executors import Executor, LocalExecutor
from benchmark.common.io import remove_interrupted_writes
from benchmark.common.progress import progress_bar
from benchmark.common.provenance import cpu_capability, library_versions
from benchmark.data.config import CollectConfig
from benchmark.data.store import (
    MANIFEST_NAME,
    TRANSITION_ARRAYS,
    TaskDataset,
    imported_source,
    read_store_manifest,
    sha256_of,
    write_store_manifest,
    write_task_dataset,
)
from benchmark.tasks.manifest import Task


def select_trajectories(experience: Mapping[str, np.ndarray], n_trajectories: int,
                        rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``n_trajectories`` complete episodes drawn uniformly without replacement, kept in episode order.

    An episode is complete when its last step terminated or was truncated at the horizon; the run's final
    episode, cut off by the end of training, is not eligible.
    """
    episode = experience["episode"]
    ends = np.flatnonzero(experience["terminated"] | experience["truncated"])
    complete = episode[ends]
    if len(complete) < n_trajectories:
        raise ConfigError("collect.n_trajectories", f"asks for {n_trajectories} trajectories but SAC completed "
                          f"only {len(complete)} episodes; raise collect.sac_steps", got=n_trajectories)
    chosen = np.sort(rng.choice(complete, size=n_trajectories, replace=False))
    keep = np.isin(episode, chosen)
    return {name: np.ascontiguousarray(experience[name][keep]) for name in TRANSITION_ARRAYS}


def _identity(config: CollectConfig) -> dict[str, Any]:
    """The collector config as stored in the manifest; stored tasks are reused only under an equal record."""
    # ``workers`` only decides how batches are spread over processes, never what they compute.
    record = dataclasses.asdict(config)
    record.pop("workers")
    # The per-task collector ignores the shared collector's fields: leaving them out keeps the identity of
    # stores made before the shared collector existed.
    if record["collector"] == "per-task":
        record.pop("collector")
        record.pop("shared_updates_per_step")
    # Stores written before ``device`` existed were all made on the CPU and record no device: leaving the
    # default out keeps them valid, while a store made on a GPU records it.
    if record["device"] == "cpu":
        record.pop("device")
    return json.loads(json.dumps(record))  # the form it has once read back from the manifest (tuples -> lists)


@dataclass(frozen=True)
class CollectionJob:
    """One batch of tasks trained together in one process."""

    index: int
    tasks: tuple[Task, ...]
    config: CollectConfig
    seed: int
    store: str

    @property
    def batch_identity(self) -> str | None:
        """What a shared agent's data depends on beyond the collector config: every task of the batch with its
        factor values and its normalised task input (which moves when a factor's training range does). None
        for the per-task collector, whose agents learn from one task each."""
        if self.config.collector != "shared":
            return None
        record = [[t.task_id, dict(t.factors), [f.normalised(t.factors[f.name]) for f in t.spec.factors]]
                  for t in self.tasks]
        return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def run_job(job: CollectionJob, position: int = 0) -> dict[str, dict[str, Any]]:
    """Train the batch, keep each task's trajectories, write each task's file; return manifest entries."""
    import torch

    from benchmark.data.sac_training import train_sac, train_shared_sac

    config = job.config
    torch.set_num_threads(config.torch_threads)
    seeds = [seeding.int_seed(job.seed, "collect", task.task_id) for task in job.tasks]
    label = job.tasks[0].task_id if len(job.tasks) == 1 else f"{job.tasks[0].task_id} +{len(job.tasks) - 1}"
    with progress_bar(total=config.sac_steps, desc=label, unit="step", position=position, leave=False) as bar:
        def report(done: int) -> None:
            bar.update(done - bar.n)

        if config.collector == "shared":
            agent_seed = seeding.int_seed(job.seed, "collect", job.tasks[0].family, "shared-agent")
            experiences = train_shared_sac(job.tasks, config.sac, config.sac_steps, config.warmup_steps, seeds,
                                           agent_seed, config.shared_updates_per_step, on_step=report,
                                           device=config.device)
        else:
            experiences = train_sac(job.tasks, config.sac, config.sac_steps, config.warmup_steps, seeds,
                                    device=config.device, on_step=report)
    entries = {}
    batch = job.batch_identity
    for task, experience in zip(job.tasks, experiences, strict=True):
        rng = seeding.rng(job.seed, "collect", task.task_id, "trajectories")
        arrays = select_trajectories(experience, job.config.n_trajectories, rng)
        entries[task.task_id] = write_task_dataset(job.store, TaskDataset(task=task, arrays=arrays))
        # Where the data was drawn: another instruction set rounds the SAC updates otherwise (docs/statistics.md).
        entries[task.task_id]["cpu_capability"] = cpu_capability()
        if batch is not None:
            entries[task.task_id]["batch"] = batch
    return entries


def _run_job_in_worker(args: tuple[CollectionJob, int]) -> dict[str, dict[str, Any]]:
    job, position = args
    return run_job(job, position)


def plan_jobs(tasks: Sequence[Task], config: CollectConfig, seed: int, store: str) -> list[CollectionJob]:
    """Batches of ``batch_tasks`` tasks of the same family, in manifest order; with the shared collector, one
    batch per family (its agent learns from all of them)."""
    jobs: list[CollectionJob] = []
    families = list(dict.fromkeys(t.family for t in tasks))
    for family in families:
        members = [t for t in tasks if t.family == family]
        size = len(members) if config.collector == "shared" else config.batch_tasks
        for start in range(0, len(members), size):
            jobs.append(CollectionJob(len(jobs), tuple(members[start:start + size]), config, seed, store))
    return jobs


def finished_tasks(store: str | os.PathLike[str], config: CollectConfig, tasks: Sequence[Task],
                   seed: int) -> set[str]:
    """Tasks whose file exists, matches its checksum, has the task's factor values, and was made by an
    identical collector config in an identical batch (`CollectionJob.batch_identity`)."""
    manifest = read_store_manifest(store)
    if manifest["collector"] != _identity(config):
        return set()
    batches = {t.task_id: job.batch_identity
               for job in plan_jobs(tasks, config, seed, str(store)) for t in job.tasks}
    done = set()
    for task in tasks:
        entry = manifest["tasks"].get(task.task_id)
        if (entry is None or entry["factors"] != dict(task.factors)
                or entry.get("batch") != batches[task.task_id]):
            continue
        path = Path(store) / entry["file"]
        if path.exists() and sha256_of(path) == entry["sha256"]:
            done.add(task.task_id)
    return done


def collect(tasks: Sequence[Task], config: CollectConfig, seed: int, store: str | os.PathLike[str],
            log: Callable[[str], None] = print, executor: Executor | None = None, force: bool = False
            ) -> dict[str, Any]:
    """Collect every task's dataset into ``store``, resuming a previous run; return the final manifest.

    Batches run on ``executor`` (default: a local pool of ``config.workers`` processes); a batch whose worker
    died is simply run again, since it writes the same bytes. A store written by an import is left untouched
    (`ConfigError`) unless ``force`` is true.
    """
    store = str(store)
    manifest = read_store_manifest(store)
    source = imported_source(manifest)
    if source is not None and not force:
        raise ConfigError("collector.imported_from", f"the store {store} was imported ({source}); collecting "
                          "would replace its data: pass --force to collect it anyway",
                          source=str(Path(store) / MANIFEST_NAME))
    if source is not None:
        log(f"{store}: replacing the data imported from {source} (--force)")
    Path(store).mkdir(parents=True, exist_ok=True)
    done = finished_tasks(store, config, tasks, seed)
    if manifest["collector"] not in (None, _identity(config)):
        log(f"{store}: the collector config changed; every task is collected again")
    manifest = {"format": manifest["format"], "collector": _identity(config), "versions": library_versions(),
                "tasks": {k: v for k, v in manifest["tasks"].items() if k in done}}
    _remove_unlisted_files(store, manifest)
    jobs = [job for job in plan_jobs(tasks, config, seed, store)
            if not all(t.task_id in done for t in job.tasks)]
    log(f"{store}: {len(done)} of {len(tasks)} tasks already collected, {len(jobs)} batches to run")
    write_store_manifest(store, _sorted_manifest(manifest))
    if not jobs:
        return manifest
    own_executor = executor is None
    executor = executor or LocalExecutor(config.workers)
    try:
        with progress_bar(total=len(tasks), initial=len(done), desc="tasks collected", unit="task",
                          position=0) as overall:
            slots = max(1, getattr(executor, "workers", 1))
            for _, entries in executor.imap_unordered(_run_job_in_worker,
                                                      [(job, 1 + job.index % slots) for job in jobs]):
                manifest["tasks"].update(entries)
                write_store_manifest(store, _sorted_manifest(manifest))
                overall.update(len(set(entries) - done))
    finally:
        if own_executor:
            executor.close()
    return manifest


def _remove_unlisted_files(store: str, manifest: Mapping[str, Any]) -> None:
    """Delete data files the manifest does not vouch for (stale tasks, or a batch killed mid-way), and the
    temporary files of writes that a kill interrupted."""
    listed = {entry["file"] for entry in manifest["tasks"].values()}
    for path in Path(store).glob("*.npz"):
        if path.name not in listed:
            path.unlink()
    remove_interrupted_writes(store)


def _sorted_manifest(manifest: Mapping[str, Any]) -> dict[str, Any]:
    return dict(manifest) | {"tasks": dict(sorted(manifest["tasks"].items()))}
