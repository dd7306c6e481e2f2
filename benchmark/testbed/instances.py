"""The testbed as a distribution: named instances of its design, split once into tuning and held-out sets.

An instance is one draw of the design's variables: the data seed (the action mixing and every transition),
the output mixing (none, or a fixed rotation of y) and the noise level. A setting chosen by measurement on the
testbed (a method's weights, `benchmark.testbed.selection`) is chosen on the tuning instances only; the
`identifiability` stage reports every method, at its chosen setting, on the held-out instances, and shows the
tuning instances' rows beside them, labelled, so that the gap between the two is visible.

Instance 0 (plain design, seed 0) is where CATAL's readings were first measured, so it is a tuning instance.
The held-out seeds are disjoint from every seed any choice was made on. Each set covers the three designs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from benchmark.testbed.mdp import SyntheticTestbedConfig

Role = Literal["tuning", "held-out"]

DESIGNS: dict[str, SyntheticTestbedConfig] = {
    "plain": SyntheticTestbedConfig(),
    "rotated": SyntheticTestbedConfig(output_mixing="rotation"),
    "noisy": SyntheticTestbedConfig(noise_std=0.15),
}
"""The design variants: the published design, its outputs mixed by a rotation, and three times the noise."""


@dataclass(frozen=True)
class TestbedInstance:
    """One instance of the testbed: its design variant and data seed, and which set it belongs to."""

    __test__ = False  # not a pytest class

    design: str
    data_seed: int
    role: Role

    @property
    def name(self) -> str:
        """The ``testbed`` column of its rows: ``synthetic/<design>-<seed>``."""
        return f"synthetic/{self.design}-{self.data_seed}"

    @property
    def config(self) -> SyntheticTestbedConfig:
        return dataclasses.replace(DESIGNS[self.design], seed=self.data_seed)


TUNING_INSTANCES = (TestbedInstance("plain", 0, "tuning"), TestbedInstance("rotated", 100, "tuning"),
                    TestbedInstance("noisy", 101, "tuning"))
HELD_OUT_INSTANCES = (TestbedInstance("plain", 200, "held-out"), TestbedInstance("rotated", 201, "held-out"),
                      TestbedInstance("noisy", 202, "held-out"))

TUNING_SEEDS = (10, 11)
"""Method seeds of the selection's trials; the published rows use seeds 0, 1, ... (the profile's)."""


def instance_named(name: str) -> TestbedInstance:
    """The instance whose `TestbedInstance.name` is ``name``."""
    for instance in (*TUNING_INSTANCES, *HELD_OUT_INSTANCES):
        if instance.name == name:
            return instance
    known = ", ".join(i.name for i in (*TUNING_INSTANCES, *HELD_OUT_INSTANCES))
    raise KeyError(f"no testbed instance {name!r}; known: {known}")
