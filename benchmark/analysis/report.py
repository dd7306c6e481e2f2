"""REPORT.md: the paper's claims, claim by claim and in aggregate, beside ours, with the sizes and caveats of the
profile.

The claims and their verdicts come from the statistics stage (``statistics/claims.csv``: exactly the paper's
claims under ``source = paper``, `benchmark.analysis.claims` says which) and the figure claims from the
disentanglement stage (``figure_claims.csv``); the rule is `benchmark.analysis.verdicts`'. Comparisons the
paper does not make, and the reference policies, are in a separate "Beyond the paper" section that never
speaks for the paper.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from benchmark.analysis.claims import BEYOND, PAPER, REFERENCE_POLICIES
from benchmark.analysis.inference import (
    break_points,
    factor_names,
    method_means,
    relative_columns,
    seed_interval,
)
from benchmark.analysis.null_report import (
    POWER_LEAD,
    equivalence_sentence,
    mc_percent,
    null_sentence,
    power_sentence,
    sensitivity_caption,
    sensitivity_table,
    sign_sentence,
)
from benchmark.analysis.null_simulation import NullSummary
from benchmark.analysis.paper_tables import published_tables
from benchmark.analysis.signal import NOISE_MULTIPLE, signal_flags
from benchmark.analysis.statistics_report import RULE_TEXT
from benchmark.analysis.tables import (
    TABLE1,
    TABLE2,
    family_short_name,
    method_label,
    render_markdown,
)
from benchmark.analysis.testability import REFERENCE_SEPARATION, family_testability
from benchmark.analysis.verdicts import CONTRADICTED, HELD, MAX_SEEDS, UNTESTABLE, VERDICTS
from benchmark.tasks.families import FAMILIES

CAVEAT_SIMULATOR = (
    "Our environments are gymnasium v5 on MuJoCo {mujoco}; the paper's baselines used mujoco-py 1.31/2.0 and "
    "older environment versions, and the paper does not publish its factor ranges, network sizes, step counts "
    "or loss weights (docs/protocol.md records our choices). Absolute returns are therefore not comparable with the "
    "paper's: compare orderings and differences.")
CAVEAT_PROFILE = {
    "smoke": "This is the **smoke** profile: tiny sizes that exercise every code path in minutes. Its numbers "
             "say nothing about the methods; with one seed every claim is untestable.",
    "mini": "This is the **mini** profile, sized for 2 CPU cores in about two hours: far fewer tasks, SAC steps, "
            "trajectories and BRAC steps than the paper. Verdicts are about these sizes only.",
    "paper": "This is the **paper** profile: the paper's task counts, trajectories and seeds.",
}


def _fmt(value: float, digits: int = 1) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _p(value: float) -> str:
    if value is None or math.isnan(value):
        return "n/a"
    return f"{value:.3g}" if value >= 1e-3 else "<0.001"


def _tested(claims: pd.DataFrame) -> pd.Series:
    """The claims that were tested: in a testable cell (every verdict but ``untestable``)."""
    return claims["verdict"] != UNTESTABLE


def _count(value: float) -> str:
    if value is None or math.isnan(value):
        return "n/a"
    return f"≥ {int(value)}" if value >= MAX_SEEDS else str(int(value))


def _verdict_counts(verdicts: pd.Series) -> str:
    counts = verdicts.value_counts()
    return ", ".join(f"**{int(counts.get(v, 0))} {v}**" for v in VERDICTS)


def _claims_table(claims: pd.DataFrame, with_paper: bool) -> list[str]:
    header = ("| claim | source | " + ("paper Δ (effect size) | " if with_paper else "")
              + "ours: Δ [Holm CI] | p (Holm) | margin | margin equivalence needs | seeds | seeds needed | "
                "min. detectable | verdict |")
    lines = [header, "|" + "---|" * (header.count("|") - 1)]
    for r in claims.itertuples(index=False):
        paper = f"{_fmt(r.paper_difference)} ({_fmt(r.paper_effect_size, 2)}) | " if with_paper else ""
        verdict = r.verdict if r.verdict != UNTESTABLE else f"untestable: {r.reason}"
        lines.append(f"| {r.claim} | {r.group if r.source == PAPER else r.where} | {paper}{_fmt(r.difference)} "
                     f"[{_fmt(r.ci_low)}, {_fmt(r.ci_high)}] | {_p(r.p_holm)} | {_fmt(r.margin)} | "
                     f"{_fmt(r.equivalence_half_width)} | {r.seeds} | {_count(r.seeds_needed)} | "
                     f"{_fmt(r.min_detectable)} | {verdict} |")
    return lines


def _family_parts(contributions: pd.DataFrame, setting: str, other: str) -> str:
    """Each pooled family's term of one aggregate Δ and its share of the variance, in words (the terms sum to
    the Δ; `benchmark.analysis.across_families.aggregate_contributions`)."""
    rows = contributions[(contributions["setting"] == setting) & (contributions["other"] == other)]
    return "; ".join(f"{family_short_name(r.family)} {_fmt(r.difference, 3)} ({_fmt(100 * r.variance_share, 0)} %)"
                     for r in rows.itertuples(index=False)) or "n/a"


def _aggregate_section(aggregate: pd.DataFrame, contributions: pd.DataFrame, improvement: pd.DataFrame,
                       iqm: pd.DataFrame, profile_name: str) -> list[str]:
    """The headline: per setting and overall, CATAL against each method on the normalised scale, with the
    families each row pools and each family's part in its Δ."""
    probability = improvement.set_index(["setting", "other"])
    iqm_by = iqm.set_index(["setting", "method"])
    lines = ["## Aggregate verdicts (the paper's headline)", "",
             "\"CATAL consistently outperforms the baselines\" across settings, and its ablations: per setting "
             "and over all three (overall), the mean over the paper's families **whose cell of that setting can "
             "test a claim** of the normalised score (0 = task-blind, 1 = oracle), each pooled family with equal "
             "weight, tested over seeds with the rule above (Holm over the methods of one setting). A row pools "
             "as many families as the column says, not always four. A family whose oracle barely beats "
             "task-blind has a small unit, so one of its returns weighs more after normalisation: the last column "
             "gives each family's term of the Δ (the terms sum to it) and its share of the variance, which says "
             "which family decides the row. Beside it, rliable's IQM and P(CATAL > X) with stratified-bootstrap "
             "95 % intervals (descriptive).", "",
             "| setting | X | source | families | Δ normalised [Holm CI] | p (Holm) | verdict | IQM CATAL | IQM X | "
             "P(CATAL > X) [95 % CI] | each family's term (share of variance) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in aggregate.itertuples(index=False):
        p_row = probability.loc[(r.setting, r.other)] if (r.setting, r.other) in probability.index else None
        iqm_a = iqm_by.loc[(r.setting, r.method), "iqm"] if (r.setting, r.method) in iqm_by.index else math.nan
        iqm_b = iqm_by.loc[(r.setting, r.other), "iqm"] if (r.setting, r.other) in iqm_by.index else math.nan
        prob = ("n/a" if p_row is None else
                f"{_fmt(p_row['probability'], 2)} [{_fmt(p_row['ci_low'], 2)}, {_fmt(p_row['ci_high'], 2)}]")
        lines.append(f"| {r.setting} | {method_label(r.other)} | {r.source} | {r.n_families} | "
                     f"{_fmt(r.difference, 3)} [{_fmt(r.ci_low, 3)}, {_fmt(r.ci_high, 3)}] | {_p(r.p_holm)} | "
                     f"{r.verdict} | {_fmt(iqm_a, 3)} | {_fmt(iqm_b, 3)} | {prob} | "
                     f"{_family_parts(contributions, r.setting, r.other)} |")
    lines += ["", f"![Aggregate interval estimates and performance profiles](../../paper_figures/{profile_name}/"
              "aggregate.png)", "", "*Aggregate: IQM per method and setting with 95 % stratified-bootstrap "
              "intervals, and performance profiles (fraction of runs above each normalised score).*", ""]
    return lines


def _bounds_section(seeds: pd.DataFrame) -> list[str]:
    """The reference policies' means per family and setting, when they ran: bounds, not claims."""
    rows = seeds[seeds["method"].isin(REFERENCE_POLICIES)]
    if rows.empty:
        return ["The reference policies (task-blind, oracle) did not run in this profile: no cell can test a "
                "claim, so every claim is untestable and there is no normalised scale.", ""]
    lines = ["Reference policies (bounds: 0 and 1 of the normalised score, and the margin's basis):", "",
             "| family | setting | policy | mean over seeds | seeds |", "|---|---|---|---|---|"]
    for r in rows.itertuples(index=False):
        lines.append(f"| {family_short_name(r.family)} | {r.setting} | {r.method} | {_fmt(r.mean)} | {r.n} |")
    return lines + [""]


def _paper_table_markdown(spec) -> str:
    published = published_tables()
    rows = published[published["table"] == spec.name]
    family_by_short = {f.short_name: f.name for f in FAMILIES.values()}
    cells = pd.DataFrame({"method": rows["method"], "family": rows["family"].map(family_by_short),
                          "setting": rows["setting"], "n_seeds": 5, "mean": rows["mean"], "std": rows["std"]})
    return render_markdown(cells, spec, score_rule="as published (the paper does not state its score rule)")


COLLECTORS = {
    "per-task": "one SAC agent per training task, as in the paper",
    "shared": "one task-conditioned SAC agent per family, trained on all its tasks, each task's experience kept "
              "apart and its trajectories drawn from it (docs/protocol.md, \"Offline data\", says why this profile "
              "uses it)",
}
"""What the report says of each collector (`benchmark.data.collect`)."""


def _signal_section(signal: pd.DataFrame, testability: pd.DataFrame) -> list[str]:
    """The signal table (``signal.csv``, `benchmark.analysis.signal`) and its flags in words; whether knowing the
    task pays is said per family only as a summary of its cells (``stats_testability.csv``)."""
    lines = ["## Do these sizes carry signal?", "",
             "A family can say something about the methods only if its offline data carries behaviour (beats "
             "both the random and the zero-action policy), if knowing the task pays (the oracle beats "
             "task-blind), and if the methods differ by more than seed noise. Random, zero action and offline "
             "data: mean returns on the training tasks; task-blind, oracle and the methods' mean: mean scores "
             "on the recombination, ID and OOD test tasks. Seed noise: the median over grid entries of the "
             "seeds' standard deviation; the methods' spread is in units of it. The references' gap is in units "
             "of their own pooled seed std (signal.csv), and so is the data's lead over the random and "
             "zero-action policies; whether knowing the task pays is decided per cell, in the next section, and "
             "the last line here only summarises those cells.", "",
             "| family | random | zero action | offline data | task-blind | oracle | methods' mean | seed std | "
             "spread / noise | (oracle − task-blind) / references' std |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in signal.itertuples(index=False):
        gap = ((r.oracle - r.task_blind) / r.reference_noise if r.reference_noise and r.reference_noise > 0
               else math.nan)
        lines.append(f"| {family_short_name(r.family)} | {_fmt(r.random)} | {_fmt(r.zero_action)} | {_fmt(r.data)} | "
                     f"{_fmt(r.task_blind)} | {_fmt(r.oracle)} | {_fmt(r.methods_mean)} | {_fmt(r.seed_std)} | "
                     f"{_fmt(r.spread_over_noise)} | {_fmt(gap)} |")
    lines.append("")
    flags = signal_flags(signal, {f: family_short_name(f) for f in signal["family"]})
    lines += [f"- {line}" for line in flags] or [
        f"- Every family passes every check by at least {NOISE_MULTIPLE:g}x the seed noise."]
    lines.append("- Where knowing the task pays (the next section's cells): " + "; ".join(
        f"{family_short_name(f)}: {family_testability(testability, f)}" for f in signal["family"]) + ".")
    return lines + [""]


def _testability_section(testability: pd.DataFrame) -> list[str]:
    """Which (family, setting) cells can test a claim (``statistics/stats_testability.csv``), with the reference
    gap in units of the references' own pooled seed std."""
    lines = ["## Which cells can test a claim", "",
             "A claim is tested only where both reference policies ran 2 seeds or more, the offline data carries "
             "behaviour (the signal check above), and the oracle beats task-blind by at least "
             f"{REFERENCE_SEPARATION:g} of the two references' pooled seed std (docs/statistics.md says why that bar: "
             "a cell whose references truly separate by 3 std passes it at 3 seeds with probability 0.98). "
             "Elsewhere a claim is *untestable* and stays out of every count of decided claims and of the "
             "aggregates; there is no normalised scale there.", "",
             "| family | setting | oracle − task-blind | in the references' pooled seed std | testable | reason |",
             "|---|---|---|---|---|---|"]
    for r in testability.itertuples(index=False):
        reason = r.reason if isinstance(r.reason, str) and r.reason else "-"
        lines.append(f"| {family_short_name(r.family)} | {r.setting} | {_fmt(r.gap)} | {_fmt(r.gap_in_noise, 2)} | "
                     f"{'yes' if bool(r.testable) else 'no'} | {reason} |")
    return lines + [""]


INFERENCE_COLUMNS = ("family", "method", "seed", "score_own", "score_deranged", "score_mean", "floor_train")
"""Columns of ``inference.csv`` the report reads beside each factor's (``floor_train`` came with the per-factor
read-out: a file without it is of the earlier version)."""


def _seed_span(values: pd.Series, digits: int) -> str:
    """The mean over seeds with its `seed_interval`, or the mean alone where one seed ran."""
    mean, low, high = seed_interval(values.tolist())
    if not np.isfinite(mean):
        return "–"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]" if np.isfinite(low) else f"{mean:.{digits}f}"


def _inference_section(inference: pd.DataFrame, learners: Sequence[str], testability: pd.DataFrame,
                       profile_name: str) -> list[str]:
    """How task inference stands (``inference.csv``, `benchmark.analysis.inference`): per family and grid entry
    the means over seeds of each link, then per family in words how each link stands, with its interval."""
    frame = relative_columns(inference)
    means = method_means(frame)
    lines = ["## Where task inference breaks", "",
             "Task inference is a chain: the code must carry the task's factors, and the policy must act on it; "
             "only then can it pay over task-blind. Decodability: per factor, the R² of a read-out fitted on the "
             "training tasks' codes (the code the policy sees, on their offline contexts) and scored on the test "
             "tasks, by a ridge and a kernel ridge probe (penalties chosen by leave-task-out CV within the "
             "training tasks); each factor weighted by what knowing it is worth to the oracle (its loss when that "
             "entry of its code is centred), over the oracle's own weighted R². Usage: the score lost when each "
             "test task's policy is given the code of the next task of its set (a fixed derangement), over what "
             "that costs the oracle. Gain: over task-blind, in the family's references' pooled seed std. Per "
             "run, every factor's R² with its interval over test tasks, its task-permutation null and p, and the "
             "floor of a code that carries nothing are in inference.csv; the per-task predictions in "
             "inference_predictions.csv.", "",
             "Decodability and gain: the mean over seeds with its 90 % seed interval.", "",
             "| family | method | decodability / oracle's (ridge) | (kernel) | test R² per factor (kernel) | "
             "loss, deranged code | loss, mean code | gain over task-blind |", "|---|---|---|---|---|---|---|---|"]
    for r in means.itertuples(index=False):
        runs = frame[(frame["family"] == r.family) & (frame["method"] == r.method)]
        per_factor = ", ".join(f"{name} {runs[f'r2_kernel_test_{name}'].mean():.2f}"
                               for name in factor_names(inference, r.family))
        decodability = " | ".join(_seed_span(runs[f"decodability_{probe}"], 2) for probe in ("ridge", "kernel"))
        lines.append(f"| {family_short_name(r.family)} | {method_label(r.method)} | {decodability} | {per_factor} | "
                     f"{_fmt(r.usage_deranged)} | {_fmt(r.usage_mean)} | {_seed_span(runs['gain'], 1)} |")
    lines += [""]
    lines += [f"- {line}" for line in break_points(inference, learners, testability,
                                                   {f: family_short_name(f) for f in FAMILIES})]
    lines += ["", f"![Decodability against usage](../../paper_figures/{profile_name}/inference.png)", "",
              "*Weighted decodability against usage per family, both over the oracle's: each method's mean over "
              "seeds with its seed range; the references (diamonds) anchor the axes.*", ""]
    return lines


IDENTIFIABILITY_METRICS = (("indicator_auroc", "Î AUROC"), ("code_difference_auroc", r"\|δ\| AUROC"), ("mig", "MIG"),
                           ("dci_d", "DCI-D"), ("sap", "SAP"), ("zl_min_spread_ratio", "min z_l between / within"))
"""The identifiability table's columns the report prints (``identifiability.csv``), with their headers."""
IDENTIFIABILITY_COLUMNS = ("testbed", "role", "method", "seed", *(c for c, _ in IDENTIFIABILITY_METRICS))
"""Every column of ``identifiability.csv`` the report reads."""

_SYNTHETIC_ROLES = {"held-out": "synthetic, held-out instances", "tuning": "synthetic, tuning instances"}


def _identifiability_group(testbed: str, role: str) -> str:
    return _SYNTHETIC_ROLES.get(role) or family_short_name(testbed)


def _identifiability_section(identifiability: pd.DataFrame) -> list[str]:
    """Per testbed (the synthetic instances pooled by role) and method, the mean over instances and seeds of
    each identifiability metric (methods without an encoder phase to score are left out), and CATAL against
    CATAL-ICR and each ablation on the held-out instances."""
    lines = ["## Do the task codes recover known factors?", "",
             "identifiability.csv: every method's encoder trained on instances of the synthetic factored testbed "
             "(4 factors; designs plain, rotated outputs, three times the noise), and pretrained on each family's "
             "offline data and scored on its probe tasks, whose factors are known; the factors never enter "
             "training. On the testbed each method runs at its own setting, chosen by one procedure with the same "
             "number of trials for every method on the tuning instances (`results/testbed-selection/`); the "
             "held-out instances are the ones to read, the tuning rows are the selection's own scores. Î AUROC: "
             "how well CATAL's soft intervention indicator picks out the factors that differ between two tasks "
             "(n/a without an indicator); |δ| AUROC: the same for the plain normalised code difference that Î is "
             "computed from, so the gap between the two is what Î adds; min z_l between / within: the smallest "
             "ratio, over the z_l dimensions CATAL uses, of their spread between tasks to their spread within a "
             "task (below 1: a collapsed or per-transition dimension). Means, the range in brackets where "
             "rows differ.", ""]
    scored = identifiability[identifiability[["mig", "dci_d", "sap"]].notna().any(axis=1)]
    if scored.empty:
        return lines + ["No method has an encoder phase to score in this grid.", ""]
    header = "| testbed | method | " + " | ".join(h for _, h in IDENTIFIABILITY_METRICS) + " | rows |"
    lines += [header, "|" + "---|" * (len(IDENTIFIABILITY_METRICS) + 3)]  # a header's \| is not a column
    groups = scored.assign(group=[_identifiability_group(t, r) for t, r in zip(scored["testbed"], scored["role"])])
    for (group, method), rows in groups.groupby(["group", "method"], sort=False):
        cells = []
        for column, _ in IDENTIFIABILITY_METRICS:
            values = rows[column].dropna()
            if values.empty:
                cells.append("n/a")
            elif len(values) == 1 or values.min() == values.max():
                cells.append(_fmt(values.mean(), 2))
            else:
                cells.append(f"{_fmt(values.mean(), 2)} [{_fmt(values.min(), 2)}, {_fmt(values.max(), 2)}]")
        lines.append(f"| {group} | {method_label(method)} | " + " | ".join(cells) + f" | {len(rows)} |")
    return lines + [""] + _held_out_comparison(scored[scored["role"] == "held-out"])


def _held_out_comparison(held_out: pd.DataFrame) -> list[str]:
    """Sentences, from the numbers, on CATAL against CATAL-ICR and each ablation on the held-out instances
    (paired by instance and seed), and on what Î adds over |δ|."""
    catal = held_out[held_out["method"] == "catal"].set_index(["testbed", "seed"])
    if catal.empty:
        return []
    lines = []
    for other in ("catal-icr", "catal-i", "catal-c", "catal-r"):
        rows = held_out[held_out["method"] == other].set_index(["testbed", "seed"])
        pairs = catal.index.intersection(rows.index)
        if pairs.empty:
            continue
        ours, theirs = catal.loc[pairs, "mig"], rows.loc[pairs, "mig"]
        wins = int((ours > theirs).sum())
        verb = "above" if ours.mean() > theirs.mean() else "not above"
        lines.append(f"- Held out, CATAL's mean MIG is {_fmt(ours.mean(), 2)}, {verb} {method_label(other)}'s "
                     f"{_fmt(theirs.mean(), 2)}; CATAL is higher in {wins} of {len(pairs)} instance x seed pairs.")
    indicator, delta = catal["indicator_auroc"].dropna(), catal["code_difference_auroc"].dropna()
    if not indicator.empty and not delta.empty:
        gap = indicator.mean() - delta.mean()
        what = ("Î picks out changed factors better than the code difference it is computed from"
                if gap > 0.02 else "Î adds nothing measurable over the code difference it is computed from"
                if gap > -0.02 else "Î picks out changed factors worse than the code difference it is computed from")
        lines.append(f"- Held out, CATAL's Î AUROC is {_fmt(indicator.mean(), 2)} against {_fmt(delta.mean(), 2)} "
                     f"for |δ| from the same codes: {what} (a gap under 0.02 counts as none).")
    return lines + [""] if lines else []


def _listing(items: Sequence[str]) -> str:
    return ", ".join(items) if items else "none"


def _decided_sentence(paper_claims: pd.DataFrame, null: NullSummary, alpha: float) -> str:
    """The decided claims under the primary rule (one family per cell) beside what identical methods give on the
    same claim set, cells and seeds (`benchmark.analysis.null_report`)."""
    tested = paper_claims[_tested(paper_claims)]
    held = int((tested["verdict"] == HELD).sum())
    contradicted = int((tested["verdict"] == CONTRADICTED).sum())
    if null.claims == 0:
        return null_sentence(null, alpha)
    rule = null.primary
    decided = [(name, count, part) for name, count, part in (("held", held, rule.held),
                                                              ("contradicted", contradicted, rule.contradicted))
               if count > 0]
    odds = [f"at least {count} {name} in {mc_percent(part.p_at_least, part.p_at_least_se)} of their draws"
            for name, count, part in decided]
    if not decided:
        reading = "nothing decided"
    elif any(part.p_at_least < alpha for _, _, part in decided):
        reading = "more than identical methods give by chance (" + "; ".join(odds) + ")"
    else:
        reading = "no more than identical methods give by chance (" + "; ".join(odds) + ")"
    return (f"Of the {len(tested)} testable claims, {held} held and {contradicted} contradicted under one family "
            f"of hypotheses per cell: {reading}. " + null_sentence(null, alpha))


def _reading_section(paper_claims: pd.DataFrame, aggregate: pd.DataFrame, testability: pd.DataFrame,
                     null: NullSummary) -> list[str]:
    """What the results say about the paper and what they cannot: sentences built from the verdicts, the
    headline rows, the testable cells and the null, so that they stay true when the numbers change."""
    short = family_short_name
    testable = testability[testability["testable"].astype(bool)]
    cells = [f"{short(r.family)} {r.setting}" for r in testable.itertuples(index=False)]
    lines = ["## What these results say, and what they cannot", "",
             f"- **The paper's claims.** Of {len(paper_claims)}: {_verdict_counts(paper_claims['verdict'])}. "
             + _decided_sentence(paper_claims, null, 0.05),
             f"- **Which cells can speak.** {len(testable)} of {len(testability)} family x setting cells can test "
             f"a claim: {_listing(cells)}. Only there can a method's advantage be read as better task inference; "
             "every other claim is untestable at these sizes, which says nothing for or against the paper. Every "
             "section of this report speaks from this one rule."]
    if null.claims:
        lines += [f"- **How the count depends on the multiplicity rule.** {sensitivity_caption(null)}", "",
                  *[f"  {line}" for line in sensitivity_table(null)], ""]
    overall = aggregate[(aggregate["setting"] == "overall")]
    if len(overall):
        verdicts = "; ".join(f"CATAL > {method_label(r.other)}: {r.verdict}" for r in overall.itertuples(index=False))
        families = sorted({int(n) for n in overall["n_families"]})
        lines.append(f"- **The headline** (\"CATAL consistently outperforms the baselines\"), over all settings on "
                     f"the normalised scale, testable cells only, each pooled family with equal weight "
                     f"({' or '.join(map(str, families))} of the paper's four families pool here; the aggregate "
                     f"section gives each family's part): {verdicts}.")
    ablations = paper_claims[paper_claims["group"] == "Table 2"]
    if len(ablations):
        lines.append(f"- **The ablations** (Table 2, CATAL against CATAL-I, -C, -R, -ICR per family and setting): "
                     f"{_verdict_counts(ablations['verdict'])}.")
    equivalence = equivalence_sentence(paper_claims)
    if equivalence:
        lines.append(f"- **Equivalence.** {equivalence}")
    lines.append(f"- **{POWER_LEAD}.** {power_sentence(paper_claims)}")
    lines += ["- **What they cannot say.** Verdicts are about this profile's sizes (tasks, data, steps) and our "
              "readings of what the paper leaves open (docs/protocol.md); absolute returns are not the paper's; "
              "a method that wins at these sizes may lose at the paper's, and the reverse.",
              f"- **What a verdict is conditional on.** {CONDITIONAL_ON_DATA}", ""]
    return lines


CONDITIONAL_ON_DATA = (
    "Every seed of every method trains on one dataset per family, so a verdict holds for that draw of the "
    "data. The draw depends on the CPU's floating-point path as well as on the seed: the collection's SAC "
    "takes other rounding on another instruction set (a fresh checkout on an AVX2 machine collected other "
    "dmc-cheetah-vel datasets than the published run on AVX-512, from the same task files). Each store's "
    "manifest records the CPU capability torch reported where its data was collected; to reproduce these numbers elsewhere, import the datasets rather than "
    "collecting them again (README, \"Reproducing on another machine\").")


@dataclass(frozen=True)
class StatisticsOutputs:
    """What the report reads from the statistics stage (``results/<profile>/statistics/``)."""

    claims: pd.DataFrame
    """``claims.csv``."""
    aggregate: pd.DataFrame
    """``stats_aggregate.csv``."""
    improvement: pd.DataFrame
    """``stats_improvement.csv``."""
    iqm: pd.DataFrame
    """``stats_iqm.csv``."""
    seeds: pd.DataFrame
    """``stats_seeds.csv``."""
    testability: pd.DataFrame
    """``stats_testability.csv``."""
    contributions: pd.DataFrame
    """``stats_contributions.csv``."""
    null: NullSummary
    """``stats_null.csv`` and ``stats_sign.csv`` (`benchmark.analysis.null_report.null_summary_from_frames`)."""


def report_markdown(profile_name: str, profile: Any, families: Sequence[str], methods: Sequence[str],
                    tables_markdown: Mapping[str, str], statistics: StatisticsOutputs, versions: Mapping[str, str],
                    score_rule: str, disentanglement: pd.DataFrame, figure_claims: pd.DataFrame,
                    signal: pd.DataFrame, identifiability: pd.DataFrame, inference: pd.DataFrame) -> str:
    """The report's text. ``profile`` is the profile's `benchmark.pipeline.config.ProfileConfig` (not imported:
    the analysis layer does not depend on the pipeline); ``signal`` is ``signal.csv``
    (`benchmark.analysis.signal`), ``identifiability`` is ``identifiability.csv`` and ``inference``
    ``inference.csv``."""
    claims = statistics.claims
    paper, beyond = claims[claims["source"] == PAPER], claims[claims["source"] == BEYOND]
    splits, collect, meta = profile.splits, profile.collect, profile.metatrain
    lines = [
        f"# Replication report: profile `{profile_name}`",
        "",
        CAVEAT_PROFILE.get(profile_name, f"Profile `{profile_name}`."),
        "",
        CAVEAT_SIMULATOR.format(mujoco=versions.get("mujoco", "?")),
        "",
        "## Verdicts",
        "",
        (f"The paper's {len(paper)} claims on returns (Tables 1-2, Fig. 5, Fig. 3; each \"CATAL > X\"): "
         f"{_verdict_counts(paper['verdict'])}. {_decided_sentence(paper, statistics.null, 0.05)} Beyond the "
         f"paper, {len(beyond)} more comparisons (not claims of the paper; below)."),
        "",
        RULE_TEXT + " α = 0.05. Practical margin: 5 % of (oracle − task-blind) in each testable cell "
        "(docs/statistics.md).",
        "",
        sign_sentence(statistics.null),
        "",
        *_reading_section(paper, statistics.aggregate[statistics.aggregate["source"] == PAPER],
                          statistics.testability, statistics.null),
        "## What was run",
        "",
        f"- families: {', '.join(families)}; methods: {', '.join(method_label(m) for m in methods)}; "
        f"seeds: {profile.seeds}",
        f"- tasks per family: train {splits.n_train}, recombination {splits.n_recombination}, "
        f"ID {splits.n_id}, OOD {splits.n_ood} (+ probe sets for the figures)",
        f"- offline data: {COLLECTORS.get(collect.collector, collect.collector)}; SAC for {collect.sac_steps} "
        f"steps per task ({collect.warmup_steps} random), {collect.n_trajectories} trajectories kept per task; "
        f"SAC networks {list(collect.sac.hidden_sizes)}",
        f"- encoder pretraining {meta.pretrain_steps} steps, behaviour cloning {meta.behaviour_steps}, BRAC "
        f"{meta.meta_steps} steps (α = {meta.brac.alpha}, networks {list(meta.brac.hidden_sizes)}), meta-batch "
        f"{meta.meta_batch_tasks} tasks x {meta.batch_per_task} transitions, context {meta.context_size}",
        f"- evaluation: {meta.eval_episodes} deterministic episode(s) per test task, each conditioned on whole "
        f"trajectories of that task's offline data joined to at least {meta.context_size} transitions (the "
        "same rule for every method)",
        f"- score: {score_rule}",
        "- library versions: " + ", ".join(f"{k} {v}" for k, v in sorted(versions.items())),
        "",
    ]
    lines += _signal_section(signal, statistics.testability)
    lines += _testability_section(statistics.testability)
    lines += _inference_section(inference, [m for m in methods if m not in REFERENCE_POLICIES],
                                statistics.testability, profile_name)
    for spec in (TABLE1, TABLE2):
        lines += [f"## {spec.title}", "", "Ours:", "", tables_markdown[spec.name].rstrip(), "",
                  "The paper's:", "", _paper_table_markdown(spec).rstrip(), ""]
    aggregate = statistics.aggregate
    lines += _aggregate_section(aggregate[aggregate["source"] == PAPER], statistics.contributions,
                                statistics.improvement, statistics.iqm, profile_name)
    lines += ["## The paper's claims", "",
              "One row per claim the paper makes (statistics/claims.csv, source = paper). Paper Δ: CATAL's mean "
              "minus X's in the paper's table (its return units; n/a for figures), and in brackets the same Δ "
              "over the two printed ± read as stds (an effect size, which carries over to our units). Margin "
              "equivalence needs: the half-width of our interval, the smallest margin at which the claim could be "
              "called equivalent at these seeds. Seeds needed: seeds per method for 80 % power to detect that "
              "effect size at the two methods' pooled seed std, with no gain assumed from pairing (one-sided, "
              "Bonferroni level α/m of the claim's cell); min. detectable: the smallest true Δ our seeds detect "
              "with 80 % power on the same basis.", ""]
    lines += _claims_table(paper, with_paper=True)
    lines += ["", "Per-family statistics and effect sizes: [statistics/stats.md](statistics/stats.md).", ""]
    lines += _identifiability_section(identifiability)
    lines += _figures_section(profile_name, disentanglement, figure_claims)
    lines += ["## Beyond the paper", "",
              "Comparisons the paper does not make (the source column says why), the aggregate rows it does not "
              "claim, and the reference policies. None of these is a claim of the paper.", ""]
    lines += _bounds_section(statistics.seeds)
    lines += _claims_table(beyond, with_paper=False)
    extra = aggregate[aggregate["source"] != PAPER]
    if len(extra):
        lines += ["", "| setting | X | Δ normalised [Holm CI] | p (Holm) | verdict |", "|---|---|---|---|---|"]
        lines += [f"| {r.setting} | {method_label(r.other)} | {_fmt(r.difference, 3)} [{_fmt(r.ci_low, 3)}, "
                  f"{_fmt(r.ci_high, 3)}] | {_p(r.p_holm)} | {r.verdict} |" for r in extra.itertuples(index=False)]
    lines += [""]
    return "\n".join(lines)


FIGURES = (
    ("fig2", "Fig. 2: task-code embeddings on halfcheetah (CORRO vs CATAL under mass and friction variation; CORRO "
             "under velocity-only and mass-only variation), coloured by the true factors"),
    ("fig3", "Fig. 3: CATAL and CORRO returns on halfcheetah as the number of varying factors grows"),
    ("fig4", "Fig. 4: the CATAL framework, drawn from the implementation's own stages and losses"),
    ("fig5", "Fig. 5: learning curves in the recombination setting"),
    ("fig6", "Fig. 6: t-SNE of CATAL's task codes for mass 0.5x / 1.0x / 1.5x"),
)


def _figures_section(profile_name: str, disentanglement: pd.DataFrame, figure_claims: pd.DataFrame) -> list[str]:
    from benchmark.analysis.disentanglement import disentanglement_markdown, summarise_scores

    lines = ["## Figures", ""]
    for name, caption in FIGURES:
        lines += [f"![{caption}](../../paper_figures/{profile_name}/{name}.png)", "", f"*{caption}.*", ""]
    lines += ["## The figures' claims on task codes, measured", "",
              "Each claim of Figs. 2 and 6 as a number per seed (`benchmark/analysis/figure_claims.py` states the "
              "measures and the minimum probe sizes); the rule above, Holm within each figure, margin "
              f"{_fmt(float(figure_claims['margin'].max()) if len(figure_claims) else math.nan, 2)} on the "
              "measure's own scale.", "",
              "| figure | claim | measure | ours: difference [Holm CI] | p (Holm) | seeds | verdict | note |",
              "|---|---|---|---|---|---|---|---|"]
    for r in figure_claims.itertuples(index=False):
        lines.append(f"| {r.figure} | {r.claim} | {r.measure} | {_fmt(r.difference, 3)} "
                     f"[{_fmt(r.ci_low, 3)}, {_fmt(r.ci_high, 3)}] | {_p(r.p_holm)} | {r.seeds} | {r.verdict} | "
                     f"{r.note if isinstance(r.note, str) else ''} |")
    lines += ["", "## Disentanglement of the task codes", "",
              "MIG, DCI (disentanglement, completeness, informativeness as test R²) and SAP of every method's "
              "task codes against the true factors, on the recombination, ID and OOD test tasks pooled "
              "(`benchmark/analysis/disentanglement.py` states the definitions). Compare methods within a family: with "
              "few tasks even a perfect code scores well below 1 on MIG.", "",
              disentanglement_markdown(summarise_scores(disentanglement)).rstrip(), ""]
    return lines
