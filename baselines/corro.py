"""CORRO: contrastive transition encoder with negatives that keep (s, a) and change (r, s') (Yuan & Lu, ICML 2022).

Reference code: ``PKU-RL/CORRO`` (``train_contrastive.py``, ``models/encoder.py``, ``models/generative.py``,
``offline_rl_config/*``); the reference settings and their sources are summarised in docs/protocol.md ("Baselines"). Three parts:

1. A transition encoder E1 (MLP, L2-normalised output) trained with InfoNCE (`info_nce_loss`): the query and
   the key are two transitions of the same task; the negatives keep the query's (s, a) and replace (r, s')
   by values from another task's distribution, so the only way to tell them apart is the task.
2. Negatives from a CVAE generator p(s', r | s, a, u), u ~ N(0, I), pretrained on all training data
   (`Phase.GENERATOR`), or by reward randomisation (r* = r + N(0, 0.5^2), s'* = s'), or ("none") random
   transitions of the batch.
3. A self-attention aggregator E2 (`SelfAttentionAggregator`) that turns the context's codes into z; it is
   trained by the critic's loss (`critic_parameters`) while E1 stays frozen.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from benchmark.learning import noise
from benchmark.learning.networks import mlp, rlkit_init_
from benchmark.learning.task_encoder import (
    Objective,
    Phase,
    TaskCode,
    TaskEncoder,
    TransitionBatch,
    transition_dim,
)


@dataclass(frozen=True)
class CORROConfig:
    """CORRO's hyper-parameters (``PKU-RL/CORRO`` cheetah-vel configs unless stated)."""

    latent_dim: int = 5
    """Size of z (task_embedding_size). CORRO: cheetah / ant 5, hopper 40, walker 32."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """E1's MLP widths (2 x aggregator_hidden_size). CORRO: cheetah / ant 64, hopper / walker 128."""
    normalize: bool = True
    """L2-normalise E1's output. CORRO: normalize_z True."""
    temperature: float = 0.1
    """InfoNCE temperature tau. CORRO: infonce_temp 0.1."""
    n_negatives: int = 16
    """Negatives per query. CORRO: n_negative_per_positive 16."""
    max_queries: int = 64
    """Queries per InfoNCE evaluation, drawn at random from the batch's T x N transitions.
    CORRO: contrastive_batch_size 64."""
    negatives: Literal["generative", "reward_randomize", "none"] = "generative"
    """How (r*, s'*) are produced. CORRO's headline Half-Cheetah result uses the CVAE ("generative");
    reward randomisation did best on Point and Ant."""
    reward_std: float = 0.5
    """Std of the reward noise of "reward_randomize". CORRO: reward_std 0.5 (cheetah and ant configs)."""
    aggregator: Literal["attention", "mean"] = "attention"
    """E2. CORRO: aggregate_encoder_type 'selfattn'; "mean" is its MeanEncoder (nothing trains through Q)."""
    generator_hidden_sizes: tuple[int, ...] = (64,)
    """CVAE encoder and decoder widths. CORRO: 1 layer; cheetah 64, ant / hopper / walker 128."""
    generator_latent_dim: int = 5
    """CVAE latent size. CORRO relabel configs: cheetah 5, ant / hopper / walker 64."""
    generator_kl_weight: float = 0.2
    """Weight of the CVAE's KL. CORRO: 0.2 (loss = 0.2 KL + MSE(s') + MSE(r))."""
    generator_steps: int = 10_000
    """CVAE optimiser steps before encoder pretraining. CORRO trains 100 epochs of batch 128 over the whole
    replay buffers and uses the epoch-5 checkpoint (README); epochs are not a method-level notion here, so a
    step count, of the order of 5 epochs over 20 tasks x 200 trajectories x 200 steps at the suite's batch."""
    generator_learning_rate: float = 3e-4
    """CVAE Adam step size. CORRO: 3e-4."""
    learning_rate: float = 3e-4
    """E1's Adam step size (and E2's, when the critic trains it). CORRO: encoder_lr 3e-4."""


