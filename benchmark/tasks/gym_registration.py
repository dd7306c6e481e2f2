"""Every task family as a gymnasium environment id, with its causal factors as keyword arguments.

Importing this module registers one id per family (``catal_bench/HalfCheetahVel-v0``, ...). gymnasium also
imports it itself when the id names it as its module:

    import gymnasium
    env = gymnasium.make("benchmark.tasks.gym_registration:catal_bench/HalfCheetahVel-v0",
                         velocity=1.2, mass=0.8, friction=1.1)

A factor that is not given keeps the family's default value. The environment is the one the pipeline builds
(`benchmark.tasks.envs.make_env`): the same physics, reward and 200-step horizon. A test checks that their
trajectories are equal.
"""

from __future__ import annotations

import gymnasium as gym

from benchmark.tasks.envs import TaskEnv, make_env
from benchmark.tasks.families import FAMILIES, FamilySpec
from benchmark.tasks.manifest import make_task

NAMESPACE = "catal_bench"
VERSION = 0
CUSTOM_SET = "custom"
"""The set name of a task built from keyword arguments (it is in no manifest)."""


NAMES = {"halfcheetah-vel": "HalfCheetahVel", "ant-dir": "AntDir", "hopper-params": "HopperParams",
         "walker-params": "Walker2dParams", "dmc-cheetah-vel": "DmcCheetahVel"}
"""The id's name per family, spelled after the environment it is built on; a family missing here gets its
name in camel case."""


def env_id(family: FamilySpec) -> str:
    """``catal_bench/<Name>-v0``, e.g. ``catal_bench/AntDir-v0`` for ``ant-dir``."""
    name = NAMES.get(family.name) or "".join(part.capitalize() for part in family.name.split("-"))
    return f"{NAMESPACE}/{name}-v{VERSION}"


def make_family_env(family: str, **factors: float) -> TaskEnv:
    """The environment of one task of ``family``: the given factors, the family's defaults for the rest.

    An unknown factor or a value outside what the factor allows raises `benchmark.common.errors.ConfigError`
    naming it."""
    spec = FAMILIES[family]
    values = {f.name: float(factors.pop(f.name, f.default)) for f in spec.factors}
    if factors:  # whatever is left is not a factor of this family
        values.update(factors)
    return make_env(make_task(family, CUSTOM_SET, 0, values, where=env_id(spec)))


def register_families() -> list[str]:
    """Register every family's id (idempotent); return the ids."""
    ids = []
    for spec in FAMILIES.values():
        name = env_id(spec)
        if name not in gym.registry:
            # The horizon lives in make_env's TimeLimit, so gymnasium adds none of its own.
            # The entry point by name, so that an env spec serialises (Minari records it with the datasets).
            gym.register(name, entry_point=f"{__name__}:make_family_env", kwargs={"family": spec.name},
                         max_episode_steps=None, disable_env_checker=True)
        ids.append(name)
    return ids


register_families()
