"""One run = one method x one family x one seed: where its files live, how it is built, trained, evaluated.

Layout: ``<runs root>/<family>/<method>/seed<k>/`` holds ``checkpoint.pt`` (the final policy and encoder, and
everything needed to resume), ``losses.csv`` (every named loss, every ``log_every`` iterations),
``curve.csv`` (the learning curve: per evaluation, task and episode), ``run.json``; `evaluate_run` adds
``returns.csv`` (final per-episode returns on every evaluated set), ``codes.npz`` (the task codes z inferred
from each episode's context, for the figures) and ``score.json`` (the score under both rules, and the sha256
of every other file and of its own values: `benchmark.common.run_files.damaged_files`).

Seeds: the run's training stream is ``(profile seed, "metatrain", family, k)``, deliberately independent of
the method, so that every method of a seed sees the same initial random state (common random numbers lower
the variance of method differences); evaluation has its own stream ``(profile seed, "evaluation", family, k)``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from benchmark.analysis.tables import SCORE_RULE
from benchmark.common import seeding
from benchmark.common.devices import resolve_device
from benchmark.common.errors import CatalBenchError
from benchmark.common.io import atomic_write_bytes, atomic_write_text, csv_text
from benchmark.common.provenance import library_versions
from benchmark.common.run_files import (
    CODES_NAME,
    RETURNS_NAME,
    SCORE_NAME,
    damaged_files,
    file_checksums,
    score_text,
)
from benchmark.common.source_digest import files_digest, method_source_files
from benchmark.data.store import load_task_dataset, npz_bytes
from benchmark.learning import registry
from benchmark.learning.brac import BRAC
from benchmark.learning.config import MetaTrainConfig
from benchmark.learning.evaluation import EpisodeReturn, Evaluator, mean_return
from benchmark.learning.meta_batches import MultiTaskData
from benchmark.learning.registry import build_encoder
from benchmark.learning.task_encoder import TaskEncoder
from benchmark.learning.training import MetaTrainer
from benchmark.pipeline.method_sources import REPOSITORY
from benchmark.tasks.manifest import TRAIN_SET, Task

ALTERNATIVE_SCORE_RULE = "mean return over the last k evaluations of the learning curve"

SHARED_TRAINING_SOURCES = (
    "benchmark/learning/brac.py",
    "benchmark/learning/config.py",
    "benchmark/learning/evaluation.py",
    "benchmark/learning/meta_batches.py",
    "benchmark/learning/networks.py",
    "benchmark/learning/noise.py",
    "benchmark/learning/optim.py",
    "benchmark/learning/stacked_seeds.py",
    "benchmark/learning/task_encoder.py",
    "benchmark/learning/training.py",
    "benchmark/pipeline/grid.py",
    "benchmark/pipeline/runs.py",
    "benchmark/tasks/dm_control_env.py",
    "benchmark/tasks/envs.py",
    "benchmark/tasks/families.py",
)
"""The harness code every run's result depends on. A run's code digest is these files plus its method's own
(`benchmark.common.source_digest`), so a change here retrains everything and a change to one method
retrains that method."""
METHOD_SOURCES = ("baselines", "benchmark/learning/references.py", "benchmark/learning/registry.py", "catal")
"""Where the built-in methods live. With `SHARED_TRAINING_SOURCES` they are the cell stage's code deps in
dvc.yaml (a test keeps the two equal); a plug-in's files reach the stage through ``method_sources.json``."""


def training_code_digest(method: str) -> str:
    """sha256 over the shared training code and ``method``'s own source files: part of a run's identity, so
    that a changed loss or network retrains the runs it affects instead of reusing their checkpoints."""
    shared = [REPOSITORY / source for source in SHARED_TRAINING_SOURCES]
    own = method_source_files(registry.method(method).source_module)
    return hashlib.sha256((files_digest(shared, REPOSITORY) + files_digest(own, REPOSITORY)).encode()).hexdigest()


def identity_digest(identity: Any) -> str:
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()


def load_data(store: str | os.PathLike[str], tasks: Sequence[Task], device: str = "cpu",
              method_name: str | None = None) -> MultiTaskData:
    """The tasks' offline data on ``device``, each file validated against the store and task manifests.

    The true task factors come with it only for a method the registry marks ``privileged`` (the oracle
    reference policy): this is the one place that decides, so no real method can receive them.
    """
    privileged = method_name is not None and registry.method(method_name).privileged
    return MultiTaskData([load_task_dataset(store, task) for task in tasks], device, task_factors=privileged)


