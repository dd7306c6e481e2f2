"""What identical methods give, in files and in words: ``stats_null.csv`` and ``stats_sign.csv`` written from and
read back into a `benchmark.analysis.null_simulation.NullSummary`, and the sentences and the sensitivity table
that ``stats.md`` and REPORT.md both print from them (the null of the primary rule, the decided counts under
every multiplicity rule, the sign count, and why "equivalent" cannot fire at these seeds).

Every probability and mean is printed to the digits its Monte-Carlo standard error supports (`mc_number`) and
the largest of those errors is printed beside them, so no printed digit claims more than the draws give.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import pandas as pd
from scipy import stats

from benchmark.analysis.claims import PAPER, SE_READING_SEEDS
from benchmark.analysis.null_simulation import CountNull, NullSummary, RuleNull
from benchmark.analysis.verdicts import HELD, MAX_SEEDS, UNTESTABLE

COUNT_FIELDS = tuple(f.name for f in dataclasses.fields(CountNull))
NULL_COLUMNS = ("rule", "test", "correction", "claims", "families", "reps",
                *(f"held_{f}" for f in COUNT_FIELDS), *(f"contradicted_{f}" for f in COUNT_FIELDS))
"""``stats_null.csv``: one row per multiplicity rule (the primary first); ``held_observed`` is the rule's number
of held claims in this run, the other ``held_*`` columns its null distribution (`CountNull`), and so for
contradicted."""
SIGN_COLUMNS = ("claims", "reps", *(f"positive_{f}" for f in COUNT_FIELDS))
"""``stats_sign.csv``: the testable paper claims whose mean difference has the paper's sign (> 0), observed and
under the null."""


def _count_row(prefix: str, count: CountNull) -> dict[str, object]:
    return {f"{prefix}_{name}": value for name, value in dataclasses.asdict(count).items()}


def null_frames(null: NullSummary) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``stats_null.csv`` and ``stats_sign.csv`` of a `NullSummary`."""
    rows = [{"rule": r.rule, "test": r.test, "correction": r.correction, "claims": r.claims,
             "families": r.families, "reps": r.reps, **_count_row("held", r.held),
             **_count_row("contradicted", r.contradicted)} for r in null.rules]
    sign = {"claims": null.claims, "reps": null.reps, **_count_row("positive", null.sign)}
    return pd.DataFrame(rows, columns=list(NULL_COLUMNS)), pd.DataFrame([sign], columns=list(SIGN_COLUMNS))


def _count_from(row: Mapping[str, object], prefix: str) -> CountNull:
    types = {f.name: f.type for f in dataclasses.fields(CountNull)}
    return CountNull(**{name: (int if types[name] in (int, "int") else float)(row[f"{prefix}_{name}"])
                        for name in COUNT_FIELDS})


def null_summary_from_frames(null: pd.DataFrame, sign: pd.DataFrame) -> NullSummary:
    """``stats_null.csv`` and ``stats_sign.csv`` read back."""
    rules = tuple(RuleNull(str(r["rule"]), str(r["test"]), str(r["correction"]), int(r["claims"]),
                           int(r["families"]), int(r["reps"]), _count_from(r, "held"), _count_from(r, "contradicted"))
                  for r in null.to_dict("records"))
    return NullSummary(rules, _count_from(sign.iloc[0].to_dict(), "positive"))


def _decimals(se: float) -> int:
    """The decimals a Monte-Carlo estimate supports: the last printed digit's unit at least twice its standard
    error (between 1 and 4 decimals; 2 for an exact figure)."""
    if not se > 0:
        return 2
    return max(1, min(4, math.floor(math.log10(1.0 / (2.0 * se)))))


def mc_number(value: float, se: float) -> str:
    """A simulated mean or probability to the digits its standard error ``se`` supports."""
    return f"{value:.{_decimals(se)}f}"


def mc_percent(value: float, se: float) -> str:
    """A simulated probability as a percentage, to the digits its standard error supports."""
    return f"{100 * value:.{max(0, _decimals(se) - 2)}f} %"


