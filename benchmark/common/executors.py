"""Executors: run independent, idempotent units of work (a grid cell's runs, the collector's batches).

Three implementations of one small interface (`Executor.map`, `Executor.imap_unordered`):

- `LocalExecutor` (the default): a pool of spawned processes on this machine, one torch thread each.
- `RayExecutor`: each unit is a Ray task with declared resources (CPUs, a fraction of a GPU) on an existing
  Ray cluster (``ray start`` on each machine; ``address="auto"`` or ``"HOST:PORT"``). Ray is an optional extra
  (``pip install 'catal-bench[ray]'``); this module imports it only when a `RayExecutor` first connects.
- `SlurmExecutor`: the units as one Slurm array job, submitted through submitit from a login node; each array
  task runs one unit. submitit's local mode runs the same jobs as processes on this machine (the tests use it).
  Its job folder defaults to `SLURM_LOG_DIR`, below ``results/`` and ignored by git, so that trying a grid out
  leaves no untracked folder in the checkout; where Slurm's commands are missing it is refused up front, before
  any unit runs.

Units communicate through files, not return values: a work function writes its outputs (a run directory, a
task's dataset) below the working directory and returns something small (a path, manifest entries). So
whichever executor ran a unit, the files are the same bytes. On a multi-machine Ray cluster this needs a shared
filesystem mounted at the same path on every node (NFS, Lustre, ...): each task changes into the driver's
working directory before it runs, and fails with a clear message where that directory does not exist.

Faults. Units must be resumable: a run resumes from its last checkpoint and a collection skips the tasks its
manifest vouches for, so running a unit again after its worker died gives the files an undisturbed run gives.

- A worker that dies mid-unit (SIGKILL, the out-of-memory killer, a lost node) is a *system* failure: the unit
  runs again, at most ``max_retries`` more times, then the map fails with `WorkerLostError`.
  Local pool: a dead worker breaks the whole `concurrent.futures.ProcessPoolExecutor` (``BrokenProcessPool``;
  `multiprocessing.Pool` would hang instead), which also stops the units running beside it; every unit that
  was lost (the culprit cannot be told apart) runs again in a fresh pool, and each loss counts against that
  unit's retries. Ray: the task's ``max_retries`` (Ray retries only system failures with
  ``retry_exceptions=False``).
- A unit that raises (a bad config, `benchmark.common.errors.CatalBenchError`, a bug) is a *real* failure: the map
  stops at once with that unit's exception, of the same type and message (the worker's traceback is attached
  as its ``__cause__``), the units still running are stopped, and nothing is retried.
"""

from __future__ import annotations

import abc
import argparse
import concurrent.futures
import importlib.util
import math
import multiprocessing
import os
import pickle
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from benchmark.common.allocator import tune_allocator
from benchmark.common.errors import CatalBenchError, ConfigError
from benchmark.common.quick_exit import skip_final_collection

U = TypeVar("U")
R = TypeVar("R")

EXECUTORS = ("local", "ray", "slurm")
RAY_INSTALL_HINT = "pip install 'catal-bench[ray]' (or: pip install -r requirements-ray.lock)"
SLURM_INSTALL_HINT = "pip install submitit (requirements.lock pins it)"
SLURM_LOG_DIR = os.path.join("results", ".submitit")
"""submitit's default job folder (pickled units, results, logs), relative to the working directory."""
SLURM_COMMANDS = ("sbatch", "srun")


class WorkerLostError(CatalBenchError):
    """A unit's worker process (or node) died more often than the executor retries it."""


# --------------------------------------------------------------------------------------------------------------
# Moving a unit's exception from a worker to the driver.
#
# Exceptions are pickled as (class, args), and unpickled by calling class(*args): that fails for classes whose
# constructor takes other arguments (`ConfigError(field, problem, ...)` keeps only its message in args). In a
# ProcessPoolExecutor such a failure to unpickle a result breaks the pool, which would look exactly like a dead
# worker and be retried. So a unit's exception travels as its class, args and attributes, rebuilt without
# calling the constructor.


class _RemoteTraceback(Exception):
    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return self.text


