"""The task layer's configuration: split sizes, probe sets and the random-policy rollout.

The protocol behind the defaults is in docs/protocol.md ("Splits").
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ProbeConfig:
    """A probe set: tasks that vary chosen factors while the others stay at their defaults (Figs. 2, 3, 6).

    Give either ``values`` (a grid over explicit values, e.g. mass 0.5 / 1.0 / 1.5) or ``vary`` and
    ``n_tasks`` (that many tasks whose varied factors are drawn uniformly from their training ranges).
    """

    families: tuple[str, ...]
    """Families the probe applies to; ``[all]`` means every family that has the probe's factors."""
    values: dict[str, tuple[float, ...]] = field(default_factory=dict)
    """Explicit values per factor; tasks are the grid over them."""
    vary: tuple[str, ...] = ()
    """Factors drawn at random from their training ranges."""
    n_tasks: int = 0
    """Number of random tasks when ``vary`` is used."""


@dataclass(frozen=True)
class SplitConfig:
    """Sizes of the task sets of each family (docs/protocol.md, "Splits")."""

    n_train: int = 20
    """Training tasks per family. As many as the recombination set leaves room for lie on the level grid."""
    n_recombination: int = 20
    """Test tasks whose combination of levels is absent from training."""
    n_id: int = 20
    """Test tasks with unseen values inside every training range."""
    n_ood: int = 20
    """Test tasks with at least one factor outside its training range."""
    n_levels: int = 3
    """Recombination levels per factor, evenly spaced over the training range (3: ends and middle)."""
    decimals: int = 4
    """Sampled factor values are rounded to this many decimals, so manifests stay readable."""
    probes: dict[str, ProbeConfig] = field(default_factory=dict)
    """Probe sets for the figures, by name; tasks get the set name ``probe-<name>``."""


@dataclass(frozen=True)
class RolloutConfig:
    """The random-policy rollout stage: a sanity check of every environment and a reference return."""

    episodes_per_task: int = 1
    """Episodes per task with uniformly random actions."""
