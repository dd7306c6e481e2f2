"""The claim set's own error: what identical methods give on this run's claims, simulated with the structure the
data has.

Why a simulation that keeps the structure. The paper's claims of one (family, setting) cell all compare CATAL's
same runs with other methods, so under identical methods their verdicts and signs move together: if CATAL's
seeds happen to score high, every claim of the cell leans the paper's way at once. A count over claims treated
as independent (a binomial) then claims far too narrow a range. Here every replication draws, per cell, CATAL's
per-seed values **once** and shares them between all claims of that cell, and every other method's values
independently on the same seeds (so that a paired test pairs them), all from one standard normal; cells are
drawn independently of each other. (All settings of one family are scored from one training run per seed, so
their cells correlate too; how much depends on the task sets and is not modelled.)

Each replication is decided by every multiplicity rule the statistics stage reports (`NullRule`: which claims
form one family of hypotheses, the paired or Welch's t, Holm or Benjamini-Hochberg), with each claim's margin in
units of the seed std, exactly as `benchmark.analysis.verdicts.judge_claims` decides one family
(tests/test_statistics.py checks every draw). From the counts per replication: the mean number of false
``held`` and ``contradicted``, the probability of at least one and of at least the observed number, the 95th
percentile, and the count of claims whose mean difference has the paper's sign ("CATAL > X": > 0), each
probability and mean with its Monte-Carlo standard error.

Speed: the draws are vectorised over replications (in chunks, so memory stays small), Holm's and BH's levels
too, and the one-sided tests use Student's t distribution function (`scipy.special.stdtr`) rather than its
quantile: ``ci_low > 0`` exactly when ``p(Δ > 0) < level``, and ``ci_high < −margin`` exactly when the one-sided
p-value of "Δ ≥ −margin" is below the level of the "Δ < 0" test.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special

CHUNK = 20_000
"""Replications drawn at once: about 20 MB of draws for a claim set of 40 claims at 3 seeds."""


@dataclass(frozen=True)
class NullRule:
    """One multiplicity rule as the null applies it.

    Attributes:
        name: what the rule is, in words (a row of ``stats_null.csv``).
        families: per claim, the id of its family of hypotheses (claims with the same id are corrected
            together).
        test: ``paired`` (by seed) or ``welch``.
        correction: ``holm`` or ``bh``.
    """

    name: str
    families: tuple[int, ...]
    test: str = "paired"
    correction: str = "holm"


def _holm_levels_by_row(p: np.ndarray, alpha: float) -> np.ndarray:
    """`benchmark.analysis.verdicts.holm_levels` of every row of ``p [reps, m]`` at once (every entry finite)."""
    m = p.shape[1]
    order = np.argsort(p, axis=1, kind="mergesort")
    steps = alpha / (m - np.arange(m))
    rejected = np.cumprod(np.take_along_axis(p, order, axis=1) < steps, axis=1).astype(bool)
    count = rejected.sum(axis=1)
    stop = alpha / (m - np.minimum(count, m - 1))
    levels = np.empty_like(p)
    np.put_along_axis(levels, order, np.where(rejected, steps, stop[:, None]), axis=1)
    return levels


def _bh_levels_by_row(p: np.ndarray, alpha: float) -> np.ndarray:
    """`benchmark.analysis.verdicts.bh_levels` of every row of ``p [reps, m]`` at once (every entry finite)."""
    m = p.shape[1]
    order = np.argsort(p, axis=1, kind="mergesort")
    below = np.take_along_axis(p, order, axis=1) < alpha * np.arange(1, m + 1) / m
    # k: the largest step that passes (0 if none).
    k = np.where(below.any(axis=1), m - np.argmax(below[:, ::-1], axis=1), 0)
    rank = np.arange(m)[None, :]
    sorted_levels = np.where(rank < k[:, None], k[:, None] * alpha / m, np.minimum(k + 1, m)[:, None] * alpha / m)
    levels = np.empty_like(p)
    np.put_along_axis(levels, order, sorted_levels, axis=1)
    return levels


LEVELS_BY_ROW = {"holm": _holm_levels_by_row, "bh": _bh_levels_by_row}


def one_sided_p_values(difference: np.ndarray, standard_error: np.ndarray, dof: np.ndarray,
                       margins: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per claim ``[reps, m]``: the one-sided p-values of "Δ > 0" and of "Δ < 0", and that of "Δ >= −margin"
    (below the "Δ < 0" test's level exactly when ``ci_high < −margin``). The second is 1 minus the first (Student's
    t is continuous), which halves the cost of the slow part: t's distribution function at Welch's fractional
    degrees of freedom."""
    with np.errstate(divide="ignore", invalid="ignore"):
        p_less = special.stdtr(dof, difference / standard_error)
        margin = np.asarray(margins, dtype=float)[None, :]
        p_beyond = special.stdtr(dof, (difference + margin) / standard_error)
    return 1.0 - p_less, p_less, p_beyond


