"""The SAC collection loop: K agents trained on K tasks in lock-step, everything they experience returned.

DESIGN.md ("Offline data"): per task, SAC is trained for ``total_steps`` environment steps, uniform random
actions for the first ``warmup_steps`` of them, then one gradient step per environment step (UTD 1). Training
K tasks together changes only the speed: each task keeps its own environment, replay buffer, random streams
and agent (`benchmark.data.sac.BatchedSAC` stacks the K agents' weights), so task k's data is the data it would
get alone, up to the last bits that batched matrix products round differently.

One lock-step iteration: one batched ``act`` for the K current observations, K ``env.step`` calls, K
transitions stored, then (after warm-up) one batched update on K batches, each drawn from its own task's
buffer. The buffer is the returned dataset itself, preallocated at ``total_steps``.

Random streams, all derived from the task's seed with `benchmark.common.seeding` (so adding a task to a batch moves
no other task's streams): ``("sac", "reset", episode)`` for each episode's reset, ``("sac", "warmup")`` for
the random actions, ``("sac", "replay")`` for batch indices, and ``("sac", "agent")`` for the agent's seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import torch

from benchmark.common import seeding
from benchmark.common.devices import resolve_device
from benchmark.common.errors import TrainingDivergedError
from benchmark.data.config import SACConfig
from benchmark.data.sac import BatchedSAC
from benchmark.tasks.envs import make_env
from benchmark.tasks.manifest import Task

PROGRESS_EVERY = 100
"""``on_step`` is called after every this many lock-step iterations (and once at the end)."""

DATASET_KEYS = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "episode")
"""The arrays `train_sac` returns per task, in this order."""


def _check_finite(info: dict[str, float], step: int, tasks: Sequence[Task]) -> None:
    for name, value in info.items():
        if not math.isfinite(value):
            ids = ", ".join(t.task_id for t in tasks)
            raise TrainingDivergedError(f"SAC diverged at step {step}: {name} = {value} (tasks: {ids}); "
                                        "lower sac learning_rate or check the task's reward scale")


def train_sac(tasks: Sequence[Task], config: SACConfig, total_steps: int, warmup_steps: int, seeds: Sequence[int],
              on_step: Callable[[int], None] | None = None, device: str = "cpu") -> list[dict[str, np.ndarray]]:
    """Train one SAC agent per task, all in lock-step, for ``total_steps`` environment steps each.

    Args:
        tasks: K tasks of one family (they must share observation and action sizes).
        config: SAC hyperparameters, the same for every agent.
        total_steps: environment steps per task (warm-up included).
        warmup_steps: steps of uniform random actions in [-1, 1] before the first update.
        seeds: one seed per task; every random stream of task k derives from ``seeds[k]``.
        on_step: called with the number of lock-step iterations done (each is one env step per task), every
            `PROGRESS_EVERY` iterations and at the end; meant for a progress bar.
        device: where the agents' updates run (`BatchedSAC`); environments and the buffer stay on the CPU.

    Returns:
        Per task, in order, every transition it experienced, ``N = total_steps`` rows: ``obs`` float32
        ``[N, obs_dim]``, ``actions`` float32 ``[N, act_dim]``, ``rewards`` float32 ``[N]``, ``next_obs``
        float32 ``[N, obs_dim]`` (the true last observation at an episode's end, not the reset one),
        ``terminated`` bool ``[N]``, ``truncated`` bool ``[N]`` (time limit), ``episode`` int32 ``[N]`` (0, 1, 2,
        ... in order). An episode is complete iff its last row is terminated or truncated; only the final
        episode can be incomplete (cut by ``total_steps``), and then its last row has neither flag.
    """
    k = len(tasks)
    if k == 0 or len(seeds) != k:
        raise ValueError(f"train_sac needs one seed per task, got {k} tasks and {len(seeds)} seeds")
    if total_steps < 1 or not 0 <= warmup_steps <= total_steps:
        raise ValueError(f"need total_steps >= 1 and 0 <= warmup_steps <= total_steps, "
                         f"got {total_steps} and {warmup_steps}")
    resolve_device(device, "collect.device")
    envs = [make_env(task) for task in tasks]
    obs_dim = envs[0].observation_space.shape[0]
    act_dim = envs[0].action_space.shape[0]
    for task, env in zip(tasks, envs):
        space = env.action_space
        if env.observation_space.shape != (obs_dim,) or space.shape != (act_dim,):
            raise ValueError(f"all tasks of a batch must share observation and action sizes; {task.task_id} "
                             f"has {env.observation_space.shape} and {space.shape}")
        # The agent's actions are tanh-squashed: rescaling would be needed for any other box.
        if not (np.all(space.low == -1.0) and np.all(space.high == 1.0)):
            raise ValueError(f"{task.task_id}: SAC here assumes actions in [-1, 1], got [{space.low}, {space.high}]")

    agent = BatchedSAC(obs_dim, act_dim, [seeding.int_seed(s, "sac", "agent") for s in seeds], config, device)
    warmup_rngs = [seeding.rng(s, "sac", "warmup") for s in seeds]
    replay_rngs = [seeding.rng(s, "sac", "replay") for s in seeds]

    data = [{
        "obs": np.zeros((total_steps, obs_dim), np.float32),
        "actions": np.zeros((total_steps, act_dim), np.float32),
        "rewards": np.zeros(total_steps, np.float32),
        "next_obs": np.zeros((total_steps, obs_dim), np.float32),
        "terminated": np.zeros(total_steps, bool),
        "truncated": np.zeros(total_steps, bool),
        "episode": np.zeros(total_steps, np.int32),
    } for _ in range(k)]

    # Staging arrays for the K sampled batches, filled in place every step; the tensors share their memory.
    batch_size = config.batch_size
    batch_arrays = (np.zeros((k, batch_size, obs_dim), np.float32), np.zeros((k, batch_size, act_dim), np.float32),
                    np.zeros((k, batch_size), np.float32), np.zeros((k, batch_size, obs_dim), np.float32),
                    np.zeros((k, batch_size), np.float32))
    host_tensors = tuple(torch.from_numpy(a) for a in batch_arrays)
    batch_obs, batch_actions, batch_rewards, batch_next_obs, batch_terminated = batch_arrays

    episode = [0] * k
    obs = np.zeros((k, obs_dim), np.float32)
    for i, env in enumerate(envs):
        obs[i] = env.reset(seed=seeding.int_seed(seeds[i], "sac", "reset", 0))[0]
    for step in range(total_steps):
        if step < warmup_steps:
            actions = np.stack([r.uniform(-1.0, 1.0, act_dim) for r in warmup_rngs]).astype(np.float32)
        else:
            actions = agent.act(obs, deterministic=False)
        for i, env in enumerate(envs):
            next_obs, reward, terminated, truncated, _ = env.step(actions[i])
            row = data[i]
            row["obs"][step] = obs[i]
            row["actions"][step] = actions[i]
            row["rewards"][step] = reward
            row["next_obs"][step] = next_obs
            row["terminated"][step] = terminated
            row["truncated"][step] = truncated
            row["episode"][step] = episode[i]
            if terminated or truncated:
                episode[i] += 1
                next_obs, _ = env.reset(seed=seeding.int_seed(seeds[i], "sac", "reset", episode[i]))
            obs[i] = next_obs
        if step >= warmup_steps:
            for i, row in enumerate(data):
                # Uniform over everything stored so far, with replacement (as SB3's and CleanRL's buffers).
                index = replay_rngs[i].integers(0, step + 1, size=batch_size)
                np.take(row["obs"], index, axis=0, out=batch_obs[i])
                np.take(row["actions"], index, axis=0, out=batch_actions[i])
                np.take(row["rewards"], index, out=batch_rewards[i])
                np.take(row["next_obs"], index, axis=0, out=batch_next_obs[i])
                # Termination only: a truncated transition is bootstrapped (benchmark.data.sac.critic_target).
                batch_terminated[i] = row["terminated"][index]
            # On the CPU .to() returns the staging tensors themselves; on a GPU it copies them over.
            _check_finite(agent.update(*(t.to(agent.device) for t in host_tensors)), step, tasks)
        if on_step is not None and ((step + 1) % PROGRESS_EVERY == 0 or step + 1 == total_steps):
            on_step(step + 1)
    for env in envs:
        env.close()
    return data
