"""Across families: the normalisation that puts every family on one scale, and the aggregates built on it —
rliable's IQM (`interquartile_means`) and probability of improvement (`probabilities_of_improvement`), both with
stratified bootstrap intervals, and the paper's headline as tests (`aggregate_claims`, with each family's part
in them, `aggregate_contributions`).

The aggregates pool the test settings of the paper's families, each setting and all three together
(`AGGREGATE_SETTINGS`), in testable cells only (`benchmark.analysis.testability`): an untestable cell has no
scale. The aggregate claims are judged by the same rule as the per-cell ones
(`benchmark.analysis.comparisons._judge_testable`), with seeds as the unit. Not to be confused with
`benchmark.analysis.aggregate`, the stage that gathers the runs' files into ``scores.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from benchmark.analysis.claims import BEYOND, PAPER, REFERENCE_POLICIES, TASK_BLIND, classify
from benchmark.analysis.comparisons import _judge_testable
from benchmark.analysis.intervals import (
    _generator,
    _improvement_statistic,
    _interval,
    _iqm_statistic,
    interquartile_mean,
    probability_of_improvement,
)
from benchmark.analysis.statistics_config import Normalisation, StatisticsConfig
from benchmark.analysis.tables import (
    PAPER_FAMILIES,
    family_short_name,
    sort_families,
    sort_frame,
    sort_methods,
    validate_run_scores,
)
from benchmark.analysis.testability import _cell_means, cell_testability
from benchmark.analysis.verdicts import UNTESTABLE, difference_test
from benchmark.common.errors import ConfigError
from benchmark.tasks.manifest import TEST_SETS

NORMALISATION_COLUMNS = ("family", "setting", "kind", "offset", "scale")
ALL_SETTINGS = "all"
"""`NORMALISATION_COLUMNS`' setting for a family-wide offset and scale."""


def normalisation_references(scores: pd.DataFrame, normalisation: Normalisation,
                             testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per family (``setting = all``) or per (family, setting) the ``offset`` and ``scale`` of `Normalisation`
    (``normalised = (score − offset) / scale``).

    ``reference-policies`` normalises the testable cells of ``testability`` (`cell_testability`, by default
    without the data check); an untestable cell gets kind ``untestable`` and NaN offset and scale.

    Raises:
        ConfigError: a given ``high`` is below the family's ``low``.
    """
    frame = validate_run_scores(scores)
    rows = []
    if normalisation.kind == "reference-policies":
        cells = cell_testability(frame, StatisticsConfig()) if testability is None else testability
        means = _cell_means(frame)
        for r in cells.itertuples(index=False):
            if r.testable:
                offset = float(means[(r.family, r.setting, TASK_BLIND)])
                scale, kind = float(r.gap), normalisation.kind
            else:
                offset, scale, kind = math.nan, math.nan, UNTESTABLE
            rows.append({"family": r.family, "setting": r.setting, "kind": kind, "offset": offset, "scale": scale})
        return sort_frame(pd.DataFrame(rows, columns=list(NORMALISATION_COLUMNS)))
    for family in sort_families(frame["family"]):
        values = frame.loc[frame["family"] == family, "score"].to_numpy()
        if normalisation.kind == "none":
            offset, scale = 0.0, 1.0
        elif normalisation.kind == "z-score":
            offset, scale = float(values.mean()), float(values.std(ddof=0))
        else:
            offset = float((normalisation.low or {}).get(family, values.min()))
            given_high = (normalisation.high or {}).get(family)
            if given_high is not None and given_high < offset:
                raise ConfigError(f"normalisation.high.{family}", f"must not be below low ({offset:g})",
                                  got=given_high)
            # An observed high below a given low means every run scored below the random policy: the scale
            # then spans [best run, random], so every normalised score is <= 0 and the ordering is kept.
            high = float(given_high) if given_high is not None else float(values.max())
            scale = abs(high - offset)
        rows.append({"family": family, "setting": ALL_SETTINGS, "kind": normalisation.kind, "offset": offset,
                     "scale": scale if scale > 0 else 1.0})
    return pd.DataFrame(rows, columns=list(NORMALISATION_COLUMNS))


def normalise_scores(scores: pd.DataFrame, normalisation: Normalisation,
                     testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """``scores`` plus ``normalised = (score − offset) / scale`` (`normalisation_references`; NaN in an
    untestable cell)."""
    frame = validate_run_scores(scores)
    references = normalisation_references(frame, normalisation, testability)
    per_cell = references.set_index(["family", "setting"])
    keys = [(f, s if (f, s) in per_cell.index else ALL_SETTINGS) for f, s in zip(frame["family"], frame["setting"])]
    offset = np.array([per_cell.loc[k, "offset"] for k in keys], dtype=float)
    scale = np.array([per_cell.loc[k, "scale"] for k in keys], dtype=float)
    return frame.assign(normalised=(frame["score"].to_numpy() - offset) / scale)


OVERALL = "overall"
AGGREGATE_SETTINGS = (*TEST_SETS, OVERALL)
"""The settings of the aggregates: each test setting, and all three pooled (``overall``)."""


def aggregate_frame(scores: pd.DataFrame, config: StatisticsConfig,
                    testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """Normalised scores of the runs the aggregates pool: the test settings on the paper's families (every
    family when none of them ran), in testable cells only (an untestable cell has no scale), with a
    ``stratum`` column: the family, or ``family/setting`` for ``overall``. Rows are repeated under ``setting =
    overall``; the dm_control family and probe sets are beyond the paper's headline and stay out."""
    testability = cell_testability(scores, config) if testability is None else testability
    testable = set(testability.loc[testability["testable"].astype(bool), ["family", "setting"]]
                   .itertuples(index=False, name=None))
    frame = normalise_scores(scores, config.normalisation, testability)
    in_testable = pd.Series([(f, s) in testable for f, s in zip(frame["family"], frame["setting"], strict=True)],
                            index=frame.index, dtype=bool)
    frame = frame[frame["setting"].isin(TEST_SETS) & in_testable]
    paper = frame[frame["family"].map(family_short_name).isin(PAPER_FAMILIES)]
    frame = paper if len(paper) else frame
    per_setting = frame.assign(stratum=frame["family"])
    overall = frame.assign(stratum=frame["family"] + "/" + frame["setting"], setting=OVERALL)
    return pd.concat([per_setting, overall], ignore_index=True)


