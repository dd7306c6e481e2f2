"""The verdict rule: one symmetric, multiplicity-corrected decision per claim "A > B", and the power behind it.

Why this module exists. With 3 seeds a percentile bootstrap interval covers about 76 %, not 95 %, and a rule
that needs a corrected test for "held" but only that interval for "not held" calls noise a contradiction ten
times as often as it calls it support. Here both directions are decided by the same kind of test at the same
corrected level, and the interval printed beside a verdict is the one that test implies, so a reader can check
the verdict from the interval alone.

The rule (``docs/statistics.md`` states it for readers). For a claim with per-seed values ``a`` (CATAL) and
``b`` (the other method), ``Δ = mean(a) − mean(b)``:

1. *The test.* Paired by seed when both sides have the same seeds (`paired_by_seed`): ``d_s = a_s − b_s``,
   ``t = mean(d) / (sd(d)/√n)``, ``n − 1`` degrees of freedom. Otherwise Welch's t (unequal variances,
   Welch-Satterthwaite degrees of freedom). A claim against a constant (``b`` is None) is a one-sample t.
   Exact permutation tests are not used: with 3 paired seeds the smallest attainable one-sided p-value is
   1/8, so no corrected test could ever pass.
2. *Two one-sided tests, each Holm-corrected.* Within one family of claims (`judge_claims`' input), the
   one-sided p-values for ``Δ > 0`` are Holm-corrected together, and so are those for ``Δ < 0``. Each direction
   therefore keeps its own family-wise error at α: a family of true-null claims gets a false "held" with
   probability at most α, and a false "contradicted" with probability at most α.
3. *Intervals at the corrected level.* Each claim's lower bound is the one-sided ``1 − a₊`` t-bound and its
   upper bound the one-sided ``1 − a₋`` bound, where ``a₊`` and ``a₋`` are the Holm levels at which that claim
   is tested in each direction (`holm_levels`). So ``ci_low > 0`` exactly when "Δ > 0" is rejected by Holm, and
   ``ci_high < 0`` exactly when "Δ < 0" is — the interval and the verdict never disagree.
4. *Verdict* (`verdict_from`):
   - ``held``: the corrected test for Δ > 0 passes (``ci_low > 0``);
   - ``contradicted``: the interval lies below the margin, ``ci_high < −margin``: the corrected test for
     Δ < 0 passes and the difference is beyond the margin by the interval, not by its point estimate alone;
   - ``equivalent``: not held, and the interval lies strictly inside ``(−margin, +margin)`` (two one-sided
     tests of equivalence, each at its corrected level, so at least as strict as a TOST at α);
   - ``inconclusive``: anything else, including fewer than 2 seeds on a side or no margin where one is needed.
   A difference whose interval reaches inside the margin is never "contradicted": it is "equivalent" if the
   data pin it down, "inconclusive" otherwise.
   - ``untestable``: set by the caller, never by this rule, for a claim in a cell that cannot test it
     (`benchmark.analysis.testability.cell_testability`); such a claim is not one of the family's hypotheses.

Power (`seeds_needed`, `minimum_detectable_effect`): for the paired (or one-sample) t-test at the Bonferroni
level ``α/m`` — the first and strictest Holm step, so a conservative answer — with power `POWER`, from the
noncentral t distribution. For a Welch comparison the same formulas are used with the pooled standard
deviation and ``sd·√2`` (two independent samples of ``n``).
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.optimize import brentq

HELD = "held"
CONTRADICTED = "contradicted"
EQUIVALENT = "equivalent"
INCONCLUSIVE = "inconclusive"
UNTESTABLE = "untestable"
VERDICTS = (HELD, CONTRADICTED, EQUIVALENT, INCONCLUSIVE, UNTESTABLE)
DECIDED = (HELD, CONTRADICTED, EQUIVALENT)
"""The verdicts that decide a claim; ``inconclusive`` and ``untestable`` do not."""

POWER = 0.8
"""Target power of `seeds_needed` and `minimum_detectable_effect` (the conventional 80 %)."""
MAX_SEEDS = 10_000
"""`seeds_needed` gives up above this and returns it: read it as "at least this many"."""


@dataclass(frozen=True)
class DifferenceTest:
    """The t statistic's ingredients for one claim.

    Attributes:
        difference: ``Δ = mean(a) − mean(b)`` (or ``mean(a) − constant``).
        standard_error: the standard error of Δ under the test used (0 when every seed agrees exactly).
        dof: degrees of freedom of the t reference distribution.
        n_a, n_b: seeds on each side (``n_b`` = ``n_a`` for a one-sample test).
        kind: ``paired``, ``welch`` or ``one-sample``.
        spread: the standard deviation behind the standard error, for power: of the paired differences, of
            the one sample, or pooled over the two Welch samples.
    """

    difference: float
    standard_error: float
    dof: float
    n_a: int
    n_b: int
    kind: str
    spread: float

    @property
    def testable(self) -> bool:
        return min(self.n_a, self.n_b) >= 2 and math.isfinite(self.difference) and math.isfinite(self.dof)

    @property
    def n(self) -> int:
        """The seeds behind the claim (the smaller side)."""
        return min(self.n_a, self.n_b)

    def one_sided_p(self, greater: bool) -> float:
        """p-value of H0 "Δ <= 0" (``greater``) or "Δ >= 0"; NaN if untestable."""
        if not self.testable:
            return math.nan
        if self.standard_error == 0:
            if self.difference == 0:
                return 1.0
            return 0.0 if (self.difference > 0) == greater else 1.0
        t = self.difference / self.standard_error
        return float(stats.t.sf(t, self.dof) if greater else stats.t.cdf(t, self.dof))

    def bound(self, level: float, lower: bool) -> float:
        """The one-sided ``1 − level`` t-bound of Δ; NaN if untestable or ``level`` is NaN."""
        if not self.testable or not math.isfinite(level):
            return math.nan
        half = float(stats.t.ppf(1.0 - level, self.dof)) * self.standard_error
        return self.difference - half if lower else self.difference + half


def pooled_seed_std(a: Sequence[float], b: Sequence[float]) -> float:
    """sqrt((s_a² + s_b²) / 2), the two samples' seed standard deviations pooled with equal weight (NaN with
    fewer than 2 values on a side): the unit of the references' gap and of the paper's effect sizes here."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if min(len(x), len(y)) < 2:
        return math.nan
    return math.sqrt((float(np.var(x, ddof=1)) + float(np.var(y, ddof=1))) / 2)


