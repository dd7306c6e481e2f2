"""A gymnasium adapter for DeepMind Control Suite tasks, so that dm_control families share ``make_env``'s contract.

`DmControlEnv` wraps one ``dm_control.suite`` environment (``env_id = "domain:task"``, e.g. ``"cheetah:run"``):

* observation: the task's ordered observation dict flattened, in its order, to one float64 vector;
* action: a float32 ``Box`` built from the action spec (the suite's locomotion tasks use [-1, 1]);
* reward: dm_control's own reward for the control step; ``info["x_velocity"]`` where the domain has a
  horizontal-speed readout (cheetah: the torso subtree's centre-of-mass velocity, the quantity its reward uses);
* ``reset(seed=...)`` re-seeds the task's ``RandomState`` in place before the episode starts, so that the same seed
  and the same actions give bit-identical observations; ``reset()`` without a seed continues that stream;
* termination only where dm_control ends an episode with discount 0 (never for cheetah-run); dm_control's own
  time limit is switched off, so the episode length is the ``TimeLimit`` that `benchmark.tasks.envs.make_env` adds;
* ``model`` / ``data`` are the raw ``mujoco.MjModel`` / ``mujoco.MjData`` (``physics.model.ptr`` / ``.data.ptr``)
  and ``dt`` the control timestep, as on gymnasium's MuJoCo environments, so `benchmark.tasks.envs.apply_physics` and
  every test that reads the model work on both backends.

Rendering is not offered (``render_mode`` is always ``None``). Importing dm_control picks an OpenGL backend at
import time; with no ``MUJOCO_GL`` set it tries GLFW, which on a machine without a display only prints a GLFW
"DISPLAY missing" warning. `benchmark.tasks.choose_gl_backend` (run when the package is imported, before this
module) therefore sets ``egl`` where libEGL loads and ``disable`` where it does not, unless the caller chose a
backend: either way dm_control never tries GLFW headless, and with ``egl`` the gymnasium families still render
after a dm_control environment is built.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from dm_control import suite

X_VELOCITY_METHOD = {"cheetah": "speed", "hopper": "speed", "walker": "horizontal_velocity"}
"""The domain's ``Physics`` method that reads its forward velocity, reported as ``info["x_velocity"]``."""


def parse_env_id(env_id: str) -> tuple[str, str]:
    """``"cheetah:run"`` -> ``("cheetah", "run")``, checked against the suite's task list."""
    domain, sep, task = env_id.partition(":")
    if not sep or (domain, task) not in suite.ALL_TASKS:
        raise ValueError(f"dm_control env_id must be 'domain:task' naming a suite task, got {env_id!r}")
    return domain, task


class DmControlEnv(gym.Env):
    """One dm_control suite task as a gymnasium environment (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, env_id: str, **environment_kwargs: Any) -> None:
        """``environment_kwargs`` go to ``control.Environment`` (``n_sub_steps``: physics steps per env step)."""
        self.env_id = env_id
        self.domain, self.task_name = parse_env_id(env_id)
        self._env = suite.load(self.domain, self.task_name,
                               task_kwargs={"time_limit": math.inf},  # the episode length is make_env's TimeLimit
                               environment_kwargs=environment_kwargs)
        self.physics = self._env.physics
        spec = self._env.action_spec()
        # float32 like gymnasium's MuJoCo environments (step() takes any float array and passes float64 on).
        self.action_space = gym.spaces.Box(low=np.asarray(spec.minimum, dtype=np.float32),
                                           high=np.asarray(spec.maximum, dtype=np.float32),
                                           shape=spec.shape, dtype=np.float32)
        size = sum(int(np.prod(s.shape)) for s in self._env.observation_spec().values())
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        self._x_velocity = getattr(self.physics, X_VELOCITY_METHOD.get(self.domain, ""), None)

    @property
    def model(self) -> mujoco.MjModel:
        return self.physics.model.ptr

    @property
    def data(self) -> mujoco.MjData:
        return self.physics.data.ptr

    @property
    def dt(self) -> float:
        """Simulated seconds per environment step (physics timestep x ``n_sub_steps``)."""
        return float(self._env.control_timestep())

    @property
    def task_random(self) -> np.random.RandomState:
        """The dm_control task's random stream (initial state of each episode)."""
        return self._env.task.random

    @staticmethod
    def _flatten(observation) -> np.ndarray:
        return np.concatenate([np.asarray(v, dtype=np.float64).ravel() for v in observation.values()])

    def _info(self) -> dict[str, Any]:
        return {} if self._x_velocity is None else {"x_velocity": float(self._x_velocity())}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            # In place, so the task keeps its RandomState object; a SeedSequence takes any non-negative int.
            self.task_random.seed(np.random.SeedSequence(seed).generate_state(4))
        timestep = self._env.reset()
        return self._flatten(timestep.observation), self._info()

    def step(self, action):
        timestep = self._env.step(np.asarray(action, dtype=np.float64))
        ended = timestep.last()
        terminated = bool(ended and timestep.discount == 0.0)
        truncated = bool(ended and not terminated)
        return self._flatten(timestep.observation), float(timestep.reward), terminated, truncated, self._info()

    def close(self) -> None:
        self._env.close()
