"""The fixed-policy rollout stages: every task's environment is run with uniform random or with zero actions.

They check that each task can be simulated and give two reference returns that later stages compare learned
returns against: the random policy's (the 0 of normalised scores) and the
zero-action policy's, standing still (Ant-Dir's survive bonus once paid a still ant as much as the
paper's best method; a signal check against random actions alone lets such trivial behaviour pass).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from benchmark.common import seeding
from benchmark.common.io import csv_text
from benchmark.common.progress import progress
from benchmark.tasks.envs import make_env
from benchmark.tasks.manifest import Task


@dataclass(frozen=True)
class EpisodeResult:
    task_id: str
    episode: int
    episode_return: float
    length: int
    terminated: bool


Policy = Literal["random", "zero"]
"""``random``: uniform random actions; ``zero``: the zero action every step (doing nothing)."""
POLICIES: tuple[Policy, ...] = ("random", "zero")


def fixed_policy_episode(task: Task, seed: int, episode: int, policy: Policy = "random") -> EpisodeResult:
    """One episode of ``policy``; the reset (the same for both policies) and the random actions come from the
    ``rollout`` stream."""
    env = make_env(task)
    reset_seed = seeding.int_seed(seed, "rollout", task.task_id, episode, "reset")
    env.action_space.seed(seeding.int_seed(seed, "rollout", task.task_id, episode, "actions"))
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    env.reset(seed=reset_seed)
    total, length, terminated, truncated = 0.0, 0, False, False
    while not (terminated or truncated):
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample() if policy == "random" else zero)
        total += reward
        length += 1
    env.close()
    return EpisodeResult(task.task_id, episode, total, length, bool(terminated))


def fixed_policy_rollouts(tasks: Sequence[Task], seed: int, episodes_per_task: int,
                          policy: Policy = "random") -> list[EpisodeResult]:
    if policy not in POLICIES:
        raise ValueError(f"unknown rollout policy '{policy}'; allowed: {', '.join(POLICIES)}")
    jobs = [(task, e) for task in tasks for e in range(episodes_per_task)]
    return [fixed_policy_episode(task, seed, e, policy)
            for task, e in progress(jobs, desc=f"{policy} rollouts", unit="episode")]


def results_csv(results: Sequence[EpisodeResult]) -> str:
    return csv_text(["task_id", "episode", "return", "length", "terminated"],
                    [(r.task_id, r.episode, round(r.episode_return, 6), r.length, int(r.terminated))
                     for r in results])