class UnitFailed(Exception):
    """Carrier of a unit's exception from a worker (picklable whatever the exception is)."""

    def __init__(self, payload: bytes, description: str, traceback_text: str) -> None:
        super().__init__(payload, description, traceback_text)
        self.payload, self.description, self.traceback_text = payload, description, traceback_text

    @classmethod
    def capture(cls, exc: BaseException) -> UnitFailed:
        description = f"{type(exc).__module__}.{type(exc).__qualname__}: {exc}"
        text = "".join(traceback.format_exception(exc))
        try:
            payload = pickle.dumps((type(exc), exc.args, dict(vars(exc))))
        except Exception:  # noqa: BLE001  (unpicklable args or attributes: keep the class name and message only)
            payload = b""
        return cls(payload, description, text)

    def rebuild(self) -> BaseException:
        """The unit's exception, as raised in the worker, with the worker's traceback as ``__cause__``."""
        try:
            exc_type, args, state = pickle.loads(self.payload)
            exc = exc_type.__new__(exc_type)
            exc.args = args
            exc.__dict__.update(state)
        except Exception:  # noqa: BLE001  (the class is not importable here: keep its name and message)
            exc = RuntimeError(self.description)
        exc.__cause__ = _RemoteTraceback(f"\n\"\"\"\n{self.traceback_text}\"\"\"")
        return exc

    def __str__(self) -> str:
        return self.description


def _limit_threads(threads: int) -> None:
    """One thread per worker by default (docs/protocol.md, "Simulator and versions": results depend on the thread
    count), and the allocator settings and quick exit of every process of the suite (`benchmark.common.allocator`,
    `benchmark.common.quick_exit`)."""
    tune_allocator()
    skip_final_collection()
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = str(threads)
    if "torch" in sys.modules:  # set before torch is imported, the variables suffice
        sys.modules["torch"].set_num_threads(threads)


def _call_unit(function: Callable[[U], R], unit: U) -> R:
    """Run one unit in a worker; a real exception leaves as `UnitFailed` (see above)."""
    try:
        return function(unit)
    except Exception as exc:  # noqa: BLE001  (every real failure of a unit goes back to the driver)
        raise UnitFailed.capture(exc) from None


def _describe(index: int, unit: object) -> str:
    text = repr(unit)
    return f"unit {index} ({text if len(text) <= 200 else text[:197] + '...'})"


# --------------------------------------------------------------------------------------------------------------


