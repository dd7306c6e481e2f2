"""make_env: factors change the dynamics, rewards match their formulas, episodes are deterministic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmark.tasks.envs import make_env
from benchmark.tasks.families import FAMILIES, HORIZON, get_family
from benchmark.tasks.manifest import make_task

FAMILY_NAMES = sorted(FAMILIES)


def task_with(family: str, **overrides: float):
    return make_task(family, "train", 0, {**get_family(family).defaults(), **overrides})


def run(task, actions, seed=7):
    env = make_env(task)
    obs, _ = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards), infos, env


def random_actions(family: str, n: int, seed: int = 3) -> np.ndarray:
    env = make_env(task_with(family))
    return np.random.default_rng(seed).uniform(env.action_space.low, env.action_space.high,
                                               size=(n, env.action_space.shape[0]))


PHYSICS = [(f, factor.name) for f in FAMILY_NAMES for factor in FAMILIES[f].factors if factor.kind == "physics"]


@pytest.mark.parametrize("family,factor", PHYSICS)
def test_each_physics_factor_changes_the_dynamics(family, factor):
    actions = random_actions(family, 60)
    base, _, _, _ = run(task_with(family), actions)
    changed, _, _, env = run(task_with(family, **{factor: 1.3}), actions)
    n = min(len(base), len(changed))
    assert np.abs(base[:n] - changed[:n]).max() > 1e-3, f"{factor} x1.3 left {family}'s trajectory unchanged"
    # The model itself was scaled, and the derived constants recomputed (subtree mass follows body mass).
    model = env.unwrapped.model
    spec = get_family(family).factor(factor)
    default_env = make_env(task_with(family))
    default_model = default_env.unwrapped.model
    scaled = getattr(model, spec.model_field)
    default = getattr(default_model, spec.model_field)
    if spec.model_column is not None:
        np.testing.assert_allclose(scaled[:, spec.model_column], 1.3 * default[:, spec.model_column])
        np.testing.assert_array_equal(scaled[:, 1:], default[:, 1:])
    else:
        np.testing.assert_allclose(scaled, 1.3 * default)
    if factor == "mass":
        np.testing.assert_allclose(model.body_subtreemass, 1.3 * default_model.body_subtreemass)


@pytest.mark.parametrize("family,factor,low,high", [
    ("halfcheetah-vel", "velocity", 0.5, 2.5), ("ant-dir", "direction", 0.0, math.pi)])
def test_reward_factors_change_the_reward(family, factor, low, high):
    actions = random_actions(family, 40)
    obs_low, rewards_low, _, _ = run(task_with(family, **{factor: low}), actions)
    obs_high, rewards_high, _, _ = run(task_with(family, **{factor: high}), actions)
    np.testing.assert_array_equal(obs_low, obs_high)  # a reward factor leaves the dynamics alone
    assert np.abs(rewards_low - rewards_high).max() > 0.1


def forward_velocities(env, actions, seed=7, body=None):
    """(x, y) velocity over each step from positions before and after, independent of ``info``.

    The root joint's position by default; with ``body``, that body's frame position (Ant-v5 measures the
    torso's ``xpos``, which MuJoCo computes before the step's last integration, so it differs from qpos).
    """
    env.reset(seed=seed)
    data, dt = env.unwrapped.data, env.unwrapped.dt

    def position():
        return (data.body(body).xpos if body else data.qpos)[:2].copy()

    velocities, rewards, infos = [], [], []
    for action in actions:
        before = position()
        _, reward, terminated, truncated, info = env.step(action)
        velocities.append((position() - before) / dt)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(velocities), np.array(rewards), infos


def test_halfcheetah_reward_formula():
    actions = random_actions("halfcheetah-vel", 20)
    env = make_env(task_with("halfcheetah-vel", velocity=2.0))
    velocities, rewards, _ = forward_velocities(env, actions)
    expected = -np.abs(velocities[:, 0] - 2.0) - 0.05 * (actions[: len(rewards)] ** 2).sum(axis=1)
    np.testing.assert_allclose(rewards, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("theta", [0.0, math.pi / 2, 1.25 * math.pi])
def test_ant_direction_reward_formula(theta):
    """The velocity along (cos θ, sin θ) and nothing else: no survive bonus, no control or contact cost."""
    actions = random_actions("ant-dir", 20)
    env = make_env(task_with("ant-dir", direction=theta))
    velocities, rewards, _ = forward_velocities(env, actions, body="torso")
    along = velocities[:, 0] * math.cos(theta) + velocities[:, 1] * math.sin(theta)
    np.testing.assert_allclose(rewards, along, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("theta", [0.0, math.pi, 4.5])
def test_ant_standing_still_scores_about_zero(theta):
    """With Ant-v5's survive bonus a zero-action policy scored about 200, the paper's best method."""
    env = make_env(task_with("ant-dir", direction=theta))
    env.reset(seed=3)
    total, steps, done = 0.0, 0, False
    while not done:
        _, reward, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
        total, steps, done = total + reward, steps + 1, terminated or truncated
    assert steps == HORIZON, "Ant-Dir has no early termination"
    # The settling drop from the random initial pose moves the torso a few cm: |return| is a few units,
    # against about 200 before and a random policy's tens.
    assert abs(total) < 10.0


@pytest.mark.parametrize("family", ["hopper-params", "walker-params"])
def test_locomotion_reward_formula(family):
    """Forward velocity - 1e-3 ||a||^2: v5's reward without its alive bonus (docs/protocol.md)."""
    actions = random_actions(family, 15)
    env = make_env(task_with(family, mass=1.2, friction=0.8))
    velocities, rewards, _ = forward_velocities(env, actions)
    n = len(rewards)
    expected = velocities[:, 0] - 1e-3 * (actions[:n] ** 2).sum(axis=1)
    np.testing.assert_allclose(rewards, expected, rtol=1e-9, atol=1e-9)