def paired_by_seed(seeds_a: Sequence[int], seeds_b: Sequence[int]) -> bool:
    """Pair when both sides ran exactly the same seeds: in this suite seed k of every method draws its network
    initialisation, batches and noise from the method-independent stream ("metatrain", family, k) and its
    evaluation resets from ("evaluation", family, k), on the same datasets and task sets, so seed k's runs share
    their random inputs and their differences cancel that part of the noise."""
    return len(seeds_a) >= 2 and sorted(seeds_a) == sorted(seeds_b) and len(set(seeds_a)) == len(seeds_a)


def _quiet_var(values: np.ndarray) -> float:
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.var(values, ddof=1)) if len(values) >= 2 else math.nan


def difference_test(a: Sequence[float], b: Sequence[float] | None, seeds_a: Sequence[int] | None = None,
                    seeds_b: Sequence[int] | None = None) -> DifferenceTest:
    """The test of `module notes <benchmark.analysis.verdicts>` step 1 for values ``a`` against ``b``.

    ``seeds_a`` / ``seeds_b`` name the seed of each value; with the same seeds on both sides the test is paired
    (values are matched by seed, whatever their order). ``b=None`` tests ``a`` against 0.
    """
    x = np.asarray(a, dtype=float)
    if b is None:
        n = len(x)
        spread = math.sqrt(_quiet_var(x)) if n >= 2 else math.nan
        return DifferenceTest(float(x.mean()) if n else math.nan, spread / math.sqrt(n) if n >= 2 else math.nan,
                              float(n - 1), n, n, "one-sample", spread)
    y = np.asarray(b, dtype=float)
    if seeds_a is not None and seeds_b is not None and paired_by_seed(seeds_a, seeds_b):
        order_b = {seed: i for i, seed in enumerate(seeds_b)}
        d = x - y[[order_b[seed] for seed in seeds_a]]
        paired = difference_test(d, None)
        return DifferenceTest(paired.difference, paired.standard_error, paired.dof, len(x), len(y), "paired",
                              paired.spread)
    n_a, n_b = len(x), len(y)
    difference = float(x.mean() - y.mean()) if n_a and n_b else math.nan
    if min(n_a, n_b) < 2:
        return DifferenceTest(difference, math.nan, math.nan, n_a, n_b, "welch", math.nan)
    va, vb = _quiet_var(x) / n_a, _quiet_var(y) / n_b
    se = math.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va ** 2 / (n_a - 1) + vb ** 2 / (n_b - 1)) if se > 0 else float(n_a + n_b - 2)
    pooled = math.sqrt(((n_a - 1) * _quiet_var(x) + (n_b - 1) * _quiet_var(y)) / (n_a + n_b - 2))
    return DifferenceTest(difference, se, float(dof), n_a, n_b, "welch", pooled)


