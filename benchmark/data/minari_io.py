"""The dataset store as Minari datasets, and back: one Minari dataset per task.

Minari is the format d3rlpy, torchrl and other offline-RL libraries read. Each task's dataset is written as
``catal_bench/<family>/<set>-<index>-v0``. Its environment spec is the task's gymnasium id with the task's
factors as keyword arguments (`benchmark.tasks.gym_registration`), so `MinariDataset.recover_environment`
builds the very environment the data came from. The factors are also stored in the dataset metadata and in
every episode's metadata. Observations follow Minari's convention: an episode of T steps has T + 1
observations, the store's ``obs`` followed by the last ``next_obs``.

Reading a Minari dataset back (`import_minari`) writes an ordinary store that the pipeline validates like
any other. A test exports a store, loads it with ``minari.load_dataset`` and compares every array.

A Minari file travels outside the store, whose manifest vouches for every byte, so the export records its own
checksums in the dataset metadata (`CHECKSUM_KEY`): the sha256 of every data file, of the rest of the metadata,
and of the store file the arrays encode to. The import checks them all before Minari parses anything, and
writes nothing unless every dataset of the family passes: a flipped byte or an edited array is refused, naming
the file, and never becomes training data. Each dataset is written in a hidden directory beside its final
place and renamed into it once complete, so a full disk (or a kill) leaves the previous export or none, never
a partial one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from benchmark.common.errors import CatalBenchError, ConfigError, DataIntegrityError
from benchmark.common.io import atomic_write_bytes
from benchmark.common.provenance import library_versions
from benchmark.data.store import (
    FORMAT_VERSION,
    TaskDataset,
    encode_task_dataset,
    load_task_dataset,
    read_store_manifest,
    sha256_of,
    write_store_manifest,
)
from benchmark.tasks.manifest import Task

NAMESPACE = "catal_bench"
CHECKSUM_KEY = "catal_bench_sha256"
"""Metadata key of the export's checksums: ``files`` (data file name -> sha256), ``metadata`` (sha256 of the
canonical JSON of every other metadata key) and ``arrays`` (sha256 of the store file the dataset encodes to)."""
METADATA_FILE = "metadata.json"  # Minari's, in each dataset's data/ directory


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
    dataset of the same id is replaced, so an export is the store's current content.

    Each dataset appears whole or not at all: an OSError while writing one (a full disk) leaves that id as it
    was and ends the export with a `CatalBenchError` naming the dataset's path; the datasets already written
    are complete.
    """
    root = Path(root).resolve()
    ids = []
    sizes = read_store_manifest(store)["tasks"]
    for task in tasks:
        dataset = load_task_dataset(store, task)
        name = dataset_id(task)
        target = root / name
        _check_room(target, sizes[task.task_id]["bytes"])
        try:
            exported = _export_one(store, dataset, name, root, target)
        except OSError as exc:
            raise CatalBenchError(f"{target}: the Minari dataset could not be written ({_reason(exc)}); nothing "
                                  "of it was kept (an earlier export of it is unchanged): free space or choose "
                                  "another --out, then export again") from None
        ids.append(name)
        log(f"{name}: {exported['total_episodes']} episodes, {exported['total_steps']} steps")
    return ids


ROOM_FACTOR = 3
"""Free space an export of one dataset needs, in multiples of its store file: Minari's HDF5 copy of the arrays
(about the file's size), the dataset it replaces kept until the new one is in place, and a margin. h5py can end
the process with a segmentation fault on a full disk instead of raising, so the room is checked first."""


def _check_room(target: Path, store_bytes: int) -> None:
    """Refuse, in one line, an export of ``target`` that the disk has no room for (`ROOM_FACTOR`)."""
    probe = target.parent if target.parent.exists() else next(p for p in target.parents if p.exists())
    free, needed = shutil.disk_usage(probe).free, ROOM_FACTOR * store_bytes + (1 << 20)
    if free < needed:
        raise CatalBenchError(f"{target}: the Minari dataset needs about {needed / 1e6:.1f} MB free and "
                              f"{probe} has {free / 1e6:.1f} MB; nothing was written: free space or choose "
                              "another --out, then export again")


def _reason(exc: OSError) -> str:
    text = exc.strerror or str(exc) or type(exc).__name__
    return text.splitlines()[0] if text.strip() else type(exc).__name__


def _export_one(store: str | os.PathLike[str], dataset: TaskDataset, name: str, root: Path, target: Path
                ) -> dict[str, Any]:
    """Build dataset ``name`` in a hidden directory beside ``target``, then rename it into place."""
    import minari
    from minari.namespace import create_namespace, list_local_namespaces

    task = dataset.task
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    namespace = name.rsplit("/", 1)[0]
    if namespace not in list_local_namespaces():  # what Minari's own first dataset of a namespace writes
        create_namespace(namespace)
    _remove_leftovers(target)
    scratch = Path(tempfile.mkdtemp(prefix=f".{target.name}.export-", dir=target.parent))
    try:
        os.environ["MINARI_DATASETS_PATH"] = str(scratch)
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
        data_path = Path(exported.storage.data_path)
        _, store_file, _ = encode_task_dataset(store, dataset)
        exported.storage.update_metadata({CHECKSUM_KEY: _checksums(data_path, store_file)})
        counts = {"total_episodes": exported.total_episodes, "total_steps": exported.total_steps}
        _move_into_place(scratch / name, target)
    finally:
        os.environ["MINARI_DATASETS_PATH"] = str(root)
        shutil.rmtree(scratch, ignore_errors=True)
    return counts


