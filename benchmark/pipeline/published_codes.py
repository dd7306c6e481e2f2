"""The `codes` stage: every run's task codes, published with the results, so that a reviewer can recompute the
inference stage's read-out and the disentanglement scores without retraining (the runs themselves stay in the DVC
cache).

One archive per family, ``results/<profile>/codes/<family>.npz`` (`archive_bytes`: the same runs give the same
bytes). Its arrays:

- the tasks the read-out is fitted and scored on: ``train_task_id``, ``train_factors`` ``[n_train, F]``,
  ``test_task_id``, ``test_set``, ``test_factors``, and ``factor_names`` (the family's order);
- per run, under ``<method>.<seed>.``: ``readout_train_z`` and ``readout_test_z``, the codes the read-out reads
  (`benchmark.pipeline.inference.policy_codes` of the training and the test tasks' offline data, at most
  `MAX_CONTEXTS_PER_TASK` per task, the ones `capped_rows` keeps), ``readout_train_row`` and ``readout_test_row``
  (each code's row in the task arrays above), ``readout_seed`` ``[1]`` (the run's evaluation seed, whose
  ``readout`` stream draws the read-out's null and bootstrap); and ``run.<name>``, every array of the run's own
  ``codes.npz`` (`benchmark.pipeline.runs.evaluate_run`: the evaluation episodes' codes and the test tasks'
  offline contexts, which the disentanglement stage reads).

`readout_of` gives back a run's `measure_readout` from the archive alone; a test checks it against the inference
stage's ``inference.csv``.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from benchmark.analysis.factor_readout import capped_rows, measure_readout
from benchmark.common import seeding
from benchmark.common.run_files import CODES_NAME
from benchmark.learning.training import MetaTrainer
from benchmark.pipeline.inference import policy_codes
from benchmark.pipeline.runs import load_data
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET, Task

RUN_PREFIX = "run."
"""Under ``<method>.<seed>.``, the prefix of the arrays copied from the run's own ``codes.npz``."""


def archive_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """`benchmark.data.store.npz_bytes`, deflated: the archives are committed, and their task ids and set names
    (one per code) shrink about twentyfold. The same arrays give the same bytes with the same zlib."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as archive:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]), allow_pickle=False)
    return buffer.getvalue()


def run_key(method: str, seed: int) -> str:
    return f"{method}.{seed}."


def _split(tasks: Sequence[Task]) -> tuple[list[Task], list[Task]]:
    return [t for t in tasks if t.set == TRAIN_SET], [t for t in tasks if t.set in TEST_SETS]


def task_arrays(tasks: Sequence[Task]) -> dict[str, np.ndarray]:
    """The archive's task arrays for a family's manifest."""
    train, test = _split(tasks)
    names = list(tasks[0].spec.factor_names)

    def factors(chosen: Sequence[Task]) -> np.ndarray:
        return np.array([[t.factors[n] for n in names] for t in chosen], dtype=np.float64)

    return {"factor_names": np.array(names), "train_task_id": np.array([t.task_id for t in train]),
            "train_factors": factors(train), "test_task_id": np.array([t.task_id for t in test]),
            "test_set": np.array([t.set for t in test]), "test_factors": factors(test)}


def run_arrays(trainer: MetaTrainer, tasks: Sequence[Task], store: str | Path) -> dict[str, np.ndarray]:
    """One finished run's arrays (without their ``<method>.<seed>.`` prefix): the codes the inference stage's
    read-out reads, computed as it computes them, and the run's own ``codes.npz``."""
    _, test = _split(tasks)
    config = trainer.config
    out: dict[str, np.ndarray] = {}
    test_data = load_data(store, test, config.device, trainer.identity["method"])
    for side, data in (("train", trainer.train_data), ("test", test_data)):
        z, rows = policy_codes(trainer.encoder, data, config.context_size)
        kept = capped_rows(rows)
        out[f"readout_{side}_z"] = z[kept].astype(np.float32)
        out[f"readout_{side}_row"] = rows[kept].astype(np.int32)
    out["readout_seed"] = np.array([trainer.eval_seed], dtype=np.int64)
    with np.load(trainer.run_dir / CODES_NAME, allow_pickle=False) as recorded:
        out |= {f"{RUN_PREFIX}{name}": recorded[name] for name in recorded.files}
    return out


