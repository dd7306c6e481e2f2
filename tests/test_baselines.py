"""The baselines' losses against small hand-computed cases, and the structural facts of each method."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import baselines.csro as csro_module
import baselines.focal as focal_module
from baselines.corro import CORRO, CORROConfig, SelfAttentionAggregator, info_nce_loss
from baselines.csro import CSRO, CSROConfig, club_model_loss, club_upper_bound
from baselines.focal import distance_metric_loss
from baselines.pearl import OfflinePEARL, PEARLConfig, gaussian_kl_to_prior, product_of_gaussians
from benchmark.learning.task_encoder import Phase, TransitionBatch

OBS_DIM, ACTION_DIM = 3, 2



def _batch(n_tasks: int = 3, n_transitions: int = 5) -> TransitionBatch:
    g = torch.Generator().manual_seed(0)
    shape = (n_tasks, n_transitions)
    return TransitionBatch(torch.randn(*shape, OBS_DIM, generator=g), torch.randn(*shape, ACTION_DIM, generator=g),
                           torch.randn(*shape, 1, generator=g), torch.randn(*shape, OBS_DIM, generator=g),
                           torch.arange(n_tasks))


# ---- FOCAL -------------------------------------------------------------------------------------------


def test_focal_distance_metric_loss_hand_computed() -> None:
    z = torch.tensor([[0.0, 0.0], [1.0, 1.0], [0.0, 2.0]])
    tasks = torch.tensor([0, 0, 1])
    # pairs: (0,1) same task, D = 1; (0,2) different, D = 2; (1,2) different, D = 1
    positive = math.sqrt(1.0 + 1e-3) / (1 + 1e-3)
    negative = (1 / (2.0 + 0.1) + 1 / (1.0 + 0.1)) / (2 + 1e-3)
    assert distance_metric_loss(z, tasks).item() == pytest.approx(positive + negative, rel=1e-6)


def test_focal_loss_without_positive_pairs_is_the_repulsive_term_only() -> None:
    z = torch.tensor([[0.0], [1.0]])
    assert distance_metric_loss(z, torch.tensor([0, 1])).item() == pytest.approx(1 / 1.1 / (1 + 1e-3), rel=1e-6)


# ---- CSRO --------------------------------------------------------------------------------------------


def test_club_upper_bound_hand_computed() -> None:
    z = torch.tensor([[[1.0], [3.0]]])
    mean = torch.tensor([[[0.0], [1.0]]])
    variance = torch.tensor([[[1.0], [2.0]]])
    # positive = -mean(1/1, 4/2) = -1.5; negative = -mean over (i, j) of (z_j - mu_i)^2 / var_i
    #          = -mean(1, 9, 0, 2) = -3; club = positive - negative = 1.5
    assert club_upper_bound(z, mean, variance).item() == pytest.approx(1.5)


def test_club_closed_form_matches_the_reference_all_pairs_expansion() -> None:
    g = torch.Generator().manual_seed(3)
    z, mean = torch.randn(2, 6, 4, generator=g), torch.randn(2, 6, 4, generator=g)
    variance = torch.rand(2, 6, 4, generator=g) + 0.3
    # CSRO's own expression (sac.py): expand the means over j, repeat the codes over i
    t, b, _ = mean.shape
    mean_expand = mean[:, :, None, :].expand(-1, -1, b, -1).reshape(t, b * b, -1)
    var_expand = variance[:, :, None, :].expand(-1, -1, b, -1).reshape(t, b * b, -1)
    position = -((z - mean) ** 2 / variance).mean()
    negative = -((z.repeat(1, b, 1) - mean_expand) ** 2 / var_expand).mean()
    assert club_upper_bound(z, mean, variance).item() == pytest.approx((position - negative).item(), rel=1e-5)


def test_club_model_loss_hand_computed() -> None:
    z, mean, variance = torch.tensor([2.0]), torch.tensor([0.0]), torch.tensor([2.0])
    assert club_model_loss(z, mean, variance).item() == pytest.approx(4 / 4 + 0.5 * math.log(2.0))


def test_csro_reuses_focals_loss_and_trains_its_club_network_on_detached_codes() -> None:
    assert csro_module.distance_metric_loss is focal_module.distance_metric_loss
    torch.manual_seed(0)
    model = CSRO(dataclasses.replace(CSROConfig(), hidden_sizes=(16,), club_hidden_sizes=(16,)), OBS_DIM, ACTION_DIM)
    club, representation = model.objectives()
    assert (club.name, club.phase, representation.phase) == ("club_model", Phase.ENCODER, Phase.ENCODER)
    batch = _batch()
    club.total(club.loss(batch)).backward()
    assert all(p.grad is None for p in model.encoder.parameters()), "q_psi is trained on detached z"
    model.zero_grad(set_to_none=True)
    representation.total(representation.loss(batch)).backward()
    assert all(p.grad is None for p in model.club_model.parameters()), "the encoder step leaves q_psi alone"
    assert set(representation.weights) == {"metric", "club"}
    assert representation.weights["club"] == 25.0 and representation.weights["metric"] == 10.0


# ---- CORRO -------------------------------------------------------------------------------------------


def test_info_nce_hand_computed() -> None:
    query, key = torch.tensor([[1.0, 0.0]]), torch.tensor([[1.0, 0.0]])
    negatives = torch.tensor([[[0.0, 1.0], [-1.0, 0.0]]])
    # logits / tau = [1, 0, -1] / 0.5 = [2, 0, -2]; loss = -log softmax(...)[0]
    expected = -math.log(math.exp(2) / (math.exp(2) + 1 + math.exp(-2)))
    assert info_nce_loss(query, key, negatives, temperature=0.5).item() == pytest.approx(expected, rel=1e-6)


def _corro(**overrides: object) -> CORRO:
    torch.manual_seed(0)
    config = dataclasses.replace(CORROConfig(), hidden_sizes=(16,), generator_hidden_sizes=(16,), **overrides)
    return CORRO(config, OBS_DIM, ACTION_DIM)


@pytest.mark.parametrize("negatives", ["generative", "reward_randomize"])
def test_corro_negatives_keep_state_and_action_and_change_reward_and_next_state(negatives: str) -> None:
    model = _corro(negatives=negatives)
    batch = _batch()
    obs, actions = batch.obs[0], batch.actions[0]
    made = model.make_negatives(obs, actions, batch.rewards[0], batch.next_obs[0], batch)
    assert made.shape == (5, model.config.n_negatives, 2 * OBS_DIM + ACTION_DIM + 1)
    assert torch.equal(made[..., :OBS_DIM], obs[:, None].expand(-1, 16, -1))
    assert torch.equal(made[..., OBS_DIM:OBS_DIM + ACTION_DIM], actions[:, None].expand(-1, 16, -1))
    reward = made[..., OBS_DIM + ACTION_DIM]
    assert not torch.allclose(reward, batch.rewards[0].expand(-1, 16))
    next_obs = made[..., OBS_DIM + ACTION_DIM + 1:]
    if negatives == "reward_randomize":
        assert torch.equal(next_obs, batch.next_obs[0][:, None].expand(-1, 16, -1))
        assert (reward - batch.rewards[0]).std().item() == pytest.approx(0.5, rel=0.2)
    else:
        assert not torch.allclose(next_obs, batch.next_obs[0][:, None].expand(-1, 16, -1))


def test_corro_generator_is_pretrained_first_and_only_when_used() -> None:
    generative = _corro()
    phases = [(o.name, o.phase) for o in generative.objectives()]
    assert phases == [("generator", Phase.GENERATOR), ("representation", Phase.ENCODER)]
    assert generative.objectives()[0].steps == generative.config.generator_steps
    assert set(generative.objectives()[0].loss(_batch())) == {"cvae_next_obs", "cvae_reward", "cvae_kl"}
    assert [o.name for o in _corro(negatives="reward_randomize").objectives()] == ["representation"]
    assert _corro(negatives="reward_randomize").generator is None


def test_corro_aggregator_is_a_convex_combination_trained_by_the_critic() -> None:
    model = _corro()
    assert model.trains_through_critic
    assert {id(p) for p in model.critic_parameters()} == {id(p) for p in model.aggregator.parameters()}
    assert not {id(p) for p in model.representation_parameters()} & {id(p) for p in model.critic_parameters()}
    aggregator = SelfAttentionAggregator(2)
    with torch.no_grad():
        aggregator.score.weight.copy_(torch.tensor([[0.0, 0.0]]))
    codes = torch.tensor([[[1.0, 0.0], [0.0, 1.0]]])
    assert torch.allclose(aggregator(codes), torch.tensor([[0.5, 0.5]]))  # equal scores: the mean
    assert not _corro(aggregator="mean").trains_through_critic


def test_corro_codes_are_unit_norm() -> None:
    code = _corro().encode(_batch())
    assert torch.allclose(code.mean.norm(dim=-1), torch.ones(3, 5), atol=1e-5)


# ---- PEARL -------------------------------------------------------------------------------------------


def test_product_of_gaussians_hand_computed() -> None:
    means = torch.tensor([[[0.0], [2.0]]])
    stds = torch.tensor([[[1.0], [1.0]]])
    mean, std = product_of_gaussians(means, stds)
    assert mean.item() == pytest.approx(1.0) and std.item() == pytest.approx(math.sqrt(0.5))
    # a sharper factor dominates
    mean, _ = product_of_gaussians(torch.tensor([[[0.0], [2.0]]]), torch.tensor([[[0.1], [1.0]]]))
    assert mean.item() == pytest.approx(2.0 / 101.0, rel=1e-5)


def test_pearl_kl_hand_computed() -> None:
    kl = gaussian_kl_to_prior(torch.tensor([[1.0]]), torch.tensor([[math.sqrt(0.5)]]), prior_std=1.0)
    assert kl.item() == pytest.approx(0.5 * (0.5 + 1.0 - 1.0 - math.log(0.5)), rel=1e-6)
    two_tasks = gaussian_kl_to_prior(torch.ones(2, 1), torch.full((2, 1), math.sqrt(0.5)), prior_std=1.0)
    assert two_tasks.item() == pytest.approx(2 * kl.item(), rel=1e-6), "summed over tasks, as oyster"


def test_pearl_trains_through_the_critic_with_its_kl_in_meta_training() -> None:
    torch.manual_seed(0)
    model = OfflinePEARL(dataclasses.replace(PEARLConfig(), hidden_sizes=(16,)), OBS_DIM, ACTION_DIM)
    (objective,) = model.objectives()
    assert objective.phase == Phase.META_TRAINING and objective.weights == {"kl": 0.1 / 25}  # oyster's balance at reward scale 1 (decision 0021)
    assert {id(p) for p in model.critic_parameters()} == {id(p) for p in model.parameters()}
    batch = _batch()
    mean_code, sampled = model.encode(batch), model.encode(batch, sample=True)
    assert torch.equal(mean_code.z, model.encode(batch).z) and not torch.equal(mean_code.z, sampled.z)


@pytest.mark.parametrize("name, family, expected", [
    ("corro", "hopper-params", {"latent_dim": 40, "hidden_sizes": (128, 128), "generator_latent_dim": 64}),
    ("corro", "halfcheetah-vel", {"latent_dim": 5, "hidden_sizes": (64, 64), "generator_latent_dim": 5}),
    ("csro", "halfcheetah-vel", {"club_loss_weight": 10.0, "latent_dim": 20}),
    ("csro", "ant-dir", {"club_loss_weight": 50.0}),
    ("csro", "walker-params", {"club_loss_weight": 25.0, "latent_dim": 40}),
])
def test_reference_settings_per_family(name: str, family: str, expected: dict) -> None:
    from benchmark.learning.registry import parse_method_config
    config = parse_method_config(name, None, family=family)
    assert {key: getattr(config, key) for key in expected} == expected
    assert parse_method_config(name, {"latent_dim": 7}, family=family).latent_dim == 7, "params win"
    assert parse_method_config(name, None, family="dmc-cheetah-vel") == parse_method_config(name, None)


def test_csro_and_catal_draw_distinct_tasks_focal_repeats() -> None:
    from catal.method import CATAL
    assert not CSRO.meta_batch_with_replacement and not CATAL.meta_batch_with_replacement
    assert focal_module.FOCAL.meta_batch_with_replacement
