"""A tiny collected family shared by the training and executor tests (real SAC data, a few seconds)."""

from __future__ import annotations

from pathlib import Path

from benchmark.data.collect import collect
from benchmark.data.config import CollectConfig, SACConfig
from benchmark.tasks.config import SplitConfig
from benchmark.tasks.families import get_family
from benchmark.tasks.manifest import Task
from benchmark.tasks.splits import build_family_tasks

TINY_COLLECT = CollectConfig(sac_steps=250, warmup_steps=100, n_trajectories=1, batch_tasks=8, workers=1,
                             sac=SACConfig(hidden_sizes=(16, 16), batch_size=16))


def tiny_hopper_family(store: Path, config: CollectConfig = TINY_COLLECT) -> list[Task]:
    """Hopper tasks (3 train, 1 per test set, no probes) with tiny offline datasets collected into ``store``."""
    tasks = build_family_tasks(get_family("hopper-params"),
                               SplitConfig(n_train=3, n_recombination=1, n_id=1, n_ood=1, probes={}), seed=0)
    collect(tasks, config, seed=0, store=store, log=lambda _: None)
    return tasks
