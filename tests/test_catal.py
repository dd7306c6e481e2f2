"""CATAL's pieces against independent computations, the guard on Î, and the ablation switches."""

from __future__ import annotations

import dataclasses

import pytest
import torch

import catal.method as catal_method
from benchmark.learning.registry import build_encoder, method
from benchmark.learning.task_encoder import TransitionBatch
from catal.hsic import hsic_matrix, independence_loss, median_bandwidth
from catal.intervention import SoftInterventionIndicator, bernoulli_kl, indicator_prior_loss
from catal.losses import consistency_loss, remap
from catal.method import CATAL, CATALConfig, LatentSplit, distinct_row_partners, pair_partners

OBS_DIM, ACTION_DIM = 3, 2



def naive_hsic(x: torch.Tensor, y: torch.Tensor, sigma_x: float, sigma_y: float) -> torch.Tensor:
    """Eq. 2 as written: tr(K H L H) / (n - 1)^2 with explicit H and RBF Grams, one pair at a time."""
    n = x.shape[0]
    k = torch.exp(-(x[:, None] - x[None, :]) ** 2 / (2 * sigma_x ** 2))
    gram_y = torch.exp(-(y[:, None] - y[None, :]) ** 2 / (2 * sigma_y ** 2))
    h = torch.eye(n, dtype=x.dtype) - torch.ones(n, n, dtype=x.dtype) / n
    return torch.trace(k @ h @ gram_y @ h) / (n - 1) ** 2


def test_hsic_equals_a_straightforward_eq2_computation() -> None:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(60, 4, generator=g, dtype=torch.float64)
    x[:, 1] = x[:, 0] ** 2 + 0.1 * x[:, 1]
    sigma = median_bandwidth(x)
    matrix = hsic_matrix(x, sigma)
    for i in range(4):
        for j in range(4):
            expected = naive_hsic(x[:, i], x[:, j], sigma[i].item(), sigma[j].item())
            assert torch.allclose(matrix[i, j], expected, rtol=1e-9, atol=1e-12)
    pairs = [naive_hsic(x[:, i], x[:, j], sigma[i].item(), sigma[j].item()) for i in range(4) for j in range(4)
             if i != j]
    assert torch.allclose(independence_loss(x), torch.stack(pairs).mean(), rtol=1e-9)


@pytest.mark.parametrize("n", [2, 3, 10, 11, 257])
def test_median_bandwidth_is_the_median_pairwise_distance(n: int) -> None:
    x = torch.randn(n, 3, generator=torch.Generator().manual_seed(n))
    rows, cols = torch.triu_indices(n, n, offset=1)
    expected = (x[rows] - x[cols]).abs().median(dim=0).values
    assert torch.allclose(median_bandwidth(x), expected, rtol=1e-5)


def test_hsic_is_near_zero_for_independent_and_clearly_positive_for_dependent_dimensions() -> None:
    g = torch.Generator().manual_seed(1)
    independent = torch.randn(256, 2, generator=g)
    base = torch.randn(256, 1, generator=g)
    dependent = torch.cat([base, base ** 2 + 0.05 * torch.randn(256, 1, generator=g)], dim=1)  # uncorrelated
    low, high = independence_loss(independent).item(), independence_loss(dependent).item()
    assert low < 2e-3
    assert high > 10 * low and high > 0.01


def test_hsic_is_symmetric_and_invariant_to_sample_order() -> None:
    g = torch.Generator().manual_seed(2)
    x = torch.randn(100, 5, generator=g, dtype=torch.float64)
    x[:, 2] += x[:, 0]
    matrix = hsic_matrix(x)
    assert torch.allclose(matrix, matrix.t())
    shuffled = x[torch.randperm(100, generator=g)]
    assert torch.allclose(hsic_matrix(shuffled), matrix, rtol=1e-10)
    assert torch.allclose(independence_loss(shuffled), independence_loss(x), rtol=1e-10)


def test_hsic_hand_written_backward_passes_gradcheck() -> None:
    x = torch.randn(12, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(4)).requires_grad_()
    bandwidth = median_bandwidth(x)
    assert torch.autograd.gradcheck(lambda samples: hsic_matrix(samples, bandwidth), (x,))


