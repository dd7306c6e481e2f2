"""params.yaml: profiles, their typed configuration, and validation with errors that name the field.

params.yaml has four top-level keys: ``profile`` (the one `dvc repro` and `make replicate` run),
``families`` and ``methods`` (the grid's task families and registered methods, in every profile: DVC cannot
iterate over a list chosen through another parameter, so the lists are not per profile) and ``profiles``
(name -> sections). Each section is parsed into a frozen dataclass below; unknown keys, wrong
types and out-of-range values raise a `ConfigError` that names the file and the dotted field.
Defaults in the dataclasses are the protocol of docs/protocol.md; params.yaml states every value anyway so that
a reader sees a profile in one place.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from benchmark.common.devices import DEVICE_PATTERN
from benchmark.common.errors import ConfigError
from benchmark.common.typed_config import check_keys, parse_dataclass, parse_value
from benchmark.common.yaml_files import load_yaml
from benchmark.data.config import CollectConfig
from benchmark.learning.config import MetaTrainConfig
from benchmark.tasks.config import ProbeConfig, RolloutConfig, SplitConfig
from benchmark.tasks.families import FAMILIES, HORIZON
from benchmark.tasks.manifest import TEST_SETS

PROFILES = ("smoke", "mini", "paper")
"""The profiles the pipeline knows. A params file may define others; these three must exist."""

PROFILE_SECTIONS = ("seed", "seeds", "splits", "rollout", "collect", "metatrain")
"""What every profile must state: a missing or empty one would silently run at the dataclasses' defaults,
which are the paper's sizes."""
SPLIT_SIZES = ("n_train", "n_recombination", "n_id", "n_ood")
"""What every profile's ``splits`` must state: a missing size would silently be the paper's 20 tasks."""