def _strata(frame: pd.DataFrame, method: str, setting: str, strata: Sequence[str]) -> list[np.ndarray]:
    rows = frame[(frame["method"] == method) & (frame["setting"] == setting)]
    return [rows.loc[rows["stratum"] == s].sort_values("seed")["normalised"].to_numpy() for s in strata]


def _sort_aggregate(frame: pd.DataFrame) -> pd.DataFrame:
    rank = {s: i for i, s in enumerate(AGGREGATE_SETTINGS)}
    methods = {m: i for i, m in enumerate(sort_methods(frame["method"]))} if "method" in frame else {}
    others = {m: i for i, m in enumerate(sort_methods(frame["other"]))} if "other" in frame else {}
    keys = frame["setting"].map(rank) * 10_000
    if methods:
        keys = keys + frame["method"].map(methods) * 100
    if others:
        keys = keys + frame["other"].map(others)
    return frame.iloc[np.argsort(keys.to_numpy(), kind="mergesort")].reset_index(drop=True)


IQM_COLUMNS = ("method", "setting", "n_families", "n_runs", "min_runs_per_family", "iqm", "ci_low", "ci_high")


def interquartile_means(scores: pd.DataFrame, config: StatisticsConfig | None = None,
                        testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per (method, setting of `AGGREGATE_SETTINGS`): the IQM of normalised scores over all of the method's runs
    x strata (`interquartile_mean`), with a stratified bootstrap CI (runs resampled within each family, or
    family x setting for ``overall``). NaN CI if some stratum has a single run. ``n_families`` counts strata."""
    config = config or StatisticsConfig()
    frame = aggregate_frame(scores, config, testability)
    rows = []
    for setting in AGGREGATE_SETTINGS:
        for method in sort_methods(frame["method"]):
            present = frame[(frame["method"] == method) & (frame["setting"] == setting)]
            if present.empty:
                continue
            strata_names = sorted(set(present["stratum"]))
            strata = _strata(frame, method, setting, strata_names)
            rng = _generator(config.seed, "iqm", method, setting)
            low, high = _interval(config, [strata], _iqm_statistic, rng)
            rows.append({"method": method, "setting": setting, "n_families": len(strata_names),
                         "n_runs": int(sum(len(s) for s in strata)),
                         "min_runs_per_family": int(min(len(s) for s in strata)),
                         "iqm": interquartile_mean(strata), "ci_low": low, "ci_high": high})
    return _sort_aggregate(pd.DataFrame(rows, columns=list(IQM_COLUMNS)))


IMPROVEMENT_COLUMNS = ("setting", "method", "other", "n_families", "min_runs_per_family", "probability",
                       "ci_low", "ci_high")


def _competitors(frame: pd.DataFrame, reference: str) -> list[str]:
    return [m for m in sort_methods(frame["method"]) if m != reference and m not in REFERENCE_POLICIES]


def probabilities_of_improvement(scores: pd.DataFrame, config: StatisticsConfig | None = None,
                                 testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per (setting of `AGGREGATE_SETTINGS`, other learning method): P(reference > other) over the strata both
    have runs on (`probability_of_improvement`), with a stratified bootstrap CI that resamples each method's
    runs within each stratum independently (as rliable does for a pair). NaN CI if a stratum has one run.
    Rank-based within a stratum, so the normalisation does not change it."""
    config = config or StatisticsConfig()
    frame = aggregate_frame(scores, config, testability)
    rows = []
    for setting in AGGREGATE_SETTINGS:
        in_setting = frame[frame["setting"] == setting]
        reference_strata = set(in_setting.loc[in_setting["method"] == config.reference, "stratum"])
        for other in _competitors(in_setting, config.reference) if reference_strata else []:
            strata = sorted(reference_strata & set(in_setting.loc[in_setting["method"] == other, "stratum"]))
            if not strata:
                continue
            x = _strata(frame, config.reference, setting, strata)
            y = _strata(frame, other, setting, strata)
            rng = _generator(config.seed, "improvement", config.reference, other, setting)
            low, high = _interval(config, [x, y], _improvement_statistic, rng)
            rows.append({"setting": setting, "method": config.reference, "other": other,
                         "n_families": len(strata), "min_runs_per_family": int(min(len(s) for s in x + y)),
                         "probability": probability_of_improvement(x, y), "ci_low": low, "ci_high": high})
    return _sort_aggregate(pd.DataFrame(rows, columns=list(IMPROVEMENT_COLUMNS)))


AGGREGATE_COLUMNS = ("setting", "method", "other", "source", "n_families", "seeds", "test", "difference",
                     "ci_low", "ci_high", "p_holm", "margin", "verdict")
CONTRIBUTION_COLUMNS = ("setting", "method", "other", "family", "difference", "std", "variance_share")
"""`aggregate_contributions`: each family's term of an aggregate claim's per-seed difference."""


def _family_of(stratum: str) -> str:
    return stratum.split("/", 1)[0]


def _per_seed_terms(per_seed: pd.Series, method: str, strata: Sequence[str]) -> pd.DataFrame:
    """Seed x family: the mean over the family's ``strata`` of the method's normalised score, divided by the
    number of families, so that a row sums to the equal-weight mean over families (seeds that ran every
    stratum only)."""
    rows = per_seed.loc[method].reset_index()
    rows = rows[rows["stratum"].isin(strata)]
    counts = rows.groupby("seed")["stratum"].nunique()
    rows = rows[rows["seed"].isin(counts.index[counts == len(strata)])]
    by_family = rows.assign(family=rows["stratum"].map(_family_of)).groupby(["seed", "family"])["normalised"].mean()
    terms = by_family.unstack("family").sort_index()
    return terms / terms.shape[1] if terms.shape[1] else terms


def _aggregate_pairs(frame: pd.DataFrame, config: StatisticsConfig, competitors: Sequence[str]):
    """Per setting of `AGGREGATE_SETTINGS` and competitor: the strata both ran (possibly none) and the
    per-seed family terms of each side (`_per_seed_terms`)."""
    for setting in AGGREGATE_SETTINGS:
        in_setting = frame[frame["setting"] == setting]
        per_seed = in_setting.groupby(["method", "seed", "stratum"])["normalised"].mean()
        for other in competitors:
            strata = sorted(set(in_setting.loc[in_setting["method"] == config.reference, "stratum"])
                            & set(in_setting.loc[in_setting["method"] == other, "stratum"]))
            if not strata:
                yield setting, other, in_setting, strata, None, None
                continue
            yield (setting, other, in_setting, strata, _per_seed_terms(per_seed, config.reference, strata),
                   _per_seed_terms(per_seed, other, strata))


def aggregate_claims(scores: pd.DataFrame, config: StatisticsConfig | None = None,
                     testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """The paper's headline as tests: per setting of `AGGREGATE_SETTINGS` and other learning method, "CATAL >
    other in normalised score, averaged over families", decided by the same rule as the per-cell claims.

    Only testable cells pool (`aggregate_frame`). Seeds stay the unit: seed k's value is the mean over families
    of the family's mean over its pooled settings, every family with equal weight, paired by seed. Holm runs
    over the other methods within one setting. Where no cell of a setting is testable for the pair, the row is
    ``untestable``. The margin is ``margin_fraction`` of the normalised scale (0 -> 1). ``source`` is paper
    when every pooled cell is a paper claim (CATAL against an ablation pools recombination under ``overall``,
    which the paper does not claim, so that row is beyond).
    """
    config = config or StatisticsConfig()
    testability = cell_testability(scores, config) if testability is None else testability
    frame = aggregate_frame(scores, config, testability)
    competitors = _competitors(validate_run_scores(scores), config.reference)
    rows, tests = [], []
    for setting, other, in_setting, strata, x_terms, y_terms in _aggregate_pairs(frame, config, competitors):
        original = ["id", "ood", "recombination"] if setting == OVERALL else [setting]
        if not strata:
            families = sort_families({f for f in scores["family"] if family_short_name(f) in PAPER_FAMILIES})
            sources = {getattr(classify(f, s, other), "source", BEYOND) for f in families for s in original}
            rows.append({"setting": setting, "method": config.reference, "other": other,
                         "source": PAPER if sources == {PAPER} else BEYOND, "n_families": 0, "seeds": 0,
                         "test": "", "difference": math.nan, "margin": config.margin_fraction, "testable": False})
            tests.append(difference_test([], []))
            continue
        x, y = x_terms.sum(axis=1), y_terms.sum(axis=1)
        tests.append(difference_test(x.to_numpy(), y.to_numpy(), x.index.tolist(), y.index.tolist()))
        pooled = in_setting[in_setting["stratum"].isin(strata)][["family", "setting"]].drop_duplicates()
        sources = {getattr(classify(f, s, other), "source", BEYOND) for f in pooled["family"] for s in original}
        rows.append({"setting": setting, "method": config.reference, "other": other,
                     "source": PAPER if sources == {PAPER} else BEYOND, "n_families": x_terms.shape[1],
                     "seeds": min(len(x), len(y)), "test": tests[-1].kind, "difference": tests[-1].difference,
                     "margin": config.margin_fraction, "testable": True})
    result = pd.DataFrame(rows, columns=[*AGGREGATE_COLUMNS, "testable"])
    result = _judge_testable(result, tests, ["setting"], config.alpha)
    return _sort_aggregate(result.loc[:, list(AGGREGATE_COLUMNS)])


def aggregate_contributions(scores: pd.DataFrame, config: StatisticsConfig | None = None,
                            testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """Each family's part in each aggregate claim (`CONTRIBUTION_COLUMNS`): the mean over seeds of its term of
    the per-seed difference (the terms sum to the aggregate Δ), the std of that term over seeds, and its share
    of the summed variances of the terms: which family decides the interval."""
    config = config or StatisticsConfig()
    testability = cell_testability(scores, config) if testability is None else testability
    frame = aggregate_frame(scores, config, testability)
    competitors = _competitors(validate_run_scores(scores), config.reference)
    rows = []
    for setting, other, _in_setting, strata, x_terms, y_terms in _aggregate_pairs(frame, config, competitors):
        if not strata:
            continue
        seeds = x_terms.index.intersection(y_terms.index)
        terms = x_terms.loc[seeds] - y_terms.loc[seeds]
        variances = terms.var(ddof=1) if len(seeds) > 1 else pd.Series(math.nan, index=terms.columns)
        total = float(variances.sum())
        for family in sort_families(terms.columns):
            rows.append({"setting": setting, "method": config.reference, "other": other, "family": family,
                         "difference": float(terms[family].mean()), "std": float(np.sqrt(variances[family])),
                         "variance_share": float(variances[family] / total) if total > 0 else math.nan})
    return _sort_aggregate(pd.DataFrame(rows, columns=list(CONTRIBUTION_COLUMNS)))
