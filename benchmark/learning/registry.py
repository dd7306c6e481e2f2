"""The registry of task-representation methods: name -> config class + constructor.

Adding a method is one module implementing `benchmark.learning.task_encoder.TaskEncoder` and one `register`
call; every grid, table and contract test then includes it (docs/architecture.md, "Adding a method").
CATAL's ablations are entries with preset switches, not copies: ``catal-i`` is
``CATALConfig(independence=False)``, and a params file cannot switch the independence term back on under that
name (`MethodSpec.fixed`).

The built-in methods are registered by import path ("catal.method:CATAL") and imported on first use, so that
listing the methods, their labels and their order, which the light stages (tables, report) and params
validation need, never imports torch.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from benchmark.common.errors import ConfigError
from benchmark.common.typed_config import check_ranges, parse_dataclass

if TYPE_CHECKING:
    from benchmark.learning.task_encoder import TaskEncoder


def _resolve(target: object, owner: str = "method", what: str = "import path") -> Any:
    """``target`` itself, or the object a "module:attribute" string names (imported now). A path that does not
    import is a `ConfigError` naming ``owner``'s ``what`` and the path, not a traceback from inside importlib."""
    if not isinstance(target, str):
        return target
    module, _, attribute = target.partition(":")
    try:
        return getattr(importlib.import_module(module), attribute)
    except (Exception, SystemExit) as exc:  # noqa: BLE001  (ImportError, AttributeError, the module's own error)
        raise ConfigError(owner, f"its {what} cannot be imported ({type(exc).__name__}: {exc})",
                          got=target) from None


@dataclass(frozen=True)
class MethodSpec:
    """A registered method."""

    name: str
    """Registry key, used on the command line, in params.yaml and in result files (``catal-icr``)."""
    label: str
    """Row label in tables (the paper's: ``CATAL-ICR``, ``Offline PEARL``)."""
    config: type | str
    """Frozen dataclass of the method's hyper-parameters, or its import path ("catal.method:CATALConfig")."""
    build: Callable[[Any, int, int], TaskEncoder] | str
    """``build(config, obs_dim, action_dim)``, or its import path ("catal.method:CATAL")."""
    presets: Mapping[str, object] = field(default_factory=dict)
    """Config fields that differ from ``config_class``'s defaults under this name."""
    fixed: tuple[str, ...] = ()
    """Preset fields that define the entry (an ablation's switches); a params file may not change them."""
    per_family: Mapping[str, Mapping[str, object]] | str = field(default_factory=dict)
    """The method's reference settings by family name (CORRO's and CSRO's per-environment sizes and weights),
    or their import path: applied over the presets and under a params file's values (`parse_method_config`
    with ``family``). A family without an entry keeps the config's defaults."""
    description: str = ""
    reference: bool = False
    """A reference policy (task-blind, oracle: `benchmark.learning.references`), not a method: it runs on the
    grid like one, but tables and statistics show it as a bound and keep it out of the paper's claims."""
    privileged: bool = False
    """Receives the true task factors (`benchmark.pipeline.runs.load_data`); allowed for references only."""

    def __post_init__(self) -> None:
        if self.privileged and not self.reference:
            raise ValueError(f"method '{self.name}': only a reference policy may see the true task factors")

    @property
    def source_module(self) -> str:
        """The module that defines the method's encoder (its code identity starts there), without importing
        a method registered by path."""
        return self.build.partition(":")[0] if isinstance(self.build, str) else self.build.__module__

    @property
    def config_class(self) -> type:
        """The config dataclass (imported on first use when registered by path)."""
        return _resolve(self.config, f"method '{self.name}'", "config")

    @property
    def constructor(self) -> Callable[[Any, int, int], TaskEncoder]:
        """The encoder's constructor (imported on first use when registered by path)."""
        return _resolve(self.build, f"method '{self.name}'", "build")

    def reference_settings(self, family: str | None) -> Mapping[str, object]:
        """The reference settings of ``family`` (empty for none, or when ``family`` is None)."""
        return _resolve(self.per_family, f"method '{self.name}'", "per_family").get(family, {}) \
            if family is not None else {}

    def default_config(self, family: str | None = None) -> Any:
        """The registered config: presets, then the reference settings of ``family`` (if it has any)."""
        return self.config_class(**{**self.presets, **self.reference_settings(family)})

    def check(self) -> None:
        """Presets and per-family settings must be fields of the config, fixed fields presets, and no family
        may change a fixed field (imports a path-registered method)."""
        fields = {f.name for f in dataclasses.fields(self.config_class)}
        per_family = _resolve(self.per_family, f"method '{self.name}'", "per_family")
        unknown = set(self.presets) - fields
        unknown |= {f"{family}.{key}" for family, values in per_family.items() for key in set(values) - fields}
        if set(self.fixed) & {key for values in per_family.values() for key in values}:
            raise ValueError(f"method '{self.name}': per-family settings may not change its fixed fields")
        if unknown or not set(self.fixed) <= set(self.presets):
            raise ValueError(f"method '{self.name}': presets {sorted(unknown)} are not fields of "
                             f"{self.config_class.__name__}, or fixed fields are not presets")


