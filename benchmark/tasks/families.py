"""The task families: every causal factor, its ranges and how it acts, declared in one table.

`FAMILIES` is the only place a family or a factor is defined. Everything else (splits, environments, tables,
figures) reads it, so adding a family is one entry here plus, for a new kind of reward, one function in
`benchmark.tasks.envs.REWARDS`; adding a physics factor is one `FactorSpec` naming the MuJoCo model field it scales.

Values follow docs/protocol.md: physics factors are multipliers of the default model values (the paper's "m * 1.2"),
log-uniform as in the reference rand_param_envs, 1.5^u (damping 1.3^u): trained on u in [-2, 2] (x0.44 to
x2.25) and tested out of distribution on u in [-3, -2) U (2, 3] where the reward names the task
(halfcheetah-vel, ant-dir, dmc-cheetah-vel); trained on rand_param_envs' whole u in [-3, 3] (x0.30 to x3.4) and tested on
u in [-4, -3) U (3, 4] on the physics-only families. Their levels, draws and normalisation live in log space.
Reward factors are absolute and linear (target velocity in m/s, direction in radians). The earlier x0.7-1.3
ranges were too narrow for anything to show that the tasks need task inference (docs/protocol.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from benchmark.common.errors import ConfigError

HORIZON = 200
"""Episode length in environment steps, for every family (docs/protocol.md, "Task families and factors")."""


@dataclass(frozen=True)
class Interval:
    """A real interval; ``closed_low`` / ``closed_high`` say whether each end belongs to it."""

    low: float
    high: float
    closed_low: bool = True
    closed_high: bool = True

    def __contains__(self, value: float) -> bool:
        above = value >= self.low if self.closed_low else value > self.low
        below = value <= self.high if self.closed_high else value < self.high
        return above and below

    @property
    def length(self) -> float:
        return self.high - self.low

    def __str__(self) -> str:
        return f"{'[' if self.closed_low else '('}{self.low:g}, {self.high:g}{']' if self.closed_high else ')'}"


@dataclass(frozen=True)
class FactorSpec:
    """One causal factor of a family.

    Attributes:
        name: short identifier, used as the manifest column (``mass``, ``velocity``).
        kind: ``physics`` factors multiply a MuJoCo model field; ``reward`` factors parametrise the reward.
        default: the value the factor takes when a probe set holds it fixed.
        train: the training range; ID test values are drawn from it, recombination levels lie on it.
        ood: out-of-distribution ranges, disjoint from ``train``.
        model_field: for physics factors, the ``mujoco.MjModel`` array the multiplier scales.
        model_column: if set, only this column of ``model_field`` is scaled (friction: the slide column).
        unit: printed beside values in tables.
        log_scale: the factor lives in log space (physics multipliers): its recombination levels, its uniform
            draws and its normalisation are taken on ``log(value)``, so x0.5 and x2 are equally far from x1.
    """

    name: str
    kind: Literal["physics", "reward"]
    default: float
    train: Interval
    ood: tuple[Interval, ...]
    model_field: str | None = None
    model_column: int | None = None
    unit: str = ""
    log_scale: bool = False

    def to_axis(self, value: float) -> float:
        """The value on the factor's own axis: ``log(value)`` for a log-scale factor, else the value."""
        return math.log(value) if self.log_scale else float(value)

    def from_axis(self, position: float) -> float:
        """The inverse of `to_axis`."""
        return math.exp(position) if self.log_scale else float(position)

    def levels(self, n_levels: int) -> tuple[float, ...]:
        """Recombination levels: ``n_levels`` evenly spaced points (on the factor's axis, so in log space for a
        multiplier) from one end of the train range to the other.

        With the default of 3 these are the ends and the middle (docs/protocol.md). The ends are the range's own
        bounds exactly, so that they pass the range's membership test despite rounding.
        """
        axis = np.linspace(self.to_axis(self.train.low), self.to_axis(self.train.high), n_levels)
        inner = [self.from_axis(float(v)) for v in axis[1:-1]]
        return (self.train.low, *inner, self.train.high) if n_levels > 1 else (self.from_axis(float(axis[0])),)

    def normalised(self, value: float) -> float:
        """``value`` mapped affinely (on the factor's axis) so that the training range becomes [-1, 1].

        The oracle reference policy's code (`benchmark.learning.references`) and the shared collector's task
        input: every factor on the same scale, OOD values outside [-1, 1].
        """
        low, high = self.to_axis(self.train.low), self.to_axis(self.train.high)
        return 2.0 * (self.to_axis(value) - low) / (high - low) - 1.0

    def in_train_range(self, value: float) -> bool:
        return value in self.train

    def in_ood_range(self, value: float) -> bool:
        return any(value in interval for interval in self.ood)

    def check_value(self, value: object, where: str) -> float:
        """Return ``value`` as a float if this factor allows it, else raise a `ConfigError` naming ``where``."""
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise ConfigError(where, f"factor '{self.name}' must be a number", got=value)
        number = float(value)
        if not math.isfinite(number):
            raise ConfigError(where, f"factor '{self.name}' must be finite", got=value)
        if self.kind == "physics" and number <= 0:
            raise ConfigError(where, f"factor '{self.name}' is a multiplier and must be a positive number", got=value)
        return number


