"""The dataset store as Minari datasets, and back: one Minari dataset per task.

Minari is the format d3rlpy, torchrl and other offline-RL libraries read. Each task's dataset is written as
``catal_bench/<family>/<set>-<index>-v0``. Its environment spec is the task's gymnasium id with the task's
factors as keyword arguments (`benchmark.tasks.gym_registration`), so `MinariDataset.recover_environment`
builds the very environment the data came from. The factors are also stored in the dataset metadata and in
every episode's metadata. Observations follow Minari's convention: an episode of T steps has T + 1
observations, the store's ``obs`` followed by the last ``next_obs``.

Reading a Minari dataset back (`import_minari`) writes an ordinary store that the pipeline validates like
any other. A test exports a store, loads it with ``minari.load_dataset`` and compares every array.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmark.common.errors import ConfigError, DataIntegrityError
from benchmark.common.provenance import library_versions
from benchmark.data.store import (
    FORMAT_VERSION,
    TaskDataset,
    load_task_dataset,
    read_store_manifest,
    write_store_manifest,
    write_task_dataset,
)
from benchmark.tasks.manifest import Task

NAMESPACE = "catal_bench"


def dataset_id(task: Task) -> str:
    """``catal_bench/<family>/<set>-<index>-v0`` (the task id's set and index)."""
    _, set_name, index = task.task_id.split("/")
    return f"{NAMESPACE}/{task.family}/{set_name}-{index}-v0"


def _env_spec(task: Task) -> gym.envs.registration.EnvSpec:
    from benchmark.tasks import gym_registration

    spec = gym.spec(gym_registration.env_id(task.spec))
    return dataclasses.replace(spec, kwargs={**spec.kwargs, **task.factors})


def _episodes(dataset: TaskDataset) -> list[Any]:
    from minari.data_collector.episode_buffer import EpisodeBuffer

    arrays = dataset.arrays
    episodes = []
    for number, (start, stop) in enumerate(dataset.episode_bounds()):
        observations = np.concatenate([arrays["obs"][start:stop], arrays["next_obs"][stop - 1:stop]])
        episodes.append(EpisodeBuffer(
            id=number, observations=observations, actions=arrays["actions"][start:stop],
            rewards=arrays["rewards"][start:stop].astype(np.float64).tolist(),
            terminations=arrays["terminated"][start:stop].tolist(),
            truncations=arrays["truncated"][start:stop].tolist(), infos={}))
    return episodes


def _metadata(task: Task) -> dict[str, Any]:
    return {"task_id": task.task_id, "family": task.family, "set": task.set,
            **{f"factor_{name}": float(value) for name, value in task.factors.items()}}


def export_minari(store: str | os.PathLike[str], tasks: Sequence[Task], root: str | os.PathLike[str],
                  log: Callable[[str], None] = print) -> list[str]:
    """Write every task of ``store`` as a Minari dataset below ``root``; return the dataset ids. An existing
    dataset of the same id is replaced, so an export is the store's current content."""
    import minari

    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    ids = []
    for task in tasks:
        dataset = load_task_dataset(store, task)
        name = dataset_id(task)
        if name in minari.list_local_datasets():
            minari.delete_dataset(name)
        exported = minari.create_dataset_from_buffers(
            name, _episodes(dataset), env=_env_spec(task), eval_env=_env_spec(task), author="catal-bench",
            algorithm_name="SAC (catal-bench collector)",
            description=f"catal-bench offline data of task {task.task_id}", data_format="hdf5",
            requirements=[f"{package}=={version}" for package, version in sorted(library_versions().items())
                          if package in ("gymnasium", "mujoco", "dm-control")])
        exported.storage.update_metadata({"catal_bench": _metadata(task)})
        # Each episode's index in the SAC run it was drawn from (how far into training it was), beside the task.
        sac_episodes = [int(dataset.arrays["episode"][start]) for start, _ in dataset.episode_bounds()]
        exported.storage.update_episode_metadata([{**_metadata(task), "sac_episode": number}
                                                  for number in sac_episodes])
        ids.append(name)
        log(f"{name}: {exported.total_episodes} episodes, {exported.total_steps} steps")
    return ids


def import_minari(tasks: Sequence[Task], root: str | os.PathLike[str], store: str | os.PathLike[str],
                  log: Callable[[str], None] = print) -> dict[str, Any]:
    """Read the Minari datasets of ``tasks`` (ids as `dataset_id`) from ``root`` into the store ``store``.

    A dataset's recorded factors must equal its task's; the store's manifest records where the data came from.
    """
    import minari

    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    Path(store).mkdir(parents=True, exist_ok=True)
    entries = {}
    for task in tasks:
        name = dataset_id(task)
        try:
            dataset = minari.load_dataset(name)
        except (FileNotFoundError, ValueError) as exc:
            raise ConfigError("--minari-dir", f"no Minari dataset '{name}' ({exc})", source=str(root)) from None
        recorded = dataset.storage.metadata.get("catal_bench", {})
        if recorded != _metadata(task):
            raise DataIntegrityError(f"{root}: dataset '{name}' records {recorded}, the task manifest says "
                                     f"{_metadata(task)}")
        parts: dict[str, list[np.ndarray]] = {key: [] for key in
                                              ("obs", "actions", "rewards", "next_obs", "terminated", "truncated",
                                               "episode")}
        sac_episodes = [m["sac_episode"] for m in dataset.storage.get_episode_metadata(dataset.episode_indices)]
        for episode, sac_episode in zip(dataset.iterate_episodes(), sac_episodes, strict=True):
            steps = len(episode.rewards)
            parts["obs"].append(np.asarray(episode.observations[:-1], dtype=np.float32))
            parts["next_obs"].append(np.asarray(episode.observations[1:], dtype=np.float32))
            parts["actions"].append(np.asarray(episode.actions, dtype=np.float32))
            parts["rewards"].append(np.asarray(episode.rewards, dtype=np.float32))
            parts["terminated"].append(np.asarray(episode.terminations, dtype=np.bool_))
            parts["truncated"].append(np.asarray(episode.truncations, dtype=np.bool_))
            parts["episode"].append(np.full(steps, sac_episode, dtype=np.int32))
        arrays = {key: np.concatenate(values) for key, values in parts.items()}
        entries[task.task_id] = write_task_dataset(store, TaskDataset(task=task, arrays=arrays))
        log(f"{name} -> {store}: {dataset.total_episodes} episodes")
    manifest = read_store_manifest(store)
    manifest = {"format": FORMAT_VERSION, "collector": {"imported_from": "minari", "root": str(root)},
                "versions": library_versions(), "tasks": {**manifest["tasks"], **entries}}
    write_store_manifest(store, manifest)
    return manifest