def test_hsic_subsamples_beyond_max_samples_and_keeps_gradient() -> None:
    x = torch.randn(600, 3, requires_grad=True)
    loss = independence_loss(x, max_samples=256)
    loss.backward()
    assert torch.isfinite(loss) and (x.grad.abs().sum(dim=1) > 0).sum() == 256


def test_remapping_gives_the_pair_mean_at_zero_and_z_itself_at_one() -> None:
    z1, z2 = torch.randn(5, 8), torch.randn(5, 8)
    assert torch.allclose(remap(z1, z2, torch.zeros(5, 8)), (z1 + z2) / 2)
    assert torch.equal(remap(z1, z2, torch.ones(5, 8)), z1)


def test_consistency_loss_hand_computed() -> None:
    z1 = torch.tensor([[0.0, 1.0, 2.0, 3.0]])
    z2 = torch.tensor([[1.0, 1.0, 0.0, 0.0]])
    indicator = torch.tensor([[0.0, 0.5, 0.5, 1.0]])
    # (1 - I)(z1 - z2)^2 = [1, 0, 2, 0]; mean over all 4 dimensions
    assert consistency_loss(z1, z2, indicator).item() == pytest.approx(0.75)


def test_split_fixes_the_indicator_on_shared_and_global_dimensions() -> None:
    split = LatentSplit(2, 4, 2)
    local = torch.full((3, 4), 0.3)
    full = split.full_indicator(local)
    assert full.shape == (3, 8)
    assert (full[:, :2] == 0).all() and (full[:, 2:6] == 0.3).all() and (full[:, 6:] == 1).all()


def test_soft_indicator_formula_and_monotone_guard() -> None:
    indicator = SoftInterventionIndicator(temperature=2.0, init_offset=-1.0, init_linear=0.5, init_quadratic=0.25)
    delta = torch.tensor([-2.0, 0.0, 1.0])
    expected = torch.sigmoid((-1.0 + 0.5 * delta.abs() + 0.25 * delta ** 2) / 2.0)
    assert torch.allclose(indicator(delta), expected)
    with torch.no_grad():
        indicator.raw_linear.fill_(-50.0), indicator.raw_quadratic.fill_(-50.0)
    values = indicator(torch.linspace(0, 5, 20))
    assert (values[1:] >= values[:-1]).all(), "b, c >= 0 keeps Î non-decreasing in |delta|"


def test_bernoulli_prior_is_zero_at_rho_and_large_near_one() -> None:
    assert bernoulli_kl(torch.tensor(0.1), 0.1).item() == pytest.approx(0.0, abs=1e-6)
    assert indicator_prior_loss(torch.full((10,), 0.999), 0.1) > 2.0
    with pytest.raises(ValueError):
        indicator_prior_loss(torch.zeros(1), 1.0)


def _train_indicator_on_two_tasks(prior_weight: float, steps: int = 300) -> tuple[torch.Tensor, torch.Tensor]:
    """Pairs of latent means from two tasks that differ in ONE factor, encoded on z_l dimension 0; the other
    z_l dimensions carry only per-transition noise. Train a, b, c on CATAL's consistency loss plus the guard
    (the defaults of CATALConfig), and return Î on cross-task and same-task pairs."""
    torch.manual_seed(0)
    config = CATALConfig()
    split = LatentSplit(config.shared_dim, config.local_dim, config.global_dim)
    pairs = 512
    cross = torch.arange(pairs) < pairs // 2
    mean1 = 0.1 * torch.randn(pairs, split.latent_dim)
    mean2 = 0.1 * torch.randn(pairs, split.latent_dim)
    mean2[cross, split.shared_dim] += 1.5  # the one changed factor, on the first z_l dimension
    indicator = SoftInterventionIndicator(config.indicator_temperature, config.indicator_init_offset,
                                          config.indicator_init_linear, config.indicator_init_quadratic)
    optimiser = torch.optim.Adam(indicator.parameters(), lr=0.05)
    for _ in range(steps):
        local = indicator((mean1 - mean2)[:, split.local])
        loss = config.lambda_cons * consistency_loss(mean1, mean2, split.full_indicator(local))
        loss = loss + prior_weight * indicator_prior_loss(local, config.indicator_prior)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    with torch.no_grad():
        local = indicator((mean1 - mean2)[:, split.local])
    return local[cross], local[~cross]


