"""Statistics on per-run scores: uncertainty over seeds, CATAL against every other method, and aggregates across
families with rliable's definitions (Agarwal et al., "Deep RL at the Edge of the Statistical Precipice", 2021).

Input is a run-scores frame (`benchmark.analysis.tables.RUN_COLUMNS`: ``method, family, setting, seed, score``). Four
tidy outputs, each a DataFrame in report order (family, setting, method):

1. `seed_summary` — per (method, family, setting): ``n``, mean, sample std (ddof 1) and a percentile
   bootstrap CI of the mean over seeds.
2. `compare_to_reference` — CATAL (the reference) against each other method per (family, setting):
   difference of means with a two-sample bootstrap CI, Welch's t-test, Mann-Whitney U (two-sided), both
   Holm-corrected, Cohen's d, Hedges' g, the probability of superiority, and a `claim_verdict` for
   "reference > other".
3. `interquartile_means` — per (method, setting), the IQM over all runs x families of normalised scores, with a
   stratified bootstrap CI (runs resampled within each family).
4. `probabilities_of_improvement` — per (setting, other method), P(reference > other) averaged over families,
   with a stratified bootstrap CI.

Small samples. With fewer than two seeds on either side (the ``smoke`` profile has one) no test is run: the
p-values, the CIs and Cohen's d are NaN and the verdict is ``inconclusive (n<2)``. A bootstrap CI from one
value would be a zero-width interval that claims certainty it does not have, so it is NaN too. Nothing raises.

Determinism. Every bootstrap draws from its own generator, seeded from the configured seed and the names of
what it resamples (`_generator`), so a CI depends only on its own data, the seed and the number of
repetitions — not on row order or on which other methods are in the frame — and the same inputs give the same
bytes. Written numbers use fixed formats (`FLOAT_FORMAT` in CSV, fixed decimals in Markdown).

rliable itself does not import with pandas 3 (and ignores its ``random_state``), so the definitions are
re-implemented here on numpy/scipy; the tests cross-check them against scipy where scipy has the same statistic.
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from scipy import special, stats

from benchmark.analysis.claims import (
    BEYOND,
    ORACLE,
    PAPER,
    REFERENCE_POLICIES,
    TASK_BLIND,
    classify,
    published_effect,
    published_standardised_effect,
)
from benchmark.analysis.tables import (
    PAPER_FAMILIES,
    SETTING_LABELS,
    family_short_name,
    method_label,
    published_tables,
    sort_families,
    sort_frame,
    sort_methods,
    sort_settings,
    validate_run_scores,
)
from benchmark.analysis.verdicts import (
    MAX_SEEDS,
    UNTESTABLE,
    DifferenceTest,
    Judgement,
    NullDecisions,
    difference_test,
    judge_claims,
    minimum_detectable_effect,
    pooled_seed_std,
    power,
    seeds_needed,
    simulate_identical_methods,
)
from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_text
from benchmark.tasks.manifest import TEST_SETS

FLOAT_FORMAT = "%.6g"
"""CSV float format: six significant digits, enough for any reported number and immune to last-bit noise."""
NAN_TEXT = "nan"

STATISTICS_FILES = ("stats.md", "claims.csv", "stats_seeds.csv", "stats_testability.csv", "stats_comparisons.csv",
                    "stats_margins.csv", "stats_normalisation.csv", "stats_aggregate.csv", "stats_contributions.csv",
                    "stats_iqm.csv", "stats_improvement.csv", "stats_null.csv", "stats_normalised_runs.csv")
"""What `write_statistics` writes, in this order."""


# --------------------------------------------------------------------------------------------------------------
# Configuration


NORMALISATION_KINDS = ("min-max", "z-score", "none", "reference-policies")
FAMILYWISE_RULES = ("holm", "bh")

REFERENCE_SEPARATION = 1.25
"""A (family, setting) can test a claim only where the oracle's mean beats task-blind's by at least this many of
the two references' pooled seed standard deviations (`cell_testability`). Why 1.25: simulated references with
normal seed noise (200 000 draws per point, tests/test_statistics.py checks the first two figures) pass this
bar at 3 seeds with probability 0.10 where they do not separate, 0.43 / 0.82 at a true gap of 1 / 2 seed std,
and 0.976 at 3 seed std, so a cell whose references truly separate by 3x their noise flips between testable
and not with probability 0.024; the former bar of 2 std flipped with probability 0.15 there. At 5 seeds:
0.04 at no gap, 0.994 at 3 std."""


@dataclass(frozen=True)
class Normalisation:
    """How scores of different families are put on one scale before they are aggregated across families.

    Returns of halfcheetah (negative hundreds) and walker (positive hundreds) cannot be pooled as they are: an
    IQM of raw returns would be decided by the family with the largest scale. Every family ``f`` gets an
    ``offset_f`` and a ``scale_f`` and ``normalised = (score − offset_f) / scale_f``:

    - ``min-max`` (the class's default; the statistics stage uses ``reference-policies``): ``offset = low_f``,
      ``scale = high_f − low_f``, so ``low_f`` maps to 0 and ``high_f`` to 1. rliable and D4RL put the random
      policy at ``low``; this suite does not, because on some families the random policy beats every method
      (docs/statistics.md). Where a family has no entry the lowest run score of the family is used. ``high`` defaults to the highest run score
      of the family (the "best observed"). Observed bounds come from every run of the family in the frame, all
      methods and settings, so ID and OOD of one family share one scale.
    - ``z-score``: ``offset`` and ``scale`` are the mean and population standard deviation (ddof 0) of all runs
      of the family.
    - ``none``: raw scores. Only meaningful when every family is already on one scale.
    - ``reference-policies``: per (family, setting), 0 = the task-blind policy's mean and 1 = the oracle's
      (`benchmark.analysis.claims.REFERENCE_POLICIES`): the fraction of what knowing the task is worth that a
      method recovers. The statistics stage's scale; it stays put when methods are added. It exists only in a
      testable cell (`cell_testability`); elsewhere the offset and scale are NaN and the cell stays out of
      every aggregate: no scale is ever built from a random policy, which may beat every method.

    A zero scale (every run of a family scored the same) is replaced by 1, so those runs normalise to
    ``score − offset`` (0 for observed bounds) instead of dividing by zero. Observed bounds and z-scores depend
    on which methods are in the frame: adding a method can move every normalised score, never a ranking
    within a family. Give both ``low`` and ``high`` for numbers that stay put.

    Attributes:
        kind: ``min-max``, ``z-score`` or ``none``.
        low: family name (``FamilySpec.name``) -> the score that maps to 0 (``min-max`` only).
        high: family name -> the score that maps to 1 (``min-max`` only).
    """

    kind: Literal["min-max", "z-score", "none", "reference-policies"] = "min-max"
    low: Mapping[str, float] | None = None
    high: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in NORMALISATION_KINDS:
            raise ConfigError("normalisation.kind", "unknown normalisation", got=self.kind,
                              allowed=NORMALISATION_KINDS)
        if self.kind != "min-max" and (self.low or self.high):
            raise ConfigError("normalisation", f"low/high apply to min-max only, not to '{self.kind}'")

    def describe(self) -> str:
        """One sentence for reports."""
        if self.kind == "none":
            return "raw scores (no normalisation)"
        if self.kind == "reference-policies":
            return (f"per family and setting: 0 = the {TASK_BLIND} policy's mean, 1 = the {ORACLE} policy's "
                    "mean (the reference policies), in testable cells only; untestable cells have no scale and "
                    "stay out of the aggregates")
        if self.kind == "z-score":
            return "per-family z-score: (score − mean) / std over all runs of the family (ddof 0)"
        low = "the given low score (else the family's lowest run)" if self.low else "the family's lowest run"
        high = ("the given high score (else the family's highest run)" if self.high
                else "the family's highest run")
        return f"per-family min-max: 0 = {low}, 1 = {high}"


@dataclass(frozen=True)
class StatisticsConfig:
    """Everything that decides the statistics; part of the stage's parameters.

    Attributes:
        reference: the method every other method is compared with (the paper's claims are "CATAL > X").
        bootstrap_reps: bootstrap repetitions per interval (rliable uses 50 000; with 10 000 the Monte-Carlo
            error of a 95 % percentile bound is under 1 % of the interval's width, at a fraction of the cost).
        confidence: level of every confidence interval.
        alpha: family-wise error rate of the Holm correction, and the threshold of a held claim.
        seed: root seed of every bootstrap.
        holm_by: the columns whose every combination is one family of hypotheses for Holm's correction. The
            default, ``("family", "setting")``, corrects over "reference vs each other method" within a cell of
            the tables (the claims one column of Table 1 and Table 2 makes); ``()`` corrects over every
            comparison at once (stricter).
        normalisation: how scores are put on one scale across families (`Normalisation`; the reference policies
            by default, the statistics stage's one scale).
        margin_fraction: the practical margin as a fraction of oracle − task-blind (`practical_margins`): a
            difference whose interval reaches inside it is never "contradicted". 5 % of what the task code is
            worth is well below every effect the paper reports on its own scale.
        data_carries_behaviour: family -> whether its offline data beats both the random and the zero-action
            policy (``signal.csv``, `benchmark.analysis.signal.carries_behaviour`); a family whose data does not
            tests nothing. None: not checked (a caller without the signal table).
        familywise: the second multiplicity rule, reported beside the per-group one: ``holm`` or ``bh``
            (Benjamini-Hochberg) over every testable paper claim at once (`FAMILYWISE_RULES`).
        null_reps: simulated replications of the claim set under identical methods (`null_decisions`).
    """

    reference: str = "catal"
    bootstrap_reps: int = 10_000
    confidence: float = 0.95
    alpha: float = 0.05
    seed: int = 0
    holm_by: tuple[str, ...] = ("family", "setting")
    normalisation: Normalisation = field(default_factory=lambda: Normalisation(kind="reference-policies"))
    margin_fraction: float = 0.05
    data_carries_behaviour: Mapping[str, bool] | None = None
    familywise: str = "holm"
    null_reps: int = 4000

    def __post_init__(self) -> None:
        if isinstance(self.bootstrap_reps, bool) or not isinstance(self.bootstrap_reps, int) \
                or self.bootstrap_reps < 1:
            raise ConfigError("statistics.bootstrap_reps", "must be a positive integer",
                              got=self.bootstrap_reps)
        if not 0.0 < self.margin_fraction < 1.0:
            raise ConfigError("statistics.margin_fraction", "must lie strictly between 0 and 1",
                              got=self.margin_fraction)
        for name in ("confidence", "alpha"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ConfigError(f"statistics.{name}", "must lie strictly between 0 and 1", got=value)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("statistics.seed", "must be a non-negative integer", got=self.seed)
        if self.familywise not in FAMILYWISE_RULES:
            raise ConfigError("statistics.familywise", "unknown rule", got=self.familywise,
                              allowed=FAMILYWISE_RULES)
        if isinstance(self.null_reps, bool) or not isinstance(self.null_reps, int) or self.null_reps < 1:
            raise ConfigError("statistics.null_reps", "must be a positive integer", got=self.null_reps)
        unknown = sorted(set(self.holm_by) - {"family", "setting"})
        if unknown:
            raise ConfigError("statistics.holm_by", "unknown column", got=unknown[0],
                              allowed=("family", "setting"))


# --------------------------------------------------------------------------------------------------------------
# Building blocks


def _generator(seed: int, *names: str) -> np.random.Generator:
    """A generator for one interval: ``SeedSequence(seed, spawn_key=crc32(names))``.

    CRC-32 rather than ``hash()``: Python salts string hashes per process, which would break determinism.
    """
    spawn_key = tuple(zlib.crc32(name.encode()) for name in names)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=spawn_key))


def percentile_interval(replicates: np.ndarray, confidence: float) -> tuple[float, float]:
    """The percentile bootstrap interval: the ``(1 − c)/2`` and ``(1 + c)/2`` quantiles of the replicates."""
    low, high = np.percentile(replicates, [50.0 * (1.0 - confidence), 50.0 * (1.0 + confidence)])
    return float(low), float(high)


def stratified_resample(strata: Sequence[np.ndarray], reps: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Bootstrap resamples of stratified data (rliable's ``StratifiedBootstrap`` without task resampling).

    Each stratum (a family's runs) is resampled with replacement on its own, keeping its size: resample ``r``
    of stratum ``k`` is ``strata[k][I]`` with ``I ~ Uniform{0..n_k−1}^{n_k}``. A run never moves to another
    family, so every replicate keeps the design's balance between families.

    Returns:
        One array per stratum, of shape ``(reps, n_k)``.
    """
    return [np.asarray(values, dtype=float)[rng.integers(0, len(values), size=(reps, len(values)))]
            for values in strata]


def bootstrap_interval(groups: Sequence[Sequence[np.ndarray]],
                       statistic: Callable[[Sequence[Sequence[np.ndarray]]], np.ndarray],
                       reps: int, confidence: float, rng: np.random.Generator) -> tuple[float, float]:
    """Percentile CI of ``statistic`` under a stratified bootstrap of each group independently.

    ``groups[g][k]`` is group ``g``'s stratum ``k`` (a method's runs on a family). Every stratum of every
    group is resampled by `stratified_resample`; ``statistic`` receives the same nesting with arrays of shape
    ``(reps, n)`` and returns ``(reps,)``. NaN if any stratum has fewer than 2 values (see the module notes).
    """
    if any(len(stratum) < 2 for group in groups for stratum in group):
        return math.nan, math.nan
    resampled = [stratified_resample(group, reps, rng) for group in groups]
    return percentile_interval(statistic(resampled), confidence)


def _interval(config: StatisticsConfig, groups: Sequence[Sequence[np.ndarray]],
              statistic: Callable[[Sequence[Sequence[np.ndarray]]], np.ndarray],
              rng: np.random.Generator) -> tuple[float, float]:
    return bootstrap_interval(groups, statistic, config.bootstrap_reps, config.confidence, rng)


def _as_rows(groups: Sequence[Sequence[np.ndarray]]) -> list[list[np.ndarray]]:
    # The statistics below work on (reps, n) arrays; the point estimate is the one-replicate case.
    return [[np.asarray(stratum, dtype=float)[None, :] for stratum in group] for group in groups]


def _mean_statistic(groups: Sequence[Sequence[np.ndarray]]) -> np.ndarray:
    return groups[0][0].mean(axis=-1)


def difference_statistic(groups: Sequence[Sequence[np.ndarray]]) -> np.ndarray:
    return groups[0][0].mean(axis=-1) - groups[1][0].mean(axis=-1)


def _iqm_statistic(groups: Sequence[Sequence[np.ndarray]]) -> np.ndarray:
    return stats.trim_mean(np.concatenate(list(groups[0]), axis=-1), 0.25, axis=-1)


def _improvement_statistic(groups: Sequence[Sequence[np.ndarray]]) -> np.ndarray:
    per_family = [_superiority(x, y) for x, y in zip(groups[0], groups[1])]
    return np.mean(per_family, axis=0)


def _superiority(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``U(x, y) / (n_x n_y) = mean_ij [x_i > y_j] + ½ [x_i = y_j]`` over the last axis, vectorised over reps."""
    greater = (x[..., :, None] > y[..., None, :]).mean(axis=(-2, -1))
    equal = (x[..., :, None] == y[..., None, :]).mean(axis=(-2, -1))
    return greater + 0.5 * equal


def bootstrap_mean_ci(values: Sequence[float], reps: int = 10_000, confidence: float = 0.95,
                      rng: np.random.Generator | None = None) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean: quantiles of ``mean(x[I])`` over ``reps`` resamples ``I``.

    NaN for fewer than 2 values. ``rng`` defaults to ``default_rng(0)``.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    return bootstrap_interval([[np.asarray(values, dtype=float)]], _mean_statistic, reps, confidence, rng)


def interquartile_mean(values_by_family: Sequence[Sequence[float]]) -> float:
    """IQM, rliable's definition: ``scipy.stats.trim_mean(all runs x families, 0.25)``.

    The mean of the middle 50 % of all scores pooled over families (the lowest and highest 25 % cut, with
    trim_mean's rounding: ``int(0.25 n)`` values from each end).
    """
    return float(_iqm_statistic(_as_rows([values_by_family]))[0])


def probability_of_improvement(x_by_family: Sequence[Sequence[float]],
                               y_by_family: Sequence[Sequence[float]]) -> float:
    """P(X > Y), rliable's definition: ``(1/K) Σ_k U(x_k, y_k) / (n_xk n_yk)``.

    ``U`` is the Mann-Whitney statistic of X's runs against Y's on family ``k`` (ties count one half), so each
    family's term is the probability that a random run of X beats a random run of Y there; families weigh
    equally. 1.0 when every X run beats every Y run, 0.5 for identical samples.
    """
    if len(x_by_family) != len(y_by_family) or not x_by_family:
        raise ValueError("x and y need the same, non-zero number of families")
    return float(_improvement_statistic(_as_rows([x_by_family, y_by_family]))[0])


def cohens_d(a: Sequence[float], b: Sequence[float]) -> float:
    """``d = (mean_a − mean_b) / s_p`` with ``s_p² = ((n_a − 1) s_a² + (n_b − 1) s_b²) / (n_a + n_b − 2)``.

    NaN when either sample has fewer than 2 values or ``s_p = 0``.
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(x) < 2 or len(y) < 2:
        return math.nan
    pooled = ((len(x) - 1) * x.var(ddof=1) + (len(y) - 1) * y.var(ddof=1)) / (len(x) + len(y) - 2)
    return math.nan if pooled == 0 else float((x.mean() - y.mean()) / math.sqrt(pooled))


def hedges_g(a: Sequence[float], b: Sequence[float]) -> float:
    """Cohen's d with the exact small-sample bias correction: ``g = J(ν) d``, ``ν = n_a + n_b − 2``,
    ``J(ν) = Γ(ν/2) / (sqrt(ν/2) Γ((ν − 1)/2))`` (≈ ``1 − 3 / (4ν − 1)``). NaN where d is."""
    d = cohens_d(a, b)
    if math.isnan(d):
        return math.nan
    dof = len(a) + len(b) - 2
    correction = math.exp(special.gammaln(dof / 2) - special.gammaln((dof - 1) / 2)) / math.sqrt(dof / 2)
    return float(correction * d)


# --------------------------------------------------------------------------------------------------------------
# The four outputs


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

MARGIN_BASIS_REFERENCE = "oracle − task-blind"
MARGIN_BASIS_NONE = "none (the cell is untestable)"
"""`practical_margins`' ``basis``: the range of which the margin is ``margin_fraction``."""

TESTABILITY_COLUMNS = ("family", "setting", "testable", "reason", "gap", "gap_in_noise")
"""`cell_testability`: ``gap`` is mean(oracle) − mean(task-blind), ``gap_in_noise`` the gap in units of the two
references' pooled seed standard deviation (their own noise, never the methods')."""
REASON_TESTABLE = ""
REASON_NO_REFERENCES = "the reference policies lack 2 seeds each here"
REASON_NO_BEHAVIOUR = "the offline data does not beat both the random and the zero-action policy"


def _cell_means(frame: pd.DataFrame) -> pd.Series:
    return frame.groupby(["family", "setting", "method"])["score"].mean()


def _reference_gaps(frame: pd.DataFrame) -> dict[tuple[str, str], tuple[float, float]]:
    """(family, setting) -> (mean(oracle) − mean(task-blind), the two references' pooled seed std); NaN where
    either has fewer than 2 seeds or did not run."""
    scores = {key: group["score"] for key, group in
              frame[frame["method"].isin(REFERENCE_POLICIES)].groupby(["family", "setting", "method"])}
    gaps = {}
    for family, setting in frame[["family", "setting"]].drop_duplicates().itertuples(index=False, name=None):
        blind, oracle = (scores.get((family, setting, m), pd.Series(dtype=float)) for m in (TASK_BLIND, ORACLE))
        noise = pooled_seed_std(blind, oracle)
        gaps[(family, setting)] = ((float(oracle.mean() - blind.mean()), noise) if math.isfinite(noise)
                                   else (math.nan, math.nan))
    return gaps


def _separate(gap: float, noise: float) -> bool:
    return bool(gap >= REFERENCE_SEPARATION * noise) if math.isfinite(gap) else False


def references_separate(frame: pd.DataFrame, family: str, setting: str) -> bool:
    """Whether the oracle beats task-blind on (family, setting) by `REFERENCE_SEPARATION` pooled seed
    standard deviations of the two. Where it does not, oracle − task-blind is noise: a scale or margin built
    on it would blow up every normalised difference and shrink the margin to nothing. Decided from the
    references' runs alone, never from the methods'."""
    cell = frame[(frame["family"] == family) & (frame["setting"] == setting)]
    return _separate(*_reference_gaps(cell).get((family, setting), (math.nan, math.nan)))


def cell_testability(scores: pd.DataFrame, config: StatisticsConfig) -> pd.DataFrame:
    """Per (family, setting) of the scores: can a claim be tested there (`TESTABILITY_COLUMNS`)?

    Testable means: both reference policies ran 2 seeds or more; the family's offline data carries behaviour
    (``config.data_carries_behaviour``, when given); and the references separate (`references_separate`).
    Each part is decided without the methods under test, so adding or changing a method never moves a cell
    in or out. ``reason`` says what failed first (empty where testable)."""
    frame = validate_run_scores(scores)
    behaviour = config.data_carries_behaviour
    rows = []
    for (family, setting), (gap, noise) in _reference_gaps(frame).items():
        ratio = gap / noise if math.isfinite(gap) and noise > 0 else (math.inf if gap > 0 else math.nan)
        if not math.isfinite(gap):
            reason = REASON_NO_REFERENCES
        elif behaviour is not None and not behaviour.get(family, False):
            reason = REASON_NO_BEHAVIOUR
        elif not _separate(gap, noise):
            reason = (f"the oracle beats task-blind by {ratio:.2f} of their pooled seed std, below "
                      f"{REFERENCE_SEPARATION:g}: knowing the task does not measurably pay")
        else:
            reason = REASON_TESTABLE
        rows.append({"family": family, "setting": setting, "testable": reason == REASON_TESTABLE, "reason": reason,
                     "gap": gap, "gap_in_noise": ratio})
    return sort_frame(pd.DataFrame(rows, columns=list(TESTABILITY_COLUMNS)))


def practical_margins(scores: pd.DataFrame, config: StatisticsConfig,
                      testability: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per (family, setting): the practical margin (``family, setting, margin, basis``): ``margin_fraction x
    (mean(oracle) − mean(task-blind))`` in a testable cell (`cell_testability`), a fraction of what knowing the
    task is worth there; NaN elsewhere, where no claim is tested."""
    frame = validate_run_scores(scores)
    testability = cell_testability(frame, config) if testability is None else testability
    rows = []
    for r in testability.itertuples(index=False):
        margin = config.margin_fraction * r.gap if r.testable else math.nan
        basis = MARGIN_BASIS_REFERENCE if r.testable else MARGIN_BASIS_NONE
        rows.append({"family": r.family, "setting": r.setting, "margin": float(margin), "basis": basis})
    return sort_frame(pd.DataFrame(rows, columns=["family", "setting", "margin", "basis"]))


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


CLAIMS_COLUMNS = ("claim", "source", "family", "setting", "method", "difference", "ci_low", "ci_high", "p_holm",
                  "verdict", "seeds", "seeds_needed", "group", "where", "margin", "min_detectable",
                  "paper_difference", "reason", "verdict_all_claims", "paper_effect_size", "power_at_paper_effect")
"""``claims.csv``: one row per claim; the first twelve columns are its contract (docs/statistics.md), the rest say where
the claim comes from, what the margin and power were, why an ``untestable`` claim is so (``reason``, empty for a
tested one) and its verdict under the family-wise rule over all paper claims. ``method`` is the method CATAL is
compared with."""


def claims_table(comparisons: pd.DataFrame, labels: Mapping[str, str] | None = None) -> pd.DataFrame:
    """`compare_to_reference`'s rows as claims (`CLAIMS_COLUMNS`): paper claims first, then beyond the paper."""
    frame = comparisons.assign(
        claim=[f"{method_label(r.method, labels)} > {method_label(r.other, labels)} on "
               f"{family_short_name(r.family)} {_setting(r.setting)}" for r in comparisons.itertuples(index=False)],
        seeds=comparisons[["n_method", "n_other"]].min(axis=1) if len(comparisons) else [],
    ).drop(columns=["method"]).rename(columns={"other": "method"})
    ordered = pd.concat([frame[frame["source"] == PAPER], frame[frame["source"] != PAPER]], ignore_index=True)
    return ordered.loc[:, list(CLAIMS_COLUMNS)]


NULL_COLUMNS = ("rule", "claims", "reps", "expected_held", "expected_contradicted", "p_any_held",
                "p_any_contradicted", "held_95", "contradicted_95")
"""`null_decisions` as one row of ``stats_null.csv``."""


def null_decisions_from_row(row: Mapping[str, object]) -> NullDecisions:
    """A ``stats_null.csv`` row read back."""
    return NullDecisions(claims=int(row["claims"]), reps=int(row["reps"]),
                         expected_held=float(row["expected_held"]),
                         expected_contradicted=float(row["expected_contradicted"]),
                         p_any_held=float(row["p_any_held"]), p_any_contradicted=float(row["p_any_contradicted"]),
                         held_95=int(row["held_95"]), contradicted_95=int(row["contradicted_95"]))


def null_decisions(scores: pd.DataFrame, comparisons: pd.DataFrame, config: StatisticsConfig) -> NullDecisions:
    """What identical methods give on this run's testable paper claims under the per-group rule
    (`benchmark.analysis.verdicts.simulate_identical_methods`): each Holm family with its seeds, and each
    claim's margin in units of the seed std of its cell's learning methods (pooled over them), since a false
    "contradicted" needs the interval beyond the margin. Seeded by ``config.seed``."""
    frame = validate_run_scores(scores)
    learners = frame[~frame["method"].isin(REFERENCE_POLICIES)]
    spread = learners.groupby(["family", "setting", "method"])["score"].var(ddof=1) \
        .groupby(level=["family", "setting"]).mean().pow(0.5)
    tested = comparisons[(comparisons["source"] == PAPER) & comparisons["testable"].astype(bool)]
    families = []
    for _key, group in tested.groupby(["group", *config.holm_by], sort=True):
        sigma = [spread.get((f, s), math.nan) for f, s in zip(group["family"], group["setting"], strict=True)]
        margins = [m / sd if sd > 0 else math.nan for m, sd in zip(group["margin"], sigma, strict=True)]
        families.append((int(group[["n_method", "n_other"]].min(axis=1).min()), margins))
    return simulate_identical_methods(families, config.alpha, config.null_reps, _generator(config.seed, "null"))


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
    null: NullDecisions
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


# --------------------------------------------------------------------------------------------------------------
# Writing


def frame_csv(frame: pd.DataFrame) -> str:
    """A frame as CSV text, deterministically: no index, "\\n" line ends, floats as `FLOAT_FORMAT`, NaN as
    ``nan`` (which pandas reads back as NaN)."""
    buffer = io.StringIO()
    frame.to_csv(buffer, index=False, float_format=FLOAT_FORMAT, na_rep=NAN_TEXT, lineterminator="\n")
    return buffer.getvalue()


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
    "sets), Welch's otherwise. Within one family of claims (one claim group on one family and setting) the "
    "one-sided p-values for Δ > 0 are Holm-corrected together, and so are those for Δ < 0; the interval's lower "
    "and upper bounds are the one-sided t-bounds at the Holm level of each direction, so they agree with the "
    "tests. *held*: the lower bound > 0; *contradicted*: the upper bound < −margin (the interval, not the point "
    "estimate, lies beyond the practical margin); *equivalent*: the interval lies inside ± the margin; "
    "*inconclusive*: anything else, always with fewer than 2 seeds.")


def _margin_sentence(config: StatisticsConfig) -> str:
    return (f"Practical margin: {config.margin_fraction:g} x ({MARGIN_BASIS_REFERENCE}) per testable family and "
            f"setting; {config.margin_fraction:g} on the normalised scale (0 = task-blind, 1 = oracle) for the "
            "aggregates. No margin or scale is built from the random policy.")


def null_sentence(null: NullDecisions, alpha: float) -> str:
    """What identical methods give on this claim set, in words (`null_decisions`)."""
    if null.claims == 0:
        return "No paper claim is testable here, so none can be decided, falsely or not."
    return (f"Under identical methods, the rule gives this set of {null.claims} testable claims on average "
            f"{null.expected_held:.2f} false *held* and {null.expected_contradicted:.2f} false *contradicted* "
            f"(at least one: {100 * null.p_any_held:.0f} % and {100 * null.p_any_contradicted:.0f} %; at most "
            f"{null.held_95} and {null.contradicted_95} in 95 % of {null.reps} simulated replications at this "
            f"run's seeds, groups and margins, α = {alpha:g} per group and direction).")


def statistics_markdown(result: StatisticsResult, labels: Mapping[str, str] | None = None) -> str:
    """``stats.md``: the rule, then every output as a Markdown table."""
    config = result.config
    level = f"{100 * config.confidence:g} %"
    reference = method_label(config.reference, labels)
    lines = [
        "# Statistics", "",
        RULE_TEXT + f" α = {config.alpha:g}.", "", _margin_sentence(config), "",
        (f"Aggregates: IQM and P({reference} > X) with percentile stratified-bootstrap intervals "
         f"({config.bootstrap_reps} repetitions, root seed {config.seed}, {level}); they are descriptive. "
         "The per-seed bootstrap intervals of the first table are descriptive too (with 3 seeds they cover far "
         "less than their nominal level); no verdict uses them."), "",
        null_sentence(result.null, config.alpha), "",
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
         "Hedges' g", "Seeds needed", "Min. detectable", "Verdict", f"Verdict ({config.familywise}, all claims)"],
        [[r.group, family_short_name(r.family), _setting(r.setting), method_label(r.other, labels),
          f"{r.n_method} vs {r.n_other}", r.test, _num(r.difference), _ci(r.ci_low, r.ci_high), _p(r.p_holm),
          _num(r.margin), _num(r.hedges_g), _count(r.seeds_needed), _num(r.min_detectable), r.verdict,
          r.verdict_all_claims]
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
        "stats_null.csv": frame_csv(pd.DataFrame([{"rule": "per group (Holm within each claim group)",
                                                   **dataclasses.asdict(result.null)}], columns=list(NULL_COLUMNS))),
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
        atomic_write_text(path, text)
        paths.append(path)
    return paths