def archive_arrays(tasks: Sequence[Task], runs: Mapping[tuple[str, int], Mapping[str, np.ndarray]]
                   ) -> dict[str, np.ndarray]:
    """A family's archive: its task arrays, and each run's arrays under ``<method>.<seed>.``."""
    out = task_arrays(tasks)
    for (method, seed), arrays in runs.items():
        out |= {run_key(method, seed) + name: array for name, array in arrays.items()}
    return out


def archive_runs(archive: Mapping[str, np.ndarray]) -> list[tuple[str, int]]:
    """The ``(method, seed)`` of every run in an archive, in the archive's (sorted) order."""
    keys = {name[: -len("readout_seed")] for name in archive if name.endswith(".readout_seed")}
    runs = [(key.split(".")[0], int(key.split(".")[1])) for key in keys]
    return sorted(runs)


def archive_tasks(archive: Mapping[str, np.ndarray], family: str) -> tuple[list[Task], list[Task]]:
    """The training and test tasks of an archive, as the read-out sees them (`Task`, in manifest order)."""
    names = [str(n) for n in archive["factor_names"]]

    def tasks(ids: np.ndarray, sets: Sequence[str], factors: np.ndarray) -> list[Task]:
        return [Task(str(i), family, str(s), dict(zip(names, map(float, row), strict=True)))
                for i, s, row in zip(ids, sets, factors, strict=True)]

    train = tasks(archive["train_task_id"], [TRAIN_SET] * len(archive["train_task_id"]), archive["train_factors"])
    return train, tasks(archive["test_task_id"], archive["test_set"], archive["test_factors"])


def readout_of(archive: Mapping[str, np.ndarray], family: str, method: str, seed: int
               ) -> tuple[dict[str, float], list[tuple[object, ...]]]:
    """`measure_readout` of one run from its archive alone: the inference stage's read-out columns and
    prediction rows for it, recomputed without the run."""
    train, test = archive_tasks(archive, family)
    key = run_key(method, seed)
    return measure_readout(archive[key + "readout_train_z"], archive[key + "readout_train_row"], train,
                           archive[key + "readout_test_z"], archive[key + "readout_test_row"], test,
                           seeding.rng(int(archive[key + "readout_seed"][0]), "readout"))


def finished_runs(unit: tuple[str, str, str, str, str]) -> Iterator[tuple[int, MetaTrainer, list[Task], Path]]:
    """Every seed's finished run of one (family, method) of a profile's grid, ``(params path, profile, results
    root, family, method)``: ``(seed, trainer, the family's tasks, its store)``."""
    from benchmark.common.run_files import run_directory
    from benchmark.learning.registry import parse_method_config
    from benchmark.pipeline.config import load_params
    from benchmark.pipeline.runs import build_trainer, load_trained
    from benchmark.tasks.manifest import read_manifest

    params_path, profile_name, root, family, method = unit
    params = load_params(params_path)
    profile = params.selected(profile_name)
    torch.set_num_threads(profile.metatrain.torch_threads)
    tasks = read_manifest(Path(root) / "tasks" / f"{family}.csv")
    store = Path(root) / "datasets" / family
    config = parse_method_config(method, profile.method_configs.get(method),
                                 where=f"profiles.{profile_name}.method_configs.{method}", source=params.source,
                                 family=family)
    for seed in range(profile.seeds):
        trainer = build_trainer(method, config, tasks, store, profile.metatrain, profile.seed, seed,
                                run_directory(Path(root) / "runs", family, method, seed), profile.curve_sets)
        load_trained(trainer, log=lambda _: None)
        yield seed, trainer, tasks, store


def codes_unit(unit: tuple[str, str, str, str, str]) -> tuple[str, str, dict[int, dict[str, np.ndarray]]]:
    """An executor's unit of the stage: ``(family, method, seed -> run_arrays)`` of one (family, method)."""
    family, method = unit[3], unit[4]
    with torch.no_grad():
        return family, method, {seed: run_arrays(trainer, tasks, store)
                                for seed, trainer, tasks, store in finished_runs(unit)}
