"""Tasks and the task manifest, the contract between the `tasks` stage and every later stage.

A manifest is a CSV file with one row per task of one family: ``task_id, family, set`` and then one column per
causal factor of that family, in the order of `benchmark.tasks.families.FAMILIES`. Loading validates every cell and
names the file, row and column of anything wrong.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_text
from benchmark.tasks.families import FamilySpec, get_family

TEST_SETS = ("recombination", "id", "ood")
"""The three generalisation settings of the paper, in the order they are reported."""
TRAIN_SET = "train"
PROBE_PREFIX = "probe-"
"""Probe sets (used by the figures, never for training) are named ``probe-<name>``."""

MANIFEST_KEY_COLUMNS = ("task_id", "family", "set")


@dataclass(frozen=True)
class Task:
    """One task: a family and a value for each of its causal factors.

    Attributes:
        task_id: unique and stable, ``<family>/<set>/<index>``; later stages name files after it.
        family: a key of `FAMILIES`.
        set: ``train``, one of `TEST_SETS`, or ``probe-<name>``.
        factors: factor name -> value, in the family's factor order.
    """

    task_id: str
    family: str
    set: str
    factors: Mapping[str, float]

    @property
    def spec(self) -> FamilySpec:
        return get_family(self.family)

    @property
    def file_stem(self) -> str:
        """The task id made safe as a file name (``halfcheetah-vel__train__003``)."""
        return self.task_id.replace("/", "__")


def make_task(family: str, set_name: str, index: int, factors: Mapping[str, float], where: str = "task") -> Task:
    """Build a validated task: every factor of the family present, each value allowed, nothing extra."""
    spec = get_family(family, where=f"{where}.family")
    unknown = sorted(set(factors) - set(spec.factor_names))
    if unknown:
        raise ConfigError(f"{where}.factors", f"unknown factor '{unknown[0]}' for family '{family}'",
                          allowed=spec.factor_names)
    missing = [name for name in spec.factor_names if name not in factors]
    if missing:
        raise ConfigError(f"{where}.factors", f"missing factor '{missing[0]}'", allowed=spec.factor_names)
    values = {f.name: f.check_value(factors[f.name], f"{where}.{f.name}") for f in spec.factors}
    return Task(task_id=f"{family}/{set_name}/{index:03d}", family=family, set=set_name, factors=values)


def format_value(value: float) -> str:
    """Shortest text that reads back as the same float: deterministic and readable."""
    return repr(float(value))


def manifest_text(tasks: Sequence[Task]) -> str:
    """Render tasks of one family as manifest CSV text."""
    families = {t.family for t in tasks}
    if len(families) != 1:
        raise ValueError(f"a manifest holds the tasks of exactly one family, got {sorted(families)}")
    spec = get_family(families.pop())
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*MANIFEST_KEY_COLUMNS, *spec.factor_names])
    for task in tasks:
        writer.writerow([task.task_id, task.family, task.set, *(format_value(task.factors[n]) for n in spec.factor_names)])
    return buffer.getvalue()


def write_manifest(path: str | os.PathLike[str], tasks: Sequence[Task]) -> None:
    atomic_write_text(path, manifest_text(tasks))


def read_manifest(path: str | os.PathLike[str]) -> list[Task]:
    """Read and validate one family's manifest; any malformed cell raises a `ConfigError` naming it."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("manifest", "file not found", source=source) from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise ConfigError("header", "the manifest is empty", source=source)
    header = rows[0]
    if tuple(header[:3]) != MANIFEST_KEY_COLUMNS:
        raise ConfigError("header", "must start with task_id,family,set", got=",".join(header), source=source)
    if len(rows) < 2:
        raise ConfigError("rows", "the manifest has a header but no tasks", source=source)
    family = rows[1][1] if len(rows[1]) > 1 else ""
    spec = get_family(family, where=f"{source}: row 2: family")
    if tuple(header[3:]) != spec.factor_names:
        raise ConfigError("header", f"factor columns of '{family}' must be {','.join(spec.factor_names)}",
                          got=",".join(header[3:]), source=source)
    tasks: list[Task] = []
    seen: set[str] = set()
    for line_number, row in enumerate(rows[1:], start=2):
        where = f"row {line_number}"
        if len(row) != len(header):
            raise ConfigError(where, f"has {len(row)} cells, the header has {len(header)}", source=source)
        task_id, row_family, set_name, *cells = row
        if row_family != family:
            raise ConfigError(f"{where}: family", "a manifest holds one family", got=row_family,
                              allowed=[family], source=source)
        check_set_name(set_name, f"{source}: {where}: set")
        if task_id in seen:
            raise ConfigError(f"{where}: task_id", "duplicate task id", got=task_id, source=source)
        seen.add(task_id)
        values: dict[str, float] = {}
        for name, cell in zip(spec.factor_names, cells, strict=True):
            try:
                number = float(cell)
            except ValueError:
                raise ConfigError(f"{where}: {name}", "must be a number", got=cell, source=source) from None
            values[name] = spec.factor(name).check_value(number, f"{source}: {where}: {name}")
        tasks.append(Task(task_id=task_id, family=family, set=set_name, factors=values))
    if not any(task.set == TRAIN_SET for task in tasks):  # build-tasks always writes them; training needs them
        raise ConfigError("set", f"the manifest has no '{TRAIN_SET}' rows (a family's manifest lists its "
                          "training tasks)", source=source)
    missing = [name for name in TEST_SETS if not any(task.set == name for task in tasks)]
    if missing:  # every run is evaluated, and every claim made, on each test set
        raise ConfigError("set", f"the manifest has no '{missing[0]}' rows (a family's manifest lists tasks of "
                          f"every test set: {', '.join(TEST_SETS)})", source=source)
    return tasks


def read_manifests(paths: Iterable[str | os.PathLike[str]]) -> list[Task]:
    """Read several manifests (one per family) and check that task ids are unique across them."""
    tasks: list[Task] = []
    for path in paths:
        tasks.extend(read_manifest(path))
    ids = [t.task_id for t in tasks]
    if len(ids) != len(set(ids)):
        duplicate = next(i for i in ids if ids.count(i) > 1)
        raise ConfigError("task_id", "task id appears in two manifests", got=duplicate)
    return tasks


def check_set_name(set_name: str, where: str) -> str:
    if set_name == TRAIN_SET or set_name in TEST_SETS:
        return set_name
    if set_name.startswith(PROBE_PREFIX) and len(set_name) > len(PROBE_PREFIX):
        return set_name
    raise ConfigError(where, "unknown task set", got=set_name, allowed=[TRAIN_SET, *TEST_SETS, "probe-<name>"])
