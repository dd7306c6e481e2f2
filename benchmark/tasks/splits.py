"""Split generators: the training set and the recombination / ID / OOD test sets of a family, plus probe sets.

Everything is deterministic from the profile's root seed; each set of each family draws from its own named
stream (`benchmark.common.seeding`), so changing one set's size never moves the tasks of another.

Design (docs/protocol.md, "Splits"):
- Levels: each factor has ``n_levels`` evenly spaced values on its training range (3: ends and middle), in
  log space for physics multipliers; every uniform draw below is log-uniform for them too.
- Training set: first a covering design on the level grid in which every level of every factor appears
  (``n_levels`` rows; each factor's column is an independent random permutation of its levels, so no two
  factors are confounded); then more grid combinations, as many as the recombination set leaves unused; then,
  if the grid is too small for both (3 factors x 3 levels = 27 combinations cannot hold 20 + 20), the rest of
  the training tasks are drawn uniformly from the training ranges. The manifest says which is which by value.
- Recombination: grid combinations absent from training; every level in them is seen in training.
- ID: every factor drawn uniformly from its training range, with no value equal to a level or to any
  training task's value of that factor.
- OOD: a uniformly chosen non-empty subset of factors is drawn from the OOD ranges, the rest from the training
  ranges.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from benchmark.common import seeding
from benchmark.common.errors import SplitError
from benchmark.tasks.config import ProbeConfig, SplitConfig
from benchmark.tasks.families import FactorSpec, FamilySpec, Interval
from benchmark.tasks.manifest import PROBE_PREFIX, TRAIN_SET, Task, make_task

_MAX_REJECTIONS = 10_000


def build_family_tasks(family: FamilySpec, splits: SplitConfig, seed: int) -> list[Task]:
    """Every task of ``family``: train, recombination, ID, OOD, then the probe sets that apply to it."""
    train = _training_set(family, splits, seed)
    tasks = [*train, *draw_test_sets(family, splits, seed, train)]
    for name, probe in sorted(splits.probes.items()):
        if probe_applies(probe, family):
            tasks += _probe_set(family, name, probe, splits, seed)
    return tasks


def draw_test_sets(family: FamilySpec, splits: SplitConfig, seed: int, train: Sequence[Task]) -> list[Task]:
    """The recombination, ID and OOD sets beside ``train``, each from its own stream of ``seed``: another seed
    draws other tasks of the same sets for the same training tasks (the variance study's fresh test tasks)."""
    return [*_recombination_set(family, splits, seed, train), *_id_set(family, splits, seed, train),
            *_ood_set(family, splits, seed)]


def probe_applies(probe: ProbeConfig, family: FamilySpec) -> bool:
    """A probe applies to the families it lists; ``all`` means every family that has its factors."""
    factors = set(probe.values) | set(probe.vary)
    if "all" in probe.families:
        return factors <= set(family.factor_names)
    if family.name in probe.families:
        if not factors <= set(family.factor_names):
            missing = sorted(factors - set(family.factor_names))[0]
            raise SplitError(f"probe lists family '{family.name}', which has no factor '{missing}' "
                             f"(its factors: {', '.join(family.factor_names)})")
        return True
    return False


def level_grid(family: FamilySpec, n_levels: int) -> list[tuple[float, ...]]:
    """All combinations of levels, in lexicographic order of the family's factors."""
    return list(itertools.product(*(f.levels(n_levels) for f in family.factors)))


def grid_capacity(family: FamilySpec, splits: SplitConfig) -> tuple[int, int]:
    """(training tasks placed on the grid, grid size) for these sizes; raises if the split cannot be built."""
    n_grid = splits.n_levels ** len(family.factors)
    if splits.n_train < splits.n_levels:
        raise SplitError(f"{family.name}: n_train={splits.n_train} cannot show each of the {splits.n_levels} "
                         f"levels of every factor; n_train must be at least n_levels={splits.n_levels}")
    room = n_grid - splits.n_recombination
    if room < splits.n_levels:
        raise SplitError(
            f"{family.name}: n_recombination={splits.n_recombination} asks for more held-out combinations than "
            f"exist: the level grid has {n_grid} combinations ({splits.n_levels} levels ^ {len(family.factors)} "
            f"factors) and the training set needs at least {splits.n_levels} of them to show every level, "
            f"so n_recombination can be at most {n_grid - splits.n_levels}")
    return min(splits.n_train, room), n_grid


def _training_set(family: FamilySpec, splits: SplitConfig, seed: int) -> list[Task]:
    rng = seeding.rng(seed, "tasks", family.name, TRAIN_SET)
    n_on_grid, _ = grid_capacity(family, splits)
    levels = [f.levels(splits.n_levels) for f in family.factors]
    permutations = [rng.permutation(splits.n_levels) for _ in family.factors]
    covering = [tuple(levels[j][permutations[j][i]] for j in range(len(family.factors)))
                for i in range(splits.n_levels)]
    remaining = [combo for combo in level_grid(family, splits.n_levels) if combo not in set(covering)]
    extra = [remaining[i] for i in sorted(rng.choice(len(remaining), n_on_grid - len(covering), replace=False))]
    combos: list[tuple[float, ...]] = covering + extra
    while len(combos) < splits.n_train:
        candidate = tuple(_uniform(rng, f, f.train, splits.decimals) for f in family.factors)
        if candidate not in combos:
            combos.append(candidate)
    return [_task(family, TRAIN_SET, i, combo) for i, combo in enumerate(combos)]


def _recombination_set(family: FamilySpec, splits: SplitConfig, seed: int, train: Sequence[Task]) -> list[Task]:
    rng = seeding.rng(seed, "tasks", family.name, "recombination")
    seen = {_combo(family, t) for t in train}
    unseen = [combo for combo in level_grid(family, splits.n_levels) if combo not in seen]
    if splits.n_recombination > len(unseen):
        raise SplitError(f"{family.name}: n_recombination={splits.n_recombination} but only {len(unseen)} "
                         f"level combinations are absent from the training set")
    chosen = sorted(rng.choice(len(unseen), splits.n_recombination, replace=False))
    return [_task(family, "recombination", i, unseen[k]) for i, k in enumerate(chosen)]


def _id_set(family: FamilySpec, splits: SplitConfig, seed: int, train: Sequence[Task]) -> list[Task]:
    rng = seeding.rng(seed, "tasks", family.name, "id")
    # A value is unseen if no training task and no level has it, factor by factor.
    seen_values = [{t.factors[f.name] for t in train} | set(f.levels(splits.n_levels)) for f in family.factors]
    tasks = []
    for i in range(splits.n_id):
        combo = tuple(_draw(rng, lambda: _uniform(rng, f, f.train, splits.decimals), lambda v, s=seen: v not in s,
                            f"{family.name} ID factor '{f.name}'")
                      for f, seen in zip(family.factors, seen_values, strict=True))
        tasks.append(_task(family, "id", i, combo))
    return tasks


def _ood_set(family: FamilySpec, splits: SplitConfig, seed: int) -> list[Task]:
    rng = seeding.rng(seed, "tasks", family.name, "ood")
    tasks = []
    n_factors = len(family.factors)
    for i in range(splits.n_ood):
        n_outside = int(rng.integers(1, n_factors + 1))
        outside = set(rng.choice(n_factors, n_outside, replace=False).tolist())
        combo = []
        for j, f in enumerate(family.factors):
            if j in outside:
                combo.append(_draw(rng, lambda f=f: _uniform_union(rng, f, f.ood, splits.decimals),
                                   lambda v, f=f: f.in_ood_range(v) and not f.in_train_range(v),
                                   f"{family.name} OOD factor '{f.name}'"))
            else:
                combo.append(_uniform(rng, f, f.train, splits.decimals))
        tasks.append(_task(family, "ood", i, tuple(combo)))
    return tasks


def _probe_set(family: FamilySpec, name: str, probe: ProbeConfig, splits: SplitConfig, seed: int) -> list[Task]:
    set_name = f"{PROBE_PREFIX}{name}"
    defaults = family.defaults()
    if probe.values:
        names = list(probe.values)
        rows = [dict(defaults, **dict(zip(names, values, strict=True)))
                for values in itertools.product(*(probe.values[n] for n in names))]
    else:
        rng = seeding.rng(seed, "tasks", family.name, set_name)
        varied = [family.factor(n) for n in probe.vary]
        rows = [dict(defaults, **{f.name: _uniform(rng, f, f.train, splits.decimals) for f in varied})
                for _ in range(probe.n_tasks)]
    return [make_task(family.name, set_name, i, row, where=f"splits.probes.{name}") for i, row in enumerate(rows)]


def _uniform(rng: np.random.Generator, factor: FactorSpec, interval: Interval, decimals: int) -> float:
    """A uniform draw from ``interval`` on the factor's axis (log-uniform for a multiplier), rounded, and
    redrawn until the rounded value lies in the interval."""
    low, high = factor.to_axis(interval.low), factor.to_axis(interval.high)
    return _draw(rng, lambda: round(factor.from_axis(float(rng.uniform(low, high))), decimals),
                 lambda v: v in interval, f"interval {interval}")


def _uniform_union(rng: np.random.Generator, factor: FactorSpec, intervals: Sequence[Interval],
                   decimals: int) -> float:
    """A uniform draw (on the factor's axis) from a union of intervals, each picked with probability
    proportional to its length on that axis."""
    lengths = np.array([factor.to_axis(iv.high) - factor.to_axis(iv.low) for iv in intervals], dtype=float)
    pick = intervals[int(rng.choice(len(intervals), p=lengths / lengths.sum()))]
    low, high = factor.to_axis(pick.low), factor.to_axis(pick.high)
    return round(factor.from_axis(float(rng.uniform(low, high))), decimals)


def _draw(rng: np.random.Generator, sample, accept, what: str) -> float:
    for _ in range(_MAX_REJECTIONS):
        value = sample()
        if accept(value):
            return value
    raise SplitError(f"could not draw a value for {what} in {_MAX_REJECTIONS} tries; "
                     f"its range is too narrow for the requested decimals")


def _combo(family: FamilySpec, task: Task) -> tuple[float, ...]:
    return tuple(task.factors[n] for n in family.factor_names)


def _task(family: FamilySpec, set_name: str, index: int, combo: Sequence[float]) -> Task:
    return make_task(family.name, set_name, index, dict(zip(family.factor_names, combo, strict=True)))

