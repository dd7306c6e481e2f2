"""Executors: ordered results, real errors unchanged and never retried, killed workers retried, and a two-node
Ray cluster on loopback that trains a tiny grid into files identical to the local pool's."""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest
from repo_paths import REPO

from benchmark.cli import build_parser, main
from benchmark.common.errors import ConfigError
from benchmark.common.executors import (
    SLURM_LOG_DIR,
    LocalExecutor,
    RayExecutor,
    SlurmExecutor,
    WorkerLostError,
    ray_available,
)

# Nothing here imports torch at module level: spawned workers import this module to find the unit functions,
# and the cheap ones should start in a fraction of a second.

needs_ray = pytest.mark.skipif(not ray_available(), reason="Ray is an optional extra: pip install 'catal-bench[ray]' "
                                                           "(or -r requirements-ray.lock) to run the Ray executor tests")

# ---------------------------------------------------------------------------------------------------------------
# Unit functions (module level: workers import them by name; Ray ships them by value, see the cluster below).


def _record_call(calls: str, index: int) -> None:
    Path(calls, f"{index}-{uuid.uuid4().hex}").touch()


def calls_of(calls: Path, index: int) -> int:
    return len(list(calls.glob(f"{index}-*")))


def square(unit: tuple[str, int, str]) -> int:
    """``index ** 2``; ``mode`` makes it fail: a bad config, or SIGKILL of its own worker (once, or always)."""
    calls, index, mode = unit
    _record_call(calls, index)
    if mode == "config-error":
        raise ConfigError("profiles.tiny.workers", "must be positive", got=-index, source="params.yaml")
    marker = Path(calls, f"killed-{index}")
    if mode == "kill-always" or (mode == "kill-once" and not marker.exists()):
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return index * index


def ray_node_of_unit(seconds: float) -> str:
    """The Ray node this unit ran on (it holds its CPU for ``seconds``, so concurrent units spread out)."""
    import ray

    time.sleep(seconds)
    return ray.get_runtime_context().get_node_id()


def collect_job(unit) -> list[str]:
    from benchmark.data.collect import run_job

    job, = unit
    return sorted(run_job(job))


def train_tiny_run(unit: tuple) -> str:
    """One grid run (train, then evaluate) with tiny sizes; ``kill_at``: SIGKILL the worker at that iteration
    the first time, after a checkpoint, so that the retry must resume from it."""
    from benchmark.learning.registry import parse_method_config
    from benchmark.pipeline.runs import build_trainer, evaluate_run
    from benchmark.tasks.manifest import read_manifest

    store, tasks_csv, run_dir, method, overrides, config, seed_index, kill_at = unit
    tasks = read_manifest(tasks_csv)
    trainer = build_trainer(method, parse_method_config(method, overrides), tasks, store, config, 0, seed_index,
                            run_dir, ("recombination", "id", "ood"))
    trainer.try_resume(log=lambda _: None)
    marker = Path(run_dir).parent / f"killed-{Path(run_dir).name}"

    def maybe_die(iteration: int) -> None:
        if iteration == kill_at and not marker.exists():
            marker.touch()
            os.kill(os.getpid(), signal.SIGKILL)

    trainer.train(on_iteration=maybe_die)
    evaluate_run(trainer, tasks, store)
    return run_dir


# ---------------------------------------------------------------------------------------------------------------
# Local pool


def test_the_local_pool_returns_results_in_order(tmp_path):
    units = [(str(tmp_path), i, "ok") for i in range(6)]
    assert LocalExecutor(workers=2).map(square, units) == [i * i for i in range(6)]
    assert sorted(LocalExecutor(workers=2).imap_unordered(square, units)) == [(i, i * i) for i in range(6)]
    assert LocalExecutor(workers=1).map(square, units) == [i * i for i in range(6)]  # inline
    assert LocalExecutor(workers=3).map(square, []) == []


@pytest.mark.parametrize("workers", [1, 2])
def test_a_real_error_fails_the_map_unchanged_and_is_not_retried(tmp_path, workers):
    units = [(str(tmp_path), i, "config-error" if i == 2 else "ok") for i in range(4)]
    with pytest.raises(ConfigError) as caught:
        LocalExecutor(workers=workers).map(square, units)
    expected = ConfigError("profiles.tiny.workers", "must be positive", got=-2, source="params.yaml")
    assert type(caught.value) is ConfigError and str(caught.value) == str(expected)
    assert (caught.value.field, caught.value.got) == ("profiles.tiny.workers", -2)
    if workers > 1:  # the worker's traceback travels with it
        assert "in square" in str(caught.value.__cause__)
    assert calls_of(tmp_path, 2) == 1


