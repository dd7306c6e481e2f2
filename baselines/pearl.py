"""Offline PEARL: a probabilistic context encoder trained through the critic (Rakelly et al., ICML 2019).

Reference code: ``katerakelly/oyster`` (``rlkit/torch/sac/agent.py``, ``sac.py``, ``configs/default.py``);
the reference settings and their sources are summarised in docs/protocol.md ("Baselines"). No dedicated Offline-PEARL code exists: as CATAL and
CSRO describe it, it is PEARL's encoder and KL, trained jointly with the critic, on the suite's BRAC.

- Each transition gives a Gaussian factor N(mu_n, sigma_n^2) (MLP, no output activation, sigma^2 = softplus).
- The task posterior is their product (`product_of_gaussians`); z is sampled from it by reparameterisation.
- The encoder's loss is the critic's TD loss (Q sees z with gradient; V and the actor see it detached, which
  is the trainer's business: `critic_parameters` are the encoder's) plus kl_lambda * sum_tasks
  KL(q(z | c) || N(0, I)), added to the critic's loss during meta-training (`Phase.META_TRAINING`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from torch import Tensor, nn

from benchmark.learning.networks import rlkit_init_
from benchmark.learning.task_encoder import (
    GaussianTransitionEncoder,
    Phase,
    TaskCode,
    TaskEncoder,
    TransitionBatch,
    reparameterised_sample,
    transition_dim,
)


@dataclass(frozen=True)
class PEARLConfig:
    """Offline PEARL's hyper-parameters (oyster ``configs/default.py`` unless stated)."""

    latent_dim: int = 5
    """Size of z. oyster: latent_size 5."""
    hidden_sizes: tuple[int, ...] = (200, 200, 200)
    """Encoder MLP widths. oyster: 3 x 200 (``launch_experiment.py``: net_size 200 for the encoder)."""
    kl_lambda: float = 0.1 / 25
    """Weight of the KL to the prior: oyster's 0.1 at oyster's reward scale 5, which makes its TD loss (the rest
    of the encoder's loss) 25x larger; the shared BRAC scales rewards by 1, so 0.1 / 25 keeps oyster's balance
    (docs/decisions/0021-pearl-td-kl-balance.md)."""
    prior_std: float = 1.0
    """Std of the prior N(0, prior_std^2 I). oyster: 1; FOCAL-ICLR's copy of PEARL uses 0.05."""
    use_next_obs: bool = True
    """Feed s' to the encoder. oyster's default is (s, a, r) (use_next_obs_in_context False) except where
    dynamics vary; the suite's tasks vary dynamics in every family (mass, friction...), so True."""
    min_variance: float = 1e-7
    """Floor on each factor's variance. oyster: clamp(min=1e-7)."""
    learning_rate: float = 3e-4
    """Context encoder Adam step size. oyster: context_lr 3e-4."""


def product_of_gaussians(means: Tensor, stds: Tensor) -> tuple[Tensor, Tensor]:
    """Product of N Gaussian factors over axis -2, ``[T, N, L] -> ([T, L], [T, L])``:

    sigma^2 = 1 / sum_n (1 / sigma_n^2),   mu = sigma^2 * sum_n mu_n / sigma_n^2   (oyster ``_product_of_gaussians``;
    the prior is not one of the factors there either).
    """
    precision = stds.pow(-2)
    variance = 1.0 / precision.sum(dim=-2)
    mean = variance * (means * precision).sum(dim=-2)
    return mean, variance.sqrt()


def gaussian_kl_to_prior(mean: Tensor, std: Tensor, prior_std: float) -> Tensor:
    """sum over tasks and dimensions of KL(N(mu, sigma^2) || N(0, s^2)) =
    log(s / sigma) + (sigma^2 + mu^2) / (2 s^2) - 1/2.

    Summed, not averaged, over tasks as oyster does (``torch.sum(torch.stack(kl_divs))``), so the term grows
    with the meta-batch size exactly as in the reference.
    """
    kl = math.log(prior_std) - std.log() + (std ** 2 + mean ** 2) / (2 * prior_std ** 2) - 0.5
    return kl.sum()


class OfflinePEARL(TaskEncoder):
    """PEARL's product-of-Gaussians encoder; trained through the critic plus a KL to the prior."""

    representation_phase = Phase.META_TRAINING

    def __init__(self, config: PEARLConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim)
        self.latent_dim = config.latent_dim
        self.encoder = GaussianTransitionEncoder(transition_dim(obs_dim, action_dim, config.use_next_obs),
                                                 config.hidden_sizes, config.latent_dim, config.min_variance)
        rlkit_init_(self.encoder.net)

    def posterior(self, context: TransitionBatch) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        means, stds = self.encoder(context.transitions(self.config.use_next_obs))
        return (means, stds, *product_of_gaussians(means, stds))

    def encode(self, context: TransitionBatch, sample: bool = False) -> TaskCode:
        """z ~ q(z | c) (``sample=True``, PEARL's training) or its mean."""
        means, stds, z_mean, z_std = self.posterior(context)
        z = reparameterised_sample(z_mean, z_std) if sample else z_mean
        return TaskCode(mean=means, std=stds, z=z, z_std=z_std)

    @property
    def loss_weights(self) -> dict[str, float]:
        return {"kl": self.config.kl_lambda}

    def representation_loss(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """``kl``: sum over rows of KL(q(z | c_t) || N(0, prior_std^2 I)); the rest of PEARL's encoder loss is
        the critic's TD loss, which the trainer adds."""
        _, _, z_mean, z_std = self.posterior(batch)
        return {"kl": gaussian_kl_to_prior(z_mean, z_std, self.config.prior_std)}

    def critic_parameters(self) -> list[nn.Parameter]:
        return list(self.encoder.parameters())

