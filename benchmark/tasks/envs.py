"""Task-conditioned environments: ``make_env(task)`` builds a gymnasium MuJoCo environment for one task.

The family's ``backend`` says how: ``gymnasium.make`` of a v5 environment, or a DeepMind Control Suite task
through the gymnasium adapter `benchmark.tasks.dm_control_env.DmControlEnv` (imported only when such a family is
built). The task's physics factors multiply the default model arrays right after the environment is built (a
fresh model every time, so multipliers never compound), then ``mujoco.mj_setConst`` recomputes the derived constants
(subtree masses, the solver's inverse weights) that MuJoCo otherwise keeps from the default model. The
family's reward replaces the environment's, and every episode is cut at `HORIZON` steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from benchmark.common.errors import ConfigError
from benchmark.tasks.families import HORIZON, FamilySpec
from benchmark.tasks.manifest import Task
from benchmark.tasks.quiet_warnings import install as quiet_known_warnings

RENDER_KEYWORDS = ("render_mode", "width", "height", "camera_id", "camera_name", "default_camera_config",
                   "max_geom", "visual_options")
"""Keywords that only change how an environment is drawn: gymnasium's ``render_mode`` and the MuJoCo
environments' renderer settings. `make_env` passes them to ``gymnasium.make``; they are never task factors."""

RewardFunction = Callable[[Mapping[str, float], np.ndarray, Mapping[str, Any], float], float]


def target_velocity_reward(factors: Mapping[str, float], action: np.ndarray, info: Mapping[str, Any],
                           env_reward: float) -> float:
    """HalfCheetah-Vel (and dm_control's cheetah at the same task): ``-|v_x - v_goal| - 0.05 * ||a||^2``."""
    return -abs(float(info["x_velocity"]) - factors["velocity"]) - 0.05 * float(np.dot(action, action))


def target_direction_reward(factors: Mapping[str, float], action: np.ndarray, info: Mapping[str, Any],
                            env_reward: float) -> float:
    """Ant-Dir: the torso's velocity along (cos θ, sin θ), nothing else (CORRO's ant_dir; docs/protocol.md).

    No survive bonus and no control or contact cost: with Ant-v5's +1 per step a policy that stands still
    scored about 200 per 200-step episode, as much as the paper's best method (docs/protocol.md), so the return did
    not measure walking in the task's direction at all. The family also switches off early termination
    (``terminate_when_unhealthy=False``), which the survive bonus was there to balance.
    """
    theta = factors["direction"]
    return math.cos(theta) * float(info["x_velocity"]) + math.sin(theta) * float(info["y_velocity"])


def environment_reward(factors: Mapping[str, float], action: np.ndarray, info: Mapping[str, Any],
                       env_reward: float) -> float:
    """The environment's reward unchanged.

    Hopper / Walker v5: ``v_x + 1 (alive) - 1e-3 ||a||^2`` (the families switch the alive bonus off).
    """
    return float(env_reward)


REWARDS: dict[str, RewardFunction] = {
    "target_velocity": target_velocity_reward,
    "target_direction": target_direction_reward,
    "environment": environment_reward,
}
"""Reward functions by the name a `FamilySpec` gives in its ``reward`` field."""


class TaskEnv(gym.Wrapper):
    """Applies a task's reward and exposes the task to evaluation code.

    ``info["env_reward"]`` keeps the environment's own reward for diagnostics.
    """

    def __init__(self, env: gym.Env, task: Task) -> None:
        super().__init__(env)
        self.task = task
        self._reward = REWARDS[task.spec.reward]

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float64)
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        info["env_reward"] = float(env_reward)
        return obs, self._reward(self.task.factors, action, info, float(env_reward)), terminated, truncated, info


def apply_physics(model: mujoco.MjModel, data: mujoco.MjData, family: FamilySpec, factors: Mapping[str, float]) -> None:
    """Multiply the model arrays named by the family's physics factors, then recompute derived constants.

    ``model`` / ``data`` are the raw mujoco structs (for dm_control, ``physics.model.ptr`` / ``physics.data.ptr``).
    Call it before the first reset: ``mj_setConst`` leaves ``data`` at the model's reference configuration.
    """
    for spec in family.factors:
        if spec.kind != "physics":
            continue
        array = getattr(model, spec.model_field)
        if spec.model_column is None:
            array *= factors[spec.name]
        else:
            array[:, spec.model_column] *= factors[spec.name]
    mujoco.mj_setConst(model, data)


def make_env(task: Task, horizon: int = HORIZON, render: Mapping[str, Any] | None = None) -> TaskEnv:
    """A gymnasium environment for ``task``: factors applied, the family's reward, ``horizon``-step episodes.

    The environment is deterministic: the same reset seed and the same actions give bit-identical observations.
    Seed the action space separately (``env.action_space.seed``) when sampling random actions. ``render``:
    gymnasium's ``render_mode`` and the MuJoCo environments' camera keywords (`RENDER_KEYWORDS`), for the
    gymnasium families; rendering never changes a trajectory.
    """
    family = task.spec
    render = dict(render or {})
    if family.backend == "dm_control":
        if render.get("render_mode") is not None:
            raise ConfigError("render_mode", f"family '{family.name}' (dm_control) offers no rendering",
                              got=render["render_mode"])
        from benchmark.tasks.dm_control_env import (
            DmControlEnv,  # dm_control is imported only for its families
        )

        quiet_known_warnings()  # after dm_control's import, which installs its own warning route
        # The wrappers gym.make adds (its env checker is disabled for every family anyway).
        env = gym.wrappers.TimeLimit(gym.wrappers.OrderEnforcing(DmControlEnv(family.env_id, **family.env_kwargs)),
                                     max_episode_steps=horizon)
    else:
        quiet_known_warnings()
        env = gym.make(family.env_id, max_episode_steps=horizon, disable_env_checker=True, **family.env_kwargs,
                       **render)
    base = env.unwrapped
    apply_physics(base.model, base.data, family, task.factors)
    return TaskEnv(env, task)
