"""The dataset store: exact round trip, byte-identical files, and refusal of anything corrupt."""

from __future__ import annotations

import hashlib
import io
import json

import numpy as np
import pytest

from benchmark.common.errors import DataIntegrityError
from benchmark.data.store import (
    MANIFEST_NAME,
    TaskDataset,
    load_task_dataset,
    npz_bytes,
    read_store_manifest,
    write_store_manifest,
    write_task_dataset,
)
from benchmark.tasks.families import get_family
from benchmark.tasks.manifest import make_task


def synthetic_arrays(n_episodes=3, length=5, obs_dim=11, act_dim=3, seed=0):
    rng = np.random.default_rng(seed)
    n = n_episodes * length
    truncated = np.zeros(n, dtype=bool)
    truncated[length - 1::length] = True
    next_obs = rng.normal(size=(n, obs_dim)).astype(np.float32)
    obs = np.roll(next_obs, 1, axis=0)  # each step starts where the previous one ended ...
    obs[::length] = rng.normal(size=(n_episodes, obs_dim))  # ... except after a reset
    return {
        "obs": obs,
        "actions": rng.uniform(-1, 1, size=(n, act_dim)).astype(np.float32),
        "rewards": rng.normal(size=n).astype(np.float32),
        "next_obs": next_obs,
        "terminated": np.zeros(n, dtype=bool),
        "truncated": truncated,
        "episode": np.repeat(np.arange(n_episodes, dtype=np.int32) * 2, length),
    }


@pytest.fixture
def task():
    return make_task("hopper-params", "train", 0, {**get_family("hopper-params").defaults(), "mass": 1.3})


@pytest.fixture
def store(tmp_path, task):
    entry = write_task_dataset(tmp_path, TaskDataset(task=task, arrays=synthetic_arrays()))
    write_store_manifest(tmp_path, {"format": 1, "collector": {"sac_steps": 1}, "versions": {},
                                    "tasks": {task.task_id: entry}})
    return tmp_path


def test_round_trip_is_exact(store, task):
    loaded = load_task_dataset(store, task)
    for name, array in synthetic_arrays().items():
        assert loaded.arrays[name].dtype == array.dtype
        np.testing.assert_array_equal(loaded.arrays[name], array)
    assert loaded.episode_bounds() == [(0, 5), (5, 10), (10, 15)]
    entry = read_store_manifest(store)["tasks"][task.task_id]
    assert entry["n_trajectories"] == 3 and entry["n_transitions"] == 15 and entry["obs_dim"] == 11


def test_identical_arrays_give_identical_bytes():
    assert npz_bytes(synthetic_arrays()) == npz_bytes(synthetic_arrays())
    assert npz_bytes(synthetic_arrays()) != npz_bytes(synthetic_arrays(seed=1))
    with np.load(io.BytesIO(npz_bytes(synthetic_arrays()))) as archive:
        assert sorted(archive.files) == sorted(synthetic_arrays())


def data_file(store, task):
    return store / f"{task.file_stem}.npz"


def test_flipped_byte_is_refused(store, task):
    path = data_file(store, task)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DataIntegrityError, match=f"{path}: sha256 does not match"):
        load_task_dataset(store, task)


def test_truncated_file_is_refused(store, task):
    path = data_file(store, task)
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(DataIntegrityError, match=f"{path}: .* bytes, the manifest says .*truncated"):
        load_task_dataset(store, task)


def test_missing_file_and_missing_entry_are_refused(store, task):
    other = make_task("hopper-params", "train", 1, get_family("hopper-params").defaults())
    with pytest.raises(DataIntegrityError, match="no dataset for task 'hopper-params/train/001'"):
        load_task_dataset(store, other)
    data_file(store, task).unlink()
    with pytest.raises(DataIntegrityError, match="missing"):
        load_task_dataset(store, task)


def test_factor_mismatch_with_the_task_manifest_is_refused(store, task):
    lighter = make_task("hopper-params", "train", 0, {**task.factors, "mass": 0.9})
    with pytest.raises(DataIntegrityError, match="factor values disagree with the task manifest"):
        load_task_dataset(store, lighter)


def rewrite_consistently(store, task, mutate):
    """Replace the file with a mutated one and make the manifest vouch for it, to reach the content checks."""
    arrays = synthetic_arrays()
    mutate(arrays)
    arrays["factors"] = np.array([task.factors[n] for n in task.spec.factor_names])
    data = npz_bytes(arrays)
    data_file(store, task).write_bytes(data)
    manifest = read_store_manifest(store)
    manifest["tasks"][task.task_id].update(sha256=hashlib.sha256(data).hexdigest(), bytes=len(data))
    write_store_manifest(store, manifest)


def _one_long_trajectory(arrays: dict, repeats: int) -> None:
    """The arrays repeated and chained into one trajectory, longer than any episode can be."""
    for key in list(arrays):
        arrays[key] = np.concatenate([arrays[key]] * repeats)
    arrays["terminated"][:] = False
    arrays["truncated"][:] = False
    arrays["truncated"][-1] = True
    arrays["obs"][1:] = arrays["next_obs"][:-1]


@pytest.mark.parametrize("mutate,message", [
    (lambda a: a.update(rewards=a["rewards"].astype(np.float64)), "array 'rewards' must be float32"),
    (lambda a: a["obs"].__setitem__((2, 3), np.nan), "array 'obs' holds NaN"),
    (lambda a: a.update(actions=a["actions"][:-1]), "array 'actions' has 14 rows, rewards has 15"),
    (lambda a: a.pop("next_obs"), "array 'next_obs' is missing"),
    (lambda a: a["truncated"].__setitem__(-1, False), "last trajectory is incomplete"),
    (lambda a: a["obs"].__setitem__((3, 0), 7.0), "transition 3's obs is not the previous step's next_obs"),
    (lambda a: a["rewards"].__setitem__(4, 5e4), "a reward of 50000"),
    (lambda a: a.update(actions=a["actions"] * 1000), r"an action of .*; every family's actions lie in \[-1, 1\]"),
    (lambda a: _one_long_trajectory(a, repeats=50), "a trajectory of 750 steps"),
])
def test_malformed_contents_are_refused(store, task, mutate, message):
    rewrite_consistently(store, task, mutate)
    with pytest.raises(DataIntegrityError, match=message):
        load_task_dataset(store, task)


def test_shape_disagreeing_with_the_manifest_is_refused(store, task):
    manifest = read_store_manifest(store)
    manifest["tasks"][task.task_id]["obs_dim"] = 17
    write_store_manifest(store, manifest)
    with pytest.raises(DataIntegrityError, match="obs has width 11, the manifest says 17"):
        load_task_dataset(store, task)


def test_garbled_manifest_is_refused(store, task):
    (store / MANIFEST_NAME).write_text("{not json")
    with pytest.raises(DataIntegrityError, match="not valid JSON"):
        load_task_dataset(store, task)
    (store / MANIFEST_NAME).write_text(json.dumps({"format": 99, "tasks": {}}))
    with pytest.raises(DataIntegrityError, match="not a catal-bench dataset manifest"):
        load_task_dataset(store, task)


def test_every_family_acts_within_the_bound_the_store_checks():
    from benchmark.data.store import ACTION_BOUND
    from benchmark.tasks.envs import make_env
    from benchmark.tasks.families import FAMILIES, get_family
    from benchmark.tasks.manifest import make_task

    for name in FAMILIES:
        env = make_env(make_task(name, "train", 0, get_family(name).defaults()))
        assert env.action_space.low.min() == -ACTION_BOUND and env.action_space.high.max() == ACTION_BOUND, name
