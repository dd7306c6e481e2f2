"""CATAL (Cong, Yu & Lan, AAAI-26): causally disentangled task representations for offline meta-RL.

Paper: Cong, Yu & Lan, AAAI-26 (DOI 10.1609/aaai.v40i25.39200); no code was released. The encoder
maps each transition (s, a, r, s') to a Gaussian over z = (z_s, z_l, z_g) and is trained on

    L = lambda_indep L_indep + lambda_cons L_cons + lambda_recon L_recon  (Eq. 10)  + lambda_prior L_prior

where L_indep is HSIC between latent dimensions (`catal.hsic`), L_cons the Î-gated consistency of a pair of
transitions (`catal.losses`), L_recon the NLL of (s', r) decoded from (s, a, z~) with the remapped code z~
(`catal.decoder`), and L_prior our guard against the indicator's degenerate optimum (`catal.intervention`;
not in the paper), plus lambda_kl KL(q(z|x,y) || N(0, I)), the prior p(z) the theorem assumes. The policy
sees (z_l, z_g) only ("representation filtering"), except in CATAL-ICR, where nothing makes z_s shared.

Readings where the paper is not explicit (docs/protocol.md, "CATAL's readings", with every measurement; on the
synthetic testbed `benchmark.testbed`): Î from the difference of task-level latent means,
normalised by the within-task latent scale, with gradient (`catal.intervention`); Eq. 7 and 8 on latent
samples of paired transitions (``consistency_on``, ``remap_on``: on posterior means or task-level codes z_l
collapses); pairs of distinct tasks (meta-batches of distinct tasks, rows paired by a random derangement,
`distinct_row_partners`); L_recon as y's log-likelihood, summed over its dimensions; lambda_indep 200. The
weights of the prior p(z) and of the guard are chosen per variant by the testbed selection, on tuning
instances only, with the same budget as every other method (`benchmark.testbed.selection`;
`benchmark.learning.registry.TESTBED_SELECTED`), and the identifiability stage reports them on held-out
instances. On the real families' training tasks the code carries the task (with L_recon averaged over y's
dimensions it had collapsed onto the prior on every family).

The ablations of Table 2 are this class with switches off (`CATALConfig.independence`, ``consistency``,
``remapping``), registered as ``catal-i``, ``catal-c``, ``catal-r`` and ``catal-icr`` in `benchmark.learning.registry`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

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
    docs/protocol.md, "CATAL's fixed choices" (paper: sizes NOT FOUND)."""
    local_dim: int = 4
    """|z_l|: locally varying factors; consistency and remapping gated by Î. docs/protocol.md."""
    global_dim: int = 2
    """|z_g|: globally varying factors; unconstrained (Î = 1). docs/protocol.md."""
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
    lambda_indep: float = 200.0
    """Weight of L_indep. Paper: "non-negative hyperparameters", values NOT FOUND. HSIC with the median-bandwidth
    RBF kernel is small: ~0.08 for two identical dimensions at n = 256, ~5e-4 for independent ones. 200,
    measured on the synthetic testbed with L_recon in nats per transition (docs/protocol.md): Î AUROC
    0.90 and MIG 0.56 on seed 0 against 0.84 and 0.19 at 50, where several z_l dimensions copy the same
    factor (Î is monotone in |delta|, so its AUROC is that of the code). On halfcheetah-vel's training tasks
    it keeps all four z_l dimensions (between / within 1.4-1.7)."""
    lambda_cons: float = 10.0
    """Weight of L_cons. Values NOT FOUND. 10, measured on the synthetic identifiability testbed
    (`benchmark.testbed`, docs/protocol.md): at 1 the consistency term is too weak against
    reconstruction to keep unchanged factors out of a dimension (DCI-D 0.72, MIG 0.21 at 1000 steps against
    0.73 / 0.34 at 10)."""
    lambda_recon: float = 1.0
    """Weight of L_recon, the NLL of y summed over its dimensions (`catal.decoder.reconstruction_loss`). Values
    NOT FOUND; 1: the other weights are measured against it."""
    lambda_indicator_prior: float = 0.3
    """Weight of the guard L_prior (ours). The registered variants take theirs from the testbed selection
    (`benchmark.learning.registry.TESTBED_SELECTED`: 0 for CATAL and CATAL-C, 0.3 for CATAL-I and CATAL-R); this
    class default is the first measurement, on the published testbed instance (docs/protocol.md). The mechanism is
    bistable in it: at 1 (with lambda_cons = 10) Î stays at rho, consistency erases z_l and, with the prior p(z),
    every dimension collapses; at 0.1 Î sits high (~0.85) on unchanged factors too; 0.3 gave the best indicator
    AUROC and DCI-D we measured."""
    indicator_prior: float = 0.1
    """rho: prior probability that a factor is intervened on between the two transitions of a pair; Î sits
    near it where there is no evidence of a change (ours)."""
    indicator_temperature: float = 1.0
    """C in Eq. 6: 1, on a delta already normalised by ``indicator_scale`` (docs/protocol.md)."""
    indicator_init_offset: float = -2.0
    """Initial a; Î starts at sigmoid(-2) = 0.12 for equal means."""
    indicator_init_linear: float = 1.0
    """Initial b."""
    indicator_init_quadratic: float = 1.0
    """Initial c."""
    indicator_monotone: bool = True
    """Keep b, c >= 0 (part of the guard; `catal.intervention`)."""
    indicator_delta: Literal["task", "transition"] = "task"
    """Where delta (Eq. 5) is taken. ``task``: between the two rows' task-level latent means (the mean of
    mu(x, y) over each row's transitions), the paper's "dimension-wise difference between two tasks";
    ``transition``: between the two paired transitions' means (the suite's first reading, under which
    per-transition noise swamps the task signal)."""
    indicator_scale: Literal["within_task", "between_task", "none"] = "within_task"
    """How delta is normalised before Eq. 6. ``within_task``: divided per dimension by the batch's pooled
    within-task std of mu (a detached batch statistic), so Î reacts to a difference measured in units of the
    dimension's own per-transition noise whatever the latent's scale; ``none``: raw delta."""
    indicator_gradient: bool = True
    """Let delta carry the encoder's gradient. With it the encoder learns where raising Î pays (lower
    consistency cost, the decoder seeing z1 itself); the Bernoulli prior prices every raised Î, and raising a
    normalised delta needs a dimension that differs between tasks more than within one."""
    lambda_kl: float = 0.6
    """Weight of KL(q(z|x,y) || N(0, I)), the prior p(z) the theorem assumes (q(z|x,y) ~ q(y|x,z) p(z)); not in Eq. 10.
    The registered variants take theirs from the testbed selection (0.3 for every variant:
    `benchmark.learning.registry.TESTBED_SELECTED`); the history of this class default follows. Without it nothing
    fixes the latent's scale or prices information, and z_g auto-encodes each transition's (s', r) (within-task
    spread above the between-task spread). On the synthetic testbed (docs/protocol.md) the mechanism is bistable in
    it; measured when L_recon was averaged over the testbed's 4 output dimensions, 0.05 let z_g work per transition,
    0.1 collapsed all but one z_l dimension and 0.15 was best (Î AUROC 0.79-0.90, MIG 0.36-0.54 over 3 seeds). 0.6
    is that weight in nats per output dimension summed, as L_recon now is (4 x 0.15)."""
    consistency_on: Literal["sample", "mean", "task"] = "sample"
    """What Eq. 7's z1, z2 are. ``sample``: latent samples of two paired transitions (Eq. 7 as written);
    ``mean``: their posterior means mu; ``task``: the two rows' task-level codes (the mean of each row's
    samples), with Î per pair of tasks. Measured on the synthetic testbed (docs/protocol.md): ``mean`` and
    ``task`` collapse z_l within 250 steps (between-task spread <= 0.002), because there the only evidence
    that raises Î is the task-level difference, which is ~0 at initialisation; only ``sample`` keeps z_l."""
    remap_on: Literal["sample", "task"] = "sample"
    """What Eq. 8 remaps and the decoder sees. ``sample``: each transition's latent sample, mixed with its
    partner's; ``task``: the row's task-level code, mixed with the partner row's (every transition of a row
    decoded from its task code). ``task`` measured on the testbed: with ``consistency_on="sample"`` Î AUROC
    0.64 against 0.69 (seed 0); with ``consistency_on="task"`` z_l collapses and z_g takes the factors."""
    hsic_max_samples: int = 256
    """Latent samples per HSIC evaluation (random subset of the batch's T x N). docs/protocol.md; docs/performance.md
    times it (1024 made a 2000-step testbed run take 480 s instead of 30 s)."""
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


