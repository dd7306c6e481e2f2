"""One contract every registered method passes (the d3rlpy ``algo_test.py`` pattern), plus the README's worked
example of adding a method, registered and run through the same contract."""

from __future__ import annotations

import dataclasses
import io
import math
from dataclasses import dataclass

import pytest
import torch
from torch import Tensor, nn

from benchmark.common.errors import ConfigError
from benchmark.learning.networks import mlp
from benchmark.learning.registry import (
    METHODS,
    MethodSpec,
    build_encoder,
    method,
    parse_method_config,
    register,
)
from benchmark.learning.task_encoder import (
    Objective,
    Phase,
    TaskCode,
    TaskEncoder,
    TransitionBatch,
    gaussian_nll,
    mean_aggregate,
    transition_dim,
)

OBS_DIM, ACTION_DIM, N_TASKS, N_TRANSITIONS = 3, 2, 4, 8
BUILTIN = ("catal", "catal-i", "catal-c", "catal-r", "catal-icr", "pearl", "focal", "corro", "csro")



def make_batch(seed: int = 0, n_tasks: int = N_TASKS, n_transitions: int = N_TRANSITIONS) -> TransitionBatch:
    """Rows 1 and 2 are the same task (FOCAL's positive pair); each task shifts rewards and dynamics."""
    g = torch.Generator().manual_seed(seed)
    task_index = torch.tensor([0, 1, 1, 2, 3, 4, 5, 6][:n_tasks])
    shift = task_index.float()[:, None, None]
    obs = torch.randn(n_tasks, n_transitions, OBS_DIM, generator=g)
    actions = torch.randn(n_tasks, n_transitions, ACTION_DIM, generator=g)
    rewards = shift - actions.pow(2).sum(-1, keepdim=True) * 0.1
    next_obs = obs + 0.1 * shift * actions.sum(-1, keepdim=True)
    return TransitionBatch(obs, actions, rewards, next_obs, task_index)


def tiny_config(name: str) -> object:
    """The registered config with every ``*hidden_sizes`` field shrunk to (16, 16), and few CVAE steps."""
    config = method(name).default_config()
    small = {f.name: (16, 16) for f in dataclasses.fields(config) if f.name.endswith("hidden_sizes")}
    return dataclasses.replace(config, **small)


def build(name: str, seed: int = 0) -> TaskEncoder:
    torch.manual_seed(seed)
    return build_encoder(name, OBS_DIM, ACTION_DIM, tiny_config(name))


def check_contract(name: str) -> None:
    """Everything a generic trainer relies on, for method ``name``."""
    encoder = build(name)
    batch = make_batch()

    # encode: shapes and finiteness
    for sample in (False, True):
        code = encoder.encode(batch, sample=sample)
        assert isinstance(code, TaskCode)
        latent = encoder.latent_dim
        assert code.mean.shape == code.std.shape == (N_TASKS, N_TRANSITIONS, latent)
        assert code.z.shape == code.z_std.shape == (N_TASKS, latent)
        assert all(torch.isfinite(t).all() for t in (code.mean, code.std, code.z, code.z_std))
        assert (code.std >= 0).all() and (code.z_std >= 0).all()
        assert encoder.policy_input(code.z).shape == (N_TASKS, encoder.policy_input_dim)
        assert encoder.policy_input_dim <= latent

    # objectives: disjoint parameter groups that, with the critic's, cover every parameter
    objectives = encoder.objectives()
    assert [o.name for o in objectives if o.name == "representation"] == ["representation"]
    groups = [set(map(id, o.parameters)) for o in objectives]
    assert all(groups), "every objective trains something"
    assert sum(len(g) for g in groups) == len(set().union(*groups)), "objectives share parameters"
    critic = set(map(id, encoder.critic_parameters()))
    assert set(map(id, encoder.parameters())) == set().union(*groups) | critic, "untrained parameters"
    assert encoder.trains_through_critic == bool(critic)
    for objective in objectives:
        losses = objective.loss(batch)
        assert losses and set(losses) <= set(objective.weights)
        for term, value in losses.items():
            assert value.dim() == 0 and torch.isfinite(value), (name, term)
        assert torch.isfinite(objective.total(losses))
    assert set(encoder.representation_loss(batch)) <= set(encoder.loss_weights)

    # the critic's gradient reaches exactly what critic_parameters names
    if encoder.trains_through_critic:
        fake_critic_loss = encoder.policy_input(encoder.encode(batch, sample=True).z).pow(2).sum()
        grads = torch.autograd.grad(fake_critic_loss, encoder.critic_parameters(), allow_unused=True)
        assert any(g is not None and g.abs().sum() > 0 for g in grads)

    # optimiser steps on a fixed batch: every objective's total falls
    torch.manual_seed(1)
    optimisers = [torch.optim.Adam(o.parameters, lr=1e-3) for o in objectives]
    history: dict[str, list[float]] = {o.name: [] for o in objectives}
    for _ in range(60):
        for objective, optimiser in zip(objectives, optimisers, strict=True):
            total = objective.total(objective.loss(batch))
            optimiser.zero_grad()
            total.backward()
            optimiser.step()
            history[objective.name].append(total.item())
    for objective_name, values in history.items():
        assert all(math.isfinite(v) for v in values), (name, objective_name)
        first, last = sum(values[:5]) / 5, sum(values[-5:]) / 5
        assert last < first, f"{name}: '{objective_name}' did not fall ({first:.4f} -> {last:.4f})"

    # save and reload: identical outputs
    buffer = io.BytesIO()
    torch.save(encoder.state_dict(), buffer)
    buffer.seek(0)
    reloaded = build(name, seed=123)
    reloaded.load_state_dict(torch.load(buffer))
    encoder.eval(), reloaded.eval()
    with torch.no_grad():
        a, b = encoder.encode(batch), reloaded.encode(batch)
        assert torch.equal(a.mean, b.mean) and torch.equal(a.z, b.z) and torch.equal(a.std, b.std)
        torch.manual_seed(7)
        losses_a = encoder.representation_loss(batch)
        torch.manual_seed(7)
        losses_b = reloaded.representation_loss(batch)
        assert {k: v.item() for k, v in losses_a.items()} == {k: v.item() for k, v in losses_b.items()}

    # same seed, same initialisation
    again = build(name)
    fresh = build(name)
    assert all(torch.equal(p, q) for p, q in zip(again.parameters(), fresh.parameters(), strict=True))