def test_a_killed_local_worker_has_its_unit_retried(tmp_path):
    units = [(str(tmp_path), i, "kill-once" if i == 1 else "ok") for i in range(4)]
    messages = []
    assert LocalExecutor(workers=2, log=messages.append).map(square, units) == [0, 1, 4, 9]
    assert calls_of(tmp_path, 1) == 2 and (tmp_path / "killed-1").exists()
    assert len(messages) == 1 and "fresh pool" in messages[0]


def test_a_worker_that_always_dies_fails_the_map_after_its_retries(tmp_path):
    units = [(str(tmp_path), i, "kill-always" if i == 0 else "ok") for i in range(2)]
    with pytest.raises(WorkerLostError, match="unit 0 .*died 2 times"):
        LocalExecutor(workers=2, max_retries=1, log=lambda _: None).map(square, units)
    assert calls_of(tmp_path, 0) == 2


def test_importing_the_executors_does_not_import_ray():
    code = "import sys, benchmark.common.executors, benchmark.pipeline.grid; assert 'ray' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------------------------------------------------------
# A tiny grid: collection jobs and training runs, each written to files.


@pytest.fixture(scope="module")
def tiny_family(tmp_path_factory):
    """Hopper tasks (3 train, 1 per test set) with tiny datasets, their manifest, and the collection config."""
    import dataclasses

    from tiny_data import TINY_COLLECT, tiny_hopper_family

    from benchmark.tasks.manifest import write_manifest

    root = tmp_path_factory.mktemp("tiny")
    config = dataclasses.replace(TINY_COLLECT, batch_tasks=3)
    tasks = tiny_hopper_family(root / "store", config)
    write_manifest(root / "tasks.csv", tasks)
    return tasks, config, root


GRID = [("catal", 0, 5), ("catal", 1, None), ("focal", 0, None)]  # (method, seed, kill at iteration)


def run_tiny_grid(executor, tiny_family, name: str, kill: bool) -> dict[str, dict[str, bytes]]:
    """Train every run of `GRID` with ``executor`` (relative run directories: the working directory matters)."""
    from test_training import METHOD_OVERRIDES, TINY_TRAIN, run_files

    _, _, root = tiny_family
    units = [(str(root / "store"), str(root / "tasks.csv"), f"runs/{name}/{method}/seed{seed}", method,
              METHOD_OVERRIDES.get(method), TINY_TRAIN, seed, kill_at if kill else None)
             for method, seed, kill_at in GRID]
    assert executor.map(train_tiny_run, units) == [unit[2] for unit in units]
    # Every file, temporaries included: a unit killed mid-write leaves `atomic_open`'s ``.NAME.XXXX.tmp``, and
    # resuming must remove it (`MetaTrainer.try_resume`), so the directories match byte for byte.
    return {unit[2].split("/", 2)[2]: run_files(Path(unit[2])) for unit in units}


@pytest.fixture(scope="module")
def undisturbed_grid(tiny_family, tmp_path_factory):
    """The tiny grid's files, trained one run after another in this process."""
    here = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("undisturbed"))
    try:
        return run_tiny_grid(LocalExecutor(workers=1), tiny_family, "inline", kill=False)
    finally:
        os.chdir(here)


