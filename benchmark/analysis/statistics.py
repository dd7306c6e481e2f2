"""Statistics on per-run scores: uncertainty over seeds, CATAL against every other method, and aggregates across
families with rliable's definitions (Agarwal et al., "Deep RL at the Edge of the Statistical Precipice", 2021).

The statistics stage's assembly: `compute_statistics` gathers every output of one set of run scores into a
`StatisticsResult`. Input is a run-scores frame (`benchmark.analysis.tables.RUN_COLUMNS`: ``method, family,
setting, seed, score``). Four tidy outputs, each a DataFrame in report order (family, setting, method):

1. `seed_summary` (here) — per (method, family, setting): ``n``, mean, sample std (ddof 1) and a percentile
   bootstrap CI of the mean over seeds.
2. `benchmark.analysis.comparisons.compare_to_reference` — CATAL (the reference) against each other method per
   (family, setting): difference of means with its Holm-corrected interval and test, Cohen's d, Hedges' g, the
   probability of superiority, and a verdict on "reference > other" in each testable cell
   (`benchmark.analysis.testability`).
3. `benchmark.analysis.across_families.interquartile_means` — per (method, setting), the IQM over all runs x
   families of normalised scores, with a stratified bootstrap CI (runs resampled within each family).
4. `benchmark.analysis.across_families.probabilities_of_improvement` — per (setting, other method),
   P(reference > other) averaged over families, with a stratified bootstrap CI.

Where the rest lives, one responsibility a module: the parameters in `benchmark.analysis.statistics_config`;
the bootstrap intervals and effect sizes in `benchmark.analysis.intervals`; the aggregate claims beside the
IQM in `benchmark.analysis.across_families`; ``stats.md`` and the stage's files in
`benchmark.analysis.statistics_report`; the simulation of identical methods in
`benchmark.analysis.null_simulation`, whose inputs (`null_decisions`) are built here.

Small samples. With fewer than two seeds on either side (the ``smoke`` profile has one) no test is run: the
p-values, the CIs and Cohen's d are NaN and the verdict is ``inconclusive (n<2)``. A bootstrap CI from one
value would be a zero-width interval that claims certainty it does not have, so it is NaN too. Nothing raises.

Determinism. Every bootstrap draws from its own generator, seeded from the configured seed and the names of
what it resamples (`benchmark.analysis.intervals._generator`), so a CI depends only on its own data, the seed
and the number of repetitions — not on row order or on which other methods are in the frame — and the same
inputs give the same bytes. Written numbers use fixed formats (`benchmark.analysis.csv_format.FLOAT_FORMAT` in
CSV, fixed decimals in Markdown).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from benchmark.analysis.across_families import (
    _sort_aggregate,
    aggregate_claims,
    aggregate_contributions,
    aggregate_frame,
    interquartile_means,
    normalisation_references,
    probabilities_of_improvement,
)
from benchmark.analysis.claims import PAPER, REFERENCE_POLICIES
from benchmark.analysis.comparisons import SENSITIVITY_RULES, compare_to_reference
from benchmark.analysis.intervals import _generator, _interval, _mean_statistic
from benchmark.analysis.null_simulation import NullRule, NullSummary, null_summary
from benchmark.analysis.statistics_config import StatisticsConfig
from benchmark.analysis.tables import sort_frame, validate_run_scores
from benchmark.analysis.testability import cell_testability, practical_margins
from benchmark.analysis.verdicts import CONTRADICTED, HELD


def seed_summary(scores: pd.DataFrame, config: StatisticsConfig | None = None) -> pd.DataFrame:
    """Per (method, family, setting): ``n, mean, std`` (ddof 1) and ``ci_low, ci_high``, the percentile
    bootstrap CI of the mean over seeds. std and CI are NaN for one seed."""
    config = config or StatisticsConfig()
    frame = validate_run_scores(scores)
    rows = []
    for (method, family, setting), group in frame.groupby(["method", "family", "setting"], sort=True):
        values = group.sort_values("seed")["score"].to_numpy()
        rng = _generator(config.seed, "seeds", method, family, setting)
        low, high = _interval(config, [[values]], _mean_statistic, rng)
        std = float(values.std(ddof=1)) if len(values) > 1 else math.nan
        rows.append({"method": method, "family": family, "setting": setting, "n": len(values),
                     "mean": float(values.mean()), "std": std, "ci_low": low, "ci_high": high})
    columns = ["method", "family", "setting", "n", "mean", "std", "ci_low", "ci_high"]
    return sort_frame(pd.DataFrame(rows, columns=columns))


def _ids(frame: pd.DataFrame, columns: list[str]) -> tuple[int, ...]:
    """Per row, the index of its combination of ``columns`` (all 0 for no columns)."""
    keys = list(zip(*(frame[c] for c in columns), strict=True)) if columns else [()] * len(frame)
    index = {key: i for i, key in enumerate(dict.fromkeys(keys))}
    return tuple(index[key] for key in keys)


def null_decisions(scores: pd.DataFrame, comparisons: pd.DataFrame, config: StatisticsConfig) -> NullSummary:
    """What identical methods give on this run's testable paper claims (`benchmark.analysis.null_simulation`),
    under every rule of `benchmark.analysis.comparisons.SENSITIVITY_RULES`, beside the observed counts.

    The claims with 2 seeds or more on each side (the others are never decided); per cell the fewest seeds of
    its claims; each claim's margin in units of the seed std of its cell's learning methods (their variances
    averaged), since a false "contradicted" needs the interval beyond the margin. Seeded by ``config.seed``."""
    frame = validate_run_scores(scores)
    learners = frame[~frame["method"].isin(REFERENCE_POLICIES)]
    spread = learners.groupby(["family", "setting", "method"])["score"].var(ddof=1) \
        .groupby(level=["family", "setting"]).mean().pow(0.5)
    seeds = comparisons[["n_method", "n_other"]].min(axis=1)
    tested = comparisons[(comparisons["source"] == PAPER) & comparisons["testable"].astype(bool) & (seeds >= 2)]
    tested = tested.reset_index(drop=True)
    cells = _ids(tested, ["family", "setting"])
    cell_seeds = tested.assign(cell=cells, seeds=tested[["n_method", "n_other"]].min(axis=1)) \
        .groupby("cell")["seeds"].min().astype(int).tolist()
    sigma = [spread.get((f, s), math.nan) for f, s in zip(tested["family"], tested["setting"], strict=True)]
    margins = [m / sd if sd > 0 else math.nan for m, sd in zip(tested["margin"], sigma, strict=True)]
    rules = [NullRule(rule.name, _ids(tested, rule.keys(config)), rule.test, rule.correction(config))
             for rule in SENSITIVITY_RULES]
    observed = [(int((tested[rule.column] == HELD).sum()), int((tested[rule.column] == CONTRADICTED).sum()))
                for rule in SENSITIVITY_RULES]
    positive = int((tested["difference"] > 0).sum())
    return null_summary(cell_seeds, cells, margins, rules, observed, positive, config.alpha, config.null_reps,
                        _generator(config.seed, "null"))


@dataclass(frozen=True)
class StatisticsResult:
    """Every statistics output of one set of run scores (frames as returned by the functions named)."""

    config: StatisticsConfig
    seeds: pd.DataFrame
    """`seed_summary`."""
    testability: pd.DataFrame
    """`cell_testability`."""
    comparisons: pd.DataFrame
    """`compare_to_reference`."""
    normalisation: pd.DataFrame
    """`normalisation_references`."""
    iqm: pd.DataFrame
    """`interquartile_means`."""
    improvement: pd.DataFrame
    """`probabilities_of_improvement`."""
    aggregate: pd.DataFrame
    """`aggregate_claims`."""
    contributions: pd.DataFrame
    """`aggregate_contributions`."""
    margins: pd.DataFrame
    """`practical_margins`."""
    null: NullSummary
    """`null_decisions`."""
    normalised_runs: pd.DataFrame
    """The runs the aggregates pool (`aggregate_frame`): ``setting, method, family, seed, normalised``, for the
    aggregate figure's performance profiles."""


def compute_statistics(scores: pd.DataFrame, config: StatisticsConfig | None = None) -> StatisticsResult:
    """Every output (and the testability, normalisation and margins used) for a run-scores frame."""
    config = config or StatisticsConfig()
    frame = validate_run_scores(scores)
    testability = cell_testability(frame, config)
    comparisons = compare_to_reference(frame, config, testability)
    return StatisticsResult(
        config=config,
        seeds=seed_summary(frame, config),
        testability=testability,
        comparisons=comparisons,
        normalisation=normalisation_references(frame, config.normalisation, testability),
        iqm=interquartile_means(frame, config, testability),
        improvement=probabilities_of_improvement(frame, config, testability),
        aggregate=aggregate_claims(frame, config, testability),
        contributions=aggregate_contributions(frame, config, testability),
        margins=practical_margins(frame, config, testability),
        null=null_decisions(frame, comparisons, config),
        normalised_runs=_sort_aggregate(aggregate_frame(frame, config, testability).loc[
            :, ["setting", "method", "family", "seed", "normalised"]].reset_index(drop=True)),
    )