class Executor(abc.ABC):
    """Runs a function over independent units. Subclasses implement `imap_unordered`.

    Use as a context manager (``with executor_from_args(...) as executor:``) so that a Ray connection the
    executor opened is closed; the local pool holds nothing between calls.
    """

    @abc.abstractmethod
    def imap_unordered(self, function: Callable[[U], R], units: Sequence[U]) -> Iterator[tuple[int, R]]:
        """``(index, function(units[index]))`` for every unit, in the order they finish.

        ``function`` must be importable by name in the workers (a module-level function of an installed
        package); units and results must be picklable. Stopping the iteration early stops the workers.
        """

    def map(self, function: Callable[[U], R], units: Sequence[U]) -> list[R]:
        """``[function(unit) for unit in units]``, computed by the executor's workers, in the units' order."""
        units = list(units)
        results: dict[int, R] = {}
        for index, result in self.imap_unordered(function, units):
            results[index] = result
        return [results[i] for i in range(len(units))]

    def close(self) -> None:
        """Release what the executor holds (nothing, for the local pool)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class LocalExecutor(Executor):
    """A pool of spawned processes on this machine (or the calling process itself, with one worker).

    Args:
        workers: processes; 0 means one per core. Never more than there are units.
        max_retries: how often a unit whose worker died runs again before the map fails.
        threads_per_worker: torch (OpenMP, MKL) threads in each worker.
        inline: run the units one after another in this process, with no pool. The default does so when only
            one worker would be used (no process start, no second torch import); a kill then stops the whole
            command, and running it again resumes.
        log: where a retry is announced (default: stderr).
    """

    def __init__(self, workers: int = 0, *, max_retries: int = 2, threads_per_worker: int = 1,
                 inline: bool | None = None, log: Callable[[str], None] | None = None) -> None:
        if workers < 0:
            raise ConfigError("workers", "must be 0 (one per core) or a positive number of processes", got=workers)
        if max_retries < 0:
            raise ConfigError("max_retries", "must be 0 or more", got=max_retries)
        self.workers = workers or os.cpu_count() or 1
        self.max_retries = max_retries
        self.threads_per_worker = threads_per_worker
        self.inline = inline
        self.log = log or (lambda message: print(message, file=sys.stderr))

    def imap_unordered(self, function: Callable[[U], R], units: Sequence[U]) -> Iterator[tuple[int, R]]:
        units = list(units)
        workers = min(self.workers, len(units))
        if not units:
            return
        if self.inline or (self.inline is None and workers == 1):
            for index, unit in enumerate(units):
                yield index, function(unit)
            return
        pending = dict(enumerate(units))
        losses = dict.fromkeys(pending, 0)
        while pending:
            lost = yield from self._one_pool(function, pending, min(workers, len(pending)))
            for index in lost:
                losses[index] += 1
                if losses[index] > self.max_retries:
                    raise WorkerLostError(
                        f"{_describe(index, units[index])}: its worker process died {losses[index]} times "
                        f"(killed, or out of memory?); finished units are kept, and a rerun resumes the rest")
            if lost:
                self.log(f"a worker process died; {len(lost)} unit(s) it stopped run again in a fresh pool "
                         f"(units {sorted(lost)})")

    def _one_pool(self, function: Callable[[U], R], pending: dict[int, U], workers: int
                  ) -> Iterator[tuple[int, R]]:
        """Run ``pending`` in one pool, yielding results and removing finished units; return the lost ones."""
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=workers,
            # Spawned, not forked: torch's thread pools do not survive a fork reliably.
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_limit_threads, initargs=(self.threads_per_worker,))
        lost: list[int] = []
        try:
            futures = {pool.submit(_call_unit, function, unit): index for index, unit in sorted(pending.items())}
            for future in concurrent.futures.as_completed(futures):
                index = futures[future]
                exc = future.exception()
                if exc is None:
                    del pending[index]
                    yield index, future.result()
                elif isinstance(exc, BrokenProcessPool):
                    lost.append(index)
                elif isinstance(exc, UnitFailed):
                    raise exc.rebuild()
                else:  # the unit or its result could not be sent (pickling): a bug, not a dead worker
                    raise exc
        finally:
            _stop_pool(pool)
        return sorted(lost)


def _stop_pool(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Shut the pool down without waiting for units still running (they are resumable)."""
    # ProcessPoolExecutor has no public way to stop running work before Python 3.14 (terminate_workers).
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        if process.is_alive():
            process.kill()
    pool.shutdown(wait=True, cancel_futures=True)


# --------------------------------------------------------------------------------------------------------------


def ray_available() -> bool:
    """Whether the optional Ray extra is installed (without importing it)."""
    return importlib.util.find_spec("ray") is not None


def _ray_unit(function: Callable[[U], R], unit: U, working_dir: str, threads: int) -> R:
    """The body of every Ray task: the driver's working directory, the thread limit, then the unit."""
    if not os.path.isdir(working_dir):
        raise UnitFailed.capture(CatalBenchError(
            f"Ray node {os.uname().nodename}: the driver's working directory {working_dir} does not exist here; "
            "the Ray executor needs a filesystem shared by every node, mounted at the same path"))
    os.chdir(working_dir)
    _limit_threads(threads)
    return _call_unit(function, unit)


