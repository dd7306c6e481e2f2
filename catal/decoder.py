"""CATAL's decoder q(y | x, z~): a Gaussian over y = (s', r) given x = (s, a) and the (remapped) code (Eq. 9)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from benchmark.learning.networks import mlp
from benchmark.learning.task_encoder import gaussian_nll


class TransitionDecoder(nn.Module):
    """MLP (s, a, z) -> mean and log-std of (s', r), one per output dimension.

    The mean of s' is parameterised as s + f(s, a, z) (a residual): the distribution family is the same as
    predicting s' directly, but the network starts near "nothing moves" instead of near 0, so the NLL is not
    dominated by the raw scale of s at the start. Log-stds are clamped to [min_log_std, max_log_std] so the
    NLL cannot run to -inf on a near-deterministic output.
    """

    def __init__(self, obs_dim: int, action_dim: int, latent_dim: int, hidden_sizes: tuple[int, ...],
                 min_log_std: float = -5.0, max_log_std: float = 2.0) -> None:
        super().__init__()
        self.obs_dim = obs_dim
        self.min_log_std = min_log_std
        self.max_log_std = max_log_std
        self.net = mlp(obs_dim + action_dim + latent_dim, hidden_sizes, 2 * (obs_dim + 1))

    def forward(self, obs: Tensor, actions: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
        """Mean and std of (s', r), each ``[..., obs_dim + 1]``."""
        out = self.net(torch.cat([obs, actions, z], dim=-1))
        width = self.obs_dim + 1
        mean, log_std = out[..., :width], out[..., width:]
        mean = mean + torch.cat([obs, torch.zeros_like(obs[..., :1])], dim=-1)
        return mean, log_std.clamp(self.min_log_std, self.max_log_std).exp()


def reconstruction_loss(decoder: TransitionDecoder, obs: Tensor, actions: Tensor, rewards: Tensor,
                        next_obs: Tensor, z: Tensor) -> Tensor:
    """L_recon = -E[log q(y1 | x1, z~1)] (Eq. 9), y = (s', r): the Gaussian NLL of y, summed over its
    obs_dim + 1 output dimensions (it is y's log-likelihood) and averaged over transitions.

    A sum, in nats per transition like the prior term it is traded against. Averaged over y's dimensions, a
    nat of task information bought the decoder 1/18 of a nat on HalfCheetah, and every code collapsed onto
    the prior on every real family (docs/protocol.md, "CATAL's readings")."""
    mean, std = decoder(obs, actions, z)
    return gaussian_nll(mean, std, torch.cat([next_obs, rewards], dim=-1)) * (obs.shape[-1] + 1)
