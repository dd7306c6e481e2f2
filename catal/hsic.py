"""The independence constraint: HSIC between every pair of latent dimensions (paper Eq. 2-3).

HSIC(z^i, z^j) = tr(K H L H) / (n - 1)^2 with K, L the Gram matrices of dimensions i and j and
H = I - 11^T / n. Because H is symmetric and idempotent, tr(K H L H) = <H K H, H L H>_F, so each dimension's
centred Gram matrix is built once and every pair costs one Frobenius inner product; all d^2 of them are one
matrix product of the flattened centred Grams. That is 10-35x faster than forming K H L H per pair
(as measured when it was written; docs/performance.md has current timings). Centring is done by subtracting row, column and grand means (O(n^2)), not with H
matmuls (O(n^3)).

Choices the paper leaves open (docs/protocol.md, "CATAL's fixed choices"): an RBF kernel
k(x, y) = exp(-(x - y)^2 / (2 sigma^2)) whose bandwidth sigma is the median pairwise distance of that
dimension in the batch (the median heuristic), and at most 256 samples (a random subset beyond that).
"""

from __future__ import annotations

import torch
from torch import Tensor

from benchmark.learning import noise

MIN_BANDWIDTH = 1e-4
"""Floor on the median-heuristic bandwidth: a dimension that has collapsed to a constant would otherwise give
sigma = 0 and a NaN kernel. Its centred Gram matrix is then ~0 and so is its HSIC with anything."""


