"""FOCAL: a deterministic context encoder trained with a distance metric loss (Li, Yang & Luo, ICLR 2021).

Reference code: ``LanqingLi1993/FOCAL-ICLR`` (``rlkit/torch/sac/sac.py`` ``z_loss``; the same function is
``FOCAL_z_loss`` in ``MoreanP/CSRO``); the reference settings and their sources are summarised in docs/protocol.md ("Baselines").
Per transition an MLP with a tanh output gives a code; the task code is their mean over the context. Task
codes of the meta-batch's rows are pulled together when the rows are the same task and pushed apart otherwise
(`distance_metric_loss`). The encoder gets no gradient from the RL losses.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from benchmark.learning.networks import mlp, rlkit_init_
from benchmark.learning.task_encoder import (
    TaskCode,
    TaskEncoder,
    TransitionBatch,
    mean_aggregate,
    transition_dim,
)


@dataclass(frozen=True)
class FOCALConfig:
    """FOCAL's hyper-parameters (FOCAL-ICLR unless stated)."""

    latent_dim: int = 20
    """Size of z. FOCAL-ICLR: latent_size 20."""
    hidden_sizes: tuple[int, ...] = (200, 200, 200)
    """Encoder MLP widths (tanh output). FOCAL-ICLR: 3 x 200."""
    z_loss_weight: float = 10.0
    """Weight of the distance metric loss. FOCAL-ICLR: z_loss_weight 10."""
    positive_epsilon: float = 1e-3
    """epsilon inside sqrt(mean (z_i - z_j)^2 + epsilon) for same-task pairs. FOCAL-ICLR: 1e-3."""
    negative_epsilon: float = 0.1
    """epsilon in 1 / (mean (z_i - z_j)^2 + epsilon) for different-task pairs (beta = 1, n = 2).
    FOCAL-ICLR: epsilon * 100 = 0.1."""
    use_next_obs: bool = True
    """Feed s' to the encoder. FOCAL-ICLR: only where dynamics vary (walker: True; cheetah-vel: False); the
    suite's tasks vary dynamics in every family, so True."""
    learning_rate: float = 3e-4
    """Encoder Adam step size. FOCAL-ICLR: context_lr 3e-4."""


def distance_metric_loss(z: Tensor, task_index: Tensor, positive_epsilon: float = 1e-3,
                         negative_epsilon: float = 0.1, count_epsilon: float = 1e-3) -> Tensor:
    """FOCAL's distance metric loss over the pairs i < j of task codes ``z [T, L]`` with tasks ``task_index [T]``:

        D_ij = mean_l (z_il - z_jl)^2
        pos  = sum_{i<j, same task}      sqrt(D_ij + positive_epsilon)
        neg  = sum_{i<j, different task} 1 / (D_ij + negative_epsilon)
        loss = pos / (n_pos + count_epsilon) + neg / (n_neg + count_epsilon)

    The ``+ count_epsilon`` in the denominators is the reference's (it makes a missing pair type contribute 0
    instead of 0 / 0); with meta-batches of distinct tasks only the repulsive term is active.
    """
    t = z.shape[0]
    rows, cols = torch.triu_indices(t, t, offset=1, device=z.device)
    distance = ((z[rows] - z[cols]) ** 2).mean(dim=-1)
    same = task_index[rows] == task_index[cols]
    # Masks by torch.where, not boolean indexing: the pair counts vary from batch to batch, and vmap (stacked
    # seeds) cannot batch a tensor whose shape depends on the data.
    positive = torch.where(same, torch.sqrt(distance + positive_epsilon), 0.0).sum()
    negative = torch.where(same, 0.0, 1.0 / (distance + negative_epsilon)).sum()
    return positive / (same.sum() + count_epsilon) + negative / ((~same).sum() + count_epsilon)


class FOCAL(TaskEncoder):
    """FOCAL's deterministic mean-pooled encoder and its distance metric loss."""

    def __init__(self, config: FOCALConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim)
        self.latent_dim = config.latent_dim
        self.encoder = rlkit_init_(mlp(transition_dim(obs_dim, action_dim, config.use_next_obs),
                                       config.hidden_sizes, config.latent_dim, output_activation="tanh"))

    def transition_codes(self, context: TransitionBatch) -> Tensor:
        """Per-transition codes, ``[T, N, latent_dim]``."""
        return self.encoder(context.transitions(self.config.use_next_obs))

    def encode(self, context: TransitionBatch, sample: bool = False) -> TaskCode:
        codes = self.transition_codes(context)
        z = mean_aggregate(codes)
        return TaskCode(mean=codes, std=torch.zeros_like(codes), z=z, z_std=torch.zeros_like(z))

    @property
    def loss_weights(self) -> dict[str, float]:
        return {"metric": self.config.z_loss_weight}

    def representation_loss(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """``metric``: `distance_metric_loss` on the rows' task codes."""
        z = mean_aggregate(self.transition_codes(batch))
        return {"metric": distance_metric_loss(z, batch.task_index, self.config.positive_epsilon,
                                               self.config.negative_epsilon)}
