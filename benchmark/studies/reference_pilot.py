"""The reference-policy pilot: does a family need task inference at a given collection and BRAC size?

Method-independent evidence for protocol choices (docs/protocol.md, "Reference policies"). On a reduced
split (8 training and 4 + 4 + 4 test tasks) the pilot collects a shared-collector dataset, then trains the two
reference policies, ``task-blind`` and ``oracle``, on the suite's BRAC for a few seeds, and sets their test
scores beside the random, zero-action and offline-data returns of the training tasks. No method under test
runs, so nothing here can tune the benchmark to a method.

A candidate protocol may change the family's environment keyword arguments (``env_overrides``): the family
table is changed for the duration of the pilot, in this process only, and the collection and evaluation run
in this process so that they see it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.data.collect import collect
from benchmark.data.config import CollectConfig, SACConfig
from benchmark.data.store import load_task_dataset
from benchmark.learning.config import BRACConfig, MetaTrainConfig
from benchmark.learning.registry import parse_method_config
from benchmark.pipeline.runs import build_trainer, evaluate_run
from benchmark.tasks import families
from benchmark.tasks.config import SplitConfig
from benchmark.tasks.manifest import TRAIN_SET
from benchmark.tasks.rollout import fixed_policy_rollouts
from benchmark.tasks.splits import build_family_tasks

PILOT_SPLIT = SplitConfig(n_train=8, n_recombination=4, n_id=4, n_ood=4, probes={})
"""The pilot's tasks: the mini profile's split without probe sets."""

REFERENCE_POLICIES = ("task-blind", "oracle")

MEAN_ROWS = ("train", "test")
"""The ``tasks`` of the rows that average over a set; every other row is one training task's."""

COLUMNS = ("family", "env_overrides", "policy", "seed", "return", "tasks", "episode_std", "episodes")
"""One row per measured return: ``policy`` is ``random``, ``zero-action`` or ``data`` (training tasks, no
seed) or a reference policy (its mean test return for one seed); ``tasks`` says which tasks were averaged:
``train`` / ``test`` for the means, or one training task's id for the per-task rows of ``random``,
``zero-action`` and ``data``, whose ``episode_std`` is the std of that task's ``episodes`` episode returns
(the data's kept trajectories; the fixed policies' rollouts). A fixed policy that is not below the data by
twice the noise of the difference on some task earns that task's reward without learning it."""


@dataclass(frozen=True)
class PilotSizes:
    """The sizes a pilot runs at (defaults: a few minutes per family on one core)."""

    sac_steps: int = 3000
    """Environment steps per task of the shared collector."""
    updates_per_step: int = 4
    """Shared SAC updates per environment step."""
    meta_steps: int = 1500
    """BRAC iterations of each reference policy."""
    seeds: int = 3
    """Seeds of each reference policy."""
    rollout_episodes: int = 2
    """Random and zero-action episodes per training task."""
    trajectories: int = 10
    """Trajectories kept per task."""
    behaviour_steps: int = 500
    """Behaviour-cloning steps before BRAC."""
    eval_episodes: int = 2
    """Evaluation episodes per test task."""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            if getattr(self, field.name) < 1:
                raise ValueError(f"{field.name} must be at least 1")


def _spread(returns: list[float]) -> float:
    """The sample std of episode returns (NaN for fewer than two)."""
    return float(np.std(returns, ddof=1)) if len(returns) > 1 else float("nan")


def sizes_label(sizes: PilotSizes) -> str:
    """The sizes that differ from `PilotSizes`' defaults, as sorted ``key=value`` (empty for none), so that a
    pilot at other sizes gets its own file and work directory."""
    default = PilotSizes()
    return "-".join(f"{f.name}={getattr(sizes, f.name)}" for f in dataclasses.fields(sizes)
                    if getattr(sizes, f.name) != getattr(default, f.name))


def overrides_label(overrides: Mapping[str, object]) -> str:
    """The overrides as one sorted ``key=value`` string (``default`` for none): a row label and a directory."""
    return "-".join(f"{k}={json.dumps(v)}" for k, v in sorted(overrides.items())) or "default"


@contextlib.contextmanager
def candidate_family(name: str, overrides: Mapping[str, object]) -> Iterator[families.FamilySpec]:
    """The family ``name`` with its environment keyword arguments updated by ``overrides``, installed in the
    family table until the block ends (module docstring)."""
    original = families.get_family(name, where="family")
    spec = (dataclasses.replace(original, env_kwargs={**original.env_kwargs, **overrides}) if overrides
            else original)
    families.FAMILIES[name] = spec
    try:
        yield spec
    finally:
        families.FAMILIES[name] = original


