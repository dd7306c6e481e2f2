"""The one interface every task-representation method implements (docs/architecture.md, "Where to add things").

A method is configuration + networks + losses, and nothing else: it never opens files, builds environments or
owns a training loop. Five methods (CATAL and its ablations, Offline PEARL, FOCAL, CORRO, CSRO) differ only in
how they learn the task code z, so one generic trainer can train all of them from what this module declares:

- `TransitionBatch` is the data contract: T tasks x N transitions, as tensors.
- `TaskEncoder.encode` maps a context to per-transition Gaussians and a task code z (`TaskCode`).
- `TaskEncoder.objectives` lists everything the method minimises, each an `Objective` with its own parameters,
  learning rate, named loss terms and their weights, and the `Phase` of the pipeline in which it is trained:
  ``generator`` (its own stage before the encoder, e.g. CORRO's CVAE), ``encoder`` (encoder pretraining,
  then frozen; CATAL, FOCAL, CSRO, CORRO's transition encoder and CSRO's CLUB network) or ``meta_training``
  (added to the critic's loss; PEARL's KL).
- `TaskEncoder.critic_parameters` names the parameters the critic's gradient may reach during meta-training
  (PEARL's encoder, CORRO's attention aggregator); everything else is frozen then.
- `TaskEncoder.policy_input` is the part of z the policy and critics see (CATAL drops z_s).

A generic trainer, in outline::

    for phase in (Phase.GENERATOR, Phase.ENCODER):
        for objective in encoder.objectives_in(phase):          # one Adam per objective
            ... objective.total(objective.loss(batch)) ...        # steps: objective.steps or the profile's
    # meta-training: z = encoder.policy_input(encoder.encode(context, sample=True).z)
    # critic loss += sum(o.total(o.loss(context)) for o in encoder.objectives_in(Phase.META_TRAINING))
    # the critic's optimiser also steps encoder.critic_parameters(); the actor sees z.detach()
"""

from __future__ import annotations

import abc
import enum
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from benchmark.learning import noise
from benchmark.learning.networks import mlp


@dataclass(frozen=True)
class TransitionBatch:
    """A multi-task batch of transitions: T rows (tasks of a meta-batch) x N transitions each.

    The same structure is a *context* for `TaskEncoder.encode` (meta-testing: T test tasks, each with one
    200-step trajectory). Rows may repeat a task (meta-batches sampled with replacement), which FOCAL's positive
    pairs need; ``task_index`` says which training task each row is. Methods that need more than this (CORRO's
    negatives) generate it from the batch itself.
    """

    obs: Tensor
    """States s, ``[T, N, obs_dim]``."""
    actions: Tensor
    """Actions a, ``[T, N, action_dim]``."""
    rewards: Tensor
    """Rewards r, ``[T, N, 1]``."""
    next_obs: Tensor
    """Next states s', ``[T, N, obs_dim]``."""
    task_index: Tensor
    """Training-task id of each row, ``[T]`` long; equal ids mean the same task."""

    def __post_init__(self) -> None:
        if self.obs.dim() != 3:
            raise ValueError(f"obs must be [T, N, obs_dim], got shape {tuple(self.obs.shape)}")
        t, n, obs_dim = self.obs.shape
        expected = {"actions": (t, n), "rewards": (t, n, 1), "next_obs": (t, n, obs_dim)}
        for name, prefix in expected.items():
            shape = tuple(getattr(self, name).shape)
            if shape[:len(prefix)] != prefix or len(shape) != 3:
                raise ValueError(f"{name} must be [T={t}, N={n}, ...] matching obs, got shape {shape}")
        if tuple(self.task_index.shape) != (t,) or self.task_index.dtype != torch.long:
            raise ValueError(f"task_index must be a long tensor of shape [{t}], got {self.task_index.dtype} "
                             f"{tuple(self.task_index.shape)}")

    @property
    def n_tasks(self) -> int:
        return self.obs.shape[0]

    @property
    def n_transitions(self) -> int:
        return self.obs.shape[1]

    @property
    def obs_dim(self) -> int:
        return self.obs.shape[2]

    @property
    def action_dim(self) -> int:
        return self.actions.shape[2]

    def transitions(self, use_next_obs: bool = True) -> Tensor:
        """The encoder input: ``cat(s, a, r, s')`` (or ``cat(s, a, r)``), shape ``[T, N, D]``."""
        parts = [self.obs, self.actions, self.rewards] + ([self.next_obs] if use_next_obs else [])
        return torch.cat(parts, dim=-1)

    def to(self, device: torch.device | str) -> TransitionBatch:
        return TransitionBatch(self.obs.to(device), self.actions.to(device), self.rewards.to(device),
                               self.next_obs.to(device), self.task_index.to(device))


