"""SAC and the lock-step collection loop: shapes, determinism, batched = separate, bootstrapping, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from benchmark.common.errors import ConfigError
from benchmark.data.config import SACConfig
from benchmark.data.sac import BatchedSAC, critic_target
from benchmark.data.sac_training import DATASET_KEYS, train_sac
from benchmark.tasks.families import HORIZON, get_family
from benchmark.tasks.manifest import make_task

SMALL = SACConfig(hidden_sizes=(64, 64), batch_size=64)
OBS, ACT = 17, 6


@pytest.fixture(autouse=True)
def one_thread():
    # Results depend on the thread count (docs/performance.md); everything here is specified for one.
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def task(family: str = "halfcheetah-vel", index: int = 0, **factors: float):
    return make_task(family, "train", index, {**get_family(family).defaults(), **factors})


def random_batch(k: int, b: int, seed: int = 0, obs_dim: int = OBS, act_dim: int = ACT) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(k, b, obs_dim, generator=g), torch.rand(k, b, act_dim, generator=g) * 2 - 1,
            torch.randn(k, b, generator=g), torch.randn(k, b, obs_dim, generator=g),
            (torch.rand(k, b, generator=g) < 0.1).float())


def agent_slice(agent: BatchedSAC, k: int) -> dict[str, torch.Tensor]:
    """Agent k's parameters, in the layout of a K = 1 agent."""
    n = agent.n_agents
    out = {f"actor.{name}": p[k:k + 1] for name, p in agent.actor.named_parameters()}
    for name, p in agent.critic.named_parameters():
        out[f"critic.{name}"] = torch.cat([p[k:k + 1], p[n + k:n + k + 1]])
    for name, p in agent.critic_target.named_parameters():
        out[f"target.{name}"] = torch.cat([p[k:k + 1], p[n + k:n + k + 1]])
    out["log_alpha"] = agent.log_alpha[k:k + 1]
    return out


def test_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="sac.batch_size"):
        SACConfig(batch_size=0)
    with pytest.raises(ConfigError, match="sac.gamma"):
        SACConfig(gamma=1.0)


def test_act_shapes_range_and_seeded_noise():
    agent = BatchedSAC(OBS, ACT, [1, 2, 3], SMALL)
    assert agent.n_agents == 3
    obs = np.random.default_rng(0).normal(size=(3, OBS)).astype(np.float32)
    action = agent.act(obs, deterministic=False)
    assert action.shape == (3, ACT) and action.dtype == np.float32
    assert np.all(np.abs(action) <= 1.0)
    np.testing.assert_array_equal(agent.act(obs, deterministic=True), agent.act(obs, deterministic=True))
    assert not np.array_equal(agent.act(obs, deterministic=False), agent.act(obs, deterministic=False))
    # The noise is the agent's own stream: a fresh agent with the same seeds samples the same actions.
    np.testing.assert_array_equal(BatchedSAC(OBS, ACT, [1, 2, 3], SMALL).act(obs, deterministic=False), action)


def test_update_returns_finite_floats():
    agent = BatchedSAC(OBS, ACT, [0, 1], SMALL)
    info = agent.update(*random_batch(2, 32))
    assert set(info) == {"critic_loss", "actor_loss", "temperature_loss", "alpha", "entropy", "q"}
    assert all(isinstance(v, float) and np.isfinite(v) for v in info.values())


def test_batched_initial_weights_equal_separate_agents():
    seeds = [11, 12, 13]
    batched = BatchedSAC(OBS, ACT, seeds, SMALL)
    for k, seed in enumerate(seeds):
        single = agent_slice(BatchedSAC(OBS, ACT, [seed], SMALL), 0)
        for name, value in agent_slice(batched, k).items():
            assert torch.equal(value, single[name]), f"agent {k}: {name} differs from a K=1 agent's"


def test_one_batched_update_equals_separate_updates():
    seeds, b = [3, 4, 5], 48
    batch = random_batch(len(seeds), b, seed=1)
    batched = BatchedSAC(OBS, ACT, seeds, SMALL)
    separate = [BatchedSAC(OBS, ACT, [s], SMALL) for s in seeds]
    for _ in range(3):
        info = batched.update(*batch)
        infos = [agent.update(*(x[k:k + 1] for x in batch)) for k, agent in enumerate(separate)]
    # Batched and single matrix products may round the last bits differently; 3 Adam steps of 3e-4 keep the
    # difference far below one step's size.
    for k, agent in enumerate(separate):
        single = agent_slice(agent, 0)
        for name, value in agent_slice(batched, k).items():
            torch.testing.assert_close(value, single[name], rtol=1e-5, atol=1e-6, msg=f"agent {k}: {name}")
    for name in info:
        assert info[name] == pytest.approx(np.mean([i[name] for i in infos]), rel=1e-4, abs=1e-6)


