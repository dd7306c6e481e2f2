"""The offline dataset store: one file per task and a manifest that vouches for every file.

Layout of a store directory::

    <store>/manifest.json           collector config (or the import's source), library versions, one entry per
                                    finished task
    <store>/<task file stem>.npz    obs, actions, rewards, next_obs, terminated, truncated, episode, factors

Files are written atomically, and with fixed zip timestamps so that identical data gives identical bytes.
`load_task_dataset` refuses anything that does not match what the manifest promises: a missing or truncated
file, a checksum mismatch, wrong shapes or dtypes, non-finite values, or factor values that disagree with
the task manifest.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.common.errors import DataIntegrityError
from benchmark.common.io import atomic_write_bytes, atomic_write_text
from benchmark.tasks.families import HORIZON
from benchmark.tasks.manifest import Task

MANIFEST_NAME = "manifest.json"
FORMAT_VERSION = 1

# name -> (dtype, rank); per-transition arrays share their first dimension.
ARRAY_SCHEMA: dict[str, tuple[np.dtype, int]] = {
    "obs": (np.dtype(np.float32), 2),
    "actions": (np.dtype(np.float32), 2),
    "rewards": (np.dtype(np.float32), 1),
    "next_obs": (np.dtype(np.float32), 2),
    "terminated": (np.dtype(np.bool_), 1),
    "truncated": (np.dtype(np.bool_), 1),
    "episode": (np.dtype(np.int32), 1),
}
TRANSITION_ARRAYS = tuple(ARRAY_SCHEMA)


@dataclass(frozen=True)
class TaskDataset:
    """The offline data of one task: whole trajectories, concatenated in episode order.

    ``episode`` is the index of the trajectory in the SAC run it was drawn from (so it also tells how far
    into training the behaviour was); each stored trajectory ends with ``terminated`` or ``truncated``.
    """

    task: Task
    arrays: Mapping[str, np.ndarray]

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise AttributeError(name) from None

    @property
    def n_transitions(self) -> int:
        return int(self.arrays["rewards"].shape[0])

    def episode_bounds(self) -> list[tuple[int, int]]:
        """(start, stop) index of each stored trajectory."""
        ends = np.flatnonzero(self.arrays["terminated"] | self.arrays["truncated"]) + 1
        starts = np.concatenate([[0], ends[:-1]])
        return list(zip(starts.tolist(), ends.tolist(), strict=True))


def sha256_of(path: str | os.PathLike[str]) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """An .npz archive readable by ``np.load``, byte-identical for identical arrays.

    ``np.savez`` stamps each member with the current time; this writes the same format with a fixed stamp.
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]), allow_pickle=False)
    return buffer.getvalue()


def encode_task_dataset(store: str | os.PathLike[str], dataset: TaskDataset) -> tuple[Path, bytes, dict[str, Any]]:
    """Validate one task's data and encode it without writing anything: its file's path in ``store``, the file's
    bytes (what `write_task_dataset` writes) and its manifest entry. A reader that must check the data before it
    replaces anything (an import) encodes every task first and writes only once all of them passed."""
    arrays = dict(dataset.arrays)
    arrays["factors"] = np.array([dataset.task.factors[n] for n in dataset.task.spec.factor_names],
                                 dtype=np.float64)
    path = Path(store) / f"{dataset.task.file_stem}.npz"
    _check_arrays(arrays, str(path))
    data = npz_bytes(arrays)
    return path, data, _manifest_entry(dataset, arrays, path, data)


def write_task_dataset(store: str | os.PathLike[str], dataset: TaskDataset) -> dict[str, Any]:
    """Validate and atomically write one task's file; return its manifest entry."""
    path, data, entry = encode_task_dataset(store, dataset)
    atomic_write_bytes(path, data)
    return entry