def transition_dim(obs_dim: int, action_dim: int, use_next_obs: bool = True) -> int:
    """Width of `TransitionBatch.transitions`: ``obs + action + 1 (+ obs)``."""
    return obs_dim + action_dim + 1 + (obs_dim if use_next_obs else 0)


@dataclass(frozen=True)
class TaskCode:
    """What `TaskEncoder.encode` returns for a context of T rows x N transitions.

    Deterministic methods (FOCAL, CSRO, CORRO) report ``std`` and ``z_std`` as zeros.
    """

    mean: Tensor
    """Per-transition code mean, ``[T, N, latent_dim]``."""
    std: Tensor
    """Per-transition code standard deviation, ``[T, N, latent_dim]``."""
    z: Tensor
    """The task code, ``[T, latent_dim]``: the aggregate's mean, or a sample from it with ``sample=True``."""
    z_std: Tensor
    """Standard deviation of the task code's distribution around its mean, ``[T, latent_dim]``."""


class Phase(enum.StrEnum):
    """When an `Objective` is trained, in pipeline order."""

    GENERATOR = "generator"
    """A stage of its own before encoder pretraining (CORRO's CVAE negative generator)."""
    ENCODER = "encoder"
    """Encoder pretraining; its parameters are frozen afterwards."""
    META_TRAINING = "meta_training"
    """Added to the critic's loss during meta-training, stepping the same parameters (PEARL's KL)."""


@dataclass(frozen=True)
class Objective:
    """One thing a method minimises, with its own optimiser.

    The trainer builds ``Adam(parameters, lr=learning_rate)`` and minimises ``total(loss(batch))``. Loss terms
    are returned *unweighted* and by name, so logs and ablations can refer to them; ``weights`` says how they
    sum. A term a configuration switches off is absent from the dict.
    """

    name: str
    """Identifier in logs and checkpoints (``representation``, ``club_model``, ``generator``)."""
    phase: Phase
    """When the trainer steps it."""
    parameters: tuple[nn.Parameter, ...]
    """What its optimiser updates. Objectives of one method never share parameters."""
    loss: Callable[[TransitionBatch], dict[str, Tensor]]
    """Named, unweighted scalar loss terms on a batch."""
    weights: Mapping[str, float]
    """Weight of each term in the total; every term ``loss`` can return has one."""
    learning_rate: float
    """Adam step size."""
    steps: int | None = None
    """Optimiser steps for a `Phase.GENERATOR` objective; ``None``: as many as the trainer's phase runs."""

    def total(self, losses: Mapping[str, Tensor]) -> Tensor:
        """``sum_k weights[k] * losses[k]`` over the terms present."""
        unknown = sorted(set(losses) - set(self.weights))
        if unknown:
            raise KeyError(f"objective '{self.name}' returned loss terms without a weight: {unknown}")
        if not losses:
            raise ValueError(f"objective '{self.name}' returned no loss terms")
        total: Tensor = sum(self.weights[name] * value for name, value in losses.items())  # type: ignore[assignment]
        return total