def pair_partners(values: Tensor, partner_rows: Tensor) -> Tensor:
    """The partner of every transition ``[T, N, ...]``: row ``partner_rows[t]``, transition ``(n - 1) mod N``.

    The paper pairs "two transitions (x1, y1), (x2, y2) sampled from the dataset"; shifting the transition
    index keeps a row paired with itself (possible only with one row) from pairing a transition with itself.
    """
    return values[partner_rows].roll(shifts=1, dims=1)


def distinct_row_partners(n_rows: int, device: torch.device) -> Tensor:
    """A random derangement of the meta-batch's rows: row ``order[k]`` is paired with ``order[k + 1]`` (cyclic),
    so no row is paired with itself (with a single row it must be). With CATAL's meta-batches of distinct
    tasks (`CATAL.meta_batch_with_replacement`) every pair is then a pair of distinct tasks, the pairs the
    consistency constraint and the indicator are about (docs/protocol.md)."""
    order = noise.randperm(n_rows, device=device)
    return order.roll(-1)[order.argsort()]


def within_task_scale(means: Tensor, floor: float = 1e-4) -> Tensor:
    """Per dimension, the pooled within-row std of per-transition means ``[T, N, L] -> [L]``, detached: the
    latent scale that normalises delta (`CATALConfig.indicator_scale`)."""
    return means.detach().var(dim=1).mean(dim=0).sqrt().clamp_min(floor)


