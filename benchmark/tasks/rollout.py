"""The random-policy rollout stage: every task's environment is built and run with uniform random actions.

It checks that each task can be simulated and gives the reference return of a random policy, which later
stages compare learned returns against (issue 10: "returns move clearly away from a random policy's").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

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


def random_episode(task: Task, seed: int, episode: int) -> EpisodeResult:
    """One episode of uniform random actions; the reset and the actions come from the ``rollout`` stream."""
    env = make_env(task)
    reset_seed = seeding.int_seed(seed, "rollout", task.task_id, episode, "reset")
    env.action_space.seed(seeding.int_seed(seed, "rollout", task.task_id, episode, "actions"))
    env.reset(seed=reset_seed)
    total, length, terminated, truncated = 0.0, 0, False, False
    while not (terminated or truncated):
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        total += reward
        length += 1
    env.close()
    return EpisodeResult(task.task_id, episode, total, length, bool(terminated))


def random_rollouts(tasks: Sequence[Task], seed: int, episodes_per_task: int) -> list[EpisodeResult]:
    jobs = [(task, e) for task in tasks for e in range(episodes_per_task)]
    return [random_episode(task, seed, e) for task, e in progress(jobs, desc="random rollouts", unit="episode")]


def results_csv(results: Sequence[EpisodeResult]) -> str:
    return csv_text(["task_id", "episode", "return", "length", "terminated"],
                    [(r.task_id, r.episode, round(r.episode_return, 6), r.length, int(r.terminated))
                     for r in results])
