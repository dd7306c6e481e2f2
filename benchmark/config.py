"""params.yaml: profiles, their typed configuration, and validation with errors that name the field.

params.yaml has four top-level keys: ``profile`` (the one `dvc repro` and `make replicate` run),
``families`` and ``methods`` (the grid's task families and registered methods, in every profile: DVC cannot
iterate over a list chosen through another parameter, so the lists are not per profile) and ``profiles``
(name -> sections). Each section is parsed into a frozen dataclass below; unknown keys, wrong
types and out-of-range values raise a `ConfigError` that names the file and the dotted field.
Defaults in the dataclasses are the protocol of DESIGN.md; params.yaml states every value anyway so that
a reader sees a profile in one place.
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from benchmark.errors import ConfigError
from benchmark.families import FAMILIES, HORIZON
from benchmark.sac import SACConfig
from benchmark.tasks import TEST_SETS
from benchmark.training import MetaTrainConfig

PROFILES = ("smoke", "mini", "paper")
"""The profiles the pipeline knows. A params file may define others; these three must exist."""
DEVICE_PATTERN = r"cpu|cuda(:[0-9]+)?"
"""The devices a profile may name (``collect.device``, ``metatrain.device``)."""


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
    """Sizes of the task sets of each family (DESIGN.md, "Settings")."""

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


@dataclass(frozen=True)
class CollectConfig:
    """Offline data collection (DESIGN.md, "Offline data"): per task, SAC for ``sac_steps`` environment steps,
    then ``n_trajectories`` whole trajectories drawn uniformly from everything it experienced."""

    sac_steps: int = 100_000
    """Environment steps of SAC training per task (UTD 1: one update per step after warm-up)."""
    warmup_steps: int = 5_000
    """Initial steps with uniformly random actions before SAC's policy acts (and updates start)."""
    n_trajectories: int = 200
    """Trajectories kept per task (the paper: 200)."""
    batch_tasks: int = 8
    """Tasks trained together in one process with stacked weights (1 = one task per process)."""
    workers: int = 0
    """Parallel processes; 0 = one per CPU core. Never changes the data, only the wall-clock."""
    torch_threads: int = 1
    """Torch threads per process; recorded, because results differ between thread counts."""
    device: str = "cpu"
    """Where the SAC updates run: ``cpu``, or ``cuda`` / ``cuda:N`` when a GPU exists. Recorded with the data,
    because results differ between devices."""
    sac: SACConfig = field(default_factory=SACConfig)
    """The SAC agent's hyper-parameters."""