class RayExecutor(Executor):
    """Each unit is a Ray task with declared resources, on an existing Ray cluster.

    Args:
        address: ``"auto"`` (the cluster this machine belongs to, or ``RAY_ADDRESS``), ``"HOST:PORT"`` of the
            head's GCS, or ``None`` to start a private single-machine Ray (for trying it out).
        num_cpus_per_task: CPUs Ray reserves for each unit; also the unit's thread count (at least 1).
        num_gpus_per_task: GPUs (a fraction shares one) Ray reserves for each unit; use it with ``device=cuda``.
        max_retries: how often Ray runs a unit again after its worker or node died (never after an exception).
        working_dir: where units run (default: the driver's current directory; it must exist on every node).
        runtime_env: passed to ``ray.init`` (for example ``{"env_vars": {...}}``).
        init_kwargs: further keyword arguments of ``ray.init``.
    """

    def __init__(self, address: str | None = "auto", *, num_cpus_per_task: float = 1,
                 num_gpus_per_task: float = 0.0, max_retries: int = 3, working_dir: str | os.PathLike[str] | None = None,
                 runtime_env: Mapping[str, Any] | None = None, init_kwargs: Mapping[str, Any] | None = None) -> None:
        if not num_cpus_per_task > 0:
            raise ConfigError("--cpus-per-task", "must be a positive number of CPUs", got=num_cpus_per_task)
        if not num_gpus_per_task >= 0:
            raise ConfigError("--gpus-per-task", "must be 0 or a positive (fractional) number of GPUs",
                              got=num_gpus_per_task)
        if max_retries < 0:
            raise ConfigError("max_retries", "must be 0 or more", got=max_retries)
        self.address = address
        self.num_cpus_per_task, self.num_gpus_per_task = num_cpus_per_task, num_gpus_per_task
        self.max_retries = max_retries
        self.working_dir = os.path.abspath(working_dir or os.getcwd())
        self.runtime_env = dict(runtime_env) if runtime_env else None
        self.init_kwargs = dict(init_kwargs or {})
        self._connected_here = False
        self._remote = None

    def connect(self):
        """Connect to the cluster (done by the first map, too); returns the `ray` module."""
        if not ray_available():
            raise ConfigError("--executor", f"the Ray executor needs Ray: {RAY_INSTALL_HINT}", got="ray")
        import ray

        if not ray.is_initialized():
            try:
                ray.init(address=self.address, runtime_env=self.runtime_env, **self.init_kwargs)
            except ConnectionError as exc:
                raise CatalBenchError(f"--address {self.address}: no Ray cluster to connect to ({exc}); start "
                                      "one with `ray start --head` or pass --address HOST:PORT") from exc
            self._connected_here = True
        if self._remote is None:
            self._remote = ray.remote(_ray_unit).options(
                num_cpus=self.num_cpus_per_task, num_gpus=self.num_gpus_per_task,
                max_retries=self.max_retries, retry_exceptions=False)
        return ray

    def imap_unordered(self, function: Callable[[U], R], units: Sequence[U]) -> Iterator[tuple[int, R]]:
        units = list(units)
        if not units:
            return
        ray = self.connect()
        from ray.exceptions import RayError, RayTaskError

        threads = max(1, int(self.num_cpus_per_task))
        refs = {self._remote.remote(function, unit, self.working_dir, threads): index
                for index, unit in enumerate(units)}
        try:
            while refs:
                [ready], _ = ray.wait(list(refs), num_returns=1)
                index = refs.pop(ready)
                try:
                    result = ray.get(ready)
                except RayTaskError as exc:
                    if isinstance(exc.cause, UnitFailed):
                        raise exc.cause.rebuild() from None
                    raise
                except RayError as exc:  # WorkerCrashedError, NodeDiedError, ... after max_retries
                    raise WorkerLostError(
                        f"{_describe(index, units[index])}: lost its Ray worker {self.max_retries + 1} times "
                        f"({type(exc).__name__}); finished units are kept, and a rerun resumes the rest") from exc
                yield index, result
        finally:
            for ref in refs:  # stopped early or failed: the other units are resumable, so stop them now
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._connected_here:
            import ray

            ray.shutdown()
            self._connected_here = False
        self._remote = None


def _slurm_unit(function: Callable[[U], R], unit: U, working_dir: str, threads: int) -> tuple[str, Any]:
    """The body of every array task: like `_ray_unit`, but a real failure is *returned* as ``("failed",
    UnitFailed)``, so that submitit's own error (a job that raised) means only one thing: the job died."""
    if not os.path.isdir(working_dir):
        return "failed", UnitFailed.capture(CatalBenchError(
            f"Slurm node {os.uname().nodename}: the submitting directory {working_dir} does not exist here; the "
            "Slurm executor needs a filesystem shared by every node, mounted at the same path"))
    os.chdir(working_dir)
    _limit_threads(threads)
    try:
        return "ok", _call_unit(function, unit)
    except UnitFailed as failed:
        return "failed", failed