def test_every_builtin_method_is_registered() -> None:
    assert set(BUILTIN) <= set(METHODS)


LEARNED = [name for name, spec in METHODS.items() if not spec.reference]
"""The methods that learn a code (the reference policies are given theirs: tests/test_references.py)."""


@pytest.mark.parametrize("name", LEARNED)
def test_method_contract(name: str) -> None:
    check_contract(name)


@pytest.mark.parametrize("name", list(METHODS))
def test_default_config_parses_from_an_empty_mapping(name: str) -> None:
    assert parse_method_config(name, {}) == method(name).default_config()


def test_ablation_switches_cannot_be_overridden_under_the_ablation_name() -> None:
    assert parse_method_config("catal-i", {"lambda_cons": 2.0}).independence is False
    with pytest.raises(ConfigError, match="independence"):
        parse_method_config("catal-i", {"independence": True})
    with pytest.raises(ConfigError, match="unknown key"):
        parse_method_config("catal", {"lambda_indepp": 1.0})
    with pytest.raises(ConfigError, match="indicator_prior"):
        parse_method_config("catal", {"indicator_prior": 1.5})


def test_transition_batch_rejects_mismatched_shapes() -> None:
    batch = make_batch()
    with pytest.raises(ValueError, match="rewards"):
        TransitionBatch(batch.obs, batch.actions, batch.rewards[:, :, 0], batch.next_obs, batch.task_index)
    with pytest.raises(ValueError, match="task_index"):
        TransitionBatch(batch.obs, batch.actions, batch.rewards, batch.next_obs, batch.task_index.float())


# ---- the README's "Adding a method" example, verbatim ----------------------------------------------------


@dataclass(frozen=True)
class MeanDecoderConfig:
    """Hyper-parameters of the example method."""

    latent_dim: int = 4
    """Size of z."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Encoder and decoder widths."""
    learning_rate: float = 3e-4
    """Adam step size of the representation objective."""


class MeanDecoder(TaskEncoder):
    """Deterministic per-transition codes, z = their mean, trained to predict (s', r) from (s, a, z)."""

    def __init__(self, config: MeanDecoderConfig, obs_dim: int, action_dim: int) -> None:
        super().__init__(config, obs_dim, action_dim)
        self.latent_dim = config.latent_dim
        self.encoder = mlp(transition_dim(obs_dim, action_dim), config.hidden_sizes, config.latent_dim)
        self.decoder = mlp(obs_dim + action_dim + config.latent_dim, config.hidden_sizes, obs_dim + 1)

    def encode(self, context: TransitionBatch, sample: bool = False) -> TaskCode:
        codes = self.encoder(context.transitions())
        z = mean_aggregate(codes)
        return TaskCode(mean=codes, std=torch.zeros_like(codes), z=z, z_std=torch.zeros_like(z))

    @property
    def loss_weights(self) -> dict[str, float]:
        return {"recon": 1.0}

    def representation_loss(self, batch: TransitionBatch) -> dict[str, Tensor]:
        """``recon``: unit-variance Gaussian NLL of (s', r) given (s, a) and the row's task code."""
        z = self.encode(batch).z[:, None, :].expand(-1, batch.n_transitions, -1)
        prediction = self.decoder(torch.cat([batch.obs, batch.actions, z], dim=-1))
        target = torch.cat([batch.next_obs, batch.rewards], dim=-1)
        return {"recon": gaussian_nll(prediction, torch.ones_like(prediction), target)}


@pytest.fixture
def example_method() -> object:
    spec = register(MethodSpec("mean-decoder", "Mean decoder", MeanDecoderConfig, MeanDecoder,
                               description="README example"))
    yield spec
    del METHODS["mean-decoder"]


def test_readme_example_method_passes_the_contract(example_method: MethodSpec) -> None:
    check_contract("mean-decoder")
    encoder = build_encoder("mean-decoder", obs_dim=17, action_dim=6,
                            config=parse_method_config("mean-decoder", {"latent_dim": 8}))
    assert encoder.policy_input_dim == 8 and not encoder.trains_through_critic
    assert [o.phase for o in encoder.objectives()] == [Phase.ENCODER]


def test_registering_a_name_twice_is_refused(example_method: MethodSpec) -> None:
    with pytest.raises(ValueError, match="already registered"):
        register(example_method)


def test_objective_total_refuses_unweighted_terms() -> None:
    objective = Objective("x", Phase.ENCODER, (nn.Parameter(torch.zeros(1)),), lambda b: {}, {"a": 2.0}, 1e-3)
    assert objective.total({"a": torch.tensor(3.0)}).item() == 6.0
    with pytest.raises(KeyError, match="b"):
        objective.total({"b": torch.tensor(1.0)})
