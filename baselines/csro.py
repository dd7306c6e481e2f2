"""CSRO: FOCAL's metric loss plus a CLUB upper bound on I(z; (s, a)) (Gao et al., NeurIPS 2023).

Reference code: ``MoreanP/CSRO`` (``rlkit/torch/sac/sac.py`` ``_take_step``, ``launch_experiment.py``);
the reference settings and their sources are summarised in docs/protocol.md ("Baselines"). The encoder is FOCAL's (imported, not copied); its
loss adds z_loss_weight * FOCAL + club_loss_weight * CLUB, where CLUB penalises how well the behaviour
(s, a) predicts the per-transition code, so the code carries the task and not the data-collecting policy.
A variational network q_psi(z | s, a) is trained on detached codes with its own optimiser (the
``club_model`` objective), before the encoder step as in the reference. The encoder gets no RL gradient.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from baselines.focal import FOCAL, FOCALConfig, distance_metric_loss
from benchmark.learning.networks import mlp, rlkit_init_
from benchmark.learning.task_encoder import Objective, Phase, TransitionBatch, mean_aggregate


@dataclass(frozen=True)
class CSROConfig(FOCALConfig):
    """CSRO's hyper-parameters (``MoreanP/CSRO`` configs). Inherits FOCAL's encoder and metric-loss fields."""

    latent_dim: int = 20
    """Size of z. CSRO: 20 (walker: 40)."""
    club_loss_weight: float = 25.0
    """Weight of the CLUB term in the encoder loss. CSRO per environment: cheetah-vel 10, hopper / walker /
    point-robot 25, ant-goal / humanoid 50; 25 (two of the suite's four families) by default."""
    club_hidden_sizes: tuple[int, ...] = (200, 200, 200)
    """q_psi(z | s, a) MLP widths (tanh on the whole output). CSRO: 3 x 200."""
    club_model_loss_weight: float = 10.0
    """Weight of q_psi's own Gaussian NLL. CSRO: club_model_loss_weight 10."""
    club_learning_rate: float = 3e-4
    """q_psi's Adam step size. CSRO: context_lr 3e-4 for both optimisers."""


REFERENCE_BY_FAMILY: dict[str, dict[str, object]] = {
    "halfcheetah-vel": {"club_loss_weight": 10.0, "latent_dim": 20},
    "ant-dir": {"club_loss_weight": 50.0, "latent_dim": 20},
    "hopper-params": {"club_loss_weight": 25.0, "latent_dim": 20},
    "walker-params": {"club_loss_weight": 25.0, "latent_dim": 40},
}
"""CSRO's settings per environment (``MoreanP/CSRO`` configs; docs/protocol.md, "Baselines"): club_loss_weight
10 for cheetah-vel, 50 for its Ant task (ant-goal), 25 for hopper and walker; latent_size 20, walker 40. A
family without an entry (the dm_control cheetah) keeps `CSROConfig`'s defaults."""


def club_model_loss(z: Tensor, mean: Tensor, variance: Tensor) -> Tensor:
    """q_psi's loss (up to a constant, its Gaussian NLL): mean[(z - mu)^2 / (2 sigma^2) + log sigma], with z
    detached by the caller (CSRO ``club_model_loss``)."""
    return ((z - mean) ** 2 / (2 * variance) + 0.5 * variance.log()).mean()


def club_upper_bound(z: Tensor, mean: Tensor, variance: Tensor) -> Tensor:
    """CSRO's CLUB term on per-transition codes ``z [T, N, L]`` and q_psi's (detached) ``mean``, ``variance``:

        positive = -mean_{t,i,l} (z_til - mu_til)^2 / sigma^2_til
        negative = -mean_{t,i,j,l} (z_tjl - mu_til)^2 / sigma^2_til     (all pairs within one row)
        club     = positive - negative

    The O(N^2) negative term is computed in closed form: mean_j (z_j - mu_i)^2 = mean_j z_j^2
    - 2 mu_i mean_j z_j + mu_i^2.
    """
    positive = -((z - mean) ** 2 / variance).mean()
    z_mean = z.mean(dim=1, keepdim=True)
    z_square_mean = (z ** 2).mean(dim=1, keepdim=True)
    negative = -((z_square_mean - 2 * mean * z_mean + mean ** 2) / variance).mean()
    return positive - negative


class CSRO(FOCAL):
    """FOCAL's encoder with the CLUB regulariser and its variational network.

    Meta-batches of distinct tasks (CSRO's ``mb_replace=False``): with repeats FOCAL's attractive term would
    switch on, which CSRO's reference leaves off."""

    meta_batch_with_replacement = False

    def __init__(self, config: CSROConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim)
        # CSRO feeds q_psi with (s, a) in every shipped config.
        self.club_model = rlkit_init_(mlp(obs_dim + action_dim, config.club_hidden_sizes, 2 * config.latent_dim,
                                          output_activation="tanh"))

    def club_distribution(self, batch: TransitionBatch) -> tuple[Tensor, Tensor]:
        """q_psi(z | s, a): mean = out[:L], variance = softplus(out[L:]); the tanh output puts the variance in
        [softplus(-1), softplus(1)] = [0.31, 1.31], as in CSRO."""
        out = self.club_model(torch.cat([batch.obs, batch.actions], dim=-1))
        return out[..., :self.latent_dim], F.softplus(out[..., self.latent_dim:])

    @property
    def loss_weights(self) -> dict[str, float]:
        return {"metric": self.config.z_loss_weight, "club": self.config.club_loss_weight}

    def representation_loss(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """``metric`` (FOCAL's, on row codes) and ``club`` (`club_upper_bound`, on per-transition codes)."""
        codes = self.transition_codes(batch)
        mean, variance = (t.detach() for t in self.club_distribution(batch))
        metric = distance_metric_loss(mean_aggregate(codes), batch.task_index, self.config.positive_epsilon,
                                      self.config.negative_epsilon)
        return {"metric": metric, "club": club_upper_bound(codes, mean, variance)}

    def club_model_losses(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """``club_model``: q_psi's NLL of the detached per-transition codes."""
        with torch.no_grad():
            codes = self.transition_codes(batch)
        mean, variance = self.club_distribution(batch)
        return {"club_model": club_model_loss(codes, mean, variance)}

    def representation_parameters(self) -> list[nn.Parameter]:
        return list(self.encoder.parameters())

    def objectives(self) -> tuple[Objective, ...]:
        club = Objective(name="club_model", phase=Phase.ENCODER, parameters=tuple(self.club_model.parameters()),
                         loss=self.club_model_losses,
                         weights={"club_model": self.config.club_model_loss_weight},
                         learning_rate=self.config.club_learning_rate)
        return (club, self.representation_objective())
