"""CATAL's consistency constraint and remapped reconstruction (paper Eq. 4, 7, 8, 9), on pairs of transitions.

Both act on a pair (z1, z2) of latent samples of two transitions, possibly from different tasks, and a
per-dimension indicator I in [0, 1]^d. The z_s / z_l / z_g split ("practical improvements") is expressed
entirely through I (see `catal.method.LatentSplit.full_indicator`): I = 0 on z_s (always consistent and
always remapped to the pair's mean), I = Î on z_l (gated), I = 1 on z_g (unconstrained: no consistency and
no remapping). Each term is therefore the paper's formula with a fixed part of Î.
"""

from __future__ import annotations

from torch import Tensor


def consistency_loss(z1: Tensor, z2: Tensor, indicator: Tensor) -> Tensor:
    """L_cons = E[ 1/d sum_i (1 - I_i) (z1_i - z2_i)^2 ] (Eq. 7), the mean over pairs and all d dimensions.

    Dimensions with I = 1 (z_g) contribute 0 but still count in 1/d, as in Eq. 7's average over all d.
    """
    return ((1.0 - indicator) * (z1 - z2) ** 2).mean()


def remap(z1: Tensor, z2: Tensor, indicator: Tensor) -> Tensor:
    """z~1 = I * z1 + (1 - I) * (z1 + z2) / 2 (Eq. 8): dimensions judged unchanged are replaced by the pair's mean."""
    return indicator * z1 + (1.0 - indicator) * 0.5 * (z1 + z2)
