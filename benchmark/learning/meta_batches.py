"""Sampling meta-batches and contexts from the offline datasets of many tasks.

All tasks' transitions are concatenated into one set of tensors, so a meta-batch of T tasks x N transitions
is one vectorised index computation and one gather, whatever T is. Randomness comes only from the numpy
generator the caller passes (its state is part of a training checkpoint).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from benchmark.data.store import TaskDataset
from benchmark.learning.references import FactorTransitionBatch
from benchmark.learning.task_encoder import TransitionBatch


@dataclass(frozen=True)
class RLBatch:
    """Transitions for the BRAC update, ``[T, N, ...]``: the encoder's view plus the termination flags."""

    transitions: TransitionBatch
    terminated: Tensor
    """1.0 where the episode terminated (truncation at the horizon is not termination), ``[T, N]``."""


class MultiTaskData:
    """The offline data of a list of tasks; row ``i`` of a batch comes from ``datasets[task_rows[i]]``.

    The tensors live on ``device`` (a training run's); indices are drawn on the CPU and sent along.
    With ``task_factors=True`` every batch is a `FactorTransitionBatch` carrying each row's true, normalised
    task factors: only for the oracle reference policy (`benchmark.learning.references`); the pipeline never
    builds such data for a real method, which therefore cannot see the factors.
    """

    def __init__(self, datasets: Sequence[TaskDataset], device: torch.device | str = "cpu",
                 task_factors: bool = False) -> None:
        if not datasets:
            raise ValueError("MultiTaskData needs at least one task dataset")
        self.tasks = [d.task for d in datasets]
        sizes = np.array([d.n_transitions for d in datasets], dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.sizes = sizes

        self.device = torch.device(device)

        def stacked(name: str) -> Tensor:
            return torch.from_numpy(np.concatenate([d.arrays[name] for d in datasets])).to(self.device)

        self.obs, self.actions, self.next_obs = stacked("obs"), stacked("actions"), stacked("next_obs")
        self.rewards = stacked("rewards")[:, None]
        self.terminated = stacked("terminated").to(torch.float32)
        self.factors: Tensor | None = None
        """Normalised true factors per task row, ``[n_tasks, n_factors]``, if ``task_factors``."""
        if task_factors:
            self.factors = torch.tensor([[f.normalised(t.factors[f.name]) for f in t.spec.factors]
                                         for t in self.tasks], dtype=torch.float32, device=self.device)
        # Global (start, stop) of every stored trajectory, per task: contexts at meta-test time.
        self.trajectories = [[(int(o + a), int(o + b)) for a, b in d.episode_bounds()]
                             for o, d in zip(self.offsets, datasets, strict=True)]

    @property
    def n_tasks(self) -> int:
        return len(self.tasks)

    @property
    def obs_dim(self) -> int:
        return self.obs.shape[1]

    @property
    def act_dim(self) -> int:
        return self.actions.shape[1]

    def _gather(self, index: np.ndarray, task_rows: np.ndarray) -> RLBatch:
        flat = torch.from_numpy(index.reshape(-1)).to(self.device)
        shape = index.shape

        def take(array: Tensor) -> Tensor:
            return array.index_select(0, flat).view(*shape, *array.shape[1:])

        rows = torch.from_numpy(task_rows.astype(np.int64)).to(self.device)
        parts = (take(self.obs), take(self.actions), take(self.rewards), take(self.next_obs), rows)
        batch = (TransitionBatch(*parts) if self.factors is None
                 else FactorTransitionBatch(*parts, factors=self.factors.index_select(0, rows)))
        return RLBatch(batch, take(self.terminated))

    def sample(self, rng: np.random.Generator, task_rows: np.ndarray, n: int) -> RLBatch:
        """``n`` transitions drawn uniformly with replacement from each listed task, ``[len(task_rows), n]``."""
        task_rows = np.asarray(task_rows, dtype=np.int64)
        within = (rng.random((len(task_rows), n)) * self.sizes[task_rows, None]).astype(np.int64)
        return self._gather(self.offsets[task_rows, None] + within, task_rows)

    def sample_tasks(self, rng: np.random.Generator, n_tasks: int, with_replacement: bool = True) -> np.ndarray:
        """A meta-batch of task rows drawn uniformly, *with* replacement (CORRO's and FOCAL's protocol; repeats
        give FOCAL its same-task pairs) or as distinct tasks (`TaskEncoder.meta_batch_with_replacement`:
        CSRO, CATAL)."""
        if with_replacement:
            return rng.integers(0, self.n_tasks, size=n_tasks)
        if n_tasks > self.n_tasks:
            raise ValueError(f"a meta-batch of {n_tasks} distinct tasks needs at least that many tasks; "
                             f"there are {self.n_tasks}")
        return rng.choice(self.n_tasks, size=n_tasks, replace=False)

    def trajectory(self, task_row: int, which: int) -> TransitionBatch:
        """Trajectory ``which`` of task ``task_row`` as a one-row context ``[1, length, ...]``."""
        return self.joined_trajectories(task_row, [which])

    def joined_trajectories(self, task_row: int, which: Sequence[int]) -> TransitionBatch:
        """Trajectories ``which`` of task ``task_row``, joined in that order, as one context ``[1, length, ...]``."""
        index = np.concatenate([np.arange(*self.trajectories[task_row][w], dtype=np.int64) for w in which])
        return self._gather(index[None, :], np.array([task_row])).transitions

    def trajectory_lengths(self, task_row: int) -> np.ndarray:
        """The length of every stored trajectory of task ``task_row``."""
        return np.array([stop - start for start, stop in self.trajectories[task_row]], dtype=np.int64)
