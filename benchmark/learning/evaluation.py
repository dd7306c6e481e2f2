"""Meta-testing: deterministic episodes on unseen tasks, each conditioned on a context from the task's own data.

docs/protocol.md ("Evaluation and scoring", "Context"): per test task, ``episodes`` deterministic episodes, each with its own
context from that test task's offline dataset (the COMRL paradigm): whole trajectories of the task in a random
order, joined until the context holds at least ``min_context_length`` transitions (the training context size,
the same rule for every method). One trajectory is usually enough; on hopper and walker many stored
trajectories are warm-up falls of 10-30 transitions, which alone made contexts far shorter than the ones the
encoders were trained on (docs/protocol.md, "Context"). The context of episode e of a task, and the environment's reset seed,
depend only on (seed, task, e): every evaluation of a run (the learning curve's points and the final one) sees
the same contexts and start states, so differences along the curve are the policy's, not the draw's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from benchmark.common import seeding
from benchmark.learning.brac import BRAC
from benchmark.learning.meta_batches import MultiTaskData
from benchmark.learning.task_encoder import TaskEncoder
from benchmark.tasks.envs import make_env
from benchmark.tasks.families import HORIZON


@dataclass(frozen=True)
class EpisodeReturn:
    task_id: str
    set: str
    episode: int
    episode_return: float
    length: int


@dataclass(frozen=True)
class EvaluationResult:
    episodes: list[EpisodeReturn]
    codes: np.ndarray
    """The full task code z inferred from each episode's context, ``[len(episodes), latent_dim]``."""


class Evaluator:
    """Evaluates a policy on a fixed list of tasks; environments and context choices are built once.

    ``env_cache`` ((task id, episode) -> environment) lets several evaluators of one run share environments:
    building one costs 20-150 ms, and each episode starts from its own seeded reset anyway.
    """

    def __init__(self, data: MultiTaskData, episodes: int, seed: int, min_context_length: int,
                 env_cache: dict[tuple[str, int], object] | None = None) -> None:
        self.data = data
        self.slots: list[tuple[int, int]] = [(row, e) for row in range(data.n_tasks) for e in range(episodes)]
        cache = {} if env_cache is None else env_cache
        for row, e in self.slots:
            key = (data.tasks[row].task_id, e)
            if key not in cache:
                cache[key] = make_env(data.tasks[row])
        self.envs = [cache[(data.tasks[row].task_id, e)] for row, e in self.slots]
        self.reset_seeds = [seeding.int_seed(seed, "eval", data.tasks[row].task_id, e, "reset")
                            for row, e in self.slots]
        self.min_context_length = min_context_length
        self.context_choice = [
            context_trajectories(data.trajectory_lengths(row), min_context_length,
                                 seeding.rng(seed, "eval", data.tasks[row].task_id, e, "context"))
            for row, e in self.slots]

    @torch.no_grad()
    def codes(self, encoder: TaskEncoder) -> torch.Tensor:
        """z of every slot's context, ``[slots, latent_dim]`` (contexts differ in length, so one by one)."""
        return torch.cat([encoder.encode(self.data.joined_trajectories(row, which)).z
                          for (row, _), which in zip(self.slots, self.context_choice, strict=True)])

    def offline_context_codes(self, encoder: TaskEncoder) -> tuple[list[int], torch.Tensor]:
        """`offline_context_codes` of the evaluated tasks' data: many codes per task, for embeddings and
        disentanglement scores that need more than the ``episodes`` codes the evaluation infers."""
        return offline_context_codes(encoder, self.data, self.min_context_length)

    @torch.no_grad()
    def run(self, encoder: TaskEncoder, brac: BRAC) -> EvaluationResult:
        """All slots' episodes stepped in lock-step: one batched policy forward per environment step."""
        was_training = encoder.training
        encoder.eval()
        codes = self.codes(encoder)
        policy_z = encoder.policy_input(codes)
        obs = np.stack([env.reset(seed=s)[0] for env, s in zip(self.envs, self.reset_seeds, strict=True)])
        returns = np.zeros(len(self.slots))
        lengths = np.zeros(len(self.slots), dtype=np.int64)
        active = np.ones(len(self.slots), dtype=bool)
        for _ in range(HORIZON):
            live = np.flatnonzero(active)
            if len(live) == 0:
                break
            live_obs = torch.as_tensor(obs[live], dtype=torch.float32, device=policy_z.device)
            actions = brac.act(live_obs, policy_z[live]).cpu().numpy()
            for slot, action in zip(live, actions, strict=True):
                next_obs, reward, terminated, truncated, _ = self.envs[slot].step(action)
                obs[slot] = next_obs
                returns[slot] += reward
                lengths[slot] += 1
                if terminated or truncated:
                    active[slot] = False
        encoder.train(was_training)
        episodes = [EpisodeReturn(self.data.tasks[row].task_id, self.data.tasks[row].set, e, float(ret), int(n))
                    for (row, e), ret, n in zip(self.slots, returns, lengths, strict=True)]
        return EvaluationResult(episodes, codes.cpu().numpy())


@torch.no_grad()
def offline_context_codes(encoder: TaskEncoder, data: MultiTaskData, min_context_length: int
                          ) -> tuple[list[int], torch.Tensor]:
    """The codes of every task's offline data cut into disjoint contexts (`disjoint_contexts`), with the task
    row of each, inferred in eval mode (the encoder's mode is restored after). Draws nothing at random, so a
    trainer may call it between two iterations without changing the run."""
    was_training = encoder.training
    encoder.eval()
    rows, codes = [], []
    for row in range(data.n_tasks):
        for which in disjoint_contexts(data.trajectory_lengths(row), min_context_length):
            rows.append(row)
            codes.append(encoder.encode(data.joined_trajectories(row, which)).z)
    encoder.train(was_training)
    return rows, torch.cat(codes)


def context_trajectories(lengths: np.ndarray, min_length: int, rng: np.random.Generator) -> list[int]:
    """Which trajectories form one test context: a random order of them all, cut after the first prefix that
    holds at least ``min_length`` transitions (every trajectory, if even all of them hold fewer)."""
    order = rng.permutation(len(lengths))
    enough = np.flatnonzero(np.cumsum(lengths[order]) >= min_length)
    stop = int(enough[0]) + 1 if len(enough) else len(order)
    return [int(i) for i in order[:stop]]


def disjoint_contexts(lengths: np.ndarray, min_length: int) -> list[list[int]]:
    """A task's trajectories in stored order, cut into consecutive groups of at least ``min_length``
    transitions (the test contexts' rule, without overlap); a short remainder joins the last group."""
    groups: list[list[int]] = []
    current: list[int] = []
    held = 0
    for index, length in enumerate(lengths.tolist()):
        current.append(index)
        held += int(length)
        if held >= min_length:
            groups.append(current)
            current, held = [], 0
    if current:
        if groups:
            groups[-1].extend(current)
        else:
            groups.append(current)
    return groups


def mean_return(episodes: Sequence[EpisodeReturn]) -> float:
    """The score rule: mean return over test tasks and episodes."""
    return float(np.mean([e.episode_return for e in episodes]))