def test_state_dict_round_trip_continues_identically():
    batch = random_batch(2, 32)
    agent = BatchedSAC(OBS, ACT, [7, 8], SMALL)
    agent.update(*batch)
    state = agent.state_dict()
    restored = BatchedSAC(OBS, ACT, [7, 8], SMALL)
    restored.load_state_dict(state)
    assert agent.update(*batch) == restored.update(*batch)
    for (name, a), b in zip(agent.actor.named_parameters(), restored.actor.parameters()):
        assert torch.equal(a, b), name


def test_critic_target_bootstraps_through_truncation_not_termination():
    # The formula alone: termination zeroes the bootstrap, anything else keeps it.
    target = critic_target(rewards=torch.tensor([[1.0, 1.0]]), terminated=torch.tensor([[1.0, 0.0]]),
                           next_q=torch.tensor([[[5.0, 5.0]], [[4.0, 4.0]]]), next_log_prob=torch.tensor([[-1.0, -1.0]]),
                           alpha=torch.tensor([0.5]), gamma=0.9)
    assert target.tolist() == [[1.0, pytest.approx(1.0 + 0.9 * (4.0 + 0.5))]]
    # Through the agent: a terminated row's target is its reward; a non-terminated row's is not.
    agent = BatchedSAC(OBS, ACT, [0], SMALL)
    next_obs = torch.randn(1, 2, OBS)
    y = agent.critic_target_values(torch.tensor([[2.0, 2.0]]), next_obs, torch.tensor([[1.0, 0.0]]),
                                   torch.zeros(1, 2, ACT))
    assert y[0, 0].item() == 2.0 and y[0, 1].item() != 2.0


def test_replay_batches_carry_termination_not_truncation(monkeypatch):
    # Hopper with v5's healthy termination (the family itself never terminates: docs/protocol.md) terminates
    # often under random actions; a short horizon-bound run also truncates. Every sampled row is matched back
    # to the dataset to check that the batch's `terminated` is the stored termination flag.
    import dataclasses

    from benchmark.tasks import families

    hopper = families.FAMILIES["hopper-params"]
    monkeypatch.setitem(families.FAMILIES, "hopper-params",
                        dataclasses.replace(hopper, env_kwargs={**hopper.env_kwargs, "terminate_when_unhealthy": True}))
    captured = []
    original = BatchedSAC.update

    def capture(self, *batch):
        captured.append([x.clone() for x in batch])
        return original(self, *batch)

    monkeypatch.setattr(BatchedSAC, "update", capture)
    data = train_sac([task("hopper-params")], SMALL, total_steps=260, warmup_steps=250, seeds=[0])[0]
    assert data["terminated"].any()
    rows = {data["obs"][i].tobytes() + data["actions"][i].tobytes(): i for i in range(len(data["obs"]))}
    for obs, actions, rewards, next_obs, terminated in captured:
        index = np.array([rows[o.numpy().tobytes() + a.numpy().tobytes()] for o, a in zip(obs[0], actions[0])])
        np.testing.assert_array_equal(terminated[0].numpy(), data["terminated"][index].astype(np.float32))
        np.testing.assert_array_equal(rewards[0].numpy(), data["rewards"][index])
        np.testing.assert_array_equal(next_obs[0].numpy(), data["next_obs"][index])


