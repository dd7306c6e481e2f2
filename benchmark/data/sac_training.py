"""The SAC collection loops: K tasks stepped in lock-step, everything each experiences returned.

Two collectors (``collect.collector``) share the lock-step loop (`_LockStep`) and differ in who acts and learns:

- `train_sac` (``per-task``, the paper's protocol): K independent agents, one per task;
- `train_shared_sac` (``shared``): one task-conditioned agent for all K tasks of a family, its input the
  observation plus the task's normalised factors. SAC is the data collector, not a method under test, so
  giving it the task is allowed; it learns from all K tasks' experience at once, so a small per-task budget
  still yields behaviour (docs/protocol.md: at mini sizes per-task SAC did not beat a random policy on ant, halfcheetah
  and dm_control cheetah). Each task's experience is still kept in its own buffer, and its trajectories are
  drawn from that buffer only.

docs/protocol.md ("Offline data"): per task, SAC is trained for ``total_steps`` environment steps, uniform random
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


class _LockStep:
    """K tasks' environments stepped together; every transition goes to its own task's preallocated buffer.

    ``buffers[name]`` is ``[K, total_steps, ...]``; ``data[k]`` holds task k's views of it (the arrays
    `train_sac` returns), so a batch over several tasks is one fancy-indexing gather.
    """

    def __init__(self, tasks: Sequence[Task], seeds: Sequence[int], total_steps: int, warmup_steps: int) -> None:
        k = len(tasks)
        if k == 0 or len(seeds) != k:
            raise ValueError(f"SAC collection needs one seed per task, got {k} tasks and {len(seeds)} seeds")
        if total_steps < 1 or not 0 <= warmup_steps <= total_steps:
            raise ValueError(f"need total_steps >= 1 and 0 <= warmup_steps <= total_steps, "
                             f"got {total_steps} and {warmup_steps}")
        self.tasks, self.seeds = tasks, seeds
        self.envs = [make_env(task) for task in tasks]
        self.obs_dim = obs_dim = self.envs[0].observation_space.shape[0]
        self.act_dim = act_dim = self.envs[0].action_space.shape[0]
        for task, env in zip(tasks, self.envs):
            space = env.action_space
            if env.observation_space.shape != (obs_dim,) or space.shape != (act_dim,):
                raise ValueError(f"all tasks of a batch must share observation and action sizes; {task.task_id} "
                                 f"has {env.observation_space.shape} and {space.shape}")
            # The agent's actions are tanh-squashed: rescaling would be needed for any other box.
            if not (np.all(space.low == -1.0) and np.all(space.high == 1.0)):
                raise ValueError(f"{task.task_id}: SAC here assumes actions in [-1, 1], got "
                                 f"[{space.low}, {space.high}]")
        self.buffers = {
            "obs": np.zeros((k, total_steps, obs_dim), np.float32),
            "actions": np.zeros((k, total_steps, act_dim), np.float32),
            "rewards": np.zeros((k, total_steps), np.float32),
            "next_obs": np.zeros((k, total_steps, obs_dim), np.float32),
            "terminated": np.zeros((k, total_steps), bool),
            "truncated": np.zeros((k, total_steps), bool),
            "episode": np.zeros((k, total_steps), np.int32),
        }
        self.data = [{name: array[i] for name, array in self.buffers.items()} for i in range(k)]
        self.warmup_rngs = [seeding.rng(s, "sac", "warmup") for s in seeds]
        self.warmup_steps = warmup_steps
        self.episode = [0] * k
        self.obs = np.zeros((k, obs_dim), np.float32)
        for i, env in enumerate(self.envs):
            self.obs[i] = env.reset(seed=seeding.int_seed(seeds[i], "sac", "reset", 0))[0]

    def warmup_actions(self) -> np.ndarray:
        """Uniform random actions ``[K, act_dim]``, task k's from its own warm-up stream."""
        return np.stack([r.uniform(-1.0, 1.0, self.act_dim) for r in self.warmup_rngs]).astype(np.float32)

    def step(self, step: int, actions: np.ndarray) -> None:
        """One environment step of every task; store the transitions at row ``step``; reset finished episodes."""
        for i, env in enumerate(self.envs):
            next_obs, reward, terminated, truncated, _ = env.step(actions[i])
            row = self.data[i]
            row["obs"][step] = self.obs[i]
            row["actions"][step] = actions[i]
            row["rewards"][step] = reward
            row["next_obs"][step] = next_obs
            row["terminated"][step] = terminated
            row["truncated"][step] = truncated
            row["episode"][step] = self.episode[i]
            if terminated or truncated:
                self.episode[i] += 1
                next_obs, _ = env.reset(seed=seeding.int_seed(self.seeds[i], "sac", "reset", self.episode[i]))
            self.obs[i] = next_obs

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _report(on_step: Callable[[int], None] | None, step: int, total_steps: int) -> None:
    if on_step is not None and ((step + 1) % PROGRESS_EVERY == 0 or step + 1 == total_steps):
        on_step(step + 1)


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
    resolve_device(device, "collect.device")
    loop = _LockStep(tasks, seeds, total_steps, warmup_steps)
    k, obs_dim, act_dim = len(tasks), loop.obs_dim, loop.act_dim
    agent = BatchedSAC(obs_dim, act_dim, [seeding.int_seed(s, "sac", "agent") for s in seeds], config, device)
    replay_rngs = [seeding.rng(s, "sac", "replay") for s in seeds]

    # Staging arrays for the K sampled batches, filled in place every step; the tensors share their memory.
    batch_size = config.batch_size
    batch_arrays = (np.zeros((k, batch_size, obs_dim), np.float32), np.zeros((k, batch_size, act_dim), np.float32),
                    np.zeros((k, batch_size), np.float32), np.zeros((k, batch_size, obs_dim), np.float32),
                    np.zeros((k, batch_size), np.float32))
    host_tensors = tuple(torch.from_numpy(a) for a in batch_arrays)
    batch_obs, batch_actions, batch_rewards, batch_next_obs, batch_terminated = batch_arrays

    for step in range(total_steps):
        loop.step(step, loop.warmup_actions() if step < warmup_steps else agent.act(loop.obs, deterministic=False))
        if step >= warmup_steps:
            for i, row in enumerate(loop.data):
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
        _report(on_step, step, total_steps)
    loop.close()
    return loop.data


