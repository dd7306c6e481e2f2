"""Collection end to end: deterministic files, resume after SIGKILL, trajectory selection, and refusals."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from repo_paths import REPO

from benchmark.common.errors import ConfigError, DataIntegrityError
from benchmark.data.collect import collect, finished_tasks, plan_jobs, select_trajectories
from benchmark.data.config import CollectConfig, SACConfig
from benchmark.data.store import MANIFEST_NAME, load_task_dataset, read_store_manifest
from benchmark.tasks.families import FAMILIES, Interval, get_family
from benchmark.tasks.manifest import make_task

TINY = CollectConfig(sac_steps=300, warmup_steps=100, n_trajectories=1, batch_tasks=2, workers=1,
                     sac=SACConfig(hidden_sizes=(32, 32), batch_size=32))


def hopper_tasks(n):
    defaults = get_family("hopper-params").defaults()
    return [make_task("hopper-params", "train", i, {**defaults, "mass": 0.8 + 0.1 * i}) for i in range(n)]


def store_bytes(store: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(store.iterdir()) if not p.name.startswith(".")}


@pytest.fixture(scope="module")
def reference_store(tmp_path_factory):
    store = tmp_path_factory.mktemp("reference")
    collect(hopper_tasks(3), TINY, seed=5, store=store, log=lambda _: None)
    return store


def test_collection_end_to_end(reference_store):
    manifest = read_store_manifest(reference_store)
    assert sorted(manifest["tasks"]) == [t.task_id for t in hopper_tasks(3)]
    assert set(manifest["versions"]) >= {"mujoco", "gymnasium", "torch"}
    assert manifest["collector"]["sac_steps"] == 300
    for task in hopper_tasks(3):
        data = load_task_dataset(reference_store, task)
        assert len(data.episode_bounds()) == TINY.n_trajectories
        assert data.obs.shape[1] == 11 and data.actions.shape[1] == 3
        # Stored trajectories are real consecutive transitions: next_obs of a step is obs of the following one.
        for start, stop in data.episode_bounds():
            np.testing.assert_array_equal(data.next_obs[start:stop - 1], data.obs[start + 1:stop])


def test_two_runs_write_identical_files(reference_store, tmp_path):
    collect(hopper_tasks(3), TINY, seed=5, store=tmp_path, log=lambda _: None)
    assert store_bytes(tmp_path) == store_bytes(reference_store)


def test_a_second_run_skips_finished_tasks(reference_store, tmp_path):
    messages = []
    for name, data in store_bytes(reference_store).items():
        (tmp_path / name).write_bytes(data)
    collect(hopper_tasks(3), TINY, seed=5, store=tmp_path, log=messages.append)
    assert "3 of 3 tasks already collected, 0 batches to run" in messages[-1]


def test_changed_config_recollects(reference_store, tmp_path):
    for name, data in store_bytes(reference_store).items():
        (tmp_path / name).write_bytes(data)
    messages = []
    changed = CollectConfig(**{**TINY.__dict__, "warmup_steps": 150})
    collect(hopper_tasks(3), changed, seed=5, store=tmp_path, log=messages.append)
    assert any("collector config changed" in m for m in messages)
    assert read_store_manifest(tmp_path)["collector"]["warmup_steps"] == 150


SCRIPT = """
import sys
from benchmark.data.collect import collect
sys.path.insert(0, {tests!r})
from test_collect import TINY, hopper_tasks
import dataclasses
collect(hopper_tasks(3), dataclasses.replace(TINY, batch_tasks=1), seed=5, store={store!r}, log=lambda _: None)
"""


@pytest.mark.slow(seconds=7)
def test_resume_after_sigkill_gives_the_files_of_an_uninterrupted_run(tmp_path):
    import dataclasses

    uninterrupted = tmp_path / "uninterrupted"
    one_per_batch = dataclasses.replace(TINY, batch_tasks=1)
    collect(hopper_tasks(3), one_per_batch, seed=5, store=uninterrupted, log=lambda _: None)

    killed = tmp_path / "killed"
    script = SCRIPT.format(tests=str(REPO / "tests"), store=str(killed))
    process = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.time() + 120
    while time.time() < deadline:  # kill once the first task is in the manifest and the rest are not
        manifest = killed / MANIFEST_NAME
        if manifest.exists() and len(json.loads(manifest.read_text())["tasks"]) >= 1:
            break
        time.sleep(0.02)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL
    partial = read_store_manifest(killed)
    assert 1 <= len(partial["tasks"]) < 3, "the kill must land mid-collection for this test to mean anything"

    messages = []
    collect(hopper_tasks(3), one_per_batch, seed=5, store=killed, log=messages.append)
    assert f"{len(partial['tasks'])} of 3 tasks already collected" in messages[0]
    assert store_bytes(killed) == store_bytes(uninterrupted)


def test_corrupted_file_is_refused_and_then_recollected(reference_store, tmp_path):
    for name, data in store_bytes(reference_store).items():
        (tmp_path / name).write_bytes(data)
    task = hopper_tasks(3)[1]
    path = tmp_path / f"{task.file_stem}.npz"
    data = bytearray(path.read_bytes())
    data[-50] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(DataIntegrityError, match=str(path)):
        load_task_dataset(tmp_path, task)
    messages = []
    collect(hopper_tasks(3), TINY, seed=5, store=tmp_path, log=messages.append)
    assert "2 of 3 tasks already collected" in messages[-1]
    assert store_bytes(tmp_path) == store_bytes(reference_store)


def test_task_manifest_mismatch_is_refused(reference_store):
    task = hopper_tasks(3)[0]
    other_factors = make_task(task.family, task.set, 0, {**task.factors, "friction": 1.2})
    with pytest.raises(DataIntegrityError, match="factor values disagree"):
        load_task_dataset(reference_store, other_factors)


def test_select_trajectories_keeps_whole_complete_episodes():
    episode = np.repeat(np.arange(5, dtype=np.int32), 4)
    terminated = np.zeros(20, dtype=bool)
    terminated[[3, 7, 11, 15]] = True  # episode 4 is cut off by the end of training
    experience = {"obs": np.arange(20, dtype=np.float32)[:, None], "actions": np.zeros((20, 1), np.float32),
                  "rewards": np.zeros(20, np.float32), "next_obs": np.zeros((20, 1), np.float32),
                  "terminated": terminated, "truncated": np.zeros(20, bool), "episode": episode}
    for seed in range(20):
        kept = select_trajectories(experience, 2, np.random.default_rng(seed))
        episodes = np.unique(kept["episode"])
        assert len(episodes) == 2 and 4 not in episodes and len(kept["obs"]) == 8
        assert list(kept["episode"]) == sorted(kept["episode"])
    with pytest.raises(ConfigError, match="only 4 episodes"):
        select_trajectories(experience, 5, np.random.default_rng(0))


def test_jobs_batch_tasks_of_one_family_in_order():
    cheetah = get_family("halfcheetah-vel").defaults()
    tasks = hopper_tasks(3) + [make_task("halfcheetah-vel", "train", i, cheetah) for i in range(2)]
    jobs = plan_jobs(tasks, TINY, seed=0, store="unused")
    assert [[t.task_id for t in job.tasks] for job in jobs] == [
        ["hopper-params/train/000", "hopper-params/train/001"], ["hopper-params/train/002"],
        ["halfcheetah-vel/train/000", "halfcheetah-vel/train/001"]]


SHARED = CollectConfig(**{**TINY.__dict__, "collector": "shared", "shared_updates_per_step": 2})


def test_the_per_task_identity_leaves_out_the_shared_collectors_fields(reference_store):
    """Stores made before the shared collector existed stay valid: the per-task record has no new keys."""
    assert "collector" not in read_store_manifest(reference_store)["collector"]
    assert "shared_updates_per_step" not in read_store_manifest(reference_store)["collector"]


def test_the_shared_collector_keeps_each_tasks_experience_apart(reference_store, tmp_path_factory):
    tasks = hopper_tasks(3)
    tmp_path = tmp_path_factory.mktemp("shared")
    assert [len(job.tasks) for job in plan_jobs(tasks, SHARED, 5, str(tmp_path))] == [3]  # one job per family
    collect(tasks, SHARED, seed=5, store=tmp_path, log=lambda _: None)
    manifest = read_store_manifest(tmp_path)
    assert manifest["collector"]["collector"] == "shared" and manifest["collector"]["shared_updates_per_step"] == 2
    for task in tasks:
        data = load_task_dataset(tmp_path, task)
        assert len(data.episode_bounds()) == SHARED.n_trajectories
        for start, stop in data.episode_bounds():  # consecutive transitions of this task's own environment
            np.testing.assert_array_equal(data.next_obs[start:stop - 1], data.obs[start + 1:stop])
    # The warm-up and resets of each task are its own streams, whatever the collector: the first warm-up
    # episode of a task is the same under both.
    for task in tasks:
        shared, own = load_task_dataset(tmp_path, task), load_task_dataset(reference_store, task)
        if shared.episode[0] == own.episode[0] == 0:
            np.testing.assert_array_equal(shared.actions[:5], own.actions[:5])
    second = tmp_path_factory.mktemp("shared-again")
    collect(tasks, SHARED, seed=5, store=second, log=lambda _: None)
    assert store_bytes(second) == store_bytes(tmp_path)
    # One agent learned from all three tasks, so none is reusable once a batch-mate changes.
    assert finished_tasks(second, SHARED, tasks, seed=5) == {t.task_id for t in tasks}
    moved = make_task("hopper-params", "train", 2, {**tasks[2].factors, "mass": 1.7})
    assert finished_tasks(second, SHARED, [*tasks[:2], moved], seed=5) == set()


def test_a_shared_batch_is_identified_by_its_tasks_and_their_normalised_input(monkeypatch):
    tasks = hopper_tasks(2)
    identity = plan_jobs(tasks, SHARED, 5, "unused")[0].batch_identity
    assert plan_jobs(tasks, TINY, 5, "unused")[0].batch_identity is None  # per-task agents: no batch-mates
    assert plan_jobs(tasks, SHARED, 5, "unused")[0].batch_identity == identity
    assert plan_jobs(tasks[:1], SHARED, 5, "unused")[0].batch_identity != identity
    # A wider training range moves every task's normalised input while its factor values stay the same.
    spec = get_family("hopper-params")
    wider = dataclasses.replace(spec.factor("mass"), train=Interval(0.1, 10.0))
    monkeypatch.setitem(FAMILIES, "hopper-params", dataclasses.replace(
        spec, factors=tuple(wider if f.name == "mass" else f for f in spec.factors)))
    assert plan_jobs(tasks, SHARED, 5, "unused")[0].batch_identity != identity


def test_an_unknown_collector_is_refused():
    with pytest.raises(ConfigError, match="collect.collector.*allowed: per-task, shared"):
        CollectConfig(collector="pooled")


def test_an_imported_store_is_replaced_only_with_force(reference_store, tmp_path, monkeypatch):
    import warnings

    from benchmark.cli import build_parser
    from benchmark.data.minari_io import export_minari, import_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))  # export and import set it; restored
    tasks = hopper_tasks(3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        export_minari(reference_store, tasks, tmp_path / "minari", log=lambda _: None)
    store = tmp_path / "imported"
    import_minari(tasks, tmp_path / "minari", store, log=lambda _: None)
    before = store_bytes(store)
    with pytest.raises(ConfigError, match="pass --force") as refused:
        collect(tasks, TINY, seed=5, store=store, log=lambda _: None)
    assert refused.value.field == "collector.imported_from" and refused.value.source == str(store / MANIFEST_NAME)
    assert f"the store {store} was imported (minari {tmp_path / 'minari'})" in str(refused.value)
    assert store_bytes(store) == before, "a refused collection leaves the imported store as it was"
    messages = []
    collect(tasks, TINY, seed=5, store=store, log=messages.append, force=True)
    assert any("replacing the data imported from minari" in m for m in messages)
    assert store_bytes(store) == store_bytes(reference_store), "with --force, the collector's own bytes"
    assert build_parser().parse_args(["collect", "--force"]).force
    assert not build_parser().parse_args(["collect"]).force


@pytest.mark.cuda
@pytest.mark.skipif(not __import__("torch").cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("collector", ["per-task", "shared"])
def test_both_collectors_run_on_a_gpu(tmp_path, collector):
    """SAC's updates on ``collect.device: cuda``: the data is written and the device recorded with it."""
    config = dataclasses.replace(TINY, device="cuda", collector=collector)
    manifest = collect(hopper_tasks(2), config, seed=5, store=tmp_path, log=lambda _: None)
    assert manifest["collector"]["device"] == "cuda"
    for task in hopper_tasks(2):
        assert len(load_task_dataset(tmp_path, task).episode_bounds()) == TINY.n_trajectories