REFERENCE_BY_FAMILY: dict[str, dict[str, object]] = {
    "halfcheetah-vel": {"latent_dim": 5, "hidden_sizes": (64, 64), "generator_hidden_sizes": (64,),
                        "generator_latent_dim": 5},
    "ant-dir": {"latent_dim": 5, "hidden_sizes": (64, 64), "generator_hidden_sizes": (128,),
                "generator_latent_dim": 64},
    "hopper-params": {"latent_dim": 40, "hidden_sizes": (128, 128), "generator_hidden_sizes": (128,),
                      "generator_latent_dim": 64},
    "walker-params": {"latent_dim": 32, "hidden_sizes": (128, 128), "generator_hidden_sizes": (128,),
                      "generator_latent_dim": 64},
}
"""CORRO's settings per environment (``offline_rl_config/args_*.py``, ``relabel_model_config/*``;
docs/protocol.md, "Baselines"): task_embedding_size, 2 x aggregator_hidden_size, and the CVAE's width and
latent size. A family without an entry (the dm_control cheetah) keeps `CORROConfig`'s defaults (cheetah's)."""


def info_nce_loss(query: Tensor, key: Tensor, negatives: Tensor, temperature: float) -> Tensor:
    """InfoNCE with the positive at index 0, for ``query [Q, L]``, ``key [Q, L]``, ``negatives [Q, K, L]``:

        logits = [q . k, q . n_1, ..., q . n_K] / tau,   loss = mean_Q -log softmax(logits)_0

    (CORRO ``contrastive_loss``: cross-entropy with label 0.)
    """
    positive = (query * key).sum(dim=-1, keepdim=True)
    negative = torch.einsum("ql,qkl->qk", query, negatives)
    logits = torch.cat([positive, negative], dim=-1) / temperature
    return F.cross_entropy(logits, torch.zeros(query.shape[0], dtype=torch.long, device=query.device))


class SelfAttentionAggregator(nn.Module):
    """z = sum_n softmax_n(w . e_n + b) e_n over a context's codes ``[T, N, L] -> [T, L]`` (CORRO ``SelfAttnEncoder``)."""

    def __init__(self, latent_dim: int) -> None:
        super().__init__()
        self.score = nn.Linear(latent_dim, 1)

    def forward(self, codes: Tensor) -> Tensor:
        weights = torch.softmax(self.score(codes).squeeze(-1), dim=-1)
        return (weights.unsqueeze(-1) * codes).sum(dim=-2)