def build_networks(method: str, method_config: Any, train_data: MultiTaskData, config: MetaTrainConfig,
                   seed: int) -> tuple[TaskEncoder, BRAC, torch.Generator]:
    """Encoder and BRAC initialised from ``seed``, on ``config.device``, and the torch generator of the run's
    noise.

    The networks are built on the CPU from torch's global generator, so initial weights depend on the seed
    only, whatever the device. On the CPU the noise generator continues that same stream, as a run always
    did; on a GPU it is a generator of that device seeded from the run's seed.
    """
    device = resolve_device(config.device, "metatrain.device")
    torch.manual_seed(seed)
    encoder = build_encoder(method, train_data.obs_dim, train_data.act_dim, method_config)
    brac = BRAC(train_data.obs_dim, train_data.act_dim, encoder.policy_input_dim, train_data.n_tasks, config.brac)
    if device.type == "cpu":
        generator = torch.Generator()
        generator.set_state(torch.get_rng_state())
    else:
        generator = torch.Generator(device).manual_seed(seeding.int_seed(seed, "noise"))
    return encoder.to(device), brac.to(device), generator


def build_trainer(method: str, method_config: Any, tasks: Sequence[Task], store: str | os.PathLike[str],
                  config: MetaTrainConfig, profile_seed: int, seed_index: int, run_dir: str | os.PathLike[str],
                  curve_sets: Sequence[str]) -> MetaTrainer:
    """Load the data, seed torch, build encoder and BRAC, and wrap them in a `MetaTrainer`."""
    resolve_device(config.device, "metatrain.device")  # before the data is sent there
    torch.set_num_threads(config.torch_threads)
    family = tasks[0].family
    train = [t for t in tasks if t.set == TRAIN_SET]
    curve = [t for t in tasks if t.set in curve_sets]
    train_data = load_data(store, train, config.device, method)
    curve_data = load_data(store, curve, config.device, method)
    seed = seeding.int_seed(profile_seed, "metatrain", family, seed_index)
    encoder, brac, generator = build_networks(method, method_config, train_data, config, seed)
    identity = {
        "method": method, "method_config": dataclasses.asdict(method_config) if method_config else None,
        "family": family, "seed_index": seed_index, "profile_seed": profile_seed,
        "metatrain": dataclasses.asdict(config), "train_tasks": [t.task_id for t in train],
        "curve_tasks": [t.task_id for t in curve], "torch_threads": torch.get_num_threads(),
        "code_sha256": training_code_digest(method),
    }
    return MetaTrainer(encoder, brac, train_data, curve_data, config, seed, generator,
                       seeding.int_seed(profile_seed, "evaluation", family, seed_index), run_dir, identity)


def evaluate_run(trainer: MetaTrainer, tasks: Sequence[Task], store: str | os.PathLike[str],
                 log: Callable[[str], None] = print) -> dict[str, Any]:
    """Evaluate the trained policy on every non-training task; write returns, codes and the score.

    First the trainer's own files are rewritten from the final state (`MetaTrainer.restore_files`): identical
    bytes for an intact run; ``log`` hears, in one line, which ones were damaged or missing and so restored,
    so that the checksums in the score never certify a damaged file."""
    if trainer.iteration < trainer.total_iterations:
        raise CatalBenchError(f"{trainer.run_dir}: the run is not trained to the end; run `train` first")
    restored = trainer.restore_files()
    if restored:
        log(f"{trainer.run_dir}: restored {', '.join(restored)} from the final checkpoint's state")
    test = [t for t in tasks if t.set != TRAIN_SET]
    config = trainer.config
    evaluator = Evaluator(load_data(store, test, config.device, trainer.identity["method"]), config.eval_episodes,
                          trainer.eval_seed, config.context_size, trainer.env_cache)
    result = evaluator.run(trainer.encoder, trainer.brac)
    rows = [(e.set, e.task_id, e.episode, e.episode_return, e.length) for e in result.episodes]
    atomic_write_text(trainer.run_dir / RETURNS_NAME, csv_text(["set", "task_id", "episode", "return", "length"], rows))
    by_task = {t.task_id: t for t in test}
    factor_names = test[0].spec.factor_names
    # One row per code: the evaluation episodes' (episode = its index), then every task's offline data in
    # disjoint contexts (episode = -1): many codes per task for the embeddings and disentanglement scores.
    context_rows, context_z = evaluator.offline_context_codes(trainer.encoder)
    context_tasks = [evaluator.data.tasks[row] for row in context_rows]
    task_ids = [e.task_id for e in result.episodes] + [t.task_id for t in context_tasks]
    atomic_write_bytes(trainer.run_dir / CODES_NAME, npz_bytes({
        "task_id": np.array(task_ids),
        "set": np.array([e.set for e in result.episodes] + [t.set for t in context_tasks]),
        "episode": np.array([e.episode for e in result.episodes] + [-1] * len(context_tasks), dtype=np.int32),
        "z": np.concatenate([result.codes, context_z.cpu().numpy()]).astype(np.float32),
        "policy_dims": np.array(_policy_dims(trainer), dtype=np.int32),
        "factor_names": np.array(factor_names),
        "factors": np.array([[by_task[task_id].factors[n] for n in factor_names] for task_id in task_ids]),
    }))
    score = score_record(result.episodes, trainer.curve_rows, trainer.config.score_last_k)
    atomic_write_text(trainer.run_dir / SCORE_NAME, score_text(
        {"rule": {"last": SCORE_RULE, "mean_last_k": ALTERNATIVE_SCORE_RULE}, "k": trainer.config.score_last_k,
         "scores": score, "versions": library_versions(), "run_identity_sha256": identity_digest(trainer.identity),
         "files": file_checksums(trainer.run_dir)}))
    return score