@dataclass(frozen=True)
class ProfileConfig:
    """Everything one profile fixes."""

    seed: int = 0
    """Root seed; every random stream of the run is spawned from it (docs/protocol.md, "Seeds")."""
    splits: SplitConfig = field(default_factory=SplitConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    collect: CollectConfig = field(default_factory=CollectConfig)
    metatrain: MetaTrainConfig = field(default_factory=MetaTrainConfig)
    seeds: int = 1
    """Independent training seeds per method and family (docs/protocol.md, "Seeds": 1 smoke, 3 mini, 5 paper)."""
    curve_sets: tuple[str, ...] = TEST_SETS
    """Test sets evaluated along the learning curve (the final evaluation covers every test and probe set)."""
    method_configs: dict[str, dict[str, object]] = field(default_factory=dict)
    """Per-method overrides of the registered configs, by registry name (``catal: {lambda_indep: 5.0}``). A
    method without an entry runs with its registered defaults."""
    workers: int = 0
    """Parallel processes for the seeds of a grid cell; 0 = one per CPU core. Never changes a result."""
    identifiability_steps: int = 2000
    """Encoder steps on the synthetic identifiability testbed (`benchmark.testbed`): its
    own size, the same in every profile but smoke, so a profile's table is the testbed's (docs/protocol.md,
    "CATAL's readings")."""
    familywise: str = "holm"
    """The multiplicity rule over every testable paper claim at once, reported beside the primary rule (one
    family per cell): ``holm`` or ``bh``, Benjamini-Hochberg (docs/statistics.md, "The other multiplicity rules,
    beside the primary one")."""


@dataclass(frozen=True)
class Params:
    """A parsed params file: the selected profile name and every profile."""

    profile: str
    families: tuple[str, ...]
    methods: tuple[str, ...]
    profiles: dict[str, ProfileConfig]
    source: str
    plugins: tuple[str, ...] = ()
    """Modules imported before the methods are checked, each registering methods of the user's own package
    (`benchmark.learning.registry.load_plugins`); installed packages may also use the entry-point group."""

    def selected(self, name: str | None = None) -> ProfileConfig:
        """The profile called ``name``, or the file's selected profile when ``name`` is None."""
        name = self.profile if name is None else name
        if name not in self.profiles:
            raise ConfigError("profile", "unknown profile", got=name, allowed=sorted(self.profiles), source=self.source)
        return self.profiles[name]


def load_params(path: str | Path = "params.yaml") -> Params:
    """Read and validate a params file."""
    source = str(path)
    raw = load_yaml(path)
    if not isinstance(raw, dict):
        raise ConfigError("params", "must be a mapping with keys 'profile', 'families', 'methods' and 'profiles'",
                          source=source)
    check_keys(raw, {"profile", "families", "methods", "profiles", "plugins"}, "", source,
                required={"profile", "families", "methods", "profiles"})
    families = parse_value(tuple[str, ...], raw["families"], "families", source)
    if not families:
        raise ConfigError("families", "must list at least one family", source=source)
    for i, family in enumerate(families):
        if family not in FAMILIES:
            raise ConfigError(f"families[{i}]", "unknown family", got=family, allowed=sorted(FAMILIES), source=source)
    methods = parse_value(tuple[str, ...], raw["methods"], "methods", source)
    plugins = parse_value(tuple[str, ...], raw.get("plugins") or [], "plugins", source)
    from benchmark.learning.registry import METHODS, load_plugins  # importing the registry imports no method

    load_plugins(plugins, source)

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
    for name, body in profiles_raw.items():
        _check_sections(body, f"profiles.{name}", source)
    profiles = {
        str(name): _validate_profile(parse_dataclass(ProfileConfig, body, f"profiles.{name}", source),
                                     f"profiles.{name}", source, families)
        for name, body in profiles_raw.items()
    }
    selected = raw["profile"]
    if selected not in profiles:
        raise ConfigError("profile", "must name a defined profile", got=selected, allowed=sorted(profiles),
                          source=source)
    return Params(profile=selected, families=families, methods=methods, profiles=profiles, source=source,
                  plugins=plugins)


def check_method_configs(params: Params) -> None:
    """Parse every profile's method configs against the methods' config classes.

    Not part of `load_params`: the classes live beside the methods' torch code, and the light stages (tables,
    statistics, figures, report) read params.yaml without importing torch. The commands that train call it
    before any work starts, so a bad method config still fails at once, naming its field.
    """
    from benchmark.learning.registry import parse_method_config

    for profile_name, profile in params.profiles.items():
        for name, overrides in profile.method_configs.items():
            for family in params.families:  # reference settings differ per family (`MethodSpec.per_family`)
                parse_method_config(name, overrides, where=f"profiles.{profile_name}.method_configs.{name}",
                                    source=params.source, family=family)


def _check_sections(body: object, where: str, source: str) -> None:
    """Every `PROFILE_SECTIONS` entry is present, and the mapping ones are not empty."""
    if not isinstance(body, dict) or not body:
        raise ConfigError(where, f"must be a mapping that states {', '.join(PROFILE_SECTIONS)}", got=body,
                          source=source)
    for section in PROFILE_SECTIONS:
        if section not in body:
            raise ConfigError(f"{where}.{section}", "is required (a missing section would run at the paper's "
                              "default sizes)", source=source)
        if section not in ("seed", "seeds") and not body[section]:
            raise ConfigError(f"{where}.{section}", "must not be empty (an empty section would run at the "
                              "paper's default sizes)", got=body[section], source=source)
    splits = body["splits"]
    for size in SPLIT_SIZES:
        if isinstance(splits, dict) and size not in splits:
            raise ConfigError(f"{where}.splits.{size}", "is required (a missing size would silently be the "
                              "paper's 20 tasks)", source=source)


def _validate_profile(profile: ProfileConfig, where: str, source: str,
                      families: tuple[str, ...] = tuple(FAMILIES)) -> ProfileConfig:
    """Range checks that types alone do not express; probe factors are checked against ``families``."""
    _require(profile.seed >= 0, f"{where}.seed", "must be a non-negative integer", profile.seed, source)
    _require(profile.familywise in ("holm", "bh"), f"{where}.familywise", "must be 'holm' or 'bh'",
             profile.familywise, source)
    splits = profile.splits
    for name in ("n_train", "n_recombination", "n_id", "n_ood"):
        _require(getattr(splits, name) >= 0, f"{where}.splits.{name}", "must be a non-negative integer",
                 getattr(splits, name), source)
    _require(splits.n_train >= 1, f"{where}.splits.n_train", "must be at least 1", splits.n_train, source)
    for name in ("n_recombination", "n_id", "n_ood"):  # every table column and statistic needs each test set
        _require(getattr(splits, name) >= 1, f"{where}.splits.{name}", "must be at least 1 (each test set needs "
                 "a task)", getattr(splits, name), source)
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
        _check_probe_factors(probe, probe_where, source, families)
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
    # Every episode lasts at most HORIZON steps, so this many steps always complete enough trajectories; on a
    # family whose episodes never end early fewer steps never do. A grid of families that can end early
    # (walker's falls) may need fewer, and the collector refuses a task that completed too few, naming the field.
    if not all(_ends_early(family) for family in families):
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
    _require(profile.identifiability_steps >= 1, f"{where}.identifiability_steps", "must be at least 1 (0 would "
             "score untrained encoders as results)", profile.identifiability_steps, source)
    _require(bool(profile.curve_sets), f"{where}.curve_sets", "must list at least one test set", [], source)
    for i, set_name in enumerate(profile.curve_sets):
        if set_name not in TEST_SETS:
            raise ConfigError(f"{where}.curve_sets[{i}]", "unknown test set", got=set_name, allowed=TEST_SETS,
                              source=source)
    for name, overrides in profile.method_configs.items():
        if not isinstance(overrides, dict):
            raise ConfigError(f"{where}.method_configs.{name}", "must be a mapping of the method's config fields "
                              "({} for the registered defaults)", got=overrides, source=source)
    _require(profile.workers >= 0, f"{where}.workers", "must be 0 (one per core) or more", profile.workers, source)
    _require(profile.rollout.episodes_per_task >= 1, f"{where}.rollout.episodes_per_task", "must be at least 1",
             profile.rollout.episodes_per_task, source)
    return profile


def _ends_early(family: str) -> bool:
    """Whether ``family``'s episodes can end before HORIZON (a family that does not say so is taken not to)."""
    return bool(FAMILIES[family].env_kwargs.get("terminate_when_unhealthy", False))


def _check_probe_factors(probe: ProbeConfig, where: str, source: str, families: tuple[str, ...]) -> None:
    """A probe's factors exist where it applies: on each family it lists, and for ``all`` on at least one of
    the grid's families (otherwise a misspelt factor would make the probe apply nowhere and its set vanish).
    Explicit values are distinct, so that no probe task is drawn twice."""
    targets = families if "all" in probe.families else tuple(f for f in probe.families if f in FAMILIES)
    known = sorted({factor for family in targets for factor in FAMILIES[family].factor_names})
    for kind, names in (("values", tuple(probe.values)), ("vary", probe.vary)):
        for name in names:
            if "all" in probe.families:
                ok = name in known
            else:
                ok = all(name in FAMILIES[family].factor_names for family in targets)
            if not ok:
                raise ConfigError(f"{where}.{kind}.{name}", "unknown factor of the probe's families", got=name,
                                  allowed=known, source=source)
    for name, values in probe.values.items():
        _require(bool(values), f"{where}.values.{name}", "must list at least one value", list(values), source)
        for i, value in enumerate(values):
            _require(value not in values[:i], f"{where}.values.{name}[{i}]", "is listed twice", value, source)


def _require(condition: bool, field_name: str, problem: str, got: object, source: str) -> None:
    if not condition:
        raise ConfigError(field_name, problem, got=got, source=source)