@dataclass(frozen=True)
class ProfileConfig:
    """Everything one profile fixes."""

    seed: int = 0
    """Root seed; every random stream of the run is spawned from it (DESIGN.md, "Determinism")."""
    splits: SplitConfig = field(default_factory=SplitConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    collect: CollectConfig = field(default_factory=CollectConfig)
    metatrain: MetaTrainConfig = field(default_factory=MetaTrainConfig)
    seeds: int = 1
    """Independent training seeds per method and family (DESIGN.md: 1 smoke, 3 mini, 5 paper)."""
    curve_sets: tuple[str, ...] = TEST_SETS
    """Test sets evaluated along the learning curve (the final evaluation covers every test and probe set)."""
    method_configs: dict[str, dict[str, object]] = field(default_factory=dict)
    """Per-method overrides of the registered configs, by registry name (``catal: {lambda_indep: 5.0}``). Every
    method of the grid has an entry (``{}`` for none): each DVC cell stage depends on its own entry only."""
    workers: int = 0
    """Parallel processes for the seeds of a grid cell; 0 = one per CPU core. Never changes a result."""


@dataclass(frozen=True)
class Params:
    """A parsed params file: the selected profile name and every profile."""

    profile: str
    families: tuple[str, ...]
    methods: tuple[str, ...]
    profiles: dict[str, ProfileConfig]
    source: str

    def selected(self, name: str | None = None) -> ProfileConfig:
        """The profile called ``name``, or the file's selected profile when ``name`` is None."""
        name = self.profile if name is None else name
        if name not in self.profiles:
            raise ConfigError("profile", "unknown profile", got=name, allowed=sorted(self.profiles), source=self.source)
        return self.profiles[name]


def load_params(path: str | Path = "params.yaml") -> Params:
    """Read and validate a params file."""
    source = str(path)
    try:
        raw = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("params", "file not found", source=source) from None
    except yaml.YAMLError as exc:
        raise ConfigError("params", f"is not valid YAML: {exc}", source=source) from None
    if not isinstance(raw, dict):
        raise ConfigError("params", "must be a mapping with keys 'profile', 'families', 'methods' and 'profiles'",
                          source=source)
    _check_keys(raw, {"profile", "families", "methods", "profiles"}, "", source,
                required={"profile", "families", "methods", "profiles"})
    families = _parse_value(tuple[str, ...], raw["families"], "families", source)
    if not families:
        raise ConfigError("families", "must list at least one family", source=source)
    for i, family in enumerate(families):
        if family not in FAMILIES:
            raise ConfigError(f"families[{i}]", "unknown family", got=family, allowed=sorted(FAMILIES), source=source)
    methods = _parse_value(tuple[str, ...], raw["methods"], "methods", source)
    from benchmark.methods import METHODS  # the registry imports this module

    for i, name in enumerate(methods):
        if name not in METHODS:
            raise ConfigError(f"methods[{i}]", "unknown method", got=name, allowed=list(METHODS), source=source)
    if not methods:
        raise ConfigError("methods", "must list at least one method", source=source)
    profiles_raw = raw["profiles"]
    if not isinstance(profiles_raw, dict) or not profiles_raw:
        raise ConfigError("profiles", "must be a non-empty mapping of profile name -> settings", source=source)
    missing = [p for p in PROFILES if p not in profiles_raw]
    if missing:
        raise ConfigError("profiles", f"profile '{missing[0]}' is missing", allowed=PROFILES, source=source)
    profiles = {
        str(name): _validate_profile(parse_dataclass(ProfileConfig, body, f"profiles.{name}", source),
                                     f"profiles.{name}", source)
        for name, body in profiles_raw.items()
    }
    selected = raw["profile"]
    if selected not in profiles:
        raise ConfigError("profile", "must name a defined profile", got=selected, allowed=sorted(profiles),
                          source=source)
    for name, profile in profiles.items():
        missing = [m for m in methods if m not in profile.method_configs]
        if missing:
            raise ConfigError(f"profiles.{name}.method_configs", f"has no entry for method '{missing[0]}' (give "
                              "'{}' for the registered defaults)", source=source)
    return Params(profile=selected, families=families, methods=methods, profiles=profiles, source=source)


def _validate_profile(profile: ProfileConfig, where: str, source: str) -> ProfileConfig:
    """Range checks that types alone do not express."""
    splits = profile.splits
    for name in ("n_train", "n_recombination", "n_id", "n_ood"):
        _require(getattr(splits, name) >= 0, f"{where}.splits.{name}", "must be a non-negative integer",
                 getattr(splits, name), source)
    _require(splits.n_train >= 1, f"{where}.splits.n_train", "must be at least 1", splits.n_train, source)
    _require(splits.n_levels >= 2, f"{where}.splits.n_levels", "must be at least 2", splits.n_levels, source)
    _require(0 <= splits.decimals <= 12, f"{where}.splits.decimals", "must be between 0 and 12", splits.decimals,
             source)
    for probe_name, probe in splits.probes.items():
        probe_where = f"{where}.splits.probes.{probe_name}"
        if bool(probe.values) == bool(probe.vary):
            raise ConfigError(probe_where, "give exactly one of 'values' or 'vary'", source=source)
        if probe.vary:
            _require(probe.n_tasks >= 1, f"{probe_where}.n_tasks", "must be at least 1 when 'vary' is given",
                     probe.n_tasks, source)
        for i, family in enumerate(probe.families):
            if family != "all" and family not in FAMILIES:
                raise ConfigError(f"{probe_where}.families[{i}]", "unknown family", got=family,
                                  allowed=["all", *sorted(FAMILIES)], source=source)
    collect = profile.collect
    for name in ("sac_steps", "n_trajectories", "batch_tasks", "torch_threads"):
        _require(getattr(collect, name) >= 1, f"{where}.collect.{name}", "must be at least 1",
                 getattr(collect, name), source)
    _require(0 <= collect.warmup_steps < collect.sac_steps, f"{where}.collect.warmup_steps",
             "must be non-negative and smaller than sac_steps", collect.warmup_steps, source)
    _require(re.fullmatch(DEVICE_PATTERN, collect.device) is not None, f"{where}.collect.device",
             "must be 'cpu', 'cuda' or 'cuda:N'", collect.device, source)
    _require(collect.workers >= 0, f"{where}.collect.workers", "must be 0 (one per core) or more", collect.workers,
             source)
    # Every episode lasts at most HORIZON steps, so this many steps always complete enough trajectories.
    _require(collect.sac_steps >= collect.n_trajectories * HORIZON, f"{where}.collect.sac_steps",
             f"must be at least n_trajectories x {HORIZON} = {collect.n_trajectories * HORIZON} so that SAC "
             f"completes enough trajectories", collect.sac_steps, source)
    metatrain = profile.metatrain
    for name in ("meta_batch_tasks", "context_size", "batch_per_task", "eval_every", "eval_episodes",
                 "score_last_k", "checkpoint_every", "log_every", "torch_threads", "meta_steps"):
        _require(getattr(metatrain, name) >= 1, f"{where}.metatrain.{name}", "must be at least 1",
                 getattr(metatrain, name), source)
    _require(metatrain.seed_batch >= 1, f"{where}.metatrain.seed_batch", "must be at least 1 (1 = one seed per "
             "process)", metatrain.seed_batch, source)
    _require(re.fullmatch(DEVICE_PATTERN, metatrain.device) is not None, f"{where}.metatrain.device",
             "must be 'cpu', 'cuda' or 'cuda:N'", metatrain.device, source)
    for name in ("pretrain_steps", "behaviour_steps"):
        _require(getattr(metatrain, name) >= 0, f"{where}.metatrain.{name}", "must be a non-negative integer",
                 getattr(metatrain, name), source)
    _require(profile.seeds >= 1, f"{where}.seeds", "must be at least 1", profile.seeds, source)
    for i, set_name in enumerate(profile.curve_sets):
        if set_name not in TEST_SETS:
            raise ConfigError(f"{where}.curve_sets[{i}]", "unknown test set", got=set_name, allowed=TEST_SETS,
                              source=source)
    from benchmark.methods import parse_method_config  # the registry imports this module

    for name, overrides in profile.method_configs.items():
        parse_method_config(name, overrides, where=f"{where}.method_configs.{name}", source=source)
    _require(profile.workers >= 0, f"{where}.workers", "must be 0 (one per core) or more", profile.workers, source)
    _require(profile.rollout.episodes_per_task >= 1, f"{where}.rollout.episodes_per_task", "must be at least 1",
             profile.rollout.episodes_per_task, source)
    return profile


def _require(condition: bool, field_name: str, problem: str, got: object, source: str) -> None:
    if not condition:
        raise ConfigError(field_name, problem, got=got, source=source)


def _check_keys(data: Mapping[str, Any], allowed: set[str], where: str, source: str,
                required: set[str] = frozenset()) -> None:
    prefix = f"{where}." if where else ""
    for key in data:
        if key not in allowed:
            raise ConfigError(f"{prefix}{key}", "unknown key", allowed=sorted(allowed), source=source)
    for key in sorted(required):
        if key not in data:
            raise ConfigError(f"{prefix}{key}", "is required", source=source)


def parse_dataclass(cls: type, data: object, where: str, source: str) -> Any:
    """Build dataclass ``cls`` from a YAML mapping, checking keys and types field by field."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(where, f"must be a mapping of {cls.__name__} fields", got=data, source=source)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    required = {name for name, f in fields.items()
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    _check_keys(data, set(fields), where, source, required=required)
    values = {key: _parse_value(hints[key], value, f"{where}.{key}", source) for key, value in data.items()}
    try:
        return cls(**values)
    except ConfigError as exc:  # a dataclass's own __post_init__ check: report it at its place in the file
        raise exc.relocated(f"{where}.{exc.field.rsplit('.', 1)[-1]}", source) from None


def _parse_value(annotation: Any, value: object, where: str, source: str) -> Any:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if dataclasses.is_dataclass(annotation):
        return parse_dataclass(annotation, value, where, source)
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(where, "must be true or false", got=value, source=source)
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(where, "must be an integer", got=value, source=source)
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(where, "must be a number", got=value, source=source)
        return float(value)
    if annotation is object:  # checked later by whoever owns the value (method configs: the registry)
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(where, "must be a string", got=value, source=source)
        return value
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        if not isinstance(value, list):
            raise ConfigError(where, "must be a list", got=value, source=source)
        return tuple(_parse_value(args[0], item, f"{where}[{i}]", source) for i, item in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(where, "must be a mapping", got=value, source=source)
        return {str(k): _parse_value(args[1], v, f"{where}.{k}", source) for k, v in value.items()}
    if origin in (typing.Union, types.UnionType):
        errors = []
        for option in args:
            if option is type(None):
                if value is None:
                    return None
                continue
            try:
                return _parse_value(option, value, where, source)
            except ConfigError as exc:
                errors.append(exc)
        raise errors[0] if errors else ConfigError(where, "must not be null", source=source)
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(where, "is not an allowed value", got=value, allowed=args, source=source)
        return value
    raise TypeError(f"parse_dataclass cannot handle annotation {annotation!r} at {where}")


def resolve_device(name: str, field_name: str) -> Any:
    """The ``torch.device`` a config names; a GPU that this machine lacks is a `ConfigError` naming the field,
    raised before any work starts rather than deep inside the first tensor operation."""
    import torch  # here, so that reading a params file does not need torch

    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(field_name, "names a GPU, but torch finds no CUDA device on this machine", got=name,
                          allowed=["cpu"])
    return device