def test_train_sac_outputs_and_episode_bookkeeping():
    calls = []
    total = 450
    datasets = train_sac([task(index=0), task(index=1, velocity=2.0)], SMALL, total_steps=total,
                         warmup_steps=300, seeds=[0, 1], on_step=calls.append)
    assert calls[-1] == total and calls == sorted(calls)
    assert len(datasets) == 2
    for data in datasets:
        assert tuple(data) == DATASET_KEYS
        dtypes = {"obs": np.float32, "actions": np.float32, "rewards": np.float32, "next_obs": np.float32,
                  "terminated": np.bool_, "truncated": np.bool_, "episode": np.int32}
        for key, dtype in dtypes.items():
            assert data[key].dtype == dtype, key
            assert data[key].shape[0] == total, key
        assert data["obs"].shape == (total, OBS) and data["actions"].shape == (total, ACT)
        assert np.all(np.abs(data["actions"]) <= 1.0)
        # HalfCheetah never terminates: episodes 0 and 1 are truncated at the horizon, episode 2 is incomplete.
        np.testing.assert_array_equal(data["episode"], np.arange(total) // HORIZON)
        assert not data["terminated"].any()
        assert np.flatnonzero(data["truncated"]).tolist() == [HORIZON - 1, 2 * HORIZON - 1]
        # Consecutive rows of an episode chain up: next_obs of one step is obs of the next.
        same = data["episode"][1:] == data["episode"][:-1]
        np.testing.assert_array_equal(data["next_obs"][:-1][same], data["obs"][1:][same])
    assert not np.array_equal(datasets[0]["obs"], datasets[1]["obs"])


def test_train_sac_is_deterministic():
    def run():
        return train_sac([task(index=0), task("halfcheetah-vel", 1, mass=1.2)], SMALL, total_steps=260,
                         warmup_steps=200, seeds=[5, 6])

    first, second = run(), run()
    for a, b in zip(first, second):
        for key in DATASET_KEYS:
            assert a[key].tobytes() == b[key].tobytes(), key


def test_critic_and_actor_losses_fall_on_a_fixed_batch():
    # If a gradient had the wrong sign or missed a parameter, these would not fall.
    torch.manual_seed(0)
    obs, actions, _, next_obs, _ = random_batch(2, 128, seed=3)
    rewards = actions.sum(-1) - obs[..., 0]  # a learnable reward function of (s, a)
    terminated = torch.ones(2, 128)  # no bootstrap: the regression target stays fixed
    agent = BatchedSAC(OBS, ACT, [0, 1], SMALL)
    probe = obs[:, 0].numpy()
    first_action = agent.act(probe, deterministic=True).mean()
    first = agent.update(obs, actions, rewards, next_obs, terminated)
    for _ in range(200):
        last = agent.update(obs, actions, rewards, next_obs, terminated)
    assert last["critic_loss"] < 0.2 * first["critic_loss"], (first, last)
    # The reward grows with every action component, so the actor must move its mean action towards +1.
    assert agent.act(probe, deterministic=True).mean() > first_action + 0.15


def episode_returns(data: dict[str, np.ndarray]) -> np.ndarray:
    """Returns of the complete episodes, in order."""
    done = data["terminated"] | data["truncated"]
    complete = np.unique(data["episode"][done])
    return np.array([data["rewards"][data["episode"] == e].sum() for e in complete])


@pytest.mark.slow(seconds=17)
def test_batched_agents_learn_as_well_as_separate_agents():
    """The issue's check, small: on halfcheetah-vel, K=4 batched agents and 4 separate K=1 agents (other seeds)
    both beat the random policy, and their mean final returns lie within each other's seed spread.

    Sized to take ~20 s: 2x64 networks, 1400 steps; a larger learning rate and a smaller initial temperature
    than the defaults make 1000 updates enough to move clearly away from random (about +40 in return).
    """
    config = SACConfig(hidden_sizes=(64, 64), batch_size=64, learning_rate=1e-3, initial_temperature=0.1)
    steps, warmup, k = 1400, 400, 4
    the_task = task(velocity=0.5)
    batched = train_sac([the_task] * k, config, steps, warmup, seeds=list(range(k)))
    separate = [train_sac([the_task], config, steps, warmup, seeds=[100 + i])[0] for i in range(k)]
    # The random policy's return: the two warm-up episodes of every run.
    random_return = np.mean([episode_returns(d)[:2].mean() for d in batched + separate])
    final_batched = np.array([episode_returns(d)[-2:].mean() for d in batched])
    final_separate = np.array([episode_returns(d)[-2:].mean() for d in separate])
    spread = max(final_batched.std(), final_separate.std(), 5.0)
    assert final_batched.mean() > random_return + 2 * spread, (random_return, final_batched)
    assert final_separate.mean() > random_return + 2 * spread, (random_return, final_separate)
    assert abs(final_batched.mean() - final_separate.mean()) < 2 * spread, (final_batched, final_separate)