def fixed_policies_below_data(frame: pd.DataFrame, multiple: float = 2.0) -> dict[str, tuple[int, int]]:
    """For ``random`` and ``zero-action``: on how many training tasks (of how many) the pilot's data beats the
    fixed policy by ``multiple`` times the noise of the difference of the two mean returns, the standard error
    sqrt(s_data^2 / n_data + s_fixed^2 / n_fixed) (the per-task rows of `COLUMNS`; NaN with one episode, which
    counts as not beaten)."""
    per_task = frame[~frame["tasks"].isin(MEAN_ROWS)].set_index(["policy", "tasks"])
    data = per_task.loc["data"]
    counts = {}
    for policy in ("random", "zero-action"):
        fixed = per_task.loc[policy].reindex(data.index)
        noise = np.sqrt(data["episode_std"] ** 2 / data["episodes"]
                        + fixed["episode_std"] ** 2 / fixed["episodes"])
        counts[policy] = (int((data["return"] - fixed["return"] > multiple * noise).sum()), len(data))
    return counts


def reference_pilot(family: str, sizes: PilotSizes, work_dir: str | Path,
                    overrides: Mapping[str, object] | None = None,
                    progress: Callable[[str], None] = print) -> pd.DataFrame:
    """The pilot's returns (`COLUMNS`) for one family; the store and runs go below ``work_dir``, and a killed
    pilot resumes there (finished tasks and runs are kept)."""
    work_dir = Path(work_dir)
    overrides = dict(overrides or {})
    label = overrides_label(overrides)
    rows: list[dict[str, object]] = []

    def add(policy: str, seed: object, value: float, tasks: str, returns: list[float] | None = None) -> None:
        rows.append({"family": family, "env_overrides": label, "policy": policy, "seed": seed,
                     "return": float(value), "tasks": tasks,
                     "episode_std": _spread(returns) if returns else float("nan"),
                     "episodes": len(returns) if returns else 0})

    with candidate_family(family, overrides) as spec:
        tasks = build_family_tasks(spec, PILOT_SPLIT, seed=0)
        train = [t for t in tasks if t.set == TRAIN_SET]
        collect_config = CollectConfig(sac_steps=sizes.sac_steps, warmup_steps=min(500, sizes.sac_steps),
                                       n_trajectories=sizes.trajectories, workers=1, collector="shared",
                                       shared_updates_per_step=sizes.updates_per_step,
                                       sac=SACConfig(hidden_sizes=(128, 128), batch_size=128))
        manifest = collect(tasks, collect_config, seed=0, store=work_dir / "store", log=lambda _: None)
        add("data", "", np.mean([manifest["tasks"][t.task_id]["mean_return"] for t in train]), "train")
        per_task = []
        for task in train:
            dataset = load_task_dataset(work_dir / "store", task)
            returns = [float(dataset.rewards[a:b].sum(dtype=np.float64)) for a, b in dataset.episode_bounds()]
            per_task.append(("data", task.task_id, returns))
        for policy, name in (("random", "random"), ("zero", "zero-action")):
            episodes = fixed_policy_rollouts(train, 0, sizes.rollout_episodes, policy=policy)
            add(name, "", np.mean([e.episode_return for e in episodes]), "train")
            for task in train:
                returns = [e.episode_return for e in episodes if e.task_id == task.task_id]
                per_task.append((name, task.task_id, returns))
        progress(f"{family} [{label}]: " + ", ".join(f"{r['policy']} {r['return']:.1f}" for r in rows))
        for name, task_id, returns in per_task:
            add(name, "", float(np.mean(returns)), task_id, returns)
        config = MetaTrainConfig(pretrain_steps=0, behaviour_steps=sizes.behaviour_steps,
                                 meta_steps=sizes.meta_steps, meta_batch_tasks=8, context_size=64, batch_per_task=32,
                                 eval_every=sizes.meta_steps,
                                 eval_episodes=sizes.eval_episodes, checkpoint_every=sizes.meta_steps,
                                 brac=BRACConfig(hidden_sizes=(128, 128)))
        for policy in REFERENCE_POLICIES:
            for seed in range(sizes.seeds):
                trainer = build_trainer(policy, parse_method_config(policy), tasks, work_dir / "store", config, 0,
                                        seed, work_dir / "runs" / policy / f"seed{seed}", ["id"])
                trainer.try_resume(log=lambda _: None)
                trainer.train()
                scores = evaluate_run(trainer, tasks, work_dir / "store")
                add(policy, seed, np.mean([v["last"] for v in scores.values()]), "test")
                progress(f"{family} [{label}]: {policy} seed {seed}: {rows[-1]['return']:.1f}")
    return pd.DataFrame(rows, columns=list(COLUMNS))