class CATAL(TaskEncoder):
    """CATAL's encoder, decoder and soft intervention indicator behind the `TaskEncoder` interface."""

    meta_batch_with_replacement = False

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

    @property
    def indicated_dims(self) -> slice:
        """The dimensions Î gates: z_l."""
        return self.split.local

    @property
    def filters_shared(self) -> bool:
        """Whether representation filtering drops z_s: only when a term makes z_s shared between tasks.
        Consistency with Î = 0 pulls z_s together across every pair, and remapping hands the decoder the
        pair's mean of z_s, so z_s can carry no task-specific information the decoder uses. In CATAL-ICR
        neither acts, z_s is three more unconstrained dimensions, and the policy sees all of z."""
        return self.config.consistency or self.config.remapping

    def encode(self, context: TransitionBatch, sample: bool = False) -> TaskCode:
        """Per-transition q(z | x, y); z = mean of the per-transition means (docs/protocol.md; the paper does not say
        how transitions are aggregated). z is deterministic, ``sample`` is ignored. ``z_std`` is the std of
        the average of the N per-transition Gaussians, sqrt(sum sigma^2) / N."""
        mean, std = self.encoder(context.transitions())
        z_std = (std ** 2).sum(dim=-2).sqrt() / context.n_transitions
        return TaskCode(mean=mean, std=std, z=mean_aggregate(mean), z_std=z_std)

    def policy_input(self, z: Tensor) -> Tensor:
        """Representation filtering: (z_l, z_g), z_s dropped (all of z where nothing makes z_s shared)."""
        return z[..., self.split.shared_dim:] if self.filters_shared else z

    @property
    def policy_input_dim(self) -> int:
        return self.latent_dim - (self.split.shared_dim if self.filters_shared else 0)

    def soft_indicator(self, means: Tensor, partner_rows: Tensor) -> Tensor:
        """Î on z_l (Eq. 5-6) for every row's pairs with row ``partner_rows[t]``, from per-transition means
        ``[T, N, L]``: ``[T, 1, |z_l|]`` (one Î per pair of tasks) with ``indicator_delta="task"``,
        ``[T, N, |z_l|]`` (per pair of transitions) with ``"transition"``."""
        c = self.config
        local = means[..., self.split.local]
        if not c.indicator_gradient:
            local = local.detach()
        if c.indicator_delta == "task":
            row_means = local.mean(dim=1, keepdim=True)
            delta = row_means - row_means[partner_rows]
        else:
            delta = local - pair_partners(local, partner_rows)
        if c.indicator_scale == "within_task":
            delta = delta / within_task_scale(local)
        elif c.indicator_scale == "between_task":
            delta = delta / local.detach().mean(dim=1).std(dim=0).clamp_min(1e-4)
        return self.indicator(delta)

    def pair_indicator(self, context: TransitionBatch, partner_rows: Tensor) -> Tensor:
        """Î ``[T, |z_l|]`` of every row of ``context`` paired with row ``partner_rows[t]`` (per-transition
        values averaged under ``indicator_delta="transition"``): how the testbed scores the indicator."""
        mean, _ = self.encoder(context.transitions())
        return self.soft_indicator(mean, partner_rows).mean(dim=1)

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
        (the prior p(z)); a switched-off term is absent."""
        c = self.config
        mean, std = self.encoder(batch.transitions())
        z1 = reparameterised_sample(mean, std)  # Eq. 2-4 act on latent *samples*
        losses: dict[str, Tensor] = {}
        if c.independence:
            losses["indep"] = independence_loss(z1.reshape(-1, self.latent_dim), c.hsic_max_samples)

        partners = distinct_row_partners(batch.n_tasks, z1.device)
        z2 = pair_partners(z1, partners)
        if self.uses_indicator:
            local_indicator = self.soft_indicator(mean, partners)
            indicator = self.split.full_indicator(local_indicator)
            losses["indicator_prior"] = indicator_prior_loss(local_indicator, c.indicator_prior)
        else:
            # No z_l, or CATAL-ICR: the split alone fixes the indicator (0 on z_s, 1 on z_g).
            indicator = self.split.full_indicator(z1.new_zeros(*z1.shape[:-1], self.split.local_dim))
        task1 = z1.mean(dim=1, keepdim=True)
        task2 = task1[partners]
        if c.consistency:
            if c.consistency_on == "task":
                losses["cons"] = consistency_loss(task1, task2, indicator.mean(dim=1, keepdim=True))
            elif c.consistency_on == "mean":
                losses["cons"] = consistency_loss(mean, pair_partners(mean, partners), indicator)
            else:
                losses["cons"] = consistency_loss(z1, z2, indicator)
        if c.remap_on == "task":
            code1 = task1.expand_as(z1)
            decoder_code = remap(code1, task2.expand_as(z1), indicator) if c.remapping else code1
        else:
            decoder_code = remap(z1, z2, indicator) if c.remapping else z1
        losses["recon"] = reconstruction_loss(self.decoder, batch.obs, batch.actions, batch.rewards,
                                              batch.next_obs, decoder_code)
        if c.lambda_kl > 0:
            # KL(N(mu, sigma^2) || N(0, 1)) summed over dimensions, averaged over transitions.
            kl = 0.5 * (mean ** 2 + std ** 2 - 1.0) - std.log()
            losses["kl"] = kl.sum(dim=-1).mean()
        return losses
