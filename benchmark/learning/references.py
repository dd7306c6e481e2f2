"""The two reference policies: what BRAC does on the same data with no task information and with perfect task
information (docs/protocol.md, "Reference policies").

Both are `TaskEncoder` entries of the registry, so the grid trains and scores them on the same BRAC, data,
seeds and evaluation as the methods; `benchmark.learning.registry.MethodSpec.reference` marks them so that
tables and statistics keep them out of the paper's claims.

- ``task-blind`` (`TaskBlind`): the policy's code is a constant. What can be done without inferring the task.
- ``oracle`` (`Oracle`): the policy's code is the task's true factor values, normalised so that each training
  range is [-1, 1] (`benchmark.tasks.families.FactorSpec.normalised`). What perfect task inference buys.

Neither learns anything of its own: they have no parameters and no objectives, so the trainer skips the
encoder phase for them. The oracle reads the factors from `FactorTransitionBatch`, which only a
`benchmark.learning.meta_batches.MultiTaskData` built with ``task_factors=True`` produces; the pipeline builds
such data only for a `MethodSpec` with ``privileged=True``, so no real method ever receives the factors.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import torch
from torch import Tensor

from benchmark.learning.task_encoder import TaskCode, TaskEncoder, TransitionBatch

ORACLE_CODE_DIM = 4
"""Width of the oracle's code: the most factors any family has. A family with fewer factors pads with zeros,
a constant input that carries nothing, so every family's oracle has the same networks."""


@dataclass(frozen=True)
class FactorTransitionBatch(TransitionBatch):
    """A `TransitionBatch` that also carries each row's true task factors, for the oracle only."""

    factors: Tensor = field(kw_only=True)
    """Normalised true factors of each row's task, ``[T, n_factors]`` (training range -> [-1, 1])."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.factors.dim() != 2 or self.factors.shape[0] != self.n_tasks:
            raise ValueError(f"factors must be [T={self.n_tasks}, n_factors], got {tuple(self.factors.shape)}")

    def to(self, device: torch.device | str) -> FactorTransitionBatch:
        moved = super().to(device)
        return FactorTransitionBatch(moved.obs, moved.actions, moved.rewards, moved.next_obs, moved.task_index,
                                     factors=self.factors.to(device))


@dataclass(frozen=True)
class ReferenceConfig:
    """The reference policies have nothing to tune; the trainer reads ``learning_rate`` from every method's
    config, and it is never used, since they have no parameters."""

    learning_rate: float = 3e-4


class _FixedCode(TaskEncoder):
    """A task code that is given, not learned: no parameters, no objectives, so no encoder phase."""

    def __init__(self, config: ReferenceConfig, obs_dim: int, action_dim: int, latent_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim)
        self.latent_dim = latent_dim

    @abc.abstractmethod
    def code(self, context: TransitionBatch) -> Tensor:
        """The task code of each row, ``[T, latent_dim]``."""

    def encode(self, context: TransitionBatch, sample: bool = False) -> TaskCode:
        z = self.code(context)
        per_transition = z[:, None, :].expand(context.n_tasks, context.n_transitions, self.latent_dim)
        return TaskCode(mean=per_transition, std=torch.zeros_like(per_transition), z=z, z_std=torch.zeros_like(z))

    def representation_loss(self, batch: TransitionBatch) -> dict[str, Tensor]:
        return {}

    @property
    def loss_weights(self) -> dict[str, float]:
        return {}

    def objectives(self) -> tuple[()]:
        return ()


class TaskBlind(_FixedCode):
    """The same one-dimensional zero code for every task: BRAC learns one policy for all of them."""

    def __init__(self, config: ReferenceConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim, latent_dim=1)

    def code(self, context: TransitionBatch) -> Tensor:
        return torch.zeros(context.n_tasks, 1, dtype=context.obs.dtype, device=context.obs.device)


class Oracle(_FixedCode):
    """The task's true normalised factors, zero-padded to `ORACLE_CODE_DIM`."""

    def __init__(self, config: ReferenceConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim, latent_dim=ORACLE_CODE_DIM)

    def code(self, context: TransitionBatch) -> Tensor:
        if not isinstance(context, FactorTransitionBatch):
            raise TypeError("the oracle needs the true task factors: build its data with "
                            "MultiTaskData(..., task_factors=True)")
        factors = context.factors.to(context.obs.dtype)
        if factors.shape[1] > ORACLE_CODE_DIM:
            raise ValueError(f"a family with {factors.shape[1]} factors needs ORACLE_CODE_DIM >= {factors.shape[1]}")
        return torch.nn.functional.pad(factors, (0, ORACLE_CODE_DIM - factors.shape[1]))
