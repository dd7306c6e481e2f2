"""The dm_control adapter: masses really scaled, dm_control's reward, seeded resets, headless imports.

The environment contract itself (factors change the dynamics, determinism, spaces, horizon) is tested for every
family, this one included, by the parametrised tests in test_envs.py and test_families.py.
"""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from benchmark.tasks.envs import make_env
from benchmark.tasks.families import HORIZON, get_family
from benchmark.tasks.manifest import make_task

FAMILY = "dmc-cheetah-vel"


def env_with(**factors: float):
    return make_env(make_task(FAMILY, "train", 0, {**get_family(FAMILY).defaults(), **factors}))


def test_mass_factor_scales_the_torso_mass_despite_settotalmass():
    """cheetah.xml compiles with ``settotalmass="14"``; the factor scales the compiled masses, torso included."""
    default_env = env_with()  # kept alive: dm_control's named views hold only a weak reference to the physics
    default = default_env.unwrapped.physics.named.model
    assert default.body_mass["torso"] == pytest.approx(6.25, abs=0.01)
    assert default.body_subtreemass["torso"] == pytest.approx(14.0)
    env = env_with(mass=1.3)
    named = env.unwrapped.physics.named.model
    assert named.body_mass["torso"] == pytest.approx(1.3 * default.body_mass["torso"], rel=1e-12)
    model, default_model = env.unwrapped.model, default_env.unwrapped.model
    np.testing.assert_allclose(model.body_mass, 1.3 * default_model.body_mass, rtol=1e-12)  # every body
    # The derived constants were recomputed from the new masses (mj_setConst), not kept from the compiled model.
    assert named.body_subtreemass["torso"] == pytest.approx(1.3 * 14.0, rel=1e-12)
    np.testing.assert_allclose(model.body_subtreemass, 1.3 * default_model.body_subtreemass, rtol=1e-12)
    assert mujoco.mj_getTotalmass(env.unwrapped.model) == pytest.approx(1.3 * 14.0)
    # ``model`` is the dm_control physics' own struct: what apply_physics scaled is what dm_control simulates.
    assert env.unwrapped.model is env.unwrapped.physics.model.ptr
    again = env_with()
    assert again.unwrapped.physics.named.model.body_mass["torso"] == default.body_mass["torso"]  # no compounding


def test_action_spec_timestep_and_horizon():
    env = env_with()
    base = env.unwrapped
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    assert base.physics.timestep() == pytest.approx(0.01)
    assert base.dt == pytest.approx(0.05)  # n_sub_steps = 5 physics steps per env step
    assert HORIZON * base.dt == pytest.approx(10.0)  # 200 env steps = the suite's 10 s cheetah-run episode


def test_x_velocity_is_the_speed_dm_controls_reward_reads():
    env = env_with(mass=0.8, friction=1.2, velocity=2.0)
    env.reset(seed=1)
    env.action_space.seed(1)
    rewards, speeds = [], []
    for _ in range(40):
        action = env.action_space.sample()
        _, reward, terminated, truncated, info = env.step(action)
        assert not terminated and not truncated
        assert info["x_velocity"] == env.unwrapped.physics.speed()
        rewards.append(info["env_reward"])
        speeds.append(info["x_velocity"])
        # The family's reward: halfcheetah-vel's target velocity on that speed.
        expected = -abs(info["x_velocity"] - 2.0) - 0.05 * float(np.sum(action.astype(np.float64) ** 2))
        assert reward == pytest.approx(expected, rel=1e-12, abs=1e-12)
    # dm_control's own cheetah-run reward, kept in info: tolerance(speed, bounds=(10, inf), margin=10, linear)
    # = clip(speed / 10, 0, 1), so ``x_velocity`` is the very speed the suite rewards.
    np.testing.assert_allclose(rewards, np.clip(np.array(speeds) / 10.0, 0.0, 1.0), rtol=1e-12, atol=1e-12)


def test_reset_seed_reseeds_the_task_in_place():
    env = env_with(mass=0.9)
    random_state = env.unwrapped.task_random
    actions = np.random.default_rng(0).uniform(-1, 1, size=(30, 6))

    def episode(seed):
        observations = [env.reset(seed=seed)[0]]
        observations += [env.step(a)[0] for a in actions]
        return np.array(observations)

    first = episode(5)
    assert episode(5).tobytes() == first.tobytes()  # the same env object, reset again with the same seed
    assert env.unwrapped.task_random is random_state
    assert not np.array_equal(episode(6)[0], first[0])  # the seed sets the initial joint angles
    env.reset(seed=5)
    assert not np.array_equal(env.reset()[0], first[0])  # an unseeded reset continues the stream
    assert episode(2**40)[0].shape == (17,)  # any non-negative int is a seed, as in gymnasium


def test_unknown_env_id_is_refused():
    from benchmark.tasks.dm_control_env import DmControlEnv

    with pytest.raises(ValueError, match="domain:task"):
        DmControlEnv("cheetah-run")
    with pytest.raises(ValueError, match="domain:task"):
        DmControlEnv("cheetah:walk")


def test_headless_import_is_quiet_and_lazy():
    """No display, no MUJOCO_GL: importing and stepping prints nothing; gymnasium families never load dm_control."""
    script = (
        "import os, sys\n"
        "import benchmark.tasks.envs\n"
        "assert 'dm_control' not in sys.modules\n"
        "from benchmark.tasks.envs import make_env\n"
        "from benchmark.tasks.families import get_family\n"
        "from benchmark.tasks.manifest import make_task\n"
        f"env = make_env(make_task('{FAMILY}', 'train', 0, get_family('{FAMILY}').defaults()))\n"
        "env.reset(seed=0); env.step(env.action_space.sample())\n"
        "print(os.environ['MUJOCO_GL'])\n"
    )
    environ = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    done = subprocess.run([sys.executable, "-c", script], check=False, capture_output=True, text=True, env=environ,
                          timeout=60, cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert done.returncode == 0, done.stderr
    # The suite's choice where nothing chose a backend (`benchmark.tasks.choose_gl_backend`): never GLFW headless.
    assert done.stdout.strip() == ("egl" if ctypes.util.find_library("EGL") else "disable")
    assert done.stderr == "", done.stderr
