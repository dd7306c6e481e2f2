"""Reading YAML files strictly: a duplicate key is refused, and a syntax error names the file, line and column.

PyYAML's safe loader keeps the last of two equal keys without a word, so a params file that sets a value twice
silently runs with the second (a key beside a ``<<`` merge, which overrides the merged one, is not a repeat). Its
syntax errors span several lines and name ``<unicode string>``. Both are turned into one `ConfigError` line here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from benchmark.common.errors import ConfigError

MERGE_TAG = "tag:yaml.org,2002:merge"
"""YAML's merge key ``<<``: a profile derived from another (``paper-shapes`` from ``paper``) merges its sections
and overrides some values, so the two cannot drift apart."""


class _StrictLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """The safe loader, refusing a mapping that repeats a key. On libyaml's parser where PyYAML has it (its
    wheels do): params.yaml is read by every unit of a stage, and the pure-Python parser takes a tenth of a
    second for it."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: dict[Any, yaml.Node] = {}
    for key_node, _ in node.value:
        if key_node.tag == MERGE_TAG:  # ``<<: *anchor``: the explicit keys beside it override the merged ones
            continue
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r} (first at line {seen[key].start_mark.line + 1})",
                key_node.start_mark)
        seen[key] = key_node
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(path: str | Path) -> Any:
    """The parsed content of YAML file ``path``; a missing file, a syntax error or a repeated key is one
    `ConfigError` naming the file (and the line and column)."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("params", "file not found", source=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError("params", f"cannot be read ({exc.__class__.__name__}: {exc})", source=source) from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "somewhere"
        problem = " ".join(str(exc.problem or exc.context or "invalid YAML").split())
        raise ConfigError(where, f"is not valid YAML: {problem}", source=source) from None
    except yaml.YAMLError as exc:
        raise ConfigError("params", f"is not valid YAML: {' '.join(str(exc).split())}", source=source) from None