def median_bandwidth(samples: Tensor, iterations: int = 20) -> Tensor:
    """Per-dimension median of |x_k - x_l| over the n (n - 1) / 2 pairs k < l, ``[n, d] -> [d]``, no gradient.

    The lower median (rank ceil(P / 2) of P pairs), found by bisection on the value: for sorted x, the number
    of pairs with x_l - x_k <= t is sum_k (searchsorted(x, x_k + t) - k - 1), O(d n log n) per step. Forming
    and selecting among all d n^2 / 2 distances costs ~10 ms at n = 256, d = 8 on one core, more than the
    whole HSIC. After 20 halvings the result is within range / 2^20 (about 1e-6 relative) above the exact
    median, far below anything a kernel bandwidth is sensitive to.

    The bandwidth is a statistic of the batch, not a path for the encoder's gradient (as is usual for the
    median heuristic): HSIC with the median heuristic is meant to be invariant to a dimension's scale.
    """
    with torch.no_grad():
        ordered = samples.t().sort(dim=1).values.contiguous()  # [d, n]
        d, n = ordered.shape
        rank = (n * (n - 1) // 2 + 1) // 2
        position = torch.arange(n, device=samples.device)
        low = torch.zeros(d, dtype=ordered.dtype, device=ordered.device)
        high = ordered[:, -1] - ordered[:, 0]
        for _ in range(iterations):
            middle = 0.5 * (low + high)
            above = torch.searchsorted(ordered, (ordered + middle[:, None]).contiguous(), right=True)
            enough = (above - position - 1).sum(dim=1) >= rank
            high = torch.where(enough, middle, high)
            low = torch.where(enough, low, middle)
        return high.clamp_min(MIN_BANDWIDTH)


def centred_rbf_grams(samples: Tensor, bandwidth: Tensor | None = None) -> Tensor:
    """H K_i H for every dimension i, ``[n, d] -> [d, n, n]``, with K_i[k, l] = exp(-(x_ki - x_li)^2 / 2 sigma_i^2).

    Centring subtracts row and column means and adds the grand mean; K is symmetric, so its row means are
    its column means and are computed once.
    """
    if bandwidth is None:
        bandwidth = median_bandwidth(samples)
    return _centred_grams(_scaled_differences(samples, bandwidth)[0])


def _scaled_differences(samples: Tensor, bandwidth: Tensor) -> tuple[Tensor, Tensor]:
    """Delta[i, k, l] = (x_ki - x_li) / (sqrt(2) sigma_i), so that K_i = exp(-Delta_i^2); and K."""
    scaled = (samples / (bandwidth * 2 ** 0.5)).t().contiguous()  # [d, n]; contiguous, or every [d, n, n]
    # result below inherits transposed strides and each elementwise pass runs several times slower
    differences = scaled[:, :, None] - scaled[:, None, :]
    return torch.exp(-differences ** 2), differences


def _centred_grams(grams: Tensor) -> Tensor:
    row_means = grams.mean(dim=2)  # [d, n]
    grand_means = row_means.mean(dim=1)  # [d]
    # One [d, n, n] pass: the correction r_k + r_l - m is built first (same values, fewer full-size passes).
    return grams - (row_means[:, :, None] + row_means[:, None, :] - grand_means[:, None, None])


class _HSICMatrix(torch.autograd.Function):
    """G[i, j] = <H K_i H, H K_j H>_F / (n - 1)^2 with a hand-written backward.

    Autograd through the centring and the kernel would keep and revisit five [d, n, n] intermediates; the
    backward below needs three and no centring at all: dL/d(H K_i H) = sum_j (A_ij + A_ji) H K_j H / (n - 1)^2
    (A = dL/dG) is a combination of centred matrices, hence already centred, and the adjoint of centring is
    centring, so dL/dK_i equals it. Then dK/dDelta = -2 Delta K, and because dL/dK is symmetric and Delta
    antisymmetric, dL/dx_ki = 2 sum_l (dL/dDelta)[i, k, l] / (sqrt(2) sigma_i). `tests/test_catal.py` checks
    it with ``torch.autograd.gradcheck``.
    """

    # Written in the functorch style (forward without ctx, then setup_context), so that vmap can batch it
    # (stacked seeds, `benchmark.learning.stacked_seeds`): the intermediates the backward needs are extra outputs.
    generate_vmap_rule = True

    @staticmethod
    def forward(samples: Tensor, bandwidth: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        n = samples.shape[0]
        grams, differences = _scaled_differences(samples, bandwidth)
        centred = _centred_grams(grams)
        flat = centred.flatten(start_dim=1)
        return flat @ flat.t() / (n - 1) ** 2, grams, differences, centred

    @staticmethod
    def setup_context(ctx: torch.autograd.function.FunctionCtx, inputs: tuple[Tensor, Tensor],
                      output: tuple[Tensor, Tensor, Tensor, Tensor]) -> None:
        _matrix, grams, differences, centred = output
        ctx.mark_non_differentiable(grams, differences, centred)
        ctx.save_for_backward(grams, differences, centred, inputs[1])

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, grad_matrix: Tensor, *_intermediates: Tensor
                 ) -> tuple[Tensor, None]:
        grams, differences, centred, bandwidth = ctx.saved_tensors
        d, n, _ = grams.shape
        weights = (grad_matrix + grad_matrix.t()) / (n - 1) ** 2
        grad_grams = (weights @ centred.flatten(start_dim=1)).view(d, n, n)
        grad_differences = grad_grams.mul_(grams).mul_(differences)  # times -2, folded into the line below
        grad_scaled = -4.0 * grad_differences.sum(dim=2)  # [d, n]
        return (grad_scaled / (bandwidth[:, None] * 2 ** 0.5)).t(), None


def hsic_matrix(samples: Tensor, bandwidth: Tensor | None = None) -> Tensor:
    """All pairwise HSIC values, ``[n, d] -> [d, d]``: entry (i, j) = <H K_i H, H K_j H>_F / (n - 1)^2 (Eq. 2).

    Symmetric; the diagonal is each dimension's HSIC with itself. Differentiable in ``samples`` (not in the
    bandwidth, which is a batch statistic).
    """
    if bandwidth is None:
        bandwidth = median_bandwidth(samples)
    return _HSICMatrix.apply(samples, bandwidth.detach())[0]


def independence_loss(samples: Tensor, max_samples: int = 256) -> Tensor:
    """L_indep = 1 / (d (d - 1)) * sum_{i != j} HSIC(z^i, z^j) (Eq. 3), on a batch of latent samples ``[n, d]``.

    With more than ``max_samples`` rows a random subset (global torch RNG) is used: the cost is O(d n^2) in
    time and memory, and our measurements put n = 256 at a few ms and n = 1024 at ~1 s per backward pass.
    """
    if samples.dim() != 2:
        raise ValueError(f"samples must be [n, d], got shape {tuple(samples.shape)}")
    n, d = samples.shape
    if d < 2:
        raise ValueError("the independence loss needs at least two latent dimensions")
    if n > max_samples:
        samples = samples[noise.randperm(n, device=samples.device)[:max_samples]]
    matrix = hsic_matrix(samples)
    off_diagonal = matrix.sum() - matrix.diagonal().sum()
    return off_diagonal / (d * (d - 1))
