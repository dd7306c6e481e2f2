"""The family table is consistent with docs/protocol.md and internally coherent."""

from __future__ import annotations

import math
import re

import mujoco
import pytest

from benchmark.common.errors import ConfigError
from benchmark.tasks.envs import make_env
from benchmark.tasks.families import FAMILIES, get_family
from benchmark.tasks.manifest import make_task

FAMILY_NAMES = sorted(FAMILIES)


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_ranges_are_coherent(name):
    for factor in FAMILIES[name].factors:
        assert factor.train.low < factor.train.high
        assert factor.default in factor.train, "the default must be a training value"
        for interval in factor.ood:
            # OOD ranges never overlap the training range (open ends where they touch).
            for probe in (interval.low, interval.high, (interval.low + interval.high) / 2):
                assert not (probe in interval and probe in factor.train)
        if factor.log_scale:  # the middle level in log space: the geometric mean
            mid = math.sqrt(factor.train.low * factor.train.high)
        else:
            mid = (factor.train.low + factor.train.high) / 2
        levels = factor.levels(3)
        assert levels == pytest.approx((factor.train.low, mid, factor.train.high))
        assert all(level in factor.train for level in levels)
        assert [factor.normalised(v) for v in levels] == pytest.approx([-1.0, 0.0, 1.0], abs=1e-12)

@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_physics_factors_name_real_model_fields(name):
    spec = FAMILIES[name]
    env = make_env(make_task(name, "train", 0, spec.defaults()))  # whichever backend builds the family
    model = env.unwrapped.model
    assert isinstance(model, mujoco.MjModel)
    for factor in spec.factors:
        if factor.kind == "physics":
            array = getattr(model, factor.model_field)
            assert array.size > 0 and (array != 0).any(), f"{factor.model_field} has nothing to scale"
            if factor.model_column is not None:
                assert array.ndim == 2 and factor.model_column < array.shape[1]
        else:
            assert factor.model_field is None


def test_design_ranges():
    """Spot-check the protocol's table (docs/protocol.md)."""
    cheetah = get_family("halfcheetah-vel")
    assert cheetah.factor_names == ("velocity", "mass", "friction")
    assert (cheetah.factor("velocity").train.low, cheetah.factor("velocity").train.high) == (0.5, 2.5)
    ant = get_family("ant-dir")
    assert ant.factor("direction").train.high == pytest.approx(1.5 * math.pi)
    # dm_control's cheetah takes halfcheetah-vel's task and factors, ranges included.
    assert get_family("dmc-cheetah-vel").factors == cheetah.factors
    for name in ("hopper-params", "walker-params"):
        assert get_family(name).factor_names == ("mass", "damping", "friction", "inertia")
    mass = cheetah.factor("mass")
    # rand_param_envs' log-uniform multipliers: train 1.5^[-2, 2], OOD 1.5^[-3, -2) U 1.5^(2, 3].
    assert (mass.train.low, mass.train.high) == pytest.approx((1 / 2.25, 2.25))
    assert mass.ood[0].low == pytest.approx(1.5 ** -3) and mass.ood[1].high == pytest.approx(1.5 ** 3)
    assert 0.44 in mass.ood[0] and 0.45 not in mass.ood[0] and 2.3 in mass.ood[1] and 2.2 not in mass.ood[1]
    # The physics-only families train on rand_param_envs' whole 1.5^[-3, 3] and are tested beyond it.
    for name in ("hopper-params", "walker-params"):
        wide_mass = get_family(name).factor("mass")
        assert (wide_mass.train.low, wide_mass.train.high) == pytest.approx((1.5 ** -3, 1.5 ** 3))
        assert wide_mass.ood[0].low == pytest.approx(1.5 ** -4) and wide_mass.ood[1].high == pytest.approx(1.5 ** 4)
    damping = get_family("hopper-params").factor("damping")
    assert (damping.train.low, damping.train.high) == pytest.approx((1.3 ** -3, 1.3 ** 3))
    assert damping.ood[1].high == pytest.approx(1.3 ** 4)
    assert mass.levels(3)[1] == 1.0 and mass.normalised(1.5 ** 3) == pytest.approx(1.5)


def test_unknown_family_and_factor_errors_list_allowed_values():
    with pytest.raises(ConfigError, match="unknown family.*allowed: " + re.escape(", ".join(sorted(FAMILIES)))):
        get_family("cheetah")
    with pytest.raises(ConfigError, match="no factor 'damping'.*allowed: velocity, mass, friction"):
        get_family("halfcheetah-vel").factor("damping")


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "1.2", True])
def test_multiplier_must_be_a_positive_number(bad):
    with pytest.raises(ConfigError, match="mass"):
        get_family("hopper-params").factor("mass").check_value(bad, "task.mass")