def test_soft_indicator_rises_on_the_changed_dimension_only() -> None:
    cross, same = _train_indicator_on_two_tasks(CATALConfig().lambda_indicator_prior)
    assert cross[:, 0].mean() > 0.8, "Î rises on the dimension whose factor changed"
    assert cross[:, 1:].mean() < 0.2 and same.mean() < 0.2, "and stays low where nothing changed"


def test_without_the_guard_the_indicator_collapses_to_one() -> None:
    cross, same = _train_indicator_on_two_tasks(prior_weight=0.0)
    assert torch.cat([cross, same]).mean() > 0.9, "the degenerate optimum the guard exists for"


def test_pair_partners_never_pair_a_transition_with_itself() -> None:
    values = torch.arange(12.0).reshape(3, 4, 1)
    partners = pair_partners(values, torch.tensor([0, 2, 1]))
    assert (partners != values).all()
    assert torch.equal(partners[0, :, 0], torch.tensor([3.0, 0.0, 1.0, 2.0]))


def _batch() -> TransitionBatch:
    g = torch.Generator().manual_seed(0)
    shape = (4, 8)
    return TransitionBatch(torch.randn(*shape, OBS_DIM, generator=g), torch.randn(*shape, ACTION_DIM, generator=g),
                           torch.randn(*shape, 1, generator=g), torch.randn(*shape, OBS_DIM, generator=g),
                           torch.tensor([0, 1, 2, 3]))


def _build(name: str, **overrides: object) -> CATAL:
    torch.manual_seed(0)
    config = dataclasses.replace(method(name).default_config(), hidden_sizes=(16,), decoder_hidden_sizes=(16,),
                                 **overrides)
    return build_encoder(name, OBS_DIM, ACTION_DIM, config)  # type: ignore[return-value]


@pytest.mark.parametrize("name", ["catal", "catal-i", "catal-c", "catal-r"])
def test_policy_drops_z_s_where_a_term_makes_it_shared(name: str) -> None:
    model = _build(name)
    z = torch.arange(8.0).expand(2, 8)
    assert model.policy_input_dim == 6
    assert torch.equal(model.policy_input(z), z[:, 2:])


def test_catal_icr_policy_sees_all_of_z() -> None:
    """Without consistency and remapping nothing makes z_s shared: it is three more free dimensions."""
    model = _build("catal-icr")
    z = torch.arange(8.0).expand(2, 8)
    assert model.policy_input_dim == 8 and torch.equal(model.policy_input(z), z)


def test_full_catal_has_every_term() -> None:
    assert set(_build("catal").representation_loss(_batch())) == {"indep", "cons", "recon", "indicator_prior",
                                                                  "kl"}


def test_rows_are_paired_with_other_rows_only() -> None:
    torch.manual_seed(0)
    for n_rows in (2, 3, 16):
        partners = distinct_row_partners(n_rows, torch.device("cpu"))
        assert sorted(partners.tolist()) == list(range(n_rows)), "a permutation"
        assert (partners != torch.arange(n_rows)).all(), "without fixed points"


def test_indicator_delta_is_between_task_means_in_units_of_within_task_noise() -> None:
    model = _build("catal")
    means = torch.zeros(2, 50, model.latent_dim)
    means[..., model.split.local] = 0.01 * torch.randn(2, 50, model.split.local_dim)
    means[1, :, model.split.shared_dim] += 0.2  # 20 within-task stds apart on the first z_l dimension
    indicator = model.soft_indicator(means, torch.tensor([1, 0]))
    assert indicator.shape == (2, 1, model.split.local_dim)
    assert (indicator[:, 0, 0] > 0.99).all() and (indicator[:, 0, 1:] < 0.3).all()
    assert model.pair_indicator(_batch(), torch.tensor([1, 2, 3, 0])).shape == (4, model.split.local_dim)