def task_codes(tasks: Sequence[Task]) -> np.ndarray:
    """The shared agent's task input: each task's factors, normalised so that every training range is [-1, 1]
    (`benchmark.tasks.families.FactorSpec.normalised`), ``[K, n_factors]``."""
    return np.array([[f.normalised(t.factors[f.name]) for f in t.spec.factors] for t in tasks], np.float32)


def train_shared_sac(tasks: Sequence[Task], config: SACConfig, total_steps: int, warmup_steps: int,
                     seeds: Sequence[int], agent_seed: int, updates_per_step: int = 1,
                     on_step: Callable[[int], None] | None = None,
                     device: str = "cpu") -> list[dict[str, np.ndarray]]:
    """Train one task-conditioned SAC agent on all K tasks in lock-step, ``total_steps`` environment steps each.

    The agent sees ``cat(obs, task code)`` (`task_codes`). After warm-up, every lock-step iteration (one
    environment step of every task) is followed by ``updates_per_step`` gradient steps, each on
    ``config.batch_size`` transitions drawn uniformly from the union of the K buffers so far (a task, then a
    row of it). Task k's environment, resets and warm-up actions come from ``seeds[k]`` as in `train_sac`; the
    agent's weights, noise and batch indices from ``agent_seed``. Returns what `train_sac` returns.
    """
    if updates_per_step < 1:
        raise ValueError(f"updates_per_step must be at least 1, got {updates_per_step}")
    resolve_device(device, "collect.device")
    loop = _LockStep(tasks, seeds, total_steps, warmup_steps)
    codes = task_codes(tasks)
    agent = BatchedSAC(loop.obs_dim + codes.shape[1], loop.act_dim, [seeding.int_seed(agent_seed, "sac", "agent")],
                       config, device)
    replay_rng = seeding.rng(agent_seed, "sac", "replay")
    buffers, batch_size = loop.buffers, config.batch_size

    for step in range(total_steps):
        if step < warmup_steps:
            actions = loop.warmup_actions()
        else:
            actions = agent.act(np.concatenate((loop.obs, codes), axis=1), deterministic=False)
        loop.step(step, actions)
        if step < warmup_steps:
            _report(on_step, step, total_steps)
            continue
        for _ in range(updates_per_step):
            task = replay_rng.integers(0, len(tasks), size=batch_size)
            row = replay_rng.integers(0, step + 1, size=batch_size)
            code = codes[task]
            batch = (np.concatenate((buffers["obs"][task, row], code), axis=1), buffers["actions"][task, row],
                     buffers["rewards"][task, row], np.concatenate((buffers["next_obs"][task, row], code), axis=1),
                     buffers["terminated"][task, row].astype(np.float32))
            _check_finite(agent.update(*(torch.from_numpy(a)[None].to(agent.device) for a in batch)), step, tasks)
        _report(on_step, step, total_steps)
    loop.close()
    return loop.data