def _remove_leftovers(target: Path) -> None:
    """The hidden directories of an export of ``target`` that a kill interrupted (Minari lists no hidden
    directory, so they were never datasets)."""
    for pattern in (f".{target.name}.export-*", f".{target.name}.replaced-*"):
        for path in target.parent.glob(pattern):
            shutil.rmtree(path, ignore_errors=True)


def _move_into_place(built: Path, target: Path) -> None:
    """Rename the finished dataset ``built`` to ``target``; an existing ``target`` is moved aside first and
    removed only once the new one is in place (put back if that rename fails)."""
    if not target.exists():
        os.rename(built, target)
        return
    holder = Path(tempfile.mkdtemp(prefix=f".{target.name}.replaced-", dir=target.parent))
    aside = holder / target.name
    try:
        os.rename(target, aside)
        try:
            os.rename(built, target)
        except OSError:
            os.rename(aside, target)
            raise
    finally:
        shutil.rmtree(holder, ignore_errors=True)


def _metadata_digest(metadata: Mapping[str, Any]) -> str:
    """sha256 of the metadata without `CHECKSUM_KEY`, as canonical JSON (Minari rewrites the file on update)."""
    rest = {key: value for key, value in metadata.items() if key != CHECKSUM_KEY}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()


def _checksums(data_path: Path, store_file: bytes) -> dict[str, Any]:
    metadata = json.loads((data_path / METADATA_FILE).read_text(encoding="utf-8"))
    files = {path.name: sha256_of(path) for path in sorted(data_path.iterdir())
             if path.is_file() and path.name != METADATA_FILE}
    return {"files": files, "metadata": _metadata_digest(metadata),
            "arrays": hashlib.sha256(store_file).hexdigest()}


def _again(name: str) -> str:
    return f"export '{name}' again with export-minari"


def _verify_checksums(name: str, root: Path) -> dict[str, Any]:
    """Refuse dataset ``name`` below ``root`` unless its files and metadata are what the export recorded, so
    that nothing is parsed by Minari (or h5py) before its bytes are known to be the exported ones; return the
    recorded checksums."""
    data_path = root / name / "data"
    metadata_path = data_path / METADATA_FILE
    if not metadata_path.is_file():
        raise ConfigError("--minari-dir", f"no Minari dataset '{name}' ({metadata_path} does not exist)",
                          source=str(root))
    try:
        metadata = json.loads(metadata_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataIntegrityError(f"{metadata_path}: not valid JSON ({exc}); the file is corrupt: "
                                 f"{_again(name)}") from None
    checksums = metadata.get(CHECKSUM_KEY) if isinstance(metadata, dict) else None
    if not (isinstance(checksums, dict) and isinstance(checksums.get("files"), dict) and checksums["files"]
            and all(isinstance(checksums.get(key), str) for key in ("metadata", "arrays"))):
        raise DataIntegrityError(f"{metadata_path}: {CHECKSUM_KEY}: missing or malformed, so the data cannot be "
                                 f"checked; only datasets written by catal-bench's export-minari are imported: "
                                 f"{_again(name)}")
    if _metadata_digest(metadata) != checksums["metadata"]:
        raise DataIntegrityError(f"{metadata_path}: the metadata does not match {CHECKSUM_KEY}.metadata recorded "
                                 f"at export (changed or corrupted since): {_again(name)}")
    for file_name, digest in sorted(checksums["files"].items()):
        path = data_path / file_name
        if Path(file_name).name != file_name or not path.is_file():
            raise DataIntegrityError(f"{path}: missing, though {metadata_path} lists it in {CHECKSUM_KEY}.files: "
                                     f"{_again(name)}")
        if sha256_of(path) != digest:
            raise DataIntegrityError(f"{path}: sha256 does not match {CHECKSUM_KEY}.files.{file_name} in "
                                     f"{metadata_path} (changed or corrupted since the export): {_again(name)}")
    return checksums


def import_minari(tasks: Sequence[Task], root: str | os.PathLike[str], store: str | os.PathLike[str],
                  log: Callable[[str], None] = print) -> dict[str, Any]:
    """Read the Minari datasets of ``tasks`` (ids as `dataset_id`) from ``root`` into the store ``store``.

    Every dataset must carry the checksums of its export and match them, and its recorded factors must equal
    its task's; the store is written only once every dataset passed. The store's manifest records where the
    data came from (`benchmark.data.store.imported_source`), so that ``collect`` does not silently replace it.
    """
    import minari

    root_path = Path(root).resolve()
    os.environ["MINARI_DATASETS_PATH"] = str(root_path)
    manifest = read_store_manifest(store)
    encoded = []
    for task in tasks:
        name = dataset_id(task)
        checksums = _verify_checksums(name, root_path)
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
        path, data, entry = encode_task_dataset(store, TaskDataset(task=task, arrays=arrays))
        if hashlib.sha256(data).hexdigest() != checksums["arrays"]:
            data_path = root_path / name / "data"
            raise DataIntegrityError(f"{data_path}: the arrays read back do not match {CHECKSUM_KEY}.arrays in "
                                     f"{data_path / METADATA_FILE}: {_again(name)}")
        encoded.append((task, path, data, entry))
        log(f"{name} -> {store}: {dataset.total_episodes} episodes")
    Path(store).mkdir(parents=True, exist_ok=True)
    for _, path, data, _ in encoded:
        atomic_write_bytes(path, data)
    manifest = {"format": FORMAT_VERSION, "collector": {"imported_from": "minari", "root": str(root)},
                "versions": library_versions(),
                "tasks": {**manifest["tasks"], **{task.task_id: entry for task, _, _, entry in encoded}}}
    write_store_manifest(store, manifest)
    return manifest
