"""The statistics stage's files, written from a `benchmark.analysis.statistics.StatisticsResult`: ``stats.md``
(the rule, then every output as a Markdown table), ``claims.csv`` (the comparisons as claims, `claims_table`),
one CSV per output (`STATISTICS_FILES`) and ``aggregate_metrics.json`` (`iqm_metrics`).

Apart from the computation so that readers of these files need not load it: the report stage
(`benchmark.analysis.report`) reuses the rule's sentence (`RULE_TEXT`) and reads ``claims.csv`` back by its columns
here (`CLAIMS_COLUMNS`); the null's files and sentences are `benchmark.analysis.null_report`'s.
CSVs are `benchmark.analysis.csv_format.frame_csv` text; Markdown numbers use fixed decimals.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from benchmark.analysis.claims import PAPER
from benchmark.analysis.csv_format import frame_csv
from benchmark.analysis.null_report import (
    POWER_LEAD,
    equivalence_sentence,
    null_frames,
    null_sentence,
    power_sentence,
    sensitivity_caption,
    sensitivity_table,
    sign_sentence,
)
from benchmark.analysis.statistics import StatisticsResult
from benchmark.analysis.statistics_config import StatisticsConfig
from benchmark.analysis.tables import SETTING_LABELS, family_short_name, method_label
from benchmark.analysis.testability import MARGIN_BASIS_REFERENCE, REFERENCE_SEPARATION
from benchmark.analysis.verdicts import MAX_SEEDS
from benchmark.common.io import atomic_write_text
from benchmark.common.table_records import write_recorded_table

STATISTICS_FILES = ("stats.md", "claims.csv", "stats_seeds.csv", "stats_testability.csv", "stats_comparisons.csv",
                    "stats_margins.csv", "stats_normalisation.csv", "stats_aggregate.csv", "stats_contributions.csv",
                    "stats_iqm.csv", "stats_improvement.csv", "stats_null.csv", "stats_sign.csv",
                    "stats_normalised_runs.csv")
"""What `write_statistics` writes, in this order."""


CLAIMS_COLUMNS = ("claim", "source", "family", "setting", "method", "difference", "ci_low", "ci_high", "p_holm",
                  "verdict", "seeds", "seeds_needed", "group", "where", "margin", "min_detectable",
                  "paper_difference", "reason", "verdict_per_table", "verdict_all_claims", "verdict_welch",
                  "equivalence_half_width", "paper_effect_size", "power_at_paper_effect",
                  "power_at_paper_effect_if_se")
"""``claims.csv``: one row per claim; the first twelve columns are its contract (docs/statistics.md), the rest say where
the claim comes from, what the margin and power were, why an ``untestable`` claim is so (``reason``, empty for a
tested one), its verdict under the other multiplicity rules (`benchmark.analysis.comparisons.SENSITIVITY_RULES`),
the margin it would need to be called equivalent, and the power at the paper's effect under both readings of its
± (`benchmark.analysis.comparisons.COMPARISON_COLUMNS`). ``method`` is the method CATAL is compared with."""


def claims_table(comparisons: pd.DataFrame, labels: Mapping[str, str] | None = None) -> pd.DataFrame:
    """`benchmark.analysis.comparisons.compare_to_reference`'s rows as claims (`CLAIMS_COLUMNS`): paper claims
    first, then beyond the paper."""
    frame = comparisons.assign(
        claim=[f"{method_label(r.method, labels)} > {method_label(r.other, labels)} on "
               f"{family_short_name(r.family)} {_setting(r.setting)}" for r in comparisons.itertuples(index=False)],
        seeds=comparisons[["n_method", "n_other"]].min(axis=1) if len(comparisons) else [],
    ).drop(columns=["method"]).rename(columns={"other": "method"})
    ordered = pd.concat([frame[frame["source"] == PAPER], frame[frame["source"] != PAPER]], ignore_index=True)
    return ordered.loc[:, list(CLAIMS_COLUMNS)]


def _num(value: float, digits: int = 2) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "n/a"
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def _p(value: float) -> str:
    if math.isnan(value):
        return "n/a"
    return "<0.001" if value < 0.001 else f"{value:.3f}"


def _ci(low: float, high: float, digits: int = 2) -> str:
    return "n/a" if math.isnan(low) or math.isnan(high) else f"[{_num(low, digits)}, {_num(high, digits)}]"


def _setting(setting: str) -> str:
    return SETTING_LABELS.get(setting, setting)


def _markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


RULE_TEXT = (
    "Verdict on \"CATAL > X\" (benchmark/analysis/verdicts.py, docs/statistics.md): a claim is tested only in a "
    "testable cell, where both reference policies ran 2 seeds or more, the offline data beats the random and the "
    f"zero-action policy, and the oracle beats task-blind by at least {REFERENCE_SEPARATION:g} of their pooled seed "
    "std; elsewhere it is *untestable*, with the reason, and outside the counts of decided claims. The test: a "
    "t-test over seeds, paired by seed when both methods ran the same seeds (seed k's network initialisation, "
    "batches and evaluation resets are drawn from method-independent streams, on the same datasets and task "
    "sets), Welch's otherwise. Within one family of claims (every paper claim of one family and setting, "
    "Tables 1 and 2 together, because they compare the same runs of CATAL; the claims beyond the paper form "
    "their own family there) the one-sided p-values for Δ > 0 are Holm-corrected together, and so are those for "
    "Δ < 0; the interval's lower and upper bounds are the one-sided t-bounds at the Holm level of each "
    "direction, so they agree with the tests. *held*: the lower bound > 0; *contradicted*: the upper bound < −margin (the interval, not the point "
    "estimate, lies beyond the practical margin); *equivalent*: the interval lies inside ± the margin; "
    "*inconclusive*: anything else, always with fewer than 2 seeds.")


def _margin_sentence(config: StatisticsConfig) -> str:
    return (f"Practical margin: {config.margin_fraction:g} x ({MARGIN_BASIS_REFERENCE}) per testable family and "
            f"setting; {config.margin_fraction:g} on the normalised scale (0 = task-blind, 1 = oracle) for the "
            "aggregates. No margin or scale is built from the random policy.")


def statistics_markdown(result: StatisticsResult, labels: Mapping[str, str] | None = None) -> str:
    """``stats.md``: the rule, then every output as a Markdown table."""
    config = result.config
    level = f"{100 * config.confidence:g} %"
    reference = method_label(config.reference, labels)
    claims = claims_table(result.comparisons, labels)
    lines = [
        "# Statistics", "",
        RULE_TEXT + f" α = {config.alpha:g}.", "", _margin_sentence(config), "",
        (f"Aggregates: IQM and P({reference} > X) with percentile stratified-bootstrap intervals "
         f"({config.bootstrap_reps} repetitions, root seed {config.seed}, {level}); they are descriptive. "
         "The per-seed bootstrap intervals of the first table are descriptive too (with 3 seeds they cover far "
         "less than their nominal level); no verdict uses them."), "",
        null_sentence(result.null, config.alpha), "",
        sensitivity_caption(result.null), "", *sensitivity_table(result.null), "",
        sign_sentence(result.null), "",
        equivalence_sentence(claims), "",
        f"{POWER_LEAD}: {power_sentence(claims)}", "",
        "## Mean over seeds", "",
    ]
    lines += _markdown_table(
        ["Family", "Setting", "Method", "n", "Mean", "Std", f"{level} bootstrap CI"],
        [[family_short_name(r.family), _setting(r.setting), method_label(r.method, labels), str(r.n),
          _num(r.mean), _num(r.std), _ci(r.ci_low, r.ci_high)] for r in result.seeds.itertuples(index=False)])
    lines += ["", "## Which cells can test a claim", ""]
    lines += _markdown_table(
        ["Family", "Setting", "Oracle − task-blind", "In references' pooled seed std", "Testable", "Reason"],
        [[family_short_name(r.family), _setting(r.setting), _num(r.gap), _num(r.gap_in_noise),
          "yes" if r.testable else "no", r.reason or "-"] for r in result.testability.itertuples(index=False)])
    lines += ["", f"## {reference} against each other method", ""]
    lines += _markdown_table(
        ["Source", "Family", "Setting", "Other", "n", "Test", "Δ mean", "Holm CI", "p (Holm)", "Margin",
         "Hedges' g", "Seeds needed", "Min. detectable", "Verdict (one family per cell)", "Per table",
         f"All claims ({config.familywise})", "Welch"],
        [[r.group, family_short_name(r.family), _setting(r.setting), method_label(r.other, labels),
          f"{r.n_method} vs {r.n_other}", r.test, _num(r.difference), _ci(r.ci_low, r.ci_high), _p(r.p_holm),
          _num(r.margin), _num(r.hedges_g), _count(r.seeds_needed), _num(r.min_detectable), r.verdict,
          r.verdict_per_table, r.verdict_all_claims, r.verdict_welch]
         for r in result.comparisons.itertuples(index=False)])
    lines += ["", "## Across families", "",
              f"Normalisation: {config.normalisation.describe()}; normalised = (score − offset) / scale.", ""]
    lines += _markdown_table(
        ["Family", "Setting", "Offset", "Scale"],
        [[family_short_name(r.family), _setting(r.setting), _num(r.offset), _num(r.scale)]
         for r in result.normalisation.itertuples(index=False)])
    lines += ["", (f"Aggregate claims: per seed, the mean over families (each with equal weight) of the family's "
                   f"mean normalised score over its testable settings; {reference} against each method paired by "
                   "seed, Holm over the methods of one setting; untestable where no cell pools."), ""]
    lines += _markdown_table(
        ["Setting", "Other", "Source", "Families", "Seeds", "Δ normalised", "Holm CI", "p (Holm)", "Verdict"],
        [[_setting(r.setting), method_label(r.other, labels), r.source, str(r.n_families), str(r.seeds),
          _num(r.difference, 3), _ci(r.ci_low, r.ci_high, 3), _p(r.p_holm), r.verdict]
         for r in result.aggregate.itertuples(index=False)])
    lines += ["", ("Each family's part in each aggregate Δ (its term sums to Δ with the others') and its share of "
                   "the terms' summed variance:"), ""]
    lines += _markdown_table(
        ["Setting", "Other", "Family", "Term of Δ", "Std over seeds", "Variance share"],
        [[_setting(r.setting), method_label(r.other, labels), family_short_name(r.family), _num(r.difference, 3),
          _num(r.std, 3), _num(r.variance_share, 2)] for r in result.contributions.itertuples(index=False)])
    lines += ["", ("Interquartile mean (rliable): trim_mean(normalised scores of all runs x families, 0.25), "
                   "stratified bootstrap over runs within each family (family x setting for overall)."), ""]
    lines += _markdown_table(
        ["Setting", "Method", "Families", "Runs", "IQM", f"{level} CI"],
        [[_setting(r.setting), method_label(r.method, labels), str(r.n_families), str(r.n_runs), _num(r.iqm, 3),
          _ci(r.ci_low, r.ci_high, 3)] for r in result.iqm.itertuples(index=False)])
    lines += ["", (f"Probability of improvement (rliable): P({reference} > other) = mean over families of "
                   "U / (n_x n_y), stratified bootstrap."), ""]
    lines += _markdown_table(
        ["Setting", "Other", "Families", f"P({reference} > other)", f"{level} CI"],
        [[_setting(r.setting), method_label(r.other, labels), str(r.n_families), _num(r.probability, 3),
          _ci(r.ci_low, r.ci_high, 3)] for r in result.improvement.itertuples(index=False)])
    return "\n".join(lines) + "\n"


def _count(value: float) -> str:
    if math.isnan(value):
        return "n/a"
    return f"≥ {int(value)}" if value >= MAX_SEEDS else str(int(value))


def statistics_files(result: StatisticsResult, labels: Mapping[str, str] | None = None) -> dict[str, str]:
    """File name -> text for every file of `STATISTICS_FILES`."""
    null_frame, sign_frame = null_frames(result.null)
    texts = {
        "stats.md": statistics_markdown(result, labels),
        "claims.csv": frame_csv(claims_table(result.comparisons, labels)),
        "stats_seeds.csv": frame_csv(result.seeds),
        "stats_testability.csv": frame_csv(result.testability),
        "stats_comparisons.csv": frame_csv(result.comparisons),
        "stats_margins.csv": frame_csv(result.margins),
        "stats_normalisation.csv": frame_csv(result.normalisation),
        "stats_aggregate.csv": frame_csv(result.aggregate),
        "stats_contributions.csv": frame_csv(result.contributions),
        "stats_iqm.csv": frame_csv(result.iqm),
        "stats_improvement.csv": frame_csv(result.improvement),
        "stats_null.csv": frame_csv(null_frame),
        "stats_sign.csv": frame_csv(sign_frame),
        "stats_normalised_runs.csv": frame_csv(result.normalised_runs),
    }
    return {name: texts[name] for name in STATISTICS_FILES}


def iqm_metrics(result: StatisticsResult) -> dict[str, dict[str, float | None]]:
    """``aggregate_metrics.json`` (for ``dvc metrics``): method -> setting -> IQM of normalised scores."""
    metrics: dict[str, dict[str, float | None]] = {}
    for row in result.iqm.itertuples(index=False):
        value = None if pd.isna(row.iqm) else round(float(row.iqm), 4)
        metrics.setdefault(str(row.method), {})[str(row.setting)] = value
    return metrics


def write_statistics(result: StatisticsResult, directory: str | os.PathLike[str],
                     labels: Mapping[str, str] | None = None) -> list[Path]:
    """Write `STATISTICS_FILES` into ``directory`` atomically; return the paths in that order."""
    paths = []
    for name, text in statistics_files(result, labels).items():
        path = Path(directory) / name
        # The report reads these tables: each carries its record (benchmark.common.table_records).
        if name.endswith(".csv"):
            write_recorded_table(path, text)
        else:
            atomic_write_text(path, text)
        paths.append(path)
    return paths