def decide(p_values: tuple[np.ndarray, np.ndarray, np.ndarray], families: Sequence[int], margins: Sequence[float],
           alpha: float, correction: str = "holm") -> tuple[np.ndarray, np.ndarray]:
    """Which claims come out ``held`` and which ``contradicted`` (two ``[reps, m]`` boolean arrays), from
    `one_sided_p_values`, under the rule of `benchmark.analysis.verdicts` with the claims of one ``families`` id
    corrected together."""
    p_greater, p_less, p_beyond = p_values
    level_greater, level_less = np.empty_like(p_greater), np.empty_like(p_less)
    ids = np.asarray(families)
    levels_of = LEVELS_BY_ROW[correction]
    for family in np.unique(ids):
        columns = np.flatnonzero(ids == family)
        level_greater[:, columns] = levels_of(p_greater[:, columns], alpha)
        level_less[:, columns] = levels_of(p_less[:, columns], alpha)
    margin = np.asarray(margins, dtype=float)[None, :]
    held = p_greater < level_greater
    contradicted = ~held & np.isfinite(margin) & (margin > 0) & (p_beyond < level_less)
    return held, contradicted


def _paired(reference: np.ndarray, others: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = reference.shape[-1]
    d = reference[:, None, :] - others
    return d.mean(axis=-1), d.std(axis=-1, ddof=1) / math.sqrt(n), np.full(d.shape[:2], n - 1.0)


def _welch(reference: np.ndarray, others: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = reference.shape[-1]
    va, vb = reference.var(axis=-1, ddof=1)[:, None] / n, others.var(axis=-1, ddof=1) / n
    difference = reference.mean(axis=-1)[:, None] - others.mean(axis=-1)
    dof = (va + vb) ** 2 / (va ** 2 / (n - 1) + vb ** 2 / (n - 1))
    return difference, np.sqrt(va + vb), dof


TESTS = {"paired": _paired, "welch": _welch}


def false_decisions(reference: np.ndarray, others: np.ndarray, margins: Sequence[float], alpha: float,
                    test: str = "paired", correction: str = "holm") -> tuple[np.ndarray, np.ndarray]:
    """Per replication, how many claims of one family come out ``held`` and how many ``contradicted``:
    ``reference [reps, n]`` are the reference method's per-seed values, ``others [reps, m, n]`` each other
    method's on the same seeds, ``margins [m]`` each claim's margin."""
    p_values = one_sided_p_values(*TESTS[test](reference, others), margins)
    held, contradicted = decide(p_values, [0] * others.shape[1], margins, alpha, correction)
    return held.sum(axis=1), contradicted.sum(axis=1)


def simulate_counts(cell_seeds: Sequence[int], claim_cells: Sequence[int], margins: Sequence[float],
                    rules: Sequence[NullRule], alpha: float, reps: int, rng: np.random.Generator
                    ) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """The simulation of the module notes: per rule, the number of ``held`` and of ``contradicted`` claims in
    each replication, and the number of claims with a positive mean difference in each.

    ``cell_seeds[c]`` is cell ``c``'s number of seeds (at least 2), ``claim_cells[i]`` the cell of claim ``i``;
    claims are drawn cell by cell, CATAL once per cell. Deterministic for a given ``rng`` state."""
    cells = np.asarray(claim_cells, dtype=int)
    margin = np.asarray(margins, dtype=float)
    counts = {rule.name: (np.zeros(reps, dtype=np.int32), np.zeros(reps, dtype=np.int32)) for rule in rules}
    positive = np.zeros(reps, dtype=np.int32)
    tests = sorted({rule.test for rule in rules})
    for start in range(0, reps, CHUNK):
        size = min(CHUNK, reps - start)
        parts = {test: [np.empty((size, len(cells))) for _ in range(3)] for test in tests}
        for cell, n in enumerate(cell_seeds):
            columns = np.flatnonzero(cells == cell)
            if not len(columns):
                continue
            reference = rng.standard_normal((size, n))
            others = rng.standard_normal((size, len(columns), n))
            for test in tests:
                for target, values in zip(parts[test], TESTS[test](reference, others), strict=True):
                    target[:, columns] = values
        positive[start:start + size] = (parts[tests[0]][0] > 0).sum(axis=1)
        p_values = {test: one_sided_p_values(*parts[test], margin) for test in tests}
        for rule in rules:
            held, contradicted = decide(p_values[rule.test], rule.families, margin, alpha, rule.correction)
            counts[rule.name][0][start:start + size] = held.sum(axis=1)
            counts[rule.name][1][start:start + size] = contradicted.sum(axis=1)
    return counts, positive


@dataclass(frozen=True)
class CountNull:
    """The null distribution of one count (false ``held``, false ``contradicted``, or positive signs) beside the
    ``observed`` count: its mean, the probability of at least 1 and of at least ``observed``, each with its
    Monte-Carlo standard error; its 2.5th, 95th and 97.5th percentiles (the smallest count whose cumulative
    probability reaches the level), and the simulated probability of at most ``q95`` and of ``q025`` to ``q975``
    (the percentiles of a discrete count hold at least their level, often more)."""

    observed: int
    mean: float
    mean_se: float
    p_any: float
    p_any_se: float
    p_at_least: float
    p_at_least_se: float
    q025: int
    q95: int
    q975: int
    p_at_most_q95: float
    p_in_range: float


def _proportion(hits: np.ndarray) -> tuple[float, float]:
    p = float(hits.mean())
    return p, math.sqrt(p * (1.0 - p) / len(hits))


def summarise(counts: np.ndarray, observed: int) -> CountNull:
    """`CountNull` of simulated ``counts`` (one per replication) against an ``observed`` count (all zero and
    certain without replications)."""
    if not len(counts):
        return CountNull(observed, 0.0, 0.0, 0.0, 0.0, float(observed <= 0), 0.0, 0, 0, 0, 1.0, 1.0)
    p_any, p_any_se = _proportion(counts >= 1)
    p_at_least, p_at_least_se = _proportion(counts >= observed)
    q025, q95, q975 = (int(np.quantile(counts, q, method="inverted_cdf")) for q in (0.025, 0.95, 0.975))
    mean_se = float(counts.std(ddof=1) / math.sqrt(len(counts))) if len(counts) > 1 else 0.0
    return CountNull(observed, float(counts.mean()), mean_se, p_any, p_any_se, p_at_least, p_at_least_se, q025,
                     q95, q975, float((counts <= q95).mean()), float(((counts >= q025) & (counts <= q975)).mean()))


@dataclass(frozen=True)
class RuleNull:
    """One multiplicity rule on the run's claim set: the observed numbers of ``held`` and ``contradicted`` claims
    beside their null distributions (`CountNull`)."""

    rule: str
    test: str
    correction: str
    claims: int
    families: int
    reps: int
    held: CountNull
    contradicted: CountNull


@dataclass(frozen=True)
class NullSummary:
    """Every null statement of the statistics stage: one `RuleNull` per rule (the primary first) and the sign
    count (``sign.observed``: claims whose mean difference is > 0)."""

    rules: tuple[RuleNull, ...]
    sign: CountNull

    @property
    def primary(self) -> RuleNull:
        return self.rules[0]

    @property
    def claims(self) -> int:
        return self.rules[0].claims if self.rules else 0

    @property
    def reps(self) -> int:
        return self.rules[0].reps if self.rules else 0


def null_summary(cell_seeds: Sequence[int], claim_cells: Sequence[int], margins: Sequence[float],
                 rules: Sequence[NullRule], observed: Sequence[tuple[int, int]], positive: int, alpha: float,
                 reps: int, rng: np.random.Generator) -> NullSummary:
    """`simulate_counts` summarised against the observed counts: ``observed[k]`` is rule ``k``'s (held,
    contradicted), ``positive`` the claims with a positive mean difference. With no claim, every count is 0."""
    if len(claim_cells):
        counts, signs = simulate_counts(cell_seeds, claim_cells, margins, rules, alpha, reps, rng)
    else:
        counts = {rule.name: (np.zeros(0, dtype=np.int32),) * 2 for rule in rules}
        signs = np.zeros(0, dtype=np.int32)
    summaries = tuple(
        RuleNull(rule.name, rule.test, rule.correction, len(claim_cells), len(set(rule.families)),
                 reps if len(claim_cells) else 0, summarise(counts[rule.name][0], held),
                 summarise(counts[rule.name][1], contradicted))
        for rule, (held, contradicted) in zip(rules, observed, strict=True))
    return NullSummary(summaries, summarise(signs, positive))
