"""The store as Minari datasets: loaded with `minari.load_dataset`, every array equals the store's, the
factors are in the metadata, the env spec rebuilds the task's environment, and importing gives the store
back byte for byte."""

from __future__ import annotations

import warnings

import minari
import numpy as np
import pytest
from tiny_data import tiny_hopper_family

from benchmark.data.minari_io import dataset_id, export_minari, import_minari
from benchmark.data.store import load_task_dataset
from benchmark.pipeline.cli import main
from benchmark.tasks.manifest import write_manifest


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("minari")
    tasks = tiny_hopper_family(root / "store")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        ids = export_minari(root / "store", tasks, root / "datasets", log=lambda _: None)
    return root, tasks, ids


def test_every_array_of_an_exported_dataset_equals_the_store(exported):
    root, tasks, ids = exported
    assert ids == [dataset_id(t) for t in tasks]
    for task, name in zip(tasks, ids, strict=True):
        stored = load_task_dataset(root / "store", task)
        dataset = minari.load_dataset(name)
        bounds = stored.episode_bounds()
        assert dataset.total_episodes == len(bounds) and dataset.total_steps == stored.n_transitions
        for episode, (start, stop) in zip(dataset.iterate_episodes(), bounds, strict=True):
            np.testing.assert_array_equal(episode.observations[:-1], stored.obs[start:stop])
            np.testing.assert_array_equal(episode.observations[1:], stored.next_obs[start:stop])
            np.testing.assert_array_equal(episode.actions, stored.actions[start:stop])
            np.testing.assert_array_equal(episode.rewards, stored.rewards[start:stop])
            np.testing.assert_array_equal(episode.terminations, stored.terminated[start:stop])
            np.testing.assert_array_equal(episode.truncations, stored.truncated[start:stop])


def test_the_factors_and_the_env_spec_are_recorded(exported):
    _, tasks, ids = exported
    dataset = minari.load_dataset(ids[0])
    metadata = dataset.storage.metadata["catal_bench"]
    assert metadata["task_id"] == tasks[0].task_id
    assert {k.removeprefix("factor_"): v for k, v in metadata.items() if k.startswith("factor_")} == tasks[0].factors
    episode_metadata = list(dataset.storage.get_episode_metadata(dataset.episode_indices))
    assert all(m["task_id"] == tasks[0].task_id for m in episode_metadata)
    env = dataset.recover_environment()
    task_env = env
    while not hasattr(task_env, "task"):  # gymnasium's own wrappers sit outside the task's
        task_env = task_env.env
    assert task_env.task.factors == tasks[0].factors


def test_importing_gives_the_store_back(exported, tmp_path):
    root, tasks, _ = exported
    import_minari(tasks, root / "datasets", tmp_path / "store", log=lambda _: None)
    for task in tasks:
        original = load_task_dataset(root / "store", task).arrays
        imported = load_task_dataset(tmp_path / "store", task).arrays
        assert original.keys() == imported.keys()
        for key in original:
            np.testing.assert_array_equal(imported[key], original[key])
            assert imported[key].dtype == original[key].dtype


def test_the_export_command_writes_every_task(exported, tmp_path, capsys):
    root, tasks, _ = exported
    write_manifest(tmp_path / "tasks" / "hopper-params.csv", tasks)
    stores = tmp_path / "stores"
    (stores).mkdir()
    (stores / "hopper-params").symlink_to(root / "store")
    assert main(["export-minari", "--family", "hopper-params", "--tasks-dir", str(tmp_path / "tasks"),
                 "--store-dir", str(stores), "--out", str(tmp_path / "minari")]) == 0
    assert f"{len(tasks)} Minari datasets of hopper-params" in capsys.readouterr().out