@dataclass(frozen=True)
class FamilySpec:
    """A multi-task benchmark: one MuJoCo environment and the factors that vary between its tasks.

    Attributes:
        name: identifier used on the command line and in manifests (``halfcheetah-vel``).
        short_name: the column name the paper's tables use (``halfcheetah``); other families add columns.
        env_id: the environment the tasks are built on: a gymnasium v5 id (``HalfCheetah-v5``), or for the
            ``dm_control`` backend a suite ``domain:task`` (``cheetah:run``).
        reward: key into `benchmark.tasks.envs.REWARDS`, the family's reward function.
        factors: the causal factors, in manifest column order.
        env_kwargs: extra keyword arguments for ``gymnasium.make``, or for ``dm_control`` the suite's
            ``environment_kwargs`` (``n_sub_steps``).
        description: one line for ``--help`` and tables.
        backend: what builds the environment: ``gymnasium.make``, or the DeepMind Control Suite through the
            gymnasium adapter `benchmark.tasks.dm_control_env.DmControlEnv`. Both expose the same ``make_env`` contract.
    """

    name: str
    short_name: str
    env_id: str
    reward: str
    factors: tuple[FactorSpec, ...]
    env_kwargs: dict[str, object] = field(default_factory=dict)
    description: str = ""
    backend: Literal["gymnasium", "dm_control"] = "gymnasium"

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.factors)

    def factor(self, name: str) -> FactorSpec:
        for spec in self.factors:
            if spec.name == name:
                return spec
        raise ConfigError("factor", f"family '{self.name}' has no factor '{name}'", allowed=self.factor_names)

    def defaults(self) -> dict[str, float]:
        return {f.name: f.default for f in self.factors}


TRAIN_EXPONENT = 2.0
"""Physics multipliers are ``base^u``: u in [-TRAIN_EXPONENT, TRAIN_EXPONENT] for training ..."""
OOD_EXPONENT = 3.0
"""... and u in [-OOD_EXPONENT, -TRAIN_EXPONENT) U (TRAIN_EXPONENT, OOD_EXPONENT] out of distribution
(rand_param_envs draws u ~ U[-3, 3] for all of it)."""
WIDE_TRAIN_EXPONENT = 3.0
"""The physics-only families train on rand_param_envs' whole u in [-3, 3] ..."""
WIDE_OOD_EXPONENT = 4.0
"""... and are tested out of distribution beyond it, on u in [-4, -3) U (3, 4]. *Why* (docs/protocol.md,
"Task families and factors"; docs/decisions/0004-physics-ranges.md): at u in [-2, 2] the oracle did not beat
task-blind on any of them in the mini run."""


def _multiplier(name: str, model_field: str, model_column: int | None = None, base: float = 1.5,
                train_exponent: float = TRAIN_EXPONENT, ood_exponent: float = OOD_EXPONENT) -> FactorSpec:
    """A physics factor with the protocol's log-uniform multiplier ranges, ``base^u`` (rand_param_envs' bases:
    1.5 for mass, friction and inertia, 1.3 for damping)."""
    low, high = base ** -train_exponent, base ** train_exponent
    return FactorSpec(
        name=name,
        kind="physics",
        default=1.0,
        train=Interval(low, high),
        ood=(Interval(base ** -ood_exponent, low, closed_high=False),
             Interval(high, base ** ood_exponent, closed_low=False)),
        model_field=model_field,
        model_column=model_column,
        unit="x",
        log_scale=True,
    )


def _physics_factors(train_exponent: float, ood_exponent: float) -> dict[str, FactorSpec]:
    """Mass, damping, friction and inertia at one choice of exponents."""
    ranges = {"train_exponent": train_exponent, "ood_exponent": ood_exponent}
    return {
        "mass": _multiplier("mass", "body_mass", **ranges),
        "damping": _multiplier("damping", "dof_damping", base=1.3, **ranges),
        # Only the slide column: torsional and rolling friction are tiny and scaling them changes little.
        "friction": _multiplier("friction", "geom_friction", model_column=0, **ranges),
        "inertia": _multiplier("inertia", "body_inertia", **ranges),
    }


PHYSICS = _physics_factors(TRAIN_EXPONENT, OOD_EXPONENT)
"""The physics factors of the families whose reward names the task (halfcheetah-vel, ant-dir, dmc-cheetah-vel)."""
WIDE_PHYSICS = _physics_factors(WIDE_TRAIN_EXPONENT, WIDE_OOD_EXPONENT)
"""The physics factors of the physics-only families (hopper, walker)."""