METHODS: dict[str, MethodSpec] = {}
"""Every registered method by name, in registration order (the order of tables)."""


def register(spec: MethodSpec, replace: bool = False) -> MethodSpec:
    """Add ``spec`` to `METHODS`; re-registering a name needs ``replace=True``."""
    if spec.name in METHODS and not replace:
        raise ValueError(f"method '{spec.name}' is already registered")
    if not isinstance(spec.config, str):  # a path-registered method is checked when first used
        spec.check()
    METHODS[spec.name] = spec
    return spec


ENTRY_POINT_GROUP = "catal_bench.methods"
"""The entry-point group through which an installed package registers methods: each entry names a module
(importing it registers its methods) or a `MethodSpec`."""


def load_plugins(modules: Sequence[str] = (), source: str | None = None) -> None:
    """Register the methods of the installed ``catal_bench.methods`` entry points, then import ``modules``
    (params.yaml's ``plugins``), each of which registers its methods when imported. Idempotent: Python
    imports a module once, and an entry point's spec is registered once."""
    for entry in sorted(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            loaded = entry.load()
        except (Exception, SystemExit) as exc:  # noqa: BLE001  (a broken plug-in, or one calling sys.exit)
            raise ConfigError(f"entry point {ENTRY_POINT_GROUP}:{entry.name}", f"cannot be loaded ({exc})") from None
        if isinstance(loaded, MethodSpec) and METHODS.get(loaded.name) is not loaded:
            register(loaded)
    for i, module in enumerate(modules):
        try:
            importlib.import_module(module)
        except (Exception, SystemExit) as exc:  # noqa: BLE001  (ImportError, its own error, or sys.exit)
            raise ConfigError(f"plugins[{i}]", f"cannot be imported ({type(exc).__name__}: {exc})", got=module,
                              source=source) from None


def method(name: str) -> MethodSpec:
    if name not in METHODS:
        raise ConfigError("method", "unknown method", got=name, allowed=list(METHODS))
    return METHODS[name]


def parse_method_config(name: str, data: Mapping[str, object] | None = None, where: str = "method",
                        source: str | None = None, family: str | None = None) -> Any:
    """The config of method ``name``: its presets and the reference settings of ``family``
    (`MethodSpec.per_family`), overridden by ``data`` (a params.yaml mapping), type-checked by
    `benchmark.common.typed_config.parse_dataclass`, then range-checked (`check_ranges`). Errors name the
    field and what is allowed."""
    spec = method(name)
    spec.check()
    data = dict(data or {})
    try:
        parsed = parse_dataclass(spec.config_class, data, where, source or "params")
    except ValueError as exc:  # a config's own __post_init__ check
        raise ConfigError(where, str(exc), source=source) from None
    for key in spec.fixed:
        if key in data and getattr(parsed, key) != spec.presets[key]:
            raise ConfigError(f"{where}.{key}", f"is fixed to {spec.presets[key]!r} for '{name}' (that is what "
                              f"the name means); use another method name instead", got=data[key], source=source)
    registered = {**spec.presets, **spec.reference_settings(family)}
    try:
        config = dataclasses.replace(parsed, **{k: v for k, v in registered.items() if k not in data})
    except ValueError as exc:
        raise ConfigError(where, str(exc), source=source) from None
    check_ranges(config, where, source)
    return config


def build_encoder(name: str, obs_dim: int, action_dim: int, config: Any = None) -> TaskEncoder:
    """Construct method ``name`` for the given sizes, with ``config`` or the registered defaults."""
    spec = method(name)
    config = spec.default_config() if config is None else config
    if not isinstance(config, spec.config_class):
        raise TypeError(f"method '{name}' takes a {spec.config_class.__name__}, got {type(config).__name__}")
    return spec.constructor(config, obs_dim, action_dim)


_ABLATION_SWITCHES = ("independence", "consistency", "remapping")
_CATAL = ("catal.method:CATALConfig", "catal.method:CATAL")
TESTBED_SELECTED: dict[str, dict[str, object]] = {
    "catal": {"lambda_kl": 0.3, "lambda_indicator_prior": 0.0},
    "catal-i": {"lambda_kl": 0.3, "lambda_indicator_prior": 0.3},
    "catal-c": {"lambda_kl": 0.3, "lambda_indicator_prior": 0.0},
    "catal-r": {"lambda_kl": 0.3, "lambda_indicator_prior": 0.3},
    "catal-icr": {"lambda_kl": 0.3},
}
"""Each CATAL variant's weight of the prior p(z) and of the guard on Î, as `testbed-select` chose them on the
tuning instances (``results/testbed-selection/chosen.json``, which a test keeps these equal to;
docs/decisions/0018-testbed-selection.md). The paper gives no values, so this procedure is how the suite sets
them, for the testbed and the real families alike. The baselines keep their authors' settings on the real
families; their own testbed selection applies to their testbed rows only."""

_BUILTIN = (
    MethodSpec("catal", "CATAL", *_CATAL, presets=TESTBED_SELECTED["catal"],
               description="HSIC independence + Î-gated consistency + remapped reconstruction (the paper)"),
    MethodSpec("catal-i", "CATAL-I", *_CATAL, presets={"independence": False, **TESTBED_SELECTED["catal-i"]},
               fixed=("independence",), description="CATAL without the independence constraint"),
    MethodSpec("catal-c", "CATAL-C", *_CATAL, presets={"consistency": False, **TESTBED_SELECTED["catal-c"]},
               fixed=("consistency",), description="CATAL without the consistency constraint"),
    MethodSpec("catal-r", "CATAL-R", *_CATAL, presets={"remapping": False, **TESTBED_SELECTED["catal-r"]},
               fixed=("remapping",), description="CATAL without remapping (decoder sees z1)"),
    MethodSpec("catal-icr", "CATAL-ICR", *_CATAL,
               presets={**{switch: False for switch in _ABLATION_SWITCHES}, **TESTBED_SELECTED["catal-icr"]},
               fixed=_ABLATION_SWITCHES,
               description="CATAL without independence, consistency and remapping (Gaussian encoder + decoder)"),
    MethodSpec("pearl", "Offline PEARL", "baselines.pearl:PEARLConfig", "baselines.pearl:OfflinePEARL",
               description="product-of-Gaussians posterior, KL to the prior, trained through the critic"),
    MethodSpec("focal", "FOCAL", "baselines.focal:FOCALConfig", "baselines.focal:FOCAL",
               description="distance metric loss on task codes"),
    MethodSpec("corro", "CORRO", "baselines.corro:CORROConfig", "baselines.corro:CORRO",
               per_family="baselines.corro:REFERENCE_BY_FAMILY",
               description="InfoNCE with generated negatives, attention aggregator trained through the critic"),
    MethodSpec("csro", "CSRO", "baselines.csro:CSROConfig", "baselines.csro:CSRO",
               per_family="baselines.csro:REFERENCE_BY_FAMILY",
               description="FOCAL's loss + CLUB bound on I(z; s, a)"),
)
_REFERENCE = ("benchmark.learning.references:ReferenceConfig",)
_REFERENCES = (
    MethodSpec("task-blind", "Task-blind", *_REFERENCE, "benchmark.learning.references:TaskBlind", reference=True,
               description="reference: the policy gets a constant code (what is possible without task inference)"),
    MethodSpec("oracle", "Oracle", *_REFERENCE, "benchmark.learning.references:Oracle", reference=True,
               privileged=True, description="reference: the policy gets the true factors, normalised to the "
               "training ranges (what perfect task inference buys)"),
)
for _spec in (*_BUILTIN, *_REFERENCES):
    register(_spec)


def reference_names() -> tuple[str, ...]:
    """The registered reference policies, in registry order (tables list them apart from the methods)."""
    return tuple(name for name, spec in METHODS.items() if spec.reference)
