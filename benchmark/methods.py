"""The registry of task-representation methods: name -> config class + constructor.

Adding a method is one module implementing `benchmark.task_encoder.TaskEncoder` and one `register` call (or
one entry in `_BUILTIN` below); every grid, table and contract test then includes it. CATAL's ablations are
entries with preset switches, not copies: ``catal-i`` is ``CATALConfig(independence=False)``, and a params file
cannot switch the independence term back on under that name (`MethodSpec.fixed`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from baselines import corro, csro
from baselines.corro import CORRO, CORROConfig
from baselines.csro import CSRO, CSROConfig
from baselines.focal import FOCAL, FOCALConfig
from baselines.pearl import OfflinePEARL, PEARLConfig
from benchmark.config import parse_dataclass
from benchmark.errors import ConfigError
from benchmark.task_encoder import TaskEncoder
from catal.method import CATAL, CATALConfig


@dataclass(frozen=True)
class MethodSpec:
    """A registered method."""

    name: str
    """Registry key, used on the command line, in params.yaml and in result files (``catal-icr``)."""
    label: str
    """Row label in tables (the paper's: ``CATAL-ICR``, ``Offline PEARL``)."""
    config_class: type
    """Frozen dataclass of the method's hyper-parameters."""
    constructor: Callable[[Any, int, int], TaskEncoder]
    """``constructor(config, obs_dim, action_dim)``."""
    presets: Mapping[str, object] = field(default_factory=dict)
    """Config fields that differ from ``config_class``'s defaults under this name."""
    fixed: tuple[str, ...] = ()
    """Preset fields that define the entry (an ablation's switches); a params file may not change them."""
    per_family: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    """The method's reference settings by family name (CORRO's and CSRO's per-environment sizes and weights):
    applied over the presets and under a params file's values (`parse_method_config` with ``family``)."""
    description: str = ""

    def default_config(self, family: str | None = None) -> Any:
        """The registered config: presets, then the reference settings of ``family`` (if it has any)."""
        reference = self.per_family.get(family, {}) if family is not None else {}
        return self.config_class(**{**self.presets, **reference})


METHODS: dict[str, MethodSpec] = {}
"""Every registered method by name, in registration order (the order of tables)."""


def register(spec: MethodSpec, replace: bool = False) -> MethodSpec:
    """Add ``spec`` to `METHODS`; re-registering a name needs ``replace=True``."""
    if spec.name in METHODS and not replace:
        raise ValueError(f"method '{spec.name}' is already registered")
    fields = {f.name for f in dataclasses.fields(spec.config_class)}
    unknown = set(spec.presets) - fields
    unknown |= {f"{family}.{key}" for family, values in spec.per_family.items() for key in set(values) - fields}
    if set(spec.fixed) & {key for values in spec.per_family.values() for key in values}:
        raise ValueError(f"method '{spec.name}': per-family settings may not change its fixed fields")
    if unknown or not set(spec.fixed) <= set(spec.presets):
        raise ValueError(f"method '{spec.name}': presets {sorted(unknown)} are not fields of "
                         f"{spec.config_class.__name__}, or fixed fields are not presets")
    METHODS[spec.name] = spec
    return spec


def method(name: str) -> MethodSpec:
    if name not in METHODS:
        raise ConfigError("method", "unknown method", got=name, allowed=list(METHODS))
    return METHODS[name]


def parse_method_config(name: str, data: Mapping[str, object] | None = None, where: str = "method",
                        source: str | None = None, family: str | None = None) -> Any:
    """The config of method ``name``: its presets and the reference settings of ``family``
    (`MethodSpec.per_family`), overridden by ``data`` (a params.yaml mapping), type-checked by
    `benchmark.config.parse_dataclass`. Errors name the field and what is allowed."""
    spec = method(name)
    data = dict(data or {})
    try:
        parsed = parse_dataclass(spec.config_class, data, where, source or "params")
    except ValueError as exc:  # a config's own __post_init__ check
        raise ConfigError(where, str(exc), source=source) from None
    for key in spec.fixed:
        if key in data and getattr(parsed, key) != spec.presets[key]:
            raise ConfigError(f"{where}.{key}", f"is fixed to {spec.presets[key]!r} for '{name}' (that is what "
                              f"the name means); use another method name instead", got=data[key], source=source)
    reference = spec.per_family.get(family, {}) if family is not None else {}
    registered = {**spec.presets, **reference}
    try:
        return dataclasses.replace(parsed, **{k: v for k, v in registered.items() if k not in data})
    except ValueError as exc:
        raise ConfigError(where, str(exc), source=source) from None


def build_encoder(name: str, obs_dim: int, action_dim: int, config: Any = None) -> TaskEncoder:
    """Construct method ``name`` for the given sizes, with ``config`` or the registered defaults."""
    spec = method(name)
    config = spec.default_config() if config is None else config
    if not isinstance(config, spec.config_class):
        raise TypeError(f"method '{name}' takes a {spec.config_class.__name__}, got {type(config).__name__}")
    return spec.constructor(config, obs_dim, action_dim)


_ABLATION_SWITCHES = ("independence", "consistency", "remapping")

_BUILTIN = (
    MethodSpec("catal", "CATAL", CATALConfig, CATAL,
               description="HSIC independence + Î-gated consistency + remapped reconstruction (the paper)"),
    MethodSpec("catal-i", "CATAL-I", CATALConfig, CATAL, presets={"independence": False},
               fixed=("independence",), description="CATAL without the independence constraint"),
    MethodSpec("catal-c", "CATAL-C", CATALConfig, CATAL, presets={"consistency": False},
               fixed=("consistency",), description="CATAL without the consistency constraint"),
    MethodSpec("catal-r", "CATAL-R", CATALConfig, CATAL, presets={"remapping": False},
               fixed=("remapping",), description="CATAL without remapping (decoder sees z1)"),
    MethodSpec("catal-icr", "CATAL-ICR", CATALConfig, CATAL,
               presets={switch: False for switch in _ABLATION_SWITCHES}, fixed=_ABLATION_SWITCHES,
               description="CATAL without independence, consistency and remapping (Gaussian encoder + decoder)"),
    MethodSpec("pearl", "Offline PEARL", PEARLConfig, OfflinePEARL,
               description="product-of-Gaussians posterior, KL to the prior, trained through the critic"),
    MethodSpec("focal", "FOCAL", FOCALConfig, FOCAL, description="distance metric loss on task codes"),
    MethodSpec("corro", "CORRO", CORROConfig, CORRO, per_family=corro.REFERENCE_BY_FAMILY,
               description="InfoNCE with generated negatives, attention aggregator trained through the critic"),
    MethodSpec("csro", "CSRO", CSROConfig, CSRO, per_family=csro.REFERENCE_BY_FAMILY,
               description="FOCAL's loss + CLUB bound on I(z; s, a)"),
)
for _spec in _BUILTIN:
    register(_spec)