def _largest_se(null: NullSummary) -> float:
    errors = [c.mean_se for r in null.rules for c in (r.held, r.contradicted)]
    errors += [c.p_any_se for r in null.rules for c in (r.held, r.contradicted)]
    errors += [c.p_at_least_se for r in null.rules for c in (r.held, r.contradicted)] + [null.sign.p_at_least_se]
    return max(errors, default=0.0)


def _thousands(n: int) -> str:
    return f"{n:,}".replace(",", " ")


def precision_note(null: NullSummary) -> str:
    """How many replications, and the largest Monte-Carlo standard error of any printed mean or probability."""
    return (f"{_thousands(null.reps)} simulated replications; Monte-Carlo standard error of each printed mean and "
            f"probability at most {_largest_se(null):.4f}")


NULL_MODEL = ("identical methods: every method's per-seed score drawn from one normal distribution, CATAL's drawn "
              "once per cell and shared by every claim of that cell, as in the data (every claim of a cell "
              "compares CATAL's same runs), each other method's drawn on its own on the same seeds")


def null_sentence(null: NullSummary, alpha: float) -> str:
    """What identical methods give on this claim set under the primary rule, in words."""
    if null.claims == 0:
        return "No paper claim is testable here, so none can be decided, falsely or not."
    rule = null.primary
    held, contradicted = rule.held, rule.contradicted
    return (f"Under {NULL_MODEL}, the primary rule gives this set of {rule.claims} testable claims in "
            f"{rule.families} cells on average {mc_number(held.mean, held.mean_se)} false *held* and "
            f"{mc_number(contradicted.mean, contradicted.mean_se)} false *contradicted* (at least one: "
            f"{mc_percent(held.p_any, held.p_any_se)} and {mc_percent(contradicted.p_any, contradicted.p_any_se)}; "
            f"at most {held.q95} and {contradicted.q95} in {100 * held.p_at_most_q95:.1f} % and "
            f"{100 * contradicted.p_at_most_q95:.1f} % of replications; α = {alpha:g} per cell and direction; "
            f"{precision_note(null)}).")


def sensitivity_table(null: NullSummary) -> list[str]:
    """The decided paper claims under each multiplicity rule beside the null of that same rule (Markdown)."""
    if null.claims == 0:
        return []
    lines = ["| multiplicity rule | test | families | held | contradicted | identical methods: expected held / "
             "contradicted | P(at least 1 held) / (at least 1 contradicted) | P(at least the observed held) / "
             "(contradicted) |", "|---|---|---|---|---|---|---|---|"]
    for r in null.rules:
        h, c = r.held, r.contradicted
        test = "Welch's t" if r.test == "welch" else "paired t"
        correction = "Holm" if r.correction == "holm" else "Benjamini-Hochberg"
        lines.append(f"| {r.rule} | {test}, {correction} | {r.families} | {h.observed} | {c.observed} | "
                     f"{mc_number(h.mean, h.mean_se)} / {mc_number(c.mean, c.mean_se)} | "
                     f"{mc_percent(h.p_any, h.p_any_se)} / {mc_percent(c.p_any, c.p_any_se)} | "
                     f"{mc_percent(h.p_at_least, h.p_at_least_se)} / {mc_percent(c.p_at_least, c.p_at_least_se)} |")
    return lines


def sensitivity_caption(null: NullSummary) -> str:
    return (f"Decided paper claims under each multiplicity rule, beside what identical methods give under that "
            f"same rule on the same {null.claims} claims, cells and seeds (the same simulation; "
            f"{precision_note(null)}). The primary rule corrects the claims of one cell together because they "
            "share CATAL's runs; the per-table rule was this suite's before.")