def is_evaluated(trainer: MetaTrainer, log: Callable[[str], None] | None = None) -> bool:
    """Whether ``trainer``'s run directory holds an intact, finished evaluation of this very run (same
    identity, every file and the score's own values matching the checksums in `SCORE_NAME`), so that rerunning
    a cell retrains and re-evaluates only the runs whose method, sizes or code changed, or whose files were
    damaged. ``log`` hears, in one line naming the files, why a damaged run is not taken as done."""
    if not (trainer.run_dir / SCORE_NAME).exists():
        return False
    problems = damaged_files(trainer.run_dir)
    if problems:
        if log is not None:
            log(f"{trainer.run_dir}: damaged ({'; '.join(problems)})")
        return False
    recorded = json.loads((trainer.run_dir / SCORE_NAME).read_text(encoding="utf-8")).get("run_identity_sha256")
    return recorded == identity_digest(trainer.identity)


def _policy_dims(trainer: MetaTrainer) -> list[int]:
    """Which latent dimensions the policy sees (CATAL drops z_s), found by probing policy_input."""
    probe = torch.arange(trainer.encoder.latent_dim, dtype=torch.float32)[None, :]
    return trainer.encoder.policy_input(probe)[0].to(torch.int64).tolist()


def score_record(final: Sequence[EpisodeReturn], curve_rows: Sequence[Sequence[Any]], k: int
                 ) -> dict[str, dict[str, float]]:
    """Per set: ``last`` (the final evaluation) and ``mean_last_k`` (mean of the last k curve evaluations)."""
    scores: dict[str, dict[str, float]] = {}
    for set_name in sorted({e.set for e in final}):
        record = {"last": mean_return([e for e in final if e.set == set_name])}
        by_step: dict[int, list[float]] = {}
        for step, row_set, _task, _episode, ret, _length in curve_rows:
            if row_set == set_name:
                by_step.setdefault(step, []).append(ret)
        if by_step:
            last_steps = sorted(by_step)[-k:]
            record["mean_last_k"] = float(np.mean([np.mean(by_step[s]) for s in last_steps]))
        scores[set_name] = record
    return scores


def load_trained(trainer: MetaTrainer, log: Callable[[str], None] = print) -> MetaTrainer:
    """Restore a finished run into ``trainer`` (built with the same arguments as for training). A checkpoint
    passed over on the way (damaged: the previous one is used) is reported to ``log`` in one line; when no
    finished checkpoint is left, the error says why."""
    notes: list[str] = []
    state = trainer.read_checkpoint(notes.append, otherwise="nothing left to evaluate")
    if state is None or state["iteration"] < trainer.total_iterations:
        why = f" ({'; '.join(notes)})" if notes else ""
        raise CatalBenchError(f"{trainer.run_dir}: no finished checkpoint of this run{why}; run `train` first")
    for note in notes:
        log(note)
    trainer.load_state(state)
    return trainer
