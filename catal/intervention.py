"""The soft intervention indicator (paper Eq. 5-6) and the guard against its degenerate optimum.

Î_i = sigmoid((a + b |delta_i| + c delta_i^2) / C), delta_i = mu_i(x1, y1) - mu_i(x2, y2), with a, b, c
learnable and C a normalising constant (C = 1 on a delta already normalised by the latent's within-task
scale; see the readings below).

The degenerate optimum (docs/protocol.md, "CATAL's fixed choices"). The consistency loss sum (1 - Î) (z1 - z2)^2 and the remapped
reconstruction are both smallest when Î = 1 everywhere: that turns consistency off and remapping into the
identity, i.e. switches CATAL off. The paper states no remedy. Our guard has two parts:

1. **A Bernoulli prior on every indicator** (`indicator_prior_loss`): a priori each latent factor of a pair is
   intervened on with probability rho, and Î is treated as the posterior probability, so the loss carries the
   variational term KL(Bernoulli(Î) || Bernoulli(rho)), averaged over pairs and gated dimensions. For a single
   free indicator the optimum of  -g Î + lambda KL(Î || rho)  is logit Î = logit rho + g / lambda: Î rises
   only where the evidence g (how much consistency and reconstruction gain from letting the dimension differ)
   is large, and sits at rho (low) where there is none. Î = 1 everywhere costs lambda log(1 / rho) per
   indicator, so it is optimal only if every pair differs strongly in every dimension, which is exactly when
   it is correct. We chose a per-indicator prior rather than a prior on the batch mean of Î because the mean
   form fixes the *fraction* of intervened (pair, dimension) entries: with fewer true interventions than that
   fraction it must raise Î on unchanged dimensions to meet it.
2. **b, c >= 0** (``monotone=True``, via softplus): Î is then non-decreasing in |delta|, the paper's stated
   intuition ("Î -> 1 for large latent differences"). Without it the indicator could learn to flag *small*
   differences, the ones consistency should keep small.

Why not the other option (b, c >= 0 with a fixed offset a): with a fixed a, b -> infinity
still drives Î -> 1 for every delta != 0, and per-transition deltas are never exactly 0, so the collapse remains.

Readings of Eq. 5-6 (docs/protocol.md, "CATAL's readings"), chosen by measurement on the synthetic testbed
(`benchmark.testbed`), configured in `catal.method.CATALConfig`:

- delta is taken between the two *tasks'* latent means (the mean of mu(x, y) over each row's transitions),
  the paper's "dimension-wise difference between two tasks", not between two single transitions, whose
  per-transition noise swamps the task signal;
- delta is normalised per dimension by the batch's within-task std of mu (our reading of "C, a
  normalization constant"), so Î reacts at the scale of the dimension's own noise: at initialisation raw
  deltas (0.01-0.1) sat far below Î's scale (~1) and Î never moved;
- delta carries the encoder's gradient. Detached (the first reading here, meant to stop the encoder inflating
  its differences to escape consistency), the encoder had no signal that could raise Î, consistency erased
  z_l and all task information moved into z_g. With the gradient, raising Î costs the prior above and needs
  a dimension that differs between tasks by more than its within-task noise.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def _inverse_softplus(value: float) -> float:
    return value + math.log(-math.expm1(-value))


class SoftInterventionIndicator(nn.Module):
    """Î(delta) = sigmoid((a + b |delta| + c delta^2) / C), elementwise, with learnable scalars a, b, c (Eq. 6).

    Args:
        temperature: C.
        init_offset: initial a; sigmoid(-2) = 0.12, so training starts with consistency mostly on.
        init_linear: initial b (> 0 when ``monotone``).
        init_quadratic: initial c (> 0 when ``monotone``).
        monotone: keep b, c >= 0 through softplus (see the module docstring); otherwise b, c are free.
    """

    def __init__(self, temperature: float = 1.0, init_offset: float = -2.0, init_linear: float = 1.0,
                 init_quadratic: float = 1.0, monotone: bool = True) -> None:
        super().__init__()
        if temperature <= 0:
            raise ValueError("the indicator temperature C must be positive")
        self.temperature = temperature
        self.monotone = monotone
        to_raw = _inverse_softplus if monotone else float
        self.offset = nn.Parameter(torch.tensor(float(init_offset)))
        self.raw_linear = nn.Parameter(torch.tensor(to_raw(init_linear)))
        self.raw_quadratic = nn.Parameter(torch.tensor(to_raw(init_quadratic)))

    @property
    def linear(self) -> Tensor:
        return F.softplus(self.raw_linear) if self.monotone else self.raw_linear

    @property
    def quadratic(self) -> Tensor:
        return F.softplus(self.raw_quadratic) if self.monotone else self.raw_quadratic

    def logits(self, delta: Tensor) -> Tensor:
        return (self.offset + self.linear * delta.abs() + self.quadratic * delta ** 2) / self.temperature

    def forward(self, delta: Tensor) -> Tensor:
        return torch.sigmoid(self.logits(delta))


def bernoulli_kl(probability: Tensor, prior: float) -> Tensor:
    """KL(Bernoulli(p) || Bernoulli(rho)) = p log(p / rho) + (1 - p) log((1 - p) / (1 - rho)), elementwise."""
    p = probability.clamp(1e-6, 1 - 1e-6)
    return p * (p.log() - math.log(prior)) + (1 - p) * ((1 - p).log() - math.log(1 - prior))


def indicator_prior_loss(indicator: Tensor, prior: float) -> Tensor:
    """L_prior = mean over pairs and gated dimensions of KL(Bernoulli(Î) || Bernoulli(rho)): the guard."""
    if not 0.0 < prior < 1.0:
        raise ValueError("the indicator prior rho must lie in (0, 1)")
    return bernoulli_kl(indicator, prior).mean()
