"""Split properties, determinism and the errors for splits that cannot be built."""

from __future__ import annotations

import dataclasses

import pytest

from benchmark.common.errors import SplitError
from benchmark.tasks.config import SplitConfig
from benchmark.tasks.families import FAMILIES, get_family
from benchmark.tasks.splits import build_family_tasks

FAMILY_NAMES = sorted(FAMILIES)


@pytest.fixture(params=["smoke", "paper"])
def profile(request, params):
    return params.selected(request.param)


def by_set(tasks):
    out = {}
    for t in tasks:
        out.setdefault(t.set, []).append(t)
    return out


def combo(task):
    return tuple(task.factors.values())


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_sizes_and_unique_ids(family, profile):
    sets = by_set(build_family_tasks(get_family(family), profile.splits, profile.seed))
    s = profile.splits
    assert [len(sets[n]) for n in ("train", "recombination", "id", "ood")] == \
        [s.n_train, s.n_recombination, s.n_id, s.n_ood]
    ids = [t.task_id for ts in sets.values() for t in ts]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_training_set_shows_every_level_of_every_factor(family, profile):
    spec = get_family(family)
    train = by_set(build_family_tasks(spec, profile.splits, profile.seed))["train"]
    for factor in spec.factors:
        seen = {t.factors[factor.name] for t in train}
        assert set(factor.levels(profile.splits.n_levels)) <= seen, f"{factor.name} misses a level"
        assert all(factor.in_train_range(v) for v in seen)


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_recombination_combines_seen_levels_into_unseen_combinations(family, profile):
    spec = get_family(family)
    sets = by_set(build_family_tasks(spec, profile.splits, profile.seed))
    train_combos = {combo(t) for t in sets["train"]}
    for task in sets["recombination"]:
        assert combo(task) not in train_combos
        for factor in spec.factors:
            assert task.factors[factor.name] in factor.levels(profile.splits.n_levels)
            assert task.factors[factor.name] in {t.factors[factor.name] for t in sets["train"]}
    assert len({combo(t) for t in sets["recombination"]}) == len(sets["recombination"])


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_id_values_are_unseen_and_inside_the_training_ranges(family, profile):
    spec = get_family(family)
    sets = by_set(build_family_tasks(spec, profile.splits, profile.seed))
    for factor in spec.factors:
        train_values = {t.factors[factor.name] for t in sets["train"]}
        for task in sets["id"]:
            value = task.factors[factor.name]
            assert factor.in_train_range(value)
            assert value not in train_values


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_ood_tasks_leave_the_training_range_on_at_least_one_factor(family, profile):
    spec = get_family(family)
    ood = by_set(build_family_tasks(spec, profile.splits, profile.seed))["ood"]
    counts = []
    for task in ood:
        outside = [f for f in spec.factors if not f.in_train_range(task.factors[f.name])]
        assert outside, f"{task.task_id} lies inside every training range"
        for factor in outside:
            assert factor.in_ood_range(task.factors[factor.name])
        counts.append(len(outside))
    if len(ood) >= 20:  # the number of OOD factors varies (not always one, not always all)
        assert len(set(counts)) > 1


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_no_test_task_equals_a_training_task(family, profile):
    sets = by_set(build_family_tasks(get_family(family), profile.splits, profile.seed))
    train = {combo(t) for t in sets["train"]}
    for name in ("recombination", "id", "ood"):
        assert not train & {combo(t) for t in sets[name]}


def test_splits_are_deterministic_and_depend_on_the_seed(params):
    profile = params.selected("paper")
    spec = get_family("hopper-params")
    first = build_family_tasks(spec, profile.splits, 11)
    assert first == build_family_tasks(spec, profile.splits, 11)
    assert [combo(t) for t in first] != [combo(t) for t in build_family_tasks(spec, profile.splits, 12)]


def test_each_set_has_its_own_random_stream(params):
    """Growing the OOD set leaves the training and ID tasks where they were."""
    splits = params.selected("paper").splits
    spec = get_family("ant-dir")
    before = by_set(build_family_tasks(spec, splits, 0))
    after = by_set(build_family_tasks(spec, dataclasses.replace(splits, n_ood=30), 0))
    assert before["train"] == after["train"] and before["id"] == after["id"]
    assert after["ood"][:5] == before["ood"][:5]


def test_grid_holds_all_training_tasks_when_it_is_large_enough(params):
    """4 factors x 3 levels = 81 combinations hold 20 train + 20 recombination; 3 factors (27) do not."""
    splits = params.selected("paper").splits
    hopper = get_family("hopper-params")
    levels = {f.name: set(f.levels(3)) for f in hopper.factors}
    train = by_set(build_family_tasks(hopper, splits, 0))["train"]
    assert all(all(t.factors[n] in levels[n] for n in levels) for t in train)
    cheetah = get_family("halfcheetah-vel")
    train = by_set(build_family_tasks(cheetah, splits, 0))["train"]
    on_grid = [t for t in train if all(t.factors[f.name] in f.levels(3) for f in cheetah.factors)]
    assert len(on_grid) == 27 - splits.n_recombination


def test_probe_sets(params):
    splits = params.selected("paper").splits
    for family in FAMILY_NAMES:
        spec = get_family(family)
        sets = by_set(build_family_tasks(spec, splits, 0))
        mass = sets["probe-mass-scale"]
        assert [t.factors["mass"] for t in mass] == [0.5, 1.0, 1.5]
        for task in mass:
            assert {k: v for k, v in task.factors.items() if k != "mass"} == \
                {k: v for k, v in spec.defaults().items() if k != "mass"}
    cheetah = by_set(build_family_tasks(get_family("halfcheetah-vel"), splits, 0))
    defaults = get_family("halfcheetah-vel").defaults()
    for set_name, varied in [("probe-velocity-only", {"velocity"}), ("probe-mass-only", {"mass"}),
                             ("probe-mass-friction", {"mass", "friction"}),
                             ("probe-velocity-mass-friction", {"velocity", "mass", "friction"})]:
        tasks = cheetah[set_name]
        for name, default in defaults.items():
            values = {t.factors[name] for t in tasks}
            assert (len(values) > 1) == (name in varied), (set_name, name)
            if name not in varied:
                assert values == {default}
    assert "probe-velocity-only" not in by_set(build_family_tasks(get_family("hopper-params"), splits, 0))


def test_too_many_recombination_tasks_is_refused():
    spec = get_family("halfcheetah-vel")  # 27 combinations; the training set needs 3 to show every level
    with pytest.raises(SplitError, match="n_recombination=25.*at most 24"):
        build_family_tasks(spec, SplitConfig(n_train=20, n_recombination=25), 0)
    build_family_tasks(spec, SplitConfig(n_train=20, n_recombination=24), 0)


def test_training_set_too_small_to_show_every_level_is_refused():
    with pytest.raises(SplitError, match="n_train=2.*at least n_levels=3"):
        build_family_tasks(get_family("ant-dir"), SplitConfig(n_train=2), 0)