class TransitionCVAE(nn.Module):
    """CORRO's negative generator: a conditional VAE of y = (s', r) given x = (s, a) (``models/generative.py``).

    Encoder (s, a, r, s') -> (mu, log var) of u; decoder (s, a, u) -> (s', r), deterministic.
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden_sizes: tuple[int, ...], latent_dim: int) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.latent_dim = latent_dim
        self.encoder = rlkit_init_(mlp(transition_dim(obs_dim, action_dim), hidden_sizes, 2 * latent_dim))
        self.decoder = rlkit_init_(mlp(obs_dim + action_dim + latent_dim, hidden_sizes, obs_dim + 1))

    def decode(self, obs: Tensor, actions: Tensor, u: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(s', r) at (s, a); u ~ N(0, I) when not given, which is how negatives are drawn."""
        if u is None:
            u = noise.randn((*obs.shape[:-1], self.latent_dim), like=obs)
        out = self.decoder(torch.cat([obs, actions, u], dim=-1))
        return out[..., :self.obs_dim], out[..., self.obs_dim:]

    def losses(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """``cvae_next_obs`` = MSE(s'), ``cvae_reward`` = MSE(r) (means over elements), ``cvae_kl`` =
        mean over transitions of -1/2 sum_l (1 + log var - mu^2 - var)."""
        out = self.encoder(batch.transitions())
        mean, log_var = out[..., :self.latent_dim], out[..., self.latent_dim:]
        u = mean + torch.exp(0.5 * log_var) * noise.randn_like(mean)
        next_obs, reward = self.decode(batch.obs, batch.actions, u)
        kl = -0.5 * (1 + log_var - mean ** 2 - log_var.exp()).sum(dim=-1)
        return {"cvae_next_obs": F.mse_loss(next_obs, batch.next_obs), "cvae_reward": F.mse_loss(reward, batch.rewards),
                "cvae_kl": kl.mean()}


class CORRO(TaskEncoder):
    """CORRO's contrastive transition encoder, negative generator and attention aggregator."""

    def __init__(self, config: CORROConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim)
        if config.negatives not in ("generative", "reward_randomize", "none"):
            raise ValueError(f"unknown CORRO negatives {config.negatives!r}")
        if config.aggregator not in ("attention", "mean"):
            raise ValueError(f"unknown CORRO aggregator {config.aggregator!r}")
        self.latent_dim = config.latent_dim
        self.encoder = rlkit_init_(mlp(transition_dim(obs_dim, action_dim), config.hidden_sizes, config.latent_dim))
        self.aggregator = SelfAttentionAggregator(config.latent_dim) if config.aggregator == "attention" else None
        self.generator = (TransitionCVAE(obs_dim, action_dim, config.generator_hidden_sizes,
                                         config.generator_latent_dim)
                          if config.negatives == "generative" else None)

    def transition_codes(self, transitions: Tensor) -> Tensor:
        codes = self.encoder(transitions)
        return F.normalize(codes, dim=-1) if self.config.normalize else codes

    def encode(self, context: TransitionBatch, sample: bool = False) -> TaskCode:
        codes = self.transition_codes(context.transitions())
        z = self.aggregator(codes) if self.aggregator is not None else codes.mean(dim=-2)
        return TaskCode(mean=codes, std=torch.zeros_like(codes), z=z, z_std=torch.zeros_like(z))

    def make_negatives(self, obs: Tensor, actions: Tensor, rewards: Tensor, next_obs: Tensor,
                       batch: TransitionBatch) -> Tensor:
        """``K = n_negatives`` negative transitions per query, ``[Q, K, transition_dim]``."""
        k = self.config.n_negatives
        q = obs.shape[0]
        if self.config.negatives == "none":
            # CORRO's "None" ablation: random transitions of any task; (s, a) not kept.
            flat = batch.transitions().reshape(-1, transition_dim(self.obs_dim, self.action_dim))
            return flat[noise.randint(0, flat.shape[0], (q, k), device=obs.device)]
        obs_k = obs.unsqueeze(1).expand(q, k, -1)
        actions_k = actions.unsqueeze(1).expand(q, k, -1)
        if self.config.negatives == "reward_randomize":
            rewards_k = rewards.unsqueeze(1) + self.config.reward_std * noise.randn((q, k, 1), like=obs)
            next_obs_k = next_obs.unsqueeze(1).expand(q, k, -1)
        else:
            assert self.generator is not None
            with torch.no_grad():  # the generator is pretrained and fixed here, as in CORRO
                next_obs_k, rewards_k = self.generator.decode(obs_k, actions_k)
        return torch.cat([obs_k, actions_k, rewards_k, next_obs_k], dim=-1)

    @property
    def loss_weights(self) -> dict[str, float]:
        return {"infonce": 1.0}

    def representation_loss(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """``infonce``: `info_nce_loss` on up to ``max_queries`` random queries of the batch. The key is another
        transition of the query's row (CORRO: two random transitions of one training task)."""
        t, n = batch.n_tasks, batch.n_transitions
        n_queries = min(self.config.max_queries, t * n)
        flat_index = noise.randperm(t * n, device=batch.obs.device)[:n_queries]
        rows, cols = flat_index // n, flat_index % n
        key_cols = (cols + noise.randint(1, max(n, 2), cols.shape, device=cols.device)) % n
        transitions = batch.transitions()
        query_x, key_x = transitions[rows, cols], transitions[rows, key_cols]
        negative_x = self.make_negatives(batch.obs[rows, cols], batch.actions[rows, cols],
                                         batch.rewards[rows, cols], batch.next_obs[rows, cols], batch)
        return {"infonce": info_nce_loss(self.transition_codes(query_x), self.transition_codes(key_x),
                                         self.transition_codes(negative_x), self.config.temperature)}

    def representation_parameters(self) -> list[nn.Parameter]:
        return list(self.encoder.parameters())

    def critic_parameters(self) -> list[nn.Parameter]:
        return list(self.aggregator.parameters()) if self.aggregator is not None else []

    def objectives(self) -> tuple[Objective, ...]:
        if self.generator is None:
            return (self.representation_objective(),)
        c = self.config
        generator = Objective(name="generator", phase=Phase.GENERATOR, parameters=tuple(self.generator.parameters()),
                              loss=self.generator.losses,
                              weights={"cvae_next_obs": 1.0, "cvae_reward": 1.0, "cvae_kl": c.generator_kl_weight},
                              learning_rate=c.generator_learning_rate, steps=c.generator_steps)
        return (generator, self.representation_objective())