class SlurmExecutor(Executor):
    """The units as one Slurm array job (submitit), one unit per array task, polled from the submitting node.

    Args:
        log_dir: where submitit keeps each job's pickled inputs, outputs and logs (on the shared filesystem).
        cluster: ``"slurm"``, or ``"local"`` to run the same jobs as processes on this machine.
        partition: the Slurm partition (``--partition``); None for the cluster's default.
        time_minutes: each array task's time limit.
        cpus_per_task: CPUs per array task; also the unit's thread count.
        gpus_per_task: GPUs per array task (Slurm allocates whole GPUs: a fraction is rounded up).
        array_parallelism: at most this many array tasks run at once.
        max_retries: how often a unit whose job died (preempted, out of memory, node failure) is resubmitted.
        poll_seconds: how often the driver looks at the jobs' states.
    """

    def __init__(self, log_dir: str | os.PathLike[str] = SLURM_LOG_DIR, *, cluster: str = "slurm",
                 partition: str | None = None, time_minutes: int = 240, cpus_per_task: int = 1,
                 gpus_per_task: float = 0.0, array_parallelism: int = 256, max_retries: int = 2,
                 poll_seconds: float = 5.0, working_dir: str | os.PathLike[str] | None = None) -> None:
        if cluster not in ("slurm", "local"):
            raise ConfigError("--slurm-cluster", "unknown cluster type", got=cluster, allowed=["slurm", "local"])
        if time_minutes < 1:
            raise ConfigError("--slurm-time", "must be at least 1 minute", got=time_minutes)
        if cpus_per_task < 1 or gpus_per_task < 0 or array_parallelism < 1 or max_retries < 0:
            raise ConfigError("--cpus-per-task", "CPUs, parallelism >= 1 and GPUs, retries >= 0 per array task",
                              got=(cpus_per_task, gpus_per_task, array_parallelism, max_retries))
        self.log_dir, self.cluster, self.partition = os.path.abspath(log_dir), cluster, partition
        self.time_minutes, self.cpus_per_task = time_minutes, int(cpus_per_task)
        self.gpus_per_task = math.ceil(gpus_per_task)
        self.array_parallelism, self.max_retries, self.poll_seconds = array_parallelism, max_retries, poll_seconds
        self.working_dir = os.path.abspath(working_dir or os.getcwd())
        self._check_available()

    def _check_available(self) -> None:
        """Refuse, before any work starts, a Slurm executor that could not submit: no submitit, or (for a real
        cluster) no Slurm commands on PATH."""
        if importlib.util.find_spec("submitit") is None:
            raise ConfigError("--executor", f"the Slurm executor needs submitit: {SLURM_INSTALL_HINT}",
                              got="slurm")
        missing = [command for command in SLURM_COMMANDS if shutil.which(command) is None]
        if self.cluster == "slurm" and missing:
            raise ConfigError("--executor", f"Slurm is not available here: {' and '.join(missing)} not found "
                              "on PATH; submit from a Slurm login node, or pass --slurm-cluster local to run the "
                              "array's tasks as processes on this machine", got="slurm")

    def _submitit(self):
        self._check_available()
        import submitit

        executor = submitit.AutoExecutor(folder=self.log_dir, cluster=self.cluster)
        parameters: dict[str, Any] = {"timeout_min": self.time_minutes, "cpus_per_task": self.cpus_per_task,
                                      "slurm_array_parallelism": self.array_parallelism}
        if self.gpus_per_task:
            parameters["gpus_per_node"] = self.gpus_per_task
        if self.partition:
            parameters["slurm_partition"] = self.partition
        executor.update_parameters(**parameters)
        return submitit, executor

    def imap_unordered(self, function: Callable[[U], R], units: Sequence[U]) -> Iterator[tuple[int, R]]:
        units = list(units)
        if not units:
            return
        submitit, executor = self._submitit()
        threads = self.cpus_per_task
        losses = dict.fromkeys(range(len(units)), 0)

        def submit(indices: list[int]) -> dict[Any, int]:
            jobs = executor.map_array(_slurm_unit, [function] * len(indices), [units[i] for i in indices],
                                      [self.working_dir] * len(indices), [threads] * len(indices))
            return dict(zip(jobs, indices, strict=True))

        running = submit(list(range(len(units))))
        try:
            while running:
                finished = [job for job in running if job.done()]
                if not finished:
                    time.sleep(self.poll_seconds)
                    continue
                for job in finished:
                    index = running.pop(job)
                    try:
                        status, value = job.result()
                    except Exception as exc:  # noqa: BLE001  (the job died: preempted, killed, out of memory)
                        losses[index] += 1
                        if losses[index] > self.max_retries:
                            raise WorkerLostError(
                                f"{_describe(index, units[index])}: its Slurm job died {losses[index]} times "
                                f"({type(exc).__name__}; logs in {self.log_dir}); finished units are kept, and a "
                                "rerun resumes the rest") from exc
                        running.update(submit([index]))
                        continue
                    if status == "failed":
                        raise value.rebuild()  # its __cause__ is the job's traceback
                    yield index, value
        finally:
            for job in running:  # stopped early or failed: the other units are resumable, so stop them now
                job.cancel(check=False)


