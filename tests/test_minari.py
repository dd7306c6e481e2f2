"""The store as Minari datasets: loaded with `minari.load_dataset`, every array equals the store's, the
factors are in the metadata, the env spec rebuilds the task's environment, and importing gives the store
back byte for byte. A Minari file damaged or edited after its export is refused on import, naming it, and a
disk that fills up during an export leaves no partial dataset."""

from __future__ import annotations

import errno
import hashlib
import json
import shutil
import warnings
from pathlib import Path

import h5py
import minari
import numpy as np
import pytest
from repo_paths import REPO
from tiny_data import tiny_hopper_family

from benchmark.cli import main
from benchmark.data.minari_io import (
    CHECKSUM_KEY,
    METADATA_FILE,
    dataset_id,
    export_minari,
    import_minari,
)
from benchmark.data.store import load_task_dataset, read_store_manifest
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


# ---------------------------------------------------------------------------------------------------------------
# Trusted imports: the export's checksums are checked before anything is parsed or written, and an export that
# fails leaves no partial dataset.


def _one_line_error(capsys, argv: list[str], *expected: str) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{captured.err}"
    assert lines[0].startswith("error: ") and "Traceback" not in captured.err
    for text in expected:
        assert text in lines[0], lines[0]
    return lines[0]


def _tree(root: Path) -> dict[str, bytes]:
    """Every file below ``root`` (hidden ones included), by relative path."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def minari_copy(exported, tmp_path, monkeypatch):
    """A private copy of the exported datasets and the task manifest the import commands read."""
    root, tasks, _ = exported
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root / "datasets"))  # restored after the test
    shutil.copytree(root / "datasets", tmp_path / "minari")
    write_manifest(tmp_path / "tasks" / "hopper-params.csv", tasks)
    return tmp_path, tasks


def _import_argv(tmp_path: Path, store_dir: Path | None = None) -> list[str]:
    return ["import-minari", "--params", str(REPO / "params.yaml"), "--family", "hopper-params",
            "--tasks-dir", str(tmp_path / "tasks"), "--store-dir", str(store_dir or tmp_path / "stores"),
            "--minari-dir", str(tmp_path / "minari")]


def _data_dir(tmp_path: Path, task) -> Path:
    return tmp_path / "minari" / dataset_id(task) / "data"


def test_the_export_records_checksums_that_the_import_checks(minari_copy, capsys):
    tmp_path, tasks = minari_copy
    metadata = json.loads((_data_dir(tmp_path, tasks[0]) / METADATA_FILE).read_text())
    checksums = metadata[CHECKSUM_KEY]
    assert set(checksums) == {"files", "metadata", "arrays"} and list(checksums["files"]) == ["main_data.hdf5"]
    assert main(_import_argv(tmp_path)) == 0
    capsys.readouterr()
    store = tmp_path / "stores" / "hopper-params"
    # The arrays' checksum is the sha256 of the store file they encode to: the import rebuilds it exactly.
    assert read_store_manifest(store)["tasks"][tasks[0].task_id]["sha256"] == checksums["arrays"]


@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_an_hdf5_file_with_a_flipped_byte_is_refused_naming_it(minari_copy, capsys, where):
    tmp_path, tasks = minari_copy
    path = _data_dir(tmp_path, tasks[1]) / "main_data.hdf5"
    data = bytearray(path.read_bytes())
    data[{"first": 0, "middle": len(data) // 2, "last": -1}[where]] ^= 0x10
    path.write_bytes(bytes(data))
    _one_line_error(capsys, _import_argv(tmp_path), f"{path}: sha256 does not match",
                    f"{CHECKSUM_KEY}.files.main_data.hdf5", "export-minari")
    assert not (tmp_path / "stores").exists(), "nothing is written when a dataset of the family is refused"


@pytest.mark.parametrize("key", ["observations", "actions"])
def test_changed_observations_or_actions_are_refused_and_the_store_is_kept(minari_copy, capsys, key):
    tmp_path, tasks = minari_copy
    assert main(_import_argv(tmp_path)) == 0
    capsys.readouterr()
    store = tmp_path / "stores" / "hopper-params"
    before = _tree(store)
    path = _data_dir(tmp_path, tasks[2]) / "main_data.hdf5"
    with h5py.File(path, "r+") as file:
        file[f"episode_0/{key}"][3, 0] += 0.5
    _one_line_error(capsys, _import_argv(tmp_path), f"{path}: sha256 does not match", f"{CHECKSUM_KEY}.files")
    assert _tree(store) == before, "the earlier, good import is kept byte for byte"


def test_arrays_edited_behind_a_recomputed_file_checksum_are_refused(minari_copy, capsys):
    tmp_path, tasks = minari_copy
    data_dir = _data_dir(tmp_path, tasks[0])
    with h5py.File(data_dir / "main_data.hdf5", "r+") as file:
        file["episode_0/observations"][5, 1] += 0.25
    metadata_path = data_dir / METADATA_FILE
    metadata = json.loads(metadata_path.read_text())
    metadata[CHECKSUM_KEY]["files"]["main_data.hdf5"] = hashlib.sha256(
        (data_dir / "main_data.hdf5").read_bytes()).hexdigest()
    metadata_path.write_text(json.dumps(metadata))
    _one_line_error(capsys, _import_argv(tmp_path), f"{data_dir}: the arrays read back do not match",
                    f"{CHECKSUM_KEY}.arrays")
    assert not (tmp_path / "stores").exists()


def test_edited_metadata_is_refused_naming_the_metadata_file(minari_copy, capsys):
    tmp_path, tasks = minari_copy
    metadata_path = _data_dir(tmp_path, tasks[0]) / METADATA_FILE
    text = metadata_path.read_text()
    mass = f"\\\"mass\\\": {tasks[0].factors['mass']}"  # inside the env spec, itself a JSON string
    assert mass in text
    metadata_path.write_text(text.replace(mass, mass + "1", 1))
    _one_line_error(capsys, _import_argv(tmp_path), f"{metadata_path}: the metadata does not match",
                    f"{CHECKSUM_KEY}.metadata")
    assert not (tmp_path / "stores").exists()


@pytest.mark.parametrize("damage,expected", [
    (lambda text: json.dumps({k: v for k, v in json.loads(text).items() if k != CHECKSUM_KEY}),
     f"{CHECKSUM_KEY}: missing or malformed"),
    (lambda text: text[:len(text) // 2], "not valid JSON"),
], ids=["no-checksums", "truncated"])
def test_metadata_without_checksums_or_not_json_is_refused(minari_copy, capsys, damage, expected):
    tmp_path, tasks = minari_copy
    metadata_path = _data_dir(tmp_path, tasks[3]) / METADATA_FILE
    metadata_path.write_text(damage(metadata_path.read_text()))
    _one_line_error(capsys, _import_argv(tmp_path), f"{metadata_path}: {expected}", "export-minari")
    assert not (tmp_path / "stores").exists()


def test_collect_refuses_an_imported_store_without_force(minari_copy, capsys):
    tmp_path, _ = minari_copy
    assert main(_import_argv(tmp_path)) == 0
    capsys.readouterr()
    store = tmp_path / "stores" / "hopper-params"
    assert read_store_manifest(store)["collector"]["imported_from"] == "minari"
    before = _tree(store)
    _one_line_error(capsys, ["collect", "--params", str(REPO / "params.yaml"), "--family", "hopper-params",
                             "--tasks-dir", str(tmp_path / "tasks"), "--store-dir", str(tmp_path / "stores")],
                    f"{store / 'manifest.json'}: collector.imported_from: the store {store} was imported",
                    "pass --force")
    assert _tree(store) == before


def _run_out_of_space_at(monkeypatch, call: int) -> None:
    """Minari's HDF5 writer writes the episodes of the ``call``-th dataset, then the disk is full."""
    from minari.dataset._storages.hdf5_storage import HDF5Storage

    original, calls = HDF5Storage.update_episodes, []

    def update_episodes(self, episodes):
        original(self, episodes)
        calls.append(1)
        if len(calls) == call:
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(HDF5Storage, "update_episodes", update_episodes)


