"""Every family as a gymnasium id: it builds through `gymnasium.make`, passes gymnasium's env checker, and is
the very environment the pipeline steps (equal trajectories)."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from benchmark.common.errors import ConfigError
from benchmark.tasks import gym_registration
from benchmark.tasks.config import SplitConfig
from benchmark.tasks.envs import make_env
from benchmark.tasks.families import FAMILIES
from benchmark.tasks.manifest import make_task
from benchmark.tasks.splits import build_family_tasks

FAMILY_NAMES = sorted(FAMILIES)


def _an_ood_task(family: str):
    tasks = build_family_tasks(FAMILIES[family], SplitConfig(n_train=4, n_recombination=1, n_id=1, n_ood=1,
                                                             probes={}), seed=0)
    return next(t for t in tasks if t.set == "ood")


def _rollout(env, steps: int = 25) -> list[np.ndarray]:
    obs, _ = env.reset(seed=3)
    env.action_space.seed(5)
    trace = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        trace += [obs, np.array([reward, terminated, truncated], dtype=np.float64)]
        if terminated or truncated:
            break
    return trace


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_the_registered_env_is_the_pipelines(family):
    task = _an_ood_task(family)
    env = gymnasium.make(gym_registration.env_id(FAMILIES[family]), **task.factors)
    ours = make_env(task)
    for a, b in zip(_rollout(env), _rollout(ours), strict=True):
        np.testing.assert_array_equal(a, b)
    assert env.spec.id == gym_registration.env_id(FAMILIES[family])


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_every_registered_env_passes_the_env_checker(family):
    env = gymnasium.make(gym_registration.env_id(FAMILIES[family]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker warns about wrappers; it raises on a real defect
        check_env(env, skip_render_check=True)


def test_the_module_form_of_the_id_imports_the_registration():
    factors = {"velocity": 1.2, "mass": 0.8, "friction": 1.1}
    env = gymnasium.make("benchmark.tasks.gym_registration:catal_bench/HalfCheetahVel-v0", **factors)
    ours = make_env(make_task("halfcheetah-vel", "custom", 0, factors))
    for a, b in zip(_rollout(env), _rollout(ours), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_missing_factor_takes_the_family_default():
    env = gymnasium.make(gym_registration.env_id(FAMILIES["hopper-params"]), mass=1.5)
    defaults = {f.name: f.default for f in FAMILIES["hopper-params"].factors}
    ours = make_env(make_task("hopper-params", "custom", 0, {**defaults, "mass": 1.5}))
    for a, b in zip(_rollout(env), _rollout(ours), strict=True):
        np.testing.assert_array_equal(a, b)


def test_an_unknown_factor_is_refused_by_name():
    with pytest.raises(ConfigError, match="unknown factor 'weight'"):
        gymnasium.make(gym_registration.env_id(FAMILIES["ant-dir"]), weight=2.0)


def test_no_keyword_can_swap_the_environment_behind_an_id():
    with pytest.raises(ConfigError, match="family"):
        gymnasium.make(gym_registration.env_id(FAMILIES["hopper-params"]), family="ant-dir")
    env = gymnasium.make(gym_registration.env_id(FAMILIES["hopper-params"]))
    assert env.unwrapped.spec.kwargs == {} and env.get_wrapper_attr("task").family == "hopper-params"


def test_render_mode_is_gymnasiums_not_a_factor():
    env = gymnasium.make(gym_registration.env_id(FAMILIES["halfcheetah-vel"]), render_mode="rgb_array",
                         width=32, height=24, velocity=1.5)
    assert env.render_mode == "rgb_array" and env.get_wrapper_attr("task").factors["velocity"] == 1.5
    plain = gymnasium.make(gym_registration.env_id(FAMILIES["halfcheetah-vel"]), velocity=1.5)
    for a, b in zip(_rollout(env, 10), _rollout(plain, 10), strict=True):  # drawing never changes a trajectory
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ConfigError, match="offers no rendering"):
        gymnasium.make(gym_registration.env_id(FAMILIES["dmc-cheetah-vel"]), render_mode="rgb_array")


def test_a_frame_is_drawn_headless_with_nothing_set_even_after_a_dm_control_environment():
    """In a child process without MUJOCO_GL or a display, so this process keeps its own GL state: the suite
    chooses EGL where it loads (`benchmark.tasks.choose_gl_backend`), and building a dm-cheetah-vel environment
    first no longer takes the backend away."""
    import os
    import subprocess
    import sys

    code = ("import gymnasium, benchmark.tasks.gym_registration as g\n"
            "from benchmark.tasks.envs import make_env\nfrom benchmark.tasks.families import get_family\n"
            "from benchmark.tasks.manifest import make_task\n"
            "make_env(make_task('dmc-cheetah-vel', 'train', 0, get_family('dmc-cheetah-vel').defaults()))\n"
            "env = gymnasium.make('catal_bench/HalfCheetahVel-v0', render_mode='rgb_array', width=32, height=24)\n"
            "env.reset(seed=0)\nprint(env.render().shape)\n")
    environ = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=environ)
    if result.returncode != 0 and "OpenGL" in result.stderr + result.stdout and "EGL" in result.stderr.upper():
        pytest.skip(f"no EGL on this machine: {result.stderr.strip().splitlines()[-1]}")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "(24, 32, 3)"


def test_the_gl_backend_is_chosen_only_where_the_caller_has_not():
    from benchmark.tasks import choose_gl_backend

    assert choose_gl_backend(chosen := {"MUJOCO_GL": "osmesa"}) is None and chosen == {"MUJOCO_GL": "osmesa"}
    assert choose_gl_backend(display := {"DISPLAY": ":0"}) is None and "MUJOCO_GL" not in display
    assert choose_gl_backend(headless := {}) in ("egl", "disable") and headless["MUJOCO_GL"] in ("egl", "disable")