def _stand_still(family: str) -> tuple[int, float, bool]:
    env = make_env(task_with(family, mass=1.0))
    env.reset(seed=0)
    steps, total, terminated, truncated = 0, 0.0, False, False
    while not (terminated or truncated):
        _, reward, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
        total, steps = total + reward, steps + 1
    return steps, total, terminated


def test_standing_still_earns_nothing_and_hopper_never_ends():
    steps, total, terminated = _stand_still("hopper-params")
    assert steps == HORIZON and not terminated, "hopper has no early termination (CORRO's hopper)"
    # It tips over and slides: a few tens of return at most, either sign, against 116-152 (1 per step alive)
    # with v5's bonus, more than the offline data earned at a small budget.
    assert abs(total) < 50.0


def test_a_walker_that_falls_ends_its_episode_with_what_it_earned():
    steps, total, terminated = _stand_still("walker-params")
    assert terminated and steps < HORIZON, "walker keeps v5's termination (docs/decisions/0019)"
    assert abs(total) < 50.0, "no alive bonus: falling earns nothing"


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_same_seed_and_actions_give_bit_identical_episodes(family):
    task = task_with(family, mass=1.15)
    actions = random_actions(family, 100)
    obs_a, rewards_a, _, _ = run(task, actions)
    obs_b, rewards_b, _, _ = run(task, actions)
    assert obs_a.tobytes() == obs_b.tobytes()
    assert rewards_a.tobytes() == rewards_b.tobytes()


OBS_DIMS = {"halfcheetah-vel": 17, "ant-dir": 27, "hopper-params": 11, "walker-params": 17,
            "dmc-cheetah-vel": 17}  # dm_control cheetah: position 8 (qpos without x) + velocity 9


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_spaces_and_task_exposed(family):
    task = task_with(family)
    env = make_env(task)
    obs, info = env.reset(seed=0)
    assert obs.shape == (OBS_DIMS[family],) and obs.dtype == np.float64
    assert env.observation_space.shape == obs.shape
    space = env.action_space
    assert space.dtype == np.float32 and space.shape[0] == env.unwrapped.model.nu  # gymnasium's MuJoCo convention
    assert (space.low < space.high).all()
    obs, reward, terminated, truncated, info = env.step(space.sample())
    assert obs.shape == (OBS_DIMS[family],) and isinstance(reward, float)
    assert isinstance(terminated, bool) and isinstance(truncated, bool)
    assert math.isfinite(info["x_velocity"]) and math.isfinite(info["env_reward"])
    assert env.get_wrapper_attr("task") is task
    assert env.render_mode is None  # rendering is off by default


@pytest.mark.parametrize("family", ["halfcheetah-vel", "dmc-cheetah-vel"])
def test_episodes_are_cut_at_the_horizon(family):
    env = make_env(task_with(family))  # neither cheetah ever terminates, so truncation is the horizon
    env.reset(seed=0)
    env.action_space.seed(0)
    for step in range(1, HORIZON + 1):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == HORIZON)