@pytest.mark.parametrize("earlier", [False, True], ids=["fresh", "over-an-earlier-export"])
def test_a_full_disk_during_export_leaves_no_partial_dataset(exported, tmp_path, monkeypatch, capsys, earlier):
    root, tasks, _ = exported
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root / "datasets"))
    write_manifest(tmp_path / "tasks" / "hopper-params.csv", tasks)
    (tmp_path / "stores").mkdir()
    (tmp_path / "stores" / "hopper-params").symlink_to(root / "store")
    out = tmp_path / "minari"
    argv = ["export-minari", "--params", str(REPO / "params.yaml"), "--family", "hopper-params",
            "--tasks-dir", str(tmp_path / "tasks"), "--store-dir", str(tmp_path / "stores"), "--out", str(out)]
    complete = _tree(root / "datasets")  # the fixture's export: what a full export writes
    if earlier:
        assert main(argv) == 0
        capsys.readouterr()
        assert _tree(out) == complete, "the same store exports to the same bytes"
    _run_out_of_space_at(monkeypatch, call=3)
    victim = out / dataset_id(tasks[2])
    _one_line_error(capsys, argv, f"{victim}: the Minari dataset could not be written (No space left on device)",
                    "nothing of it was kept")
    if earlier:
        assert _tree(out) == complete, "the earlier export of every dataset is unchanged"
    else:
        written = [dataset_id(t) for t in tasks[:2]]
        assert _tree(out) == {k: v for k, v in complete.items()
                              if k.startswith(tuple(written)) or k.endswith("namespace_metadata.json")}
    assert not [p for p in out.rglob(".*")], "no hidden scratch directory is left behind"


def test_an_export_the_disk_has_no_room_for_is_refused_before_anything_is_written(exported, tmp_path, monkeypatch,
                                                                                 capsys):
    """h5py may end the process with a segmentation fault on a full disk, leaving a hidden partial folder: the
    room is checked before a dataset is written."""
    import collections

    root, tasks, _ = exported
    write_manifest(tmp_path / "tasks" / "hopper-params.csv", tasks)
    (tmp_path / "stores").mkdir()
    (tmp_path / "stores" / "hopper-params").symlink_to(root / "store")
    out = tmp_path / "minari"
    usage = collections.namedtuple("usage", "total used free")
    monkeypatch.setattr("benchmark.data.minari_io.shutil.disk_usage", lambda _path: usage(10**9, 10**9, 1000))
    argv = ["export-minari", "--params", str(REPO / "params.yaml"), "--family", "hopper-params",
            "--tasks-dir", str(tmp_path / "tasks"), "--store-dir", str(tmp_path / "stores"), "--out", str(out)]
    _one_line_error(capsys, argv, f"{out / dataset_id(tasks[0])}: the Minari dataset needs about",
                    "nothing was written")
    assert not out.exists() or not any(out.rglob("*.hdf5"))