TARGET_VELOCITY = FactorSpec(
    name="velocity",
    kind="reward",
    default=1.5,
    train=Interval(0.5, 2.5),
    ood=(Interval(0.0, 0.5, closed_high=False), Interval(2.5, 3.0, closed_low=False)),
    unit="m/s",
)
TARGET_DIRECTION = FactorSpec(
    name="direction",
    kind="reward",
    default=0.75 * math.pi,
    train=Interval(0.0, 1.5 * math.pi),
    ood=(Interval(1.5 * math.pi, 2.0 * math.pi, closed_low=False, closed_high=False),),
    unit="rad",
)

FORWARD_PROGRESS_ONLY: dict[str, object] = {"healthy_reward": 0.0, "terminate_when_unhealthy": False}
"""Hopper's v5 reward without its alive bonus and early termination (CORRO's hopper): the return is forward
progress minus the control cost. With v5's +1 per step, standing still outscored the offline data in the
reference-policy pilot (hopper 152 against 77; docs/decisions/0002-hopper-walker-no-alive-bonus.md)."""

FORWARD_PROGRESS_UNTIL_A_FALL: dict[str, object] = {"healthy_reward": 0.0, "terminate_when_unhealthy": True}
"""Walker's v5 reward without its alive bonus, with v5's early termination (height in (0.8, 2), |angle| < 1,
as PEARL's and CSRO's walker). Without termination, random flailing earned forward progress on some training
tasks (+58, +37) and BRAC's seeds spread from 14 to 216; with it the data beats random and zero action on every
training task and the references' seed spread is 4.6x smaller (docs/decisions/0019-walker-termination.md)."""

FAMILIES: dict[str, FamilySpec] = {
    spec.name: spec
    for spec in (
        FamilySpec(
            name="halfcheetah-vel",
            short_name="halfcheetah",
            env_id="HalfCheetah-v5",
            reward="target_velocity",
            factors=(TARGET_VELOCITY, PHYSICS["mass"], PHYSICS["friction"]),
            description="run at a target forward velocity",
        ),
        FamilySpec(
            name="ant-dir",
            short_name="ant",
            env_id="Ant-v5",
            reward="target_direction",
            factors=(TARGET_DIRECTION, PHYSICS["mass"], PHYSICS["friction"]),
            # 27-d observations: the 78 contact-force entries are noise for this task (docs/protocol.md). No early
            # termination: the reward is the directional velocity alone (benchmark.tasks.envs).
            env_kwargs={"include_cfrc_ext_in_observation": False, "terminate_when_unhealthy": False},
            description="walk in a target direction",
        ),
        FamilySpec(
            name="hopper-params",
            short_name="hopper",
            env_id="Hopper-v5",
            reward="environment",
            factors=tuple(WIDE_PHYSICS[n] for n in ("mass", "damping", "friction", "inertia")),
            env_kwargs=FORWARD_PROGRESS_ONLY,
            description="hop forward as fast as possible under varied physics",
        ),
        FamilySpec(
            name="walker-params",
            short_name="walker",
            env_id="Walker2d-v5",
            reward="environment",
            factors=tuple(WIDE_PHYSICS[n] for n in ("mass", "damping", "friction", "inertia")),
            env_kwargs=FORWARD_PROGRESS_UNTIL_A_FALL,
            description="walk forward as fast as possible under varied physics",
        ),
        FamilySpec(
            name="dmc-cheetah-vel",
            short_name="dmc-cheetah",
            env_id="cheetah:run",
            # dm_control's cheetah at halfcheetah-vel's task: the target-velocity reward on the torso's forward
            # (centre-of-mass) speed, no termination. Its physics timestep and default control timestep are 0.01 s.
            # We hold each action for 5 physics steps (dm_control's own n_sub_steps, the counterpart of
            # HalfCheetah-v5's frame_skip 5): one env step is 0.05 s, so HORIZON = 200 env steps is 10 s of
            # simulated time, the suite's episode and HalfCheetah-v5's 200 steps alike. Under the suite's own
            # run reward (min(v / 10, 1)) the oracle did not beat task-blind at any range tried: running as fast
            # as possible is every task's best behaviour (docs/protocol.md, "Task families and factors").
            env_kwargs={"n_sub_steps": 5},
            reward="target_velocity",
            factors=(TARGET_VELOCITY, PHYSICS["mass"], PHYSICS["friction"]),
            description="DeepMind Control Suite cheetah at a target forward velocity (beyond the paper)",
            backend="dm_control",
        ),
    )
}


def get_family(name: str, where: str = "family") -> FamilySpec:
    """Look up a family by name, with an error that lists the known ones."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise ConfigError(where, "unknown family", got=name, allowed=sorted(FAMILIES)) from None
