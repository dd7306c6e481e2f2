"""CATAL (Cong, Yu & Lan, AAAI-26): causally disentangled task representations for offline meta-RL.

Paper: ../shared/paper/catal-paper.txt (DOI 10.1609/aaai.v40i25.39200); no code was released. The encoder
maps each transition (s, a, r, s') to a Gaussian over z = (z_s, z_l, z_g) and is trained on

    L = lambda_indep L_indep + lambda_cons L_cons + lambda_recon L_recon  (Eq. 10)  + lambda_prior L_prior

where L_indep is HSIC between latent dimensions (`catal.hsic`), L_cons the Î-gated consistency of a pair of
transitions (`catal.losses`), L_recon the NLL of (s', r) decoded from (s, a, z~) with the remapped code z~
(`catal.decoder`), and L_prior our guard against the indicator's degenerate optimum (`catal.intervention`;
not in the paper). The policy sees (z_l, z_g) only ("representation filtering").

The ablations of Table 2 are this class with switches off (`CATALConfig.independence`, ``consistency``,
``remapping``), registered as ``catal-i``, ``catal-c``, ``catal-r`` and ``catal-icr`` in `benchmark.learning.registry`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from benchmark.learning import noise
from benchmark.learning.task_encoder import (
    GaussianTransitionEncoder,
    TaskCode,
    TaskEncoder,
    TransitionBatch,
    mean_aggregate,
    reparameterised_sample,
    transition_dim,
)
from catal.decoder import TransitionDecoder, reconstruction_loss
from catal.hsic import independence_loss
from catal.intervention import SoftInterventionIndicator, indicator_prior_loss
from catal.losses import consistency_loss, remap


@dataclass(frozen=True)
class CATALConfig:
    """CATAL's hyper-parameters. The paper gives none of the values; each default says where it comes from."""

    shared_dim: int = 2
    """|z_s|: factors shared by all tasks; always consistent (Î = 0) and dropped from the policy's input.
    DESIGN.md (paper: sizes NOT FOUND)."""
    local_dim: int = 4
    """|z_l|: locally varying factors; consistency and remapping gated by Î. DESIGN.md."""
    global_dim: int = 2
    """|z_g|: globally varying factors; unconstrained (Î = 1). DESIGN.md."""
    hidden_sizes: tuple[int, ...] = (200, 200, 200)
    """Encoder MLP widths. Not in the paper: 3 x 200 as in FOCAL, CSRO and PEARL, so the comparison with them
    is at equal encoder capacity."""
    decoder_hidden_sizes: tuple[int, ...] = (200, 200, 200)
    """Decoder MLP widths. Not in the paper; as the encoder."""
    min_variance: float = 1e-6
    """Floor on the encoder's per-dimension variance."""
    independence: bool = True
    """Use L_indep. False in CATAL-I and CATAL-ICR."""
    consistency: bool = True
    """Use L_cons (on z_s and z_l). False in CATAL-C and CATAL-ICR."""
    remapping: bool = True
    """Decode from the remapped z~1 (Eq. 8); False: from z1 itself. False in CATAL-R and CATAL-ICR."""
    lambda_indep: float = 10.0
    """Weight of L_indep. Paper: "non-negative hyperparameters", values NOT FOUND. HSIC with the median-bandwidth
    RBF kernel is small: ~0.08 for two identical dimensions at n = 256, ~5e-4 for independent ones, so 10
    makes full dependence cost ~1, the order of the other terms at initialisation."""
    lambda_cons: float = 1.0
    """Weight of L_cons. Values NOT FOUND; 1."""
    lambda_recon: float = 1.0
    """Weight of L_recon. Values NOT FOUND; 1 (the NLL is averaged over output dimensions, so O(1))."""
    lambda_indicator_prior: float = 0.1
    """Weight of the guard L_prior (ours). Chosen so that a pair difference of ~1 latent unit on a dimension is
    enough evidence to raise Î there (logit Î ~ logit rho + gain / weight; `catal.intervention`)."""
    indicator_prior: float = 0.1
    """rho: prior probability that a factor is intervened on between the two transitions of a pair; Î sits
    near it where there is no evidence of a change (ours)."""
    indicator_temperature: float = 1.0
    """C in Eq. 6. DESIGN.md: 1."""
    indicator_init_offset: float = -2.0
    """Initial a; Î starts at sigmoid(-2) = 0.12 for equal means."""
    indicator_init_linear: float = 1.0
    """Initial b."""
    indicator_init_quadratic: float = 1.0
    """Initial c."""
    indicator_monotone: bool = True
    """Keep b, c >= 0 (part of the guard; `catal.intervention`)."""
    lambda_kl: float = 0.0
    """Weight of KL(q(z|x,y) || N(0, I)). Not in Eq. 10, so 0 (off) by default; available because nothing else
    fixes the latent scale and the consistency loss can be lowered by shrinking it (the theorem's
    q(z|x,y) ~ q(y|x,z) p(z) does assume a prior p(z))."""
    hsic_max_samples: int = 256
    """Latent samples per HSIC evaluation (random subset of the batch's T x N). DESIGN.md / measurements.md 4c."""
    learning_rate: float = 3e-4
    """Adam step size for encoder, decoder and indicator. Not in the paper; the baselines' common 3e-4."""

    def __post_init__(self) -> None:
        for name in ("shared_dim", "local_dim", "global_dim"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.shared_dim + self.local_dim + self.global_dim < 2:
            raise ValueError("the latent needs at least two dimensions (HSIC is between pairs of dimensions)")
        if self.local_dim + self.global_dim < 1:
            raise ValueError("the policy sees z_l and z_g; at least one of local_dim, global_dim must be > 0")
        if not 0.0 < self.indicator_prior < 1.0:
            raise ValueError("indicator_prior must lie in (0, 1)")
        if self.hsic_max_samples < 4:
            raise ValueError("hsic_max_samples must be at least 4")
        for name in ("lambda_indep", "lambda_cons", "lambda_recon", "lambda_indicator_prior", "lambda_kl"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")


@dataclass(frozen=True)
class LatentSplit:
    """z = (z_s, z_l, z_g), concatenated in that order."""

    shared_dim: int
    local_dim: int
    global_dim: int

    @property
    def latent_dim(self) -> int:
        return self.shared_dim + self.local_dim + self.global_dim

    @property
    def local(self) -> slice:
        return slice(self.shared_dim, self.shared_dim + self.local_dim)

    def full_indicator(self, local_indicator: Tensor) -> Tensor:
        """[0 on z_s, Î on z_l, 1 on z_g] along the last axis: the split as a fixed part of Î."""
        prefix = local_indicator.shape[:-1]
        zeros = local_indicator.new_zeros(*prefix, self.shared_dim)
        ones = local_indicator.new_ones(*prefix, self.global_dim)
        return torch.cat([zeros, local_indicator, ones], dim=-1)


def pair_partners(values: Tensor, row_permutation: Tensor) -> Tensor:
    """The partner of every transition ``[T, N, ...]``: row ``row_permutation[t]``, transition ``(n - 1) mod N``.

    The paper pairs "two transitions (x1, y1), (x2, y2) sampled from the dataset" from tasks that may differ.
    A random permutation of the meta-batch's rows gives mostly cross-task pairs and, where a row maps to
    itself or the task repeats, a same-task pair; shifting the transition index keeps such a pair from being
    a transition paired with itself.
    """
    return values[row_permutation].roll(shifts=1, dims=1)


class CATAL(TaskEncoder):
    """CATAL's encoder, decoder and soft intervention indicator behind the `TaskEncoder` interface."""

    def __init__(self, config: CATALConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim)
        self.split = LatentSplit(config.shared_dim, config.local_dim, config.global_dim)
        self.latent_dim = self.split.latent_dim
        self.encoder = GaussianTransitionEncoder(transition_dim(obs_dim, action_dim), config.hidden_sizes,
                                                 self.latent_dim, config.min_variance)
        self.decoder = TransitionDecoder(obs_dim, action_dim, self.latent_dim, config.decoder_hidden_sizes)
        self.indicator = SoftInterventionIndicator(config.indicator_temperature, config.indicator_init_offset,
                                                   config.indicator_init_linear, config.indicator_init_quadratic,
                                                   config.indicator_monotone)

    @property
    def uses_indicator(self) -> bool:
        """Î enters the loss only through consistency or remapping (not in CATAL-ICR)."""
        return (self.config.consistency or self.config.remapping) and self.split.local_dim > 0

    def encode(self, context: TransitionBatch, sample: bool = False) -> TaskCode:
        """Per-transition q(z | x, y); z = mean of the per-transition means (DESIGN.md; the paper does not say
        how transitions are aggregated). z is deterministic, ``sample`` is ignored. ``z_std`` is the std of
        the average of the N per-transition Gaussians, sqrt(sum sigma^2) / N."""
        mean, std = self.encoder(context.transitions())
        z_std = (std ** 2).sum(dim=-2).sqrt() / context.n_transitions
        return TaskCode(mean=mean, std=std, z=mean_aggregate(mean), z_std=z_std)

    def policy_input(self, z: Tensor) -> Tensor:
        """Representation filtering: (z_l, z_g), z_s dropped."""
        return z[..., self.split.shared_dim:]

    @property
    def policy_input_dim(self) -> int:
        return self.split.local_dim + self.split.global_dim

    def soft_indicator(self, mean1: Tensor, mean2: Tensor) -> Tensor:
        """Î on z_l for pairs with latent means ``mean1``, ``mean2`` (Eq. 5-6), delta detached (see
        `catal.intervention`)."""
        delta = (mean1 - mean2)[..., self.split.local].detach()
        return self.indicator(delta)

    @property
    def loss_weights(self) -> dict[str, float]:
        c = self.config
        weights = {"recon": c.lambda_recon}
        if c.independence:
            weights["indep"] = c.lambda_indep
        if c.consistency:
            weights["cons"] = c.lambda_cons
        if self.uses_indicator:
            weights["indicator_prior"] = c.lambda_indicator_prior
        if c.lambda_kl > 0:
            weights["kl"] = c.lambda_kl
        return weights

    def representation_loss(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """``indep`` (Eq. 3), ``cons`` (Eq. 7), ``recon`` (Eq. 9), ``indicator_prior`` (the guard), ``kl``
        (optional); a switched-off term is absent."""
        c = self.config
        mean, std = self.encoder(batch.transitions())
        z1 = reparameterised_sample(mean, std)  # Eq. 2-4 act on latent *samples*
        losses: dict[str, Tensor] = {}
        if c.independence:
            losses["indep"] = independence_loss(z1.reshape(-1, self.latent_dim), c.hsic_max_samples)

        permutation = noise.randperm(batch.n_tasks, device=z1.device)
        z2, mean2 = pair_partners(z1, permutation), pair_partners(mean, permutation)
        if self.uses_indicator:
            local_indicator = self.soft_indicator(mean, mean2)
            indicator = self.split.full_indicator(local_indicator)
            losses["indicator_prior"] = indicator_prior_loss(local_indicator, c.indicator_prior)
        else:
            # No z_l, or CATAL-ICR: the split alone fixes the indicator (0 on z_s, 1 on z_g).
            indicator = self.split.full_indicator(z1.new_zeros(*z1.shape[:-1], self.split.local_dim))
        if c.consistency:
            losses["cons"] = consistency_loss(z1, z2, indicator)
        decoder_code = remap(z1, z2, indicator) if c.remapping else z1
        losses["recon"] = reconstruction_loss(self.decoder, batch.obs, batch.actions, batch.rewards,
                                              batch.next_obs, decoder_code)
        if c.lambda_kl > 0:
            # KL(N(mu, sigma^2) || N(0, 1)) summed over dimensions, averaged over transitions.
            kl = 0.5 * (mean ** 2 + std ** 2 - 1.0) - std.log()
            losses["kl"] = kl.sum(dim=-1).mean()
        return losses