@pytest.mark.slow(seconds=9)
def test_a_killed_run_is_retried_and_resumes_to_the_files_of_an_undisturbed_run(tiny_family, undisturbed_grid,
                                                                                   tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    killed = run_tiny_grid(LocalExecutor(workers=2, log=lambda _: None), tiny_family, "pool", kill=True)
    assert Path("runs/pool/catal/killed-seed0").exists()
    assert killed == undisturbed_grid


# ---------------------------------------------------------------------------------------------------------------
# Ray: a two-node cluster on loopback


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(command: list[str], env: dict[str, str], groups: list[int]) -> None:
    # Its own session: `ray start` leaves its daemons in the starter's process group, which teardown kills.
    process = subprocess.Popen(command, env=env, start_new_session=True, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    groups.append(process.pid)
    output, _ = process.communicate(timeout=90)
    if process.returncode != 0:
        raise RuntimeError(f"{' '.join(command[-8:])} failed:\n{output[-3000:]}")


def _processes_in(groups: list[int]) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if fields[0] != "Z" and int(fields[2]) in groups:
                found.append(int(stat.parent.name))
    return found


@contextlib.contextmanager
def two_node_ray_cluster():
    """A head and one worker node, one CPU each, every address on 127.0.0.1; yields the head's address.

    Loopback. On Linux Ray rewrites 127.0.0.1 to the machine's routable address (`resolve_ip_for_localhost`)
    unless ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``; but with that variable ``ray start --address`` refuses to
    start a worker node at all ("Multi-node Ray clusters are not supported"). So the head (and the driver, this
    process) run with the variable, and the worker node runs the very same ``ray start`` with only the rewrite
    turned off. Token authentication (on by default) uses a token of this test, given in ``RAY_AUTH_TOKEN``,
    so nothing is written to ~/.ray; the temp dir is private (and short: Ray's Unix sockets live below it).
    """
    temp = tempfile.mkdtemp(prefix="cb-ray-", dir="/tmp")
    port = _free_port()
    ray_bin = str(Path(sys.executable).with_name("ray"))
    env = {**os.environ, "RAY_AUTH_TOKEN": secrets.token_hex(32), "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    head_env = {**env, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
    keep_loopback = ("import sys, ray._private.services as services; "
                     "services.resolve_ip_for_localhost = lambda host: host; "
                     "from ray.scripts.scripts import main; sys.argv[0] = 'ray'; main()")
    groups: list[int] = []
    saved = {k: os.environ.get(k) for k in ("RAY_AUTH_TOKEN", "RAY_USAGE_STATS_ENABLED",
                                            "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "RAY_ADDRESS")}
    try:
        _start([ray_bin, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=1",
                f"--temp-dir={temp}", "--include-dashboard=false", "--disable-usage-stats",
                f"--dashboard-port={_free_port()}", f"--ray-client-server-port={_free_port()}",
                f"--dashboard-agent-listen-port={_free_port()}"], head_env, groups)
        _start([sys.executable, "-c", keep_loopback, "start", f"--address=127.0.0.1:{port}",
                "--node-ip-address=127.0.0.1", "--num-cpus=1", f"--dashboard-agent-listen-port={_free_port()}"],
               env, groups)
        os.environ.update({k: head_env[k] for k in saved if k in head_env})  # read when ray is imported
        os.environ.pop("RAY_ADDRESS", None)
        import ray
        import ray._private.ray_constants

        # (in case this process imported ray before: the variable is read once, at import)
        ray._private.ray_constants.ENABLE_RAY_CLUSTER = False
        ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # tests/ is not on the nodes' path
        yield f"127.0.0.1:{port}"
    finally:
        with contextlib.suppress(Exception):
            import ray

            ray.shutdown()
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for group in groups:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(group, sig)
            deadline = time.monotonic() + 5
            while _processes_in(groups) and time.monotonic() < deadline:
                time.sleep(0.1)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        shutil.rmtree(temp, ignore_errors=True)
        assert not _processes_in(groups), "Ray processes outlived the test cluster"


@needs_ray
@pytest.mark.slow(seconds=33)
def test_a_two_node_ray_cluster_on_loopback_retries_killed_workers_and_writes_the_local_pools_files(
        tiny_family, undisturbed_grid, tmp_path, monkeypatch):
    tasks, config, root = tiny_family
    monkeypatch.chdir(tmp_path)
    with two_node_ray_cluster() as address, RayExecutor(address, max_retries=2) as executor:
        nodes = [n for n in executor.connect().nodes() if n["Alive"]]
        assert len(nodes) == 2 and {n["NodeManagerAddress"] for n in nodes} == {"127.0.0.1"}
        assert len(set(executor.map(ray_node_of_unit, [1.0, 1.0]))) == 2  # one CPU each: both nodes work

        calls = tmp_path / "calls"
        calls.mkdir()
        units = [(str(calls), i, "kill-once" if i == 1 else "ok") for i in range(4)]
        assert executor.map(square, units) == [0, 1, 4, 9]
        assert calls_of(calls, 1) == 2

        units = [(str(calls), 10 + i, "config-error" if i == 1 else "ok") for i in range(3)]
        with pytest.raises(ConfigError) as caught:
            executor.map(square, units)
        assert type(caught.value) is ConfigError and caught.value.got == -11
        assert calls_of(calls, 11) == 1

        # The collector's jobs: the same dataset files as the local collection.
        from benchmark.data.collect import plan_jobs

        jobs = plan_jobs(tasks, config, 0, str(tmp_path / "ray-store"))
        assert len(jobs) == 2
        (tmp_path / "ray-store").mkdir()
        executor.map(collect_job, [(job,) for job in jobs])
        local_files = {p.name: p.read_bytes() for p in (root / "store").glob("*.npz")}
        assert {p.name: p.read_bytes() for p in (tmp_path / "ray-store").glob("*.npz")} == local_files

        on_ray = run_tiny_grid(executor, tiny_family, "ray", kill=True)
    assert Path("runs/ray/catal/killed-seed0").exists()  # its worker was killed mid-run, and the retry resumed
    assert on_ray == undisturbed_grid  # == the local pool's files (test above)


# ---------------------------------------------------------------------------------------------------------------
# Slurm, through submitit's local mode: the same array jobs, run as processes on this machine


@pytest.fixture(autouse=True)
def _jobs_import_the_tests(monkeypatch):
    """submitit's jobs unpickle the unit function by name, as a cluster job would import the suite's."""
    here = str(Path(__file__).resolve().parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [here, os.environ.get("PYTHONPATH")])))


@pytest.fixture(autouse=True)
def _dead_jobs_known_at_once(monkeypatch):
    """submitit waits 15 s for a finished job's result file to appear (`Job._results_timeout_s`: a shared
    filesystem can show it late), so every job these tests kill cost 15 s of an idle core; a local job's folder is
    on this disk."""
    from submitit.core import core

    monkeypatch.setattr(core.Job, "_results_timeout_s", 1)


def _slurm(tmp_path: Path, **kwargs) -> SlurmExecutor:
    return SlurmExecutor(tmp_path / "submitit", cluster="local", poll_seconds=0.2, **kwargs)


def test_a_slurm_array_returns_every_result_and_a_real_error_unchanged(tmp_path):
    calls = tmp_path / "calls"
    calls.mkdir()
    assert _slurm(tmp_path).map(square, [(str(calls), i, "ok") for i in range(4)]) == [0, 1, 4, 9]
    with pytest.raises(ConfigError, match="profiles.tiny.workers: must be positive") as failure:
        _slurm(tmp_path).map(square, [(str(calls), 7, "config-error")])
    assert "Traceback" in str(failure.value.__cause__)
    assert calls_of(calls, 7) == 1, "a real failure is never resubmitted"


@pytest.mark.slow(seconds=6)
def test_a_slurm_job_that_dies_is_resubmitted_and_one_that_always_dies_fails_the_map(tmp_path):
    calls = tmp_path / "calls"
    calls.mkdir()
    assert _slurm(tmp_path).map(square, [(str(calls), 0, "ok"), (str(calls), 3, "kill-once")]) == [0, 9]
    assert calls_of(calls, 3) == 2
    with pytest.raises(WorkerLostError, match="its Slurm job died 2 times"):
        _slurm(tmp_path, max_retries=1).map(square, [(str(calls), 5, "kill-always")])


@pytest.mark.slow(seconds=17)
def test_the_tiny_grid_as_a_slurm_array_writes_the_files_of_an_undisturbed_run(tiny_family, undisturbed_grid,
                                                                                tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_tiny_grid(_slurm(tmp_path), tiny_family, "slurm", kill=True) == undisturbed_grid


@pytest.mark.parametrize("command", [["collect", "--family", "hopper-params"],
                                     ["run-cell", "--family", "hopper-params"]], ids=["collect", "run-cell"])
def test_the_slurm_executor_without_slurm_is_one_line_and_writes_nothing(tmp_path, monkeypatch, capsys, command):
    monkeypatch.setenv("PATH", str(tmp_path / "no-bin"))  # neither sbatch nor srun
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main([*command, "--params", str(REPO / "params.yaml"), "--executor", "slurm"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    assert lines[0].startswith("error: --executor: Slurm is not available here: sbatch and srun not found on PATH")
    assert "--slurm-cluster local" in lines[0]
    assert list(work.iterdir()) == [], "refused before any unit ran or any job folder was made"


def test_the_default_slurm_job_folder_is_below_results_and_ignored_by_git(tmp_path, monkeypatch):
    args = build_parser().parse_args(["collect", "--executor", "slurm", "--slurm-cluster", "local"])
    assert args.slurm_log_dir == SLURM_LOG_DIR == os.path.join("results", ".submitit")
    git = shutil.which("git")
    if git is not None and (REPO / ".git").exists():
        ignored = subprocess.run([git, "check-ignore", "-q", f"{SLURM_LOG_DIR}/123_0_log.out"], cwd=REPO)
        assert ignored.returncode == 0, f"{SLURM_LOG_DIR} is not in .gitignore"
    monkeypatch.chdir(tmp_path)
    calls = tmp_path / "calls"
    calls.mkdir()
    assert SlurmExecutor(cluster="local", poll_seconds=0.2).map(square, [(str(calls), 2, "ok")]) == [4]
    assert (tmp_path / SLURM_LOG_DIR).is_dir() and not (tmp_path / ".submitit").exists()
