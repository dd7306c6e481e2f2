"""Every task family as a gymnasium environment id, with its causal factors as keyword arguments.

Importing this module registers one id per family (``catal_bench/HalfCheetahVel-v0``, ...). gymnasium also
imports it itself when the id names it as its module:

    import gymnasium
    env = gymnasium.make("benchmark.tasks.gym_registration:catal_bench/HalfCheetahVel-v0",
                         velocity=1.2, mass=0.8, friction=1.1)

A factor that is not given keeps the family's default value. gymnasium's ``render_mode`` and the MuJoCo
renderer's keywords (`benchmark.tasks.envs.RENDER_KEYWORDS`) work as for any MuJoCo environment; every other
keyword must be a factor of the family. The environment is the one the pipeline builds
(`benchmark.tasks.envs.make_env`): the same physics, reward and 200-step horizon. A test checks that their
trajectories are equal.

Each id has its own entry point (``make_<family>_env``), with nothing in the registration's keyword
arguments, so no keyword a user passes can swap the environment behind an id.
"""

from __future__ import annotations

import gymnasium as gym

from benchmark.tasks.envs import RENDER_KEYWORDS, TaskEnv, make_env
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


def make_family_env(family: str, /, **keywords: object) -> TaskEnv:
    """The environment of one task of ``family``: the given factors, the family's defaults for the rest, and
    the renderer's keywords (`RENDER_KEYWORDS`).

    An unknown factor or a value outside what the factor allows raises `benchmark.common.errors.ConfigError`
    naming it."""
    spec = FAMILIES[family]
    render = {k: keywords.pop(k) for k in RENDER_KEYWORDS if k in keywords}
    values: dict[str, object] = {f.name: float(keywords.pop(f.name, f.default)) for f in spec.factors}
    values.update(keywords)  # whatever is left is not a factor of this family: make_task names it
    return make_env(make_task(family, CUSTOM_SET, 0, values, where=env_id(spec)), render=render)


def entry_point_name(family: FamilySpec) -> str:
    """The module attribute that builds ``family``'s environment: ``make_ant_dir_env`` for ``ant-dir``."""
    return f"make_{family.name.replace('-', '_')}_env"


def _family_entry_point(family: str):
    def make(**keywords: object) -> TaskEnv:
        return make_family_env(family, **keywords)

    make.__name__ = make.__qualname__ = entry_point_name(FAMILIES[family])
    make.__doc__ = f"The environment of one task of {family} (`make_family_env`)."
    return make


for _spec in FAMILIES.values():  # module attributes, so that each id's entry point is a name (Minari records it)
    globals()[entry_point_name(_spec)] = _family_entry_point(_spec.name)


def register_families() -> list[str]:
    """Register every family's id (idempotent); return the ids."""
    ids = []
    for spec in FAMILIES.values():
        name = env_id(spec)
        if name not in gym.registry:
            # The horizon lives in make_env's TimeLimit, so gymnasium adds none of its own.
            # The entry point by name, so that an env spec serialises (Minari records it with the datasets).
            gym.register(name, entry_point=f"{__name__}:{entry_point_name(spec)}", max_episode_steps=None,
                         disable_env_checker=True)
        ids.append(name)
    return ids


register_families()