def test_delta_carries_the_encoder_gradient_unless_switched_off() -> None:
    for gradient in (True, False):
        model = _build("catal", indicator_gradient=gradient)
        mean, _ = model.encoder(_batch().transitions())
        model.soft_indicator(mean, torch.tensor([1, 2, 3, 0])).sum().backward()
        reached = any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.encoder.parameters())
        assert reached == gradient


@pytest.mark.parametrize("name, absent", [("catal-i", {"indep"}), ("catal-c", {"cons"}), ("catal-r", set()),
                                          ("catal-icr", {"indep", "cons", "indicator_prior"})])
def test_ablation_switches_remove_their_terms(name: str, absent: set[str], monkeypatch: pytest.MonkeyPatch) -> None:
    model = _build(name)
    config = model.config
    forbidden = {"independence_loss": not config.independence, "consistency_loss": not config.consistency,
                 "remap": not config.remapping}
    for function, is_off in forbidden.items():
        if is_off:  # a switched-off term is never computed, so it can carry no gradient
            monkeypatch.setattr(catal_method, function,
                                lambda *a, f=function, **k: pytest.fail(f"{name} computed {f}"))
    losses = model.representation_loss(_batch())
    assert not absent & set(losses) and not absent & set(model.loss_weights)
    model.total_loss(losses).backward()
    indicator_grads = [p.grad for p in model.indicator.parameters()]
    if name == "catal-icr":
        assert all(g is None for g in indicator_grads), "without consistency and remapping Î is unused"
    else:
        assert all(g is not None for g in indicator_grads)


def test_without_remapping_the_decoder_sees_z1(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[torch.Tensor] = []
    original = catal_method.reconstruction_loss
    monkeypatch.setattr(catal_method, "reconstruction_loss", lambda *a: seen.append(a[-1]) or original(*a))
    monkeypatch.setattr(catal_method, "reparameterised_sample", lambda mean, std: mean)  # z1 = mu, noise-free
    batch = _batch()
    for name in ("catal-r", "catal"):
        model = _build(name)
        model.representation_loss(batch)
        mean, _ = model.encoder(batch.transitions())
        assert torch.equal(seen[-1], mean) == (name == "catal-r")


def test_the_prior_term_is_present_at_the_default_and_absent_at_weight_zero() -> None:
    assert "kl" not in _build("catal", lambda_kl=0.0).representation_loss(_batch())
    losses = _build("catal").representation_loss(_batch())
    assert "kl" in losses and losses["kl"] > 0


def test_config_rejects_impossible_splits() -> None:
    with pytest.raises(ValueError, match="at least two"):
        CATALConfig(shared_dim=1, local_dim=0, global_dim=0)
    with pytest.raises(ValueError, match="policy"):
        CATALConfig(shared_dim=3, local_dim=0, global_dim=0)


@pytest.mark.parametrize("consistency_on", ["sample", "mean", "task"])
@pytest.mark.parametrize("remap_on", ["sample", "task"])
def test_every_reading_of_consistency_and_remapping_gives_finite_losses(consistency_on: str, remap_on: str) -> None:
    """The readings measured in docs/protocol.md ("CATAL's readings") all run; only ``sample`` is the default."""
    config = dataclasses.replace(CATALConfig(hidden_sizes=(16,), decoder_hidden_sizes=(16,)),
                                 consistency_on=consistency_on, remap_on=remap_on,
                                 indicator_scale="between_task" if consistency_on == "task" else "within_task")
    torch.manual_seed(0)
    encoder = CATAL(config, OBS_DIM, ACTION_DIM)
    g = torch.Generator().manual_seed(0)
    batch = TransitionBatch(torch.randn(4, 8, OBS_DIM, generator=g), torch.rand(4, 8, ACTION_DIM, generator=g),
                            torch.randn(4, 8, 1, generator=g), torch.randn(4, 8, OBS_DIM, generator=g),
                            torch.arange(4))
    losses = encoder.representation_loss(batch)
    assert set(losses) == {"indep", "cons", "recon", "indicator_prior", "kl"}
    assert all(torch.isfinite(v) for v in losses.values())
    sum(losses.values()).backward()
    assert encoder.indicator.offset.grad is not None
