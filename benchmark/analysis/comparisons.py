"""CATAL (the reference) against every other learning method per (family, setting): the judged per-cell claims
(`compare_to_reference`).

Per cell: the difference of means, the test (paired by seed where both ran the same seeds, Welch's otherwise)
and its Holm-corrected interval and p-values, the verdict on "reference > other" by the rule of
`benchmark.analysis.verdicts` (within each claim group, and under ``config.familywise`` over every testable paper
claim), the effect sizes (descriptive), the paper's published effect and the power columns at it. Claims in an
untestable cell (`benchmark.analysis.testability`) are ``untestable`` and no hypothesis of any family.

Here too the DataFrame glue of the rule (`_judge_testable`), which the aggregate claims
(`benchmark.analysis.across_families`) judge by as well; the rule itself is `benchmark.analysis.verdicts`'.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from benchmark.analysis.claims import PAPER, classify, published_effect, published_standardised_effect
from benchmark.analysis.intervals import _superiority, cohens_d, hedges_g
from benchmark.analysis.statistics_config import StatisticsConfig
from benchmark.analysis.tables import (
    published_tables,
    sort_families,
    sort_frame,
    sort_methods,
    sort_settings,
    validate_run_scores,
)
from benchmark.analysis.testability import cell_testability, practical_margins
from benchmark.analysis.verdicts import (
    UNTESTABLE,
    DifferenceTest,
    Judgement,
    difference_test,
    judge_claims,
    minimum_detectable_effect,
    pooled_seed_std,
    power,
    seeds_needed,
)
from benchmark.common.errors import ConfigError

COMPARISON_COLUMNS = (
    "family", "setting", "method", "other", "source", "group", "where", "n_method", "n_other", "test",
    "mean_method", "mean_other", "difference", "ci_low", "ci_high", "p_holm_greater", "p_holm_less", "p_holm",
    "margin", "margin_basis", "testable", "reason", "verdict", "verdict_all_claims", "cohens_d", "hedges_g",
    "prob_superiority", "paper_difference", "paper_effect_size", "seeds_needed", "power_at_paper_effect",
    "min_detectable",
)
"""Columns of `compare_to_reference`. ``p_holm`` is the Holm-corrected one-sided p-value in the direction of the
observed difference; ``testable`` / ``reason`` come from `cell_testability` (an untestable cell's claims get the
verdict ``untestable`` and no test); ``verdict_all_claims`` is the verdict under ``config.familywise`` over every
testable paper claim at once (``n/a`` beyond the paper). ``paper_difference`` is the paper's published Δ in its
return units and ``paper_effect_size`` the same Δ over its printed stds (NaN where it prints none);
``seeds_needed`` the seeds per method that detect that standardised effect at our seed spread,
``power_at_paper_effect`` the chance that our seeds detect it, and
``min_detectable`` the smallest true difference our seeds detect (both at `benchmark.analysis.verdicts.POWER`,
Bonferroni level α/m)."""
NOT_A_PAPER_CLAIM = "n/a"


def _power_columns(test: DifferenceTest, effect: float, level: float) -> dict[str, float]:
    independent = test.kind == "welch"
    return {"seeds_needed": seeds_needed(effect, test.spread, level, independent),
            "power_at_paper_effect": power(effect, test.spread, test.n, level, independent)
            if math.isfinite(effect) and math.isfinite(test.spread) and test.spread > 0 else math.nan,
            "min_detectable": minimum_detectable_effect(test.spread, test.n, level, independent)}


def _judge_groups(frame: pd.DataFrame, tests: Sequence[DifferenceTest], keys: Sequence[str],
                  margins: Sequence[float], alpha: float, correction: str = "holm") -> list[Judgement]:
    """`judge_claims` on every family of hypotheses (rows sharing ``keys``; all rows at once for no keys);
    judgements in ``frame``'s order."""
    judgements: list[Judgement | None] = [None] * len(frame)
    groups = (frame.groupby(list(keys) if len(keys) > 1 else keys[0], sort=False).groups.values() if keys
              else [frame.index]) if len(frame) else []
    for index in groups:
        positions = [frame.index.get_loc(i) for i in index]
        decided = judge_claims([tests[i] for i in positions], [margins[i] for i in positions], alpha, correction)
        for i, judgement in zip(positions, decided, strict=True):
            judgements[i] = judgement
    return [j for j in judgements if j is not None]


def _put_judgements(frame: pd.DataFrame, judgements: Sequence[Judgement]) -> None:
    """Write the judgements' interval, p-values and verdict into ``frame`` (in place, same row order)."""
    frame["ci_low"] = [j.ci_low for j in judgements]
    frame["ci_high"] = [j.ci_high for j in judgements]
    frame["p_holm"] = [j.p_holm for j in judgements]
    if "p_holm_greater" in frame.columns:
        frame["p_holm_greater"] = [j.p_holm_greater for j in judgements]
        frame["p_holm_less"] = [j.p_holm_less for j in judgements]
    frame["verdict"] = [j.verdict for j in judgements]