def _manifest_entry(dataset: TaskDataset, arrays: Mapping[str, np.ndarray], path: Path, data: bytes
                    ) -> dict[str, Any]:
    bounds = dataset.episode_bounds()
    return {
        "file": path.name,
        "sha256": hashlib.sha256(data).hexdigest(),
        "bytes": len(data),
        "family": dataset.task.family,
        "set": dataset.task.set,
        "factors": dict(dataset.task.factors),
        "n_transitions": dataset.n_transitions,
        "n_trajectories": len(bounds),
        "obs_dim": int(arrays["obs"].shape[1]),
        "act_dim": int(arrays["actions"].shape[1]),
        "mean_return": float(np.mean([arrays["rewards"][a:b].sum(dtype=np.float64) for a, b in bounds])),
    }


def read_store_manifest(store: str | os.PathLike[str]) -> dict[str, Any]:
    """The store's manifest, or an empty one if the store has none yet."""
    path = Path(store) / MANIFEST_NAME
    if not path.exists():
        return {"format": FORMAT_VERSION, "collector": None, "versions": None, "tasks": {}}
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DataIntegrityError(f"{path}: the store manifest is not valid JSON ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_VERSION or \
            not isinstance(manifest.get("tasks"), dict):
        raise DataIntegrityError(f"{path}: not a catal-bench dataset manifest of format {FORMAT_VERSION}")
    return manifest


def imported_source(manifest: Mapping[str, Any]) -> str | None:
    """Where an imported store's data came from (``"minari <root>"``), or None for a collected store. An import
    records ``{"imported_from": ..., "root": ...}`` where a collection records its collector config, so the
    collector can refuse to replace data it did not make."""
    record = manifest.get("collector")
    if isinstance(record, Mapping) and "imported_from" in record:
        return f"{record['imported_from']} {record.get('root')}"
    return None


def write_store_manifest(store: str | os.PathLike[str], manifest: Mapping[str, Any]) -> None:
    atomic_write_text(Path(store) / MANIFEST_NAME, json.dumps(manifest, indent=1, sort_keys=True) + "\n")


def load_task_dataset(store: str | os.PathLike[str], task: Task, verify_checksum: bool = True) -> TaskDataset:
    """Load one task's data, refusing anything that disagrees with the store or task manifests."""
    manifest = read_store_manifest(store)
    entry = manifest["tasks"].get(task.task_id)
    manifest_path = Path(store) / MANIFEST_NAME
    if entry is None:
        raise DataIntegrityError(f"{manifest_path}: no dataset for task '{task.task_id}' (collect it first)")
    path = Path(store) / entry["file"]
    where = str(path)
    if not path.exists():
        raise DataIntegrityError(f"{where}: file listed in the manifest is missing")
    if path.stat().st_size != entry["bytes"]:
        raise DataIntegrityError(f"{where}: {path.stat().st_size} bytes, the manifest says {entry['bytes']} "
                                 f"(truncated or replaced)")
    if verify_checksum and sha256_of(path) != entry["sha256"]:
        raise DataIntegrityError(f"{where}: sha256 does not match the manifest (corrupt file)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise DataIntegrityError(f"{where}: cannot be read as a dataset ({exc})") from None
    _check_arrays(arrays, where)
    expected = np.array([task.factors[n] for n in task.spec.factor_names], dtype=np.float64)
    if not np.array_equal(arrays.pop("factors"), expected) or entry["factors"] != dict(task.factors):
        raise DataIntegrityError(f"{where}: factor values disagree with the task manifest for '{task.task_id}'")
    for key, axis_name in (("obs_dim", "obs"), ("act_dim", "actions")):
        if arrays[axis_name].shape[1] != entry[key]:
            raise DataIntegrityError(f"{where}: {axis_name} has width {arrays[axis_name].shape[1]}, "
                                     f"the manifest says {entry[key]}")
    if arrays["rewards"].shape[0] != entry["n_transitions"]:
        raise DataIntegrityError(f"{where}: {arrays['rewards'].shape[0]} transitions, "
                                 f"the manifest says {entry['n_transitions']}")
    return TaskDataset(task=task, arrays=arrays)


def _check_arrays(arrays: Mapping[str, np.ndarray], where: str) -> None:
    missing = [n for n in (*ARRAY_SCHEMA, "factors") if n not in arrays]
    if missing:
        raise DataIntegrityError(f"{where}: array '{missing[0]}' is missing")
    n = arrays["rewards"].shape[0] if arrays["rewards"].ndim == 1 else -1
    for name, (dtype, rank) in ARRAY_SCHEMA.items():
        array = arrays[name]
        if array.dtype != dtype or array.ndim != rank:
            raise DataIntegrityError(f"{where}: array '{name}' must be {dtype} of rank {rank}, "
                                     f"got {array.dtype} of rank {array.ndim}")
        if array.shape[0] != n:
            raise DataIntegrityError(f"{where}: array '{name}' has {array.shape[0]} rows, rewards has {n}")
        if dtype.kind == "f" and not np.isfinite(array).all():
            raise DataIntegrityError(f"{where}: array '{name}' holds NaN or infinite values")
    if n == 0:
        raise DataIntegrityError(f"{where}: the dataset holds no transitions")
    if arrays["obs"].shape[1] != arrays["next_obs"].shape[1]:
        raise DataIntegrityError(f"{where}: obs and next_obs widths differ")
    if not (arrays["terminated"][-1] or arrays["truncated"][-1]):
        raise DataIntegrityError(f"{where}: the last trajectory is incomplete (no terminal or truncation flag)")
    _check_plausible(arrays, where)


MAX_ABS_REWARD = 1e3
"""No family pays more than this per step (HalfCheetah-Vel, Ant-Dir and the locomotion rewards stay within tens):
a larger reward is a forged or corrupted dataset, not behaviour."""


ACTION_BOUND = 1.0
"""Every family's action space is [-1, 1] per dimension (tests/test_datasets.py checks each one): SAC's squashed
actions and its uniform warm-up stay inside, so an action beyond it was not taken in any environment here."""


def _check_plausible(arrays: Mapping[str, np.ndarray], where: str) -> None:
    """Refuse arrays that no environment step can have produced, even with a checksum that matches: each stored
    trajectory is a chain (every ``obs`` is the previous step's ``next_obs``), lasts at most `HORIZON` steps,
    ends at its first terminal or truncation flag, its actions stay within `ACTION_BOUND` and its rewards within
    `MAX_ABS_REWARD`."""
    ends = np.flatnonzero(arrays["terminated"] | arrays["truncated"])
    starts = np.concatenate([[0], ends[:-1] + 1])
    lengths = ends - starts + 1
    if lengths.max() > HORIZON:
        raise DataIntegrityError(f"{where}: a trajectory of {int(lengths.max())} steps; episodes last at most "
                                 f"{HORIZON}")
    chained = np.ones(len(arrays["rewards"]), dtype=bool)
    chained[starts] = False  # a trajectory's first step follows a reset, not the previous step
    broken = np.flatnonzero(chained[1:] & np.any(arrays["obs"][1:] != arrays["next_obs"][:-1], axis=1))
    if broken.size:
        raise DataIntegrityError(f"{where}: transition {int(broken[0]) + 1}'s obs is not the previous step's "
                                 f"next_obs (the trajectories are not chains of environment steps)")
    if np.abs(arrays["actions"]).max() > ACTION_BOUND + 1e-6:
        raise DataIntegrityError(f"{where}: an action of {float(np.abs(arrays['actions']).max()):g}; every family's "
                                 f"actions lie in [-{ACTION_BOUND:g}, {ACTION_BOUND:g}]")
    if np.abs(arrays["rewards"]).max() > MAX_ABS_REWARD:
        raise DataIntegrityError(f"{where}: a reward of {float(np.abs(arrays['rewards']).max()):g}; no family pays "
                                 f"more than {MAX_ABS_REWARD:g} per step")
