"""CATAL (the reference) against every other learning method per (family, setting): the judged per-cell claims
(`compare_to_reference`).

Per cell: the difference of means, the test (paired by seed where both ran the same seeds, Welch's otherwise)
and its Holm-corrected interval and p-values, the verdict on "reference > other" by the rule of
`benchmark.analysis.verdicts`, the effect sizes (descriptive), the paper's published effect and the power columns
at it. Claims in an untestable cell (`benchmark.analysis.testability`) are ``untestable`` and no hypothesis of any
family.

One family of hypotheses per cell (the primary verdict): every paper claim of one (family, setting) compares the
same runs of CATAL with another method, so they stand or fall together and are corrected together: Tables 1
and 2 of a cell are one family, Fig. 5's claims are their recombination cell's, and each of Fig. 3's probe sets
is a cell of its own (a family of one). Claims beyond the paper form their own family per cell, so that adding a
method the paper does not have never moves a paper verdict. Beside it, the same claims under the other rules a
reader might have chosen (`SENSITIVITY_RULES`): per table and cell, all testable paper claims at once
(``config.familywise``), and Welch's t in place of the paired t.

Here too the DataFrame glue of the rule (`_judge_testable`), which the aggregate claims
(`benchmark.analysis.across_families`) judge by as well; the rule itself is `benchmark.analysis.verdicts`'.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from benchmark.analysis.claims import (
    PAPER,
    SE_READING_SEEDS,
    classify,
    published_effect,
    published_standardised_effect,
)
from benchmark.analysis.intervals import _superiority, cohens_d, hedges_g
from benchmark.analysis.paper_tables import published_tables
from benchmark.analysis.statistics_config import StatisticsConfig
from benchmark.analysis.tables import (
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
    "margin", "margin_basis", "testable", "reason", "verdict", "verdict_per_table", "verdict_all_claims",
    "verdict_welch", "equivalence_half_width", "cohens_d", "hedges_g", "prob_superiority", "paper_difference",
    "paper_effect_size", "seeds_needed", "power_at_paper_effect", "power_at_paper_effect_if_se", "min_detectable",
)
"""Columns of `compare_to_reference`. ``p_holm`` is the Holm-corrected one-sided p-value in the direction of the
observed difference, with one family per cell (module notes); ``testable`` / ``reason`` come from
`cell_testability` (an untestable cell's claims get the verdict ``untestable`` and no test). The other rules'
verdicts: ``verdict_per_table`` (one family per claim group and cell, this suite's rule before),
``verdict_all_claims`` (``config.familywise`` over every testable paper claim at once; ``n/a`` beyond the paper)
and ``verdict_welch`` (one family per cell, Welch's t for every claim). ``equivalence_half_width`` is half the
width of the claim's interval: "equivalent" needs it below the margin (the interval must fit inside ± the margin),
so it is the smallest margin at which the claim could be called equivalent at these seeds.
``paper_difference`` is the paper's published Δ in its return units and ``paper_effect_size`` the same Δ over its
printed ± read as standard deviations (NaN where it prints none). The power columns rest on the two methods'
pooled seed std and assume no gain from pairing (`_power_columns` says why): ``seeds_needed`` the seeds per
method that detect the paper's effect size with `benchmark.analysis.verdicts.POWER`, ``power_at_paper_effect``
the chance that our seeds detect it, ``power_at_paper_effect_if_se`` the same where the paper's ± is read as
standard errors over `benchmark.analysis.claims.SE_READING_SEEDS` seeds (an effect size that much smaller), and
``min_detectable`` the smallest true difference our seeds detect; all at the Bonferroni level α/m of the claim's
family."""
NOT_A_PAPER_CLAIM = "n/a"


@dataclass(frozen=True)
class MultiplicityRule:
    """One way of choosing the families of hypotheses (and the test), whose verdicts fill ``column``.

    ``by``: ``cell`` (the paper's, or the beyond, claims of one combination of ``config.holm_by``), ``table``
    (one claim group there) or ``all`` (every testable paper claim at once, under ``config.familywise``).
    ``test``: ``paired`` (by seed where both methods ran the same seeds, Welch's otherwise) or ``welch``."""

    column: str
    name: str
    by: str
    test: str = "paired"

    def keys(self, config: StatisticsConfig) -> list[str]:
        return {"cell": ["source", *config.holm_by], "table": ["group", *config.holm_by], "all": []}[self.by]

    def correction(self, config: StatisticsConfig) -> str:
        return config.familywise if self.by == "all" else "holm"


PRIMARY_RULE = MultiplicityRule("verdict", "one family per cell (primary)", "cell")
SENSITIVITY_RULES = (
    PRIMARY_RULE,
    MultiplicityRule("verdict_per_table", "one family per table and cell", "table"),
    MultiplicityRule("verdict_all_claims", "one family of all testable paper claims", "all"),
    MultiplicityRule("verdict_welch", "one family per cell, Welch's t", "cell", "welch"),
)
"""The multiplicity rules whose verdicts `compare_to_reference` writes, primary first; the null simulation
(`benchmark.analysis.statistics.null_decisions`) applies the same ones."""


def _power_columns(test: DifferenceTest, effect_size: float, pooled: float, level: float) -> dict[str, float]:
    """Power at the paper's standardised effect, in our units: ``effect_size x pooled`` where ``pooled`` is the two
    methods' pooled seed std. The noise is that pooled std too, with no gain assumed from pairing (the paired
    differences' sd taken as ``√2 x pooled``), not the paired differences' own sd: from 3 seeds that sd is too
    noisy to plan on (at mini one claim's was 6 % of its pooled std and gave it power 1.0). So the power is
    conservative where pairing removes shared seed noise, and it depends on the effect size, the seeds and the
    level only."""
    independent = test.kind == "welch"
    spread = pooled if independent else math.sqrt(2.0) * pooled
    usable = math.isfinite(spread) and spread > 0

    def power_at(size: float) -> float:
        return power(size * pooled, spread, test.n, level, independent) if usable and math.isfinite(size) \
            else math.nan

    return {"seeds_needed": seeds_needed(effect_size * pooled, spread, level, independent),
            "power_at_paper_effect": power_at(effect_size),
            "power_at_paper_effect_if_se": power_at(effect_size / math.sqrt(SE_READING_SEEDS)),
            "min_detectable": minimum_detectable_effect(spread, test.n, level, independent)}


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
    Holm is the paper's (or the beyond) claims on every combination of ``config.holm_by`` (by default one cell:
    up to eight paper claims); the other rules' verdicts sit beside it (`SENSITIVITY_RULES`). Cohen's d, Hedges'
    g and the probability of superiority are descriptive.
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
    rows, tests, welch_tests = [], [], []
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
                welch_tests.append(difference_test(x, y))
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
    result = _judge_testable(result, tests, PRIMARY_RULE.keys(config), config.alpha)
    result["equivalence_half_width"] = (result["ci_high"] - result["ci_low"]) / 2
    paper = (result["source"] == PAPER).to_numpy(dtype=bool) if len(result) else np.zeros(0, dtype=bool)
    for rule in SENSITIVITY_RULES[1:]:
        rule_tests = welch_tests if rule.test == "welch" else tests
        if rule.by != "all":
            result[rule.column] = _judge_testable(result, rule_tests, rule.keys(config), config.alpha)["verdict"]
            continue
        # Over the paper's claims only: the beyond claims are no part of the paper's claim set.
        result[rule.column] = NOT_A_PAPER_CLAIM
        if paper.any():
            chosen = [t for t, keep in zip(rule_tests, paper, strict=True) if keep]
            familywise = _judge_testable(result[paper], chosen, [], config.alpha, rule.correction(config))
            result.loc[paper, rule.column] = familywise["verdict"].to_numpy()
    # Power at the first (strictest) Holm step of the claim's own family.
    tested = result["testable"].to_numpy(dtype=bool) if len(result) else np.zeros(0, dtype=bool)
    sizes = result[tested].groupby(PRIMARY_RULE.keys(config), sort=False)["verdict"].transform("size")
    group_sizes = sizes.reindex(result.index)
    untested = dict.fromkeys(("seeds_needed", "power_at_paper_effect", "power_at_paper_effect_if_se",
                              "min_detectable"), math.nan)
    power_rows = [_power_columns(test, effect_size, spread, config.alpha / size) if keep else untested
                  for test, effect_size, spread, size, keep in zip(tests, result["paper_effect_size"],
                                                                   result["_method_spread"], group_sizes, tested,
                                                                   strict=True)]
    for column in untested:
        result[column] = [row[column] for row in power_rows]
    return sort_frame(result.loc[:, list(COMPARISON_COLUMNS)])
