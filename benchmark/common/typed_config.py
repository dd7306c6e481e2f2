"""Typed parsing of YAML mappings into frozen dataclasses, field by field.

Every config of the suite (profiles, SAC, BRAC, each method's hyper-parameters) is a frozen dataclass; this
module builds one from a parsed YAML mapping and turns every unknown key, wrong type or failed check into a
`ConfigError` that names the file and the dotted field.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any

from benchmark.common.errors import ConfigError


def check_keys(data: Mapping[str, Any], allowed: set[str], where: str, source: str,
                required: set[str] = frozenset()) -> None:
    prefix = f"{where}." if where else ""
    for key in data:
        if key not in allowed:
            raise ConfigError(f"{prefix}{key}", "unknown key", allowed=sorted(allowed), source=source)
    for key in sorted(required):
        if key not in data:
            raise ConfigError(f"{prefix}{key}", "is required", source=source)


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    """``cls``'s field types, resolved once per class: resolving evaluates every string annotation again, and a
    stage's units each parse params.yaml's six profiles."""
    return typing.get_type_hints(cls)


def parse_dataclass(cls: type, data: object, where: str, source: str) -> Any:
    """Build dataclass ``cls`` from a YAML mapping, checking keys and types field by field."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(where, f"must be a mapping of {cls.__name__} fields", got=data, source=source)
    hints = _type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    required = {name for name, f in fields.items()
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    check_keys(data, set(fields), where, source, required=required)
    values = {key: parse_value(hints[key], value, f"{where}.{key}", source) for key, value in data.items()}
    try:
        return cls(**values)
    except ConfigError as exc:  # a dataclass's own __post_init__ check: report it at its place in the file
        raise exc.relocated(f"{where}.{exc.field.rsplit('.', 1)[-1]}", source) from None


def parse_value(annotation: Any, value: object, where: str, source: str) -> Any:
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
        items = tuple(parse_value(args[0], item, f"{where}[{i}]", source) for i, item in enumerate(value))
        if args[0] is str:  # a list of names (families, methods, sets, factors): a repeat would count twice
            for i, item in enumerate(items):
                if item in items[:i]:
                    raise ConfigError(f"{where}[{i}]", "is listed twice; each name may appear once", got=item,
                                      source=source)
        return items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(where, "must be a mapping", got=value, source=source)
        return {str(k): parse_value(args[1], v, f"{where}.{k}", source) for k, v in value.items()}
    if origin in (typing.Union, types.UnionType):
        errors = []
        for option in args:
            if option is type(None):
                if value is None:
                    return None
                continue
            try:
                return parse_value(option, value, where, source)
            except ConfigError as exc:
                errors.append(exc)
        raise errors[0] if errors else ConfigError(where, "must not be null", source=source)
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(where, "is not an allowed value", got=value, allowed=args, source=source)
        return value
    raise TypeError(f"parse_dataclass cannot handle annotation {annotation!r} at {where}")


@dataclasses.dataclass(frozen=True)
class Bound:
    """A numeric bound on a config field: ``value > low`` (``strict``) or ``value >= low``."""

    low: float
    strict: bool = False

    def admits(self, value: float) -> bool:
        return value > self.low if self.strict else value >= self.low

    def __str__(self) -> str:
        return f"{'>' if self.strict else '>='} {self.low:g}"


RANGE_RULES: tuple[tuple[str, Bound], ...] = (
    (r".*hidden_sizes", Bound(1)),
    (r".*_dim", Bound(1)),
    (r"(n|max)_.*|.*_samples", Bound(1)),
    (r".*_steps", Bound(0)),
    (r".*learning_rate", Bound(0, strict=True)),
    (r".*temperature", Bound(0, strict=True)),
    (r".*_std|min_variance|.*_epsilon", Bound(0, strict=True)),
    (r"lambda_.*|.*_lambda|.*_weight", Bound(0)),
)
"""Bounds by field name, for configs that declare none of their own (the methods', built-in and plug-in):
widths and latent sizes >= 1, counts >= 1, step counts >= 0, rates, temperatures and scales > 0, loss
weights >= 0. The first matching pattern applies; a field states its own bound, or ``None`` for none, with
``dataclasses.field(metadata={"bound": Bound(...)})``. Every float must also be finite."""


def _bound_of(field: dataclasses.Field) -> Bound | None:
    if "bound" in field.metadata:
        return field.metadata["bound"]
    for pattern, bound in RANGE_RULES:
        if re.fullmatch(pattern, field.name):
            return bound
    return None


def check_ranges(config: Any, where: str, source: str | None) -> None:
    """Refuse a config field outside its bound (`RANGE_RULES`), or a float that is not finite, with a
    `ConfigError` naming the file and the dotted field. One mechanism for every method's config, so a
    negative width or a zero latent size fails here, not as a traceback or a NaN loss deep in training."""
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        values = value if isinstance(value, tuple) else (value,)
        numbers = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if any(isinstance(v, float) and not math.isfinite(v) for v in numbers):
            raise ConfigError(f"{where}.{field.name}", "must be a finite number", got=value, source=source)
        bound = _bound_of(field)
        if bound is None:
            continue
        if isinstance(value, tuple) and not value:
            # An empty list of widths is no network of that width but none at all (a linear map): refused, as
            # SAC's and BRAC's own lists refuse it.
            raise ConfigError(f"{where}.{field.name}", f"must list at least one entry, every entry {bound}",
                              got=list(value), source=source)
        if not numbers:
            continue
        if not all(bound.admits(v) for v in numbers):
            what = "every entry must be" if isinstance(value, tuple) else "must be"
            raise ConfigError(f"{where}.{field.name}", f"{what} {bound}", got=value, source=source)