def sign_sentence(null: NullSummary) -> str:
    """How often our mean difference has the paper's sign (every paper claim is "CATAL > X": > 0) among the
    testable paper claims, beside what identical methods give with the claims' shared runs (not a binomial)."""
    n, sign = null.claims, null.sign
    if n == 0:
        return "Direction alone: no paper claim is testable here."
    k = sign.observed
    where = "inside" if sign.q025 <= k <= sign.q975 else "outside"
    low, high = (int(v) for v in stats.binom.interval(0.95, n, 0.5))
    coins = (f" (As independent fair coins the range would be {low} to {high}, too narrow for claims that share "
             "runs.)" if sign.q025 < low or high < sign.q975 else "")
    return (f"Direction alone, without any test: our mean difference has the paper's sign in {k} of the {n} "
            f"testable paper claims. Under identical methods, simulated as above (claims of one cell share CATAL's "
            f"runs, so they lean together), the count lies within {sign.q025} to {sign.q975} in "
            f"{100 * sign.p_in_range:.1f} % of {_thousands(null.reps)} replications, and is at least {k} with "
            f"probability {mc_number(sign.p_at_least, sign.p_at_least_se)} (Monte-Carlo standard error "
            f"{sign.p_at_least_se:.4f}): {k} is {where} what chance gives.{coins}")


def equivalence_sentence(claims: pd.DataFrame) -> str:
    """Whether "equivalent" could fire on the testable paper claims at these seeds: it needs the interval inside
    ± the margin, i.e. its half-width (``equivalence_half_width``) below the margin."""
    tested = claims[(claims["source"] == PAPER) & (claims["verdict"] != UNTESTABLE)]
    ratio = (tested["equivalence_half_width"] / tested["margin"]).dropna()
    if ratio.empty:
        return ""
    could = int((ratio < 1).sum())
    spread = (f"{ratio.min():.1f} to {ratio.max():.0f} times the margin (median {ratio.median():.0f})")
    if could == 0:
        return (f"*Equivalent* cannot fire at these seeds: it needs a claim's interval inside ± its margin, so its "
                f"half-width below the margin, and in all {len(ratio)} testable claims the half-width is {spread}; "
                "a claim would need a margin as wide as its half-width (`equivalence_half_width` in claims.csv). "
                "So \"0 equivalent\" says nothing about whether the methods are alike.")
    return (f"*Equivalent* needs a claim's interval inside ± its margin, so its half-width below the margin: that "
            f"holds in {could} of the {len(ratio)} testable claims, the only ones where it could fire; over all of "
            f"them the half-width is {spread} (`equivalence_half_width` in claims.csv).")


POWER_LEAD = "Power, in the paper's own effect sizes"
"""What `power_sentence` is about, for the heading or bold lead its callers put before it."""


def power_sentence(claims: pd.DataFrame) -> str:
    """The power of the testable paper claims at the paper's own effect sizes, under both readings of its ±
    (`benchmark.analysis.claims.SE_READING_SEEDS`), beside the claims held here; what the power rests on."""
    tested = claims[(claims["source"] == PAPER) & (claims["verdict"] != UNTESTABLE)]
    powered = tested[tested["power_at_paper_effect"].notna()]
    if powered.empty:
        return "no testable paper claim has a paper Δ with a printed ± to plan on."
    as_sd, as_se = powered["power_at_paper_effect"], powered["power_at_paper_effect_if_se"]
    held = int((powered["verdict"] == HELD).sum())
    seeds = int(powered["seeds"].max())
    needed = float(powered["seeds_needed"].median())
    needed_text = f"≥ {int(needed)}" if needed >= MAX_SEEDS else f"{needed:.0f}"
    return (f"{len(powered)} testable claims have a paper Δ with a printed "
            "±, which the paper does not say is a standard deviation or a standard error. Read as seed standard "
            f"deviations, the paper's effect size (Δ over the pooled ±) is detected at our {seeds} seeds with "
            f"probability {as_sd.mean():.2f} on average, so about {as_sd.sum():.1f} of these claims would be "
            f"*held* if the paper's effects held here; read as standard errors over {SE_READING_SEEDS} seeds "
            f"(effects √{SE_READING_SEEDS} times smaller), {as_se.mean():.2f} and about {as_se.sum():.1f}. "
            f"Of these {len(powered)}, {held} {'is' if held == 1 else 'are'} *held* here. The power is each "
            "claim's at the Bonferroni level α/m of its family and rests on the two methods' pooled seed std "
            f"with no gain from pairing, not on the paired differences' own sd, which from {seeds} seeds is too "
            "noisy to plan on. Seeds per method for 80 % "
            f"power at the first reading: median {needed_text}.")