class TaskEncoder(nn.Module, abc.ABC):
    """Base class of every task-representation method.

    Subclasses set ``latent_dim``, implement `encode`, `representation_loss` and `loss_weights`, and override
    `critic_parameters`, `policy_input` / `policy_input_dim`, `representation_parameters`,
    ``representation_phase`` or `objectives` where they differ from the defaults (pass z through; all
    parameters trained by the representation loss in the encoder stage; nothing reached by the critic).

    Args:
        config: the method's frozen config dataclass; it must have a ``learning_rate`` field.
        obs_dim: state size.
        action_dim: action size.
    """

    representation_phase: Phase = Phase.ENCODER
    """When the representation objective is trained (PEARL: `Phase.META_TRAINING`)."""
    meta_batch_with_replacement: bool = True
    """Whether the tasks of a meta-batch the method's losses see are drawn with replacement (repeats possible:
    FOCAL's same-task pairs, CORRO's protocol) or are distinct (CSRO's ``mb_replace=False``; CATAL's pairs of
    distinct tasks)."""

    def __init__(self, config: Any, obs_dim: int, action_dim: int) -> None:
        super().__init__()
        self.config = config
        self.obs_dim = obs_dim
        self.action_dim = action_dim
        self.latent_dim: int = 0

    # -- the code ---------------------------------------------------------------------------------------
    @abc.abstractmethod
    def encode(self, context: TransitionBatch, sample: bool = False) -> TaskCode:
        """Per-transition Gaussians and the task code of each row of ``context``.

        ``sample=True`` draws z from a stochastic method's posterior (PEARL, for meta-training); otherwise z
        is the posterior mean. Deterministic methods ignore it.
        """

    def policy_input(self, z: Tensor) -> Tensor:
        """The part of z the policy and critics see, ``[..., policy_input_dim]``. Default: all of it."""
        return z

    @property
    def policy_input_dim(self) -> int:
        return self.latent_dim

    # -- what is trained, and how ---------------------------------------------------------------------------
    @abc.abstractmethod
    def representation_loss(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """The method's own named, unweighted loss terms on a multi-task batch."""

    @property
    @abc.abstractmethod
    def loss_weights(self) -> dict[str, float]:
        """Weight of each representation loss term (from the config)."""

    def total_loss(self, losses: Mapping[str, Tensor]) -> Tensor:
        """The weighted sum of representation loss terms."""
        return self.representation_objective().total(losses)

    def representation_parameters(self) -> list[nn.Parameter]:
        """What the representation loss trains. Default: every parameter."""
        return list(self.parameters())

    def critic_parameters(self) -> list[nn.Parameter]:
        """Parameters the critic's gradient may reach during meta-training. Default: none (z is detached)."""
        return []

    @property
    def trains_through_critic(self) -> bool:
        return len(self.critic_parameters()) > 0

    def representation_objective(self) -> Objective:
        return Objective(name="representation", phase=self.representation_phase,
                         parameters=tuple(self.representation_parameters()), loss=self.representation_loss,
                         weights=self.loss_weights, learning_rate=self.config.learning_rate)

    def objectives(self) -> tuple[Objective, ...]:
        """Everything the method minimises, in the order a trainer steps them within a phase."""
        return (self.representation_objective(),)

    def objectives_in(self, phase: Phase) -> Iterator[Objective]:
        return (o for o in self.objectives() if o.phase == phase)


# ---- shared pieces ---------------------------------------------------------------------------------------


class GaussianTransitionEncoder(nn.Module):
    """An MLP from one transition to a diagonal Gaussian over the latent: ``(mu, sigma)``.

    sigma^2 = max(softplus(raw), min_variance), PEARL's parameterisation (oyster ``agent.py``), shared by
    CATAL, whose paper only says "a Gaussian (mean, covariance)".
    """

    def __init__(self, in_dim: int, hidden_sizes: tuple[int, ...], latent_dim: int, min_variance: float) -> None:
        super().__init__()
        self.latent_dim = latent_dim
        self.min_variance = min_variance
        self.net = mlp(in_dim, hidden_sizes, 2 * latent_dim)

    def forward(self, transitions: Tensor) -> tuple[Tensor, Tensor]:
        out = self.net(transitions)
        mean, raw = out[..., :self.latent_dim], out[..., self.latent_dim:]
        variance = F.softplus(raw).clamp_min(self.min_variance)
        return mean, variance.sqrt()


def reparameterised_sample(mean: Tensor, std: Tensor) -> Tensor:
    """z = mu + sigma * eps, eps ~ N(0, I): differentiable in mu and sigma."""
    return mean + std * noise.randn_like(std)


def mean_aggregate(means: Tensor) -> Tensor:
    """Task code as the mean of per-transition means over the context, ``[T, N, L] -> [T, L]``."""
    return means.mean(dim=-2)


def gaussian_nll(mean: Tensor, std: Tensor, target: Tensor) -> Tensor:
    """Gaussian negative log-likelihood, averaged over every element:

    mean[ (target - mu)^2 / (2 sigma^2) + log sigma + log(2 pi) / 2 ].
    """
    return (0.5 * ((target - mean) / std) ** 2 + std.log() + 0.5 * math.log(2 * math.pi)).mean()