def _ascending(p_values: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The p-values as an array, and the positions of the finite ones in ascending order (ties keep their
    input order): the hypotheses of a multiplicity correction, NaN being none."""
    p = np.asarray(p_values, dtype=float)
    finite = np.flatnonzero(~np.isnan(p))
    return p, finite[np.argsort(p[finite], kind="mergesort")]


def holm_levels(p_values: Sequence[float], alpha: float) -> np.ndarray:
    """The level at which Holm's step-down procedure tests each hypothesis, in the input's order.

    With the ``m`` finite p-values sorted ascending, step ``i`` compares ``p_(i)`` with ``α/(m − i + 1)``; the
    procedure rejects steps ``1..J`` and stops at the first failure ``J + 1``. A rejected hypothesis gets its own
    step's level; every other gets the level of the step where the procedure stopped, ``α/(m − J)``, which its
    p-value does not beat (``p_(k) >= p_(J+1) >= α/(m − J)``). So ``p < level`` exactly when Holm rejects, and a
    one-sided bound at ``1 − level`` excludes 0 exactly then. NaN p-values are not hypotheses and get NaN.
    """
    p, order = _ascending(p_values)
    levels = np.full(p.shape, math.nan)
    m = len(order)
    stopped_at = m
    for step, index in enumerate(order):
        level = alpha / (m - step)
        if not p[index] < level:
            stopped_at = step
            break
        levels[index] = level
    if stopped_at < m:
        levels[order[stopped_at:]] = alpha / (m - stopped_at)
    return levels


def holm_correction(p_values: Sequence[float]) -> np.ndarray:
    """Holm's adjusted p-values ``p̃_(i) = min(1, max_{j <= i} (m − j + 1) p_(j))``: reject where ``p̃ < α``
    (the same decisions as `holm_levels`). NaN entries stay NaN and do not count in ``m``."""
    p, order = _ascending(p_values)
    adjusted = np.full(p.shape, math.nan)
    m = len(order)
    adjusted[order] = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    return adjusted


def verdict_from(difference: float, ci_low: float, ci_high: float, margin: float) -> str:
    """Step 4 of the module notes, from a difference and its corrected interval (NaN anywhere: inconclusive)."""
    if math.isnan(ci_low) or math.isnan(ci_high) or math.isnan(difference):
        return INCONCLUSIVE
    if ci_low > 0:
        return HELD
    has_margin = math.isfinite(margin) and margin > 0
    if has_margin and ci_high < -margin:
        return CONTRADICTED
    if has_margin and -margin < ci_low and ci_high < margin:
        return EQUIVALENT
    return INCONCLUSIVE


@dataclass(frozen=True)
class Judgement:
    """One claim's decision: `DifferenceTest`'s numbers, the corrected interval and p-values, and the verdict.

    ``p_holm_greater`` / ``p_holm_less`` are the Holm-adjusted one-sided p-values of each direction;
    ``p_holm`` is the one in the direction of the observed difference (the one that could decide it).
    """

    test: DifferenceTest
    margin: float
    ci_low: float
    ci_high: float
    p_holm_greater: float
    p_holm_less: float
    verdict: str

    @property
    def p_holm(self) -> float:
        return self.p_holm_less if self.test.difference < 0 else self.p_holm_greater


def bh_levels(p_values: Sequence[float], alpha: float) -> np.ndarray:
    """The levels of Benjamini-Hochberg's step-up procedure, in the input's order, with the property of
    `holm_levels`: ``p < level`` exactly where BH rejects. With the ``m`` finite p-values sorted ascending, let
    ``k`` be the largest step with ``p_(k) < k α / m`` (0 if none): the rejected hypotheses get ``k α / m`` (the
    false-coverage-adjusted level of Benjamini and Yekutieli's selected intervals), every other
    ``(k + 1) α / m``, which its p-value does not beat (``p_(j) >= j α / m`` for every ``j > k``)."""
    p, order = _ascending(p_values)
    levels = np.full(p.shape, math.nan)
    m = len(order)
    if m == 0:
        return levels
    below = np.flatnonzero(p[order] < alpha * np.arange(1, m + 1) / m)
    k = int(below[-1]) + 1 if len(below) else 0
    levels[order[:k]] = k * alpha / m
    levels[order[k:]] = min(k + 1, m) * alpha / m
    return levels


def bh_correction(p_values: Sequence[float]) -> np.ndarray:
    """Benjamini-Hochberg's adjusted p-values ``min(1, min_{j >= i} m p_(j) / j)``: reject where ``p̃ < α`` (the
    decisions of `bh_levels`). NaN entries stay NaN and do not count in ``m``."""
    p, order = _ascending(p_values)
    adjusted = np.full(p.shape, math.nan)
    m = len(order)
    scaled = m * p[order] / np.arange(1, m + 1)
    adjusted[order] = np.minimum(1.0, np.minimum.accumulate(scaled[::-1])[::-1])
    return adjusted


CORRECTIONS = {"holm": (holm_levels, holm_correction), "bh": (bh_levels, bh_correction)}
"""A multiplicity rule's (levels, adjusted p-values) by name."""


def judge_claims(tests: Sequence[DifferenceTest], margins: Sequence[float], alpha: float,
                 correction: str = "holm") -> list[Judgement]:
    """Decide one family of claims together (steps 2-4): Holm (or, with ``correction="bh"``,
    Benjamini-Hochberg) per direction over the family's testable claims."""
    levels_of, adjust = CORRECTIONS[correction]
    p_greater = [t.one_sided_p(True) for t in tests]
    p_less = [t.one_sided_p(False) for t in tests]
    level_greater, level_less = levels_of(p_greater, alpha), levels_of(p_less, alpha)
    adjusted_greater, adjusted_less = adjust(p_greater), adjust(p_less)
    judgements = []
    for i, (test, margin) in enumerate(zip(tests, margins, strict=True)):
        low, high = test.bound(level_greater[i], lower=True), test.bound(level_less[i], lower=False)
        judgements.append(Judgement(test, float(margin), low, high, float(adjusted_greater[i]),
                                    float(adjusted_less[i]), verdict_from(test.difference, low, high, margin)))
    return judgements


def _power(effect: float, spread: float, n: int, level: float, independent: bool) -> float:
    """Power of the one-sided t-test at ``level`` for a true difference ``effect`` with ``n`` seeds a side."""
    if n < 2:
        return 0.0
    dof = 2 * n - 2 if independent else n - 1
    scale = spread * math.sqrt(2.0 / n) if independent else spread / math.sqrt(n)
    critical = stats.t.ppf(1.0 - level, dof)
    return float(stats.nct.sf(critical, dof, abs(effect) / scale))


def power(effect: float, spread: float, n: int, level: float, independent: bool = False) -> float:
    """The chance that the one-sided t-test at ``level`` with ``n`` seeds a side detects a true difference
    ``effect`` at seed standard deviation ``spread`` (0 for fewer than 2 seeds)."""
    return _power(effect, spread, n, level, independent)


def seeds_needed(effect: float, spread: float, level: float, independent: bool = False) -> float:
    """The smallest number of seeds (per side) that detects a true difference ``effect`` with power `POWER` at a
    one-sided ``level``, given a seed standard deviation ``spread``. NaN when either is not finite; 2 when the
    spread is 0 (no noise: the smallest testable sample); `MAX_SEEDS` as a floor when even that is too few."""
    if not (math.isfinite(effect) and math.isfinite(spread)) or effect == 0:
        return math.nan
    if spread == 0:
        return 2.0
    def enough(n: int) -> bool:
        return _power(effect, spread, n, level, independent) >= POWER

    if enough(2):
        return 2.0
    high = 4
    while high < MAX_SEEDS and not enough(high):
        high *= 2
    if not enough(min(high, MAX_SEEDS)):
        return float(MAX_SEEDS)
    low = high // 2  # not enough; ``high`` is: bisect for the smallest n that is
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (low, middle) if enough(middle) else (middle, high)
    n = high
    return float(n)


def minimum_detectable_effect(spread: float, n: int, level: float, independent: bool = False) -> float:
    """The smallest true difference that ``n`` seeds detect with power `POWER` at a one-sided ``level`` (NaN
    for ``n < 2`` or an unknown spread; 0 for a zero spread)."""
    if n < 2 or not math.isfinite(spread):
        return math.nan
    if spread == 0:
        return 0.0
    dof = 2 * n - 2 if independent else n - 1
    scale = spread * math.sqrt(2.0 / n) if independent else spread / math.sqrt(n)
    return float(_detectable_noncentrality(dof, level) * scale)


@functools.lru_cache(maxsize=1024)
def _detectable_noncentrality(dof: int, level: float) -> float:
    """The noncentrality at which the one-sided t-test at ``level`` reaches `POWER` (a function of the degrees
    of freedom and the level only, so cached: a claim set has a handful of each)."""
    critical = stats.t.ppf(1.0 - level, dof)
    # Power rises monotonically in the noncentrality; bracket and solve power(nc) = POWER.
    return float(brentq(lambda nc: stats.nct.sf(critical, dof, nc) - POWER, 0.0, 1e3))