def _judge_testable(frame: pd.DataFrame, tests: Sequence[DifferenceTest], keys: Sequence[str], alpha: float,
                    correction: str = "holm") -> pd.DataFrame:
    """The judgements of ``frame``'s testable rows (``frame["testable"]``), grouped by ``keys``; untestable rows
    keep NaN numbers and get the verdict ``untestable``: they are not hypotheses of any family."""
    out = frame.copy()
    for column in ("ci_low", "ci_high", "p_holm", "p_holm_greater", "p_holm_less"):
        if column in out.columns:
            out[column] = math.nan
    out["verdict"] = UNTESTABLE
    mask = out["testable"].to_numpy(dtype=bool) if len(out) else np.zeros(0, dtype=bool)
    if mask.any():
        subset = out[mask].copy()
        chosen = [t for t, keep in zip(tests, mask, strict=True) if keep]
        _put_judgements(subset, _judge_groups(subset, chosen, keys, subset["margin"].tolist(), alpha, correction))
        out.loc[mask, subset.columns] = subset
    return out


def compare_to_reference(scores: pd.DataFrame, config: StatisticsConfig | None = None,
                         testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """The reference method against every other learning method, per (family, setting) where both have runs,
    decided by `benchmark.analysis.verdicts` (columns: `COMPARISON_COLUMNS`).

    Each comparison is labelled by `benchmark.analysis.claims.classify` (paper or beyond, and its claim group);
    the reference policies are bounds and are not compared. A claim is tested only in a testable cell
    (`cell_testability`); elsewhere it is ``untestable``, with the cell's reason, and is no hypothesis of its
    family. The test is paired by seed where both methods ran the same seeds
    (`benchmark.analysis.verdicts.paired_by_seed` says why), Welch's otherwise. One family of hypotheses for
    Holm is one claim group on every combination of ``config.holm_by`` (by default one table's or figure's
    column: four claims); ``verdict_all_claims`` decides every testable paper claim as one family under
    ``config.familywise``. Cohen's d, Hedges' g and the probability of superiority are descriptive.
    """
    config = config or StatisticsConfig()
    frame = validate_run_scores(scores)
    if config.reference not in set(frame["method"]):
        raise ConfigError("statistics.reference", "the reference method has no runs", got=config.reference,
                          allowed=sort_methods(frame["method"]))
    testability = cell_testability(frame, config) if testability is None else testability
    cells = {key: group.sort_values("seed") for key, group in frame.groupby(["method", "family", "setting"])}
    margins = practical_margins(frame, config, testability).set_index(["family", "setting"])
    testable = testability.set_index(["family", "setting"])
    published = published_tables()
    rows, tests = [], []
    for family in sort_families(frame["family"]):
        for setting in sort_settings(frame["setting"]):
            a = cells.get((config.reference, family, setting))
            for other in sort_methods(frame["method"]):
                b = cells.get((other, family, setting))
                source = classify(family, setting, other)
                if a is None or b is None or source is None or other == config.reference:
                    continue
                x, y = a["score"].to_numpy(), b["score"].to_numpy()
                test = difference_test(x, y, a["seed"].tolist(), b["seed"].tolist())
                margin, cell = margins.loc[(family, setting)], testable.loc[(family, setting)]
                tests.append(test)
                rows.append({
                    "family": family, "setting": setting, "method": config.reference, "other": other,
                    "source": source.source, "group": source.group, "where": source.where,
                    "n_method": len(x), "n_other": len(y), "test": test.kind,
                    "mean_method": float(x.mean()), "mean_other": float(y.mean()), "difference": test.difference,
                    "margin": float(margin["margin"]), "margin_basis": margin["basis"],
                    "testable": bool(cell["testable"]), "reason": cell["reason"],
                    "cohens_d": cohens_d(x, y), "hedges_g": hedges_g(x, y),
                    "prob_superiority": float(_superiority(x, y)),
                    "paper_difference": published_effect(family, setting, other, published),
                    "paper_effect_size": published_standardised_effect(family, setting, other, published),
                    "_method_spread": pooled_seed_std(x, y),
                })
    result = pd.DataFrame(rows)
    for column in (*COMPARISON_COLUMNS, "_method_spread"):
        if column not in result.columns:
            result[column] = math.nan if column != "testable" else False
    result = _judge_testable(result, tests, ["group", *config.holm_by], config.alpha)
    paper = (result["source"] == PAPER).to_numpy(dtype=bool) if len(result) else np.zeros(0, dtype=bool)
    result["verdict_all_claims"] = NOT_A_PAPER_CLAIM
    if paper.any():
        familywise = _judge_testable(result[paper], [t for t, keep in zip(tests, paper, strict=True) if keep], [],
                                     config.alpha, config.familywise)
        result.loc[paper, "verdict_all_claims"] = familywise["verdict"].to_numpy()
    # Power at the first (strictest) Holm step of the claim's own family, at the paper's standardised effect
    # read in our units (its effect size times the two methods' pooled seed std).
    tested = result["testable"].to_numpy(dtype=bool) if len(result) else np.zeros(0, dtype=bool)
    sizes = result[tested].groupby(["group", *config.holm_by], sort=False)["verdict"].transform("size")
    group_sizes = sizes.reindex(result.index)
    untested = {"seeds_needed": math.nan, "power_at_paper_effect": math.nan, "min_detectable": math.nan}
    power_rows = [_power_columns(test, effect_size * spread, config.alpha / size) if keep else untested
                  for test, effect_size, spread, size, keep in zip(tests, result["paper_effect_size"],
                                                                   result["_method_spread"], group_sizes, tested,
                                                                   strict=True)]
    for column in untested:
        result[column] = [row[column] for row in power_rows]
    return sort_frame(result.loc[:, list(COMPARISON_COLUMNS)])