# --------------------------------------------------------------------------------------------------------------


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--executor``, ``--address``, ``--workers``, ``--cpus-per-task``, ``--gpus-per-task``."""
    group = parser.add_argument_group("executor")
    group.add_argument("--executor", choices=EXECUTORS, default="local",
                       help="where the units run: 'local' (a pool of processes on this machine), 'ray' "
                            "(tasks on a Ray cluster; needs the [ray] extra) or 'slurm' (one Slurm array job, "
                            "submitted through submitit) (default: %(default)s)")
    group.add_argument("--address", default="auto",
                       help="Ray cluster address: 'auto' (the cluster this machine belongs to, or RAY_ADDRESS) "
                            "or HOST:PORT of the head (default: %(default)s)")
    group.add_argument("--workers", type=int,
                       help="local executor: parallel processes (default: the profile's; 0 = one per core); "
                            "with Ray, the cluster's resources decide")
    group.add_argument("--cpus-per-task", type=float, default=1.0,
                       help="Ray, Slurm: CPUs reserved per unit, also its thread count (default: %(default)s)")
    group.add_argument("--gpus-per-task", type=float,
                       help="Ray: GPUs reserved per unit, a fraction shares one (default: 0.25 when the "
                            "profile's device is cuda, else 0); Slurm: whole GPUs per array task")
    group.add_argument("--slurm-partition", help="Slurm: the partition (default: the cluster's)")
    group.add_argument("--slurm-time", type=int, default=240,
                       help="Slurm: each array task's time limit in minutes (default: %(default)s)")
    group.add_argument("--slurm-parallelism", type=int, default=256,
                       help="Slurm: at most this many array tasks at once (default: %(default)s)")
    group.add_argument("--slurm-log-dir", default=SLURM_LOG_DIR,
                       help="Slurm: submitit's job folder, on the shared filesystem (default: %(default)s, "
                            "ignored by git)")
    group.add_argument("--slurm-cluster", choices=("slurm", "local"), default="slurm",
                       help="Slurm: 'local' runs the array's tasks as processes here, to try a grid out "
                            "(default: %(default)s)")


def executor_from_args(args: argparse.Namespace, default_workers: int, *,
                       gpus_per_task: float = 0.0) -> Executor:
    """The executor the command line asks for; ``default_workers`` is the profile's pool size."""
    if args.executor == "local":
        return LocalExecutor(args.workers if args.workers is not None else default_workers)
    if args.executor == "ray":
        if not ray_available():
            raise ConfigError("--executor", f"the Ray executor needs Ray: {RAY_INSTALL_HINT}", got="ray")
        gpus = args.gpus_per_task if args.gpus_per_task is not None else gpus_per_task
        return RayExecutor(args.address, num_cpus_per_task=args.cpus_per_task, num_gpus_per_task=gpus)
    if args.executor == "slurm":
        gpus = args.gpus_per_task if args.gpus_per_task is not None else gpus_per_task
        return SlurmExecutor(args.slurm_log_dir, cluster=args.slurm_cluster, partition=args.slurm_partition,
                             time_minutes=args.slurm_time, cpus_per_task=max(1, int(args.cpus_per_task)),
                             gpus_per_task=gpus, array_parallelism=args.slurm_parallelism)
    raise ConfigError("--executor", "unknown executor", got=args.executor, allowed=EXECUTORS)


__all__ = ["EXECUTORS", "SLURM_LOG_DIR", "Executor", "LocalExecutor", "RayExecutor", "SlurmExecutor", "UnitFailed",
           "WorkerLostError", "add_executor_arguments", "executor_from_args", "ray_available"]
