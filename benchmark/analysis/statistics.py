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

import io
import math
import os
import warnings
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypeVar

import numpy as np
import pandas as pd
from scipy import special, stats

from benchmark.analysis.tables import (
    SETTING_LABELS,
    family_short_name,
    method_label,
    sort_families,
    sort_frame,
    sort_methods,
    sort_settings,
    validate_run_scores,
)
from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_text

_T = TypeVar("_T")

HELD = "held"
NOT_HELD = "not held"
INCONCLUSIVE = "inconclusive"
INCONCLUSIVE_SMALL_N = "inconclusive (n<2)"
VERDICTS = (HELD, NOT_HELD, INCONCLUSIVE, INCONCLUSIVE_SMALL_N)

FLOAT_FORMAT = "%.6g"
"""CSV float format: six significant digits, enough for any reported number and immune to last-bit noise."""
NAN_TEXT = "nan"

STATISTICS_FILES = ("stats.md", "stats_seeds.csv", "stats_comparisons.csv", "stats_normalisation.csv",
                    "stats_iqm.csv", "stats_improvement.csv")
"""What `write_statistics` writes, in this order."""


# --------------------------------------------------------------------------------------------------------------
# Configuration


@dataclass(frozen=True)
class Normalisation:
    """How scores of different families are put on one scale before they are aggregated across families.

    Returns of halfcheetah (negative hundreds) and walker (positive hundreds) cannot be pooled as they are: an
    IQM of raw returns would be decided by the family with the largest scale. Every family ``f`` gets an
    ``offset_f`` and a ``scale_f`` and ``normalised = (score − offset_f) / scale_f``:

    - ``min-max`` (default): ``offset = low_f``, ``scale = high_f − low_f``, so ``low_f`` maps to 0 and
      ``high_f`` to 1. ``low`` should be the random policy's score (rliable's and D4RL's convention); where a
      family has no entry the lowest run score of the family is used. ``high`` defaults to the highest run score
      of the family (the "best observed"). Observed bounds come from every run of the family in the frame, all
      methods and settings, so ID and OOD of one family share one scale.
    - ``z-score``: ``offset`` and ``scale`` are the mean and population standard deviation (ddof 0) of all runs
      of the family.
    - ``none``: raw scores. Only meaningful when every family is already on one scale.

    A zero scale (every run of a family scored the same) is replaced by 1, so those runs normalise to
    ``score − offset`` (0 for observed bounds) instead of dividing by zero. Observed bounds and z-scores depend
    on which methods are in the frame: adding a method can move every normalised score, never a ranking
    within a family. Give both ``low`` and ``high`` for numbers that stay put.

    Attributes:
        kind: ``min-max``, ``z-score`` or ``none``.
        low: family name (``FamilySpec.name``) -> the score that maps to 0 (``min-max`` only).
        high: family name -> the score that maps to 1 (``min-max`` only).
    """

    kind: Literal["min-max", "z-score", "none"] = "min-max"
    low: Mapping[str, float] | None = None
    high: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("min-max", "z-score", "none"):
            raise ConfigError("normalisation.kind", "unknown normalisation", got=self.kind,
                              allowed=("min-max", "z-score", "none"))
        if self.kind != "min-max" and (self.low or self.high):
            raise ConfigError("normalisation", f"low/high apply to min-max only, not to '{self.kind}'")

    def describe(self) -> str:
        """One sentence for reports."""
        if self.kind == "none":
            return "raw scores (no normalisation)"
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
        normalisation: how scores are put on one scale across families (`Normalisation`).
    """

    reference: str = "catal"
    bootstrap_reps: int = 10_000
    confidence: float = 0.95
    alpha: float = 0.05
    seed: int = 0
    holm_by: tuple[str, ...] = ("family", "setting")
    normalisation: Normalisation = field(default_factory=Normalisation)

    def __post_init__(self) -> None:
        if isinstance(self.bootstrap_reps, bool) or not isinstance(self.bootstrap_reps, int) \
                or self.bootstrap_reps < 1:
            raise ConfigError("statistics.bootstrap_reps", "must be a positive integer",
                              got=self.bootstrap_reps)
        for name in ("confidence", "alpha"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ConfigError(f"statistics.{name}", "must lie strictly between 0 and 1", got=value)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("statistics.seed", "must be a non-negative integer", got=self.seed)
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


def holm_correction(p_values: Sequence[float]) -> np.ndarray:
    """Holm's step-down adjusted p-values (family-wise error control, any dependence between tests).

    With the ``m`` finite p-values sorted ascending, ``p_(1) <= ... <= p_(m)``:
    ``p̃_(i) = min(1, max_{j <= i} (m − j + 1) p_(j))``; rejecting every ``p̃ < α`` controls the family-wise
    error at ``α``. NaN entries (tests that could not run) are not hypotheses: they do not count in ``m`` and
    stay NaN. The result is in the input's order.
    """
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full(p.shape, math.nan)
    finite = np.flatnonzero(~np.isnan(p))
    m = len(finite)
    if m == 0:
        return adjusted
    order = finite[np.argsort(p[finite], kind="mergesort")]
    scaled = (m - np.arange(m)) * p[order]
    adjusted[order] = np.minimum(1.0, np.maximum.accumulate(scaled))
    return adjusted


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


def claim_verdict(difference: float, ci_low: float, ci_high: float, p_corrected: float, n_a: int, n_b: int,
                  alpha: float = 0.05) -> str:
    """The verdict on a claim "A > B" from our runs.

    Rule (Δ = mean_A − mean_B, [lo, hi] its bootstrap CI, p̃ the Holm-corrected Welch p-value):

    - ``inconclusive (n<2)`` if either side has fewer than two seeds: nothing can be tested;
    - ``held`` if Δ > 0, p̃ < α and lo > 0: the advantage is significant after correcting for every other
      claim of its family, and the interval excludes no advantage;
    - ``not held`` if Δ <= 0 and hi <= 0: our estimate points the other way and the interval excludes any
      advantage of A (the claim is contradicted, not merely unconfirmed);
    - ``inconclusive`` otherwise: the sign agrees but the evidence is too weak, or the sign disagrees but the
      interval still admits an advantage, or a statistic is NaN.

    The two outcomes are deliberately asymmetric: the burden of proof is on the claim, so "held" needs the
    multiplicity-corrected test and the interval, while "not held" needs only that the data rule out the
    claimed direction; neither is declared on a point estimate alone.
    """
    if n_a < 2 or n_b < 2:
        return INCONCLUSIVE_SMALL_N
    if any(math.isnan(v) for v in (difference, ci_low, ci_high)):
        return INCONCLUSIVE
    if difference > 0 and not math.isnan(p_corrected) and p_corrected < alpha and ci_low > 0:
        return HELD
    if difference <= 0 and ci_high <= 0:
        return NOT_HELD
    return INCONCLUSIVE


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


def _quiet(function: Callable[..., _T], *args: object, **kwargs: object) -> _T:
    # scipy warns on near-identical samples ("catastrophic cancellation") and returns NaN or inf, which the
    # callers handle; the warning would only clutter the stage's log.
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        return function(*args, **kwargs)


COMPARISON_COLUMNS = (
    "family", "setting", "method", "other", "n_method", "n_other", "mean_method", "mean_other", "difference",
    "ci_low", "ci_high", "welch_t", "welch_df", "welch_p", "welch_p_holm", "mwu_u", "mwu_p", "mwu_p_holm",
    "cohens_d", "hedges_g", "prob_superiority", "verdict",
)


def compare_to_reference(scores: pd.DataFrame, config: StatisticsConfig | None = None) -> pd.DataFrame:
    """The reference method against every other method, per (family, setting) where both have runs.

    Columns (`COMPARISON_COLUMNS`): ``method`` is the reference, ``other`` the compared method;
    ``difference = mean_method − mean_other`` with ``[ci_low, ci_high]`` from a two-sample bootstrap (each
    method's seeds resampled on their own); Welch's t-test (``scipy.stats.ttest_ind(equal_var=False)``) and the
    two-sided Mann-Whitney U (``scipy.stats.mannwhitneyu``, U of the reference, exact or asymptotic as scipy
    chooses), each with Holm-corrected p-values over the hypothesis families of ``config.holm_by``; Cohen's d,
    Hedges' g and the probability of superiority ``U / (n_method n_other)``, the chance that a random run of
    the reference beats a random run of the other (ties ½; descriptive, so given even for one seed). The
    verdict is `claim_verdict` on Welch's corrected p. With fewer than 2 seeds on a side the tests are not run
    (NaN) and the verdict says so.
    """
    config = config or StatisticsConfig()
    frame = validate_run_scores(scores)
    if config.reference not in set(frame["method"]):
        raise ConfigError("statistics.reference", "the reference method has no runs", got=config.reference,
                          allowed=sort_methods(frame["method"]))
    cells = {key: group.sort_values("seed")["score"].to_numpy()
             for key, group in frame.groupby(["method", "family", "setting"], sort=True)}
    rows = []
    for family in sort_families(frame["family"]):
        for setting in sort_settings(frame["setting"]):
            a = cells.get((config.reference, family, setting))
            if a is None:
                continue
            for other in sort_methods(frame["method"]):
                b = cells.get((other, family, setting))
                if other == config.reference or b is None:
                    continue
                rows.append(_compare(a, b, family, setting, config.reference, other, config))
    result = pd.DataFrame(rows, columns=list(COMPARISON_COLUMNS[:-1]))
    for test in ("welch", "mwu"):
        result[f"{test}_p_holm"] = math.nan
        families = result.groupby(list(config.holm_by)).groups if config.holm_by else {(): result.index}
        for index in families.values():
            result.loc[index, f"{test}_p_holm"] = holm_correction(result.loc[index, f"{test}_p"].to_numpy())
    result["verdict"] = [
        claim_verdict(r.difference, r.ci_low, r.ci_high, r.welch_p_holm, r.n_method, r.n_other, config.alpha)
        for r in result.itertuples(index=False)
    ]
    return sort_frame(result.loc[:, list(COMPARISON_COLUMNS)])


def _compare(a: np.ndarray, b: np.ndarray, family: str, setting: str, method: str, other: str,
             config: StatisticsConfig) -> dict[str, object]:
    rng = _generator(config.seed, "difference", method, other, family, setting)
    low, high = _interval(config, [[a], [b]], difference_statistic, rng)
    testable = len(a) >= 2 and len(b) >= 2
    if testable:
        welch = _quiet(stats.ttest_ind, a, b, equal_var=False)
        mwu = _quiet(stats.mannwhitneyu, a, b, alternative="two-sided")
        welch_t, welch_df, welch_p = float(welch.statistic), float(welch.df), float(welch.pvalue)
        mwu_u, mwu_p = float(mwu.statistic), float(mwu.pvalue)
    else:
        welch_t = welch_df = welch_p = mwu_p = math.nan
        mwu_u = float(_superiority(a, b) * len(a) * len(b))
    return {
        "family": family, "setting": setting, "method": method, "other": other,
        "n_method": len(a), "n_other": len(b), "mean_method": float(a.mean()), "mean_other": float(b.mean()),
        "difference": float(a.mean() - b.mean()), "ci_low": low, "ci_high": high,
        "welch_t": welch_t, "welch_df": welch_df, "welch_p": welch_p, "mwu_u": mwu_u, "mwu_p": mwu_p,
        "welch_p_holm": math.nan, "mwu_p_holm": math.nan,
        "cohens_d": cohens_d(a, b), "hedges_g": hedges_g(a, b),
        "prob_superiority": float(_superiority(a, b)),
    }


NORMALISATION_COLUMNS = ("family", "kind", "offset", "scale")


def normalisation_references(scores: pd.DataFrame, normalisation: Normalisation) -> pd.DataFrame:
    """Per family the ``offset`` and ``scale`` of `Normalisation` (``normalised = (score − offset) / scale``).

    Raises:
        ConfigError: a given ``high`` is below the family's ``low``. (An *observed* high below a given low, when
        every run is worse than the random policy, is not an error: the scale is then ``low − high``.)
    """
    frame = validate_run_scores(scores)
    rows = []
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
        rows.append({"family": family, "kind": normalisation.kind, "offset": offset,
                     "scale": scale if scale > 0 else 1.0})
    return pd.DataFrame(rows, columns=list(NORMALISATION_COLUMNS))


def normalise_scores(scores: pd.DataFrame, normalisation: Normalisation) -> pd.DataFrame:
    """``scores`` plus ``normalised = (score − offset_f) / scale_f`` (`normalisation_references`)."""
    frame = validate_run_scores(scores)
    references = normalisation_references(frame, normalisation).set_index("family")
    offset = frame["family"].map(references["offset"])
    scale = frame["family"].map(references["scale"])
    return frame.assign(normalised=(frame["score"] - offset) / scale)


def _strata(frame: pd.DataFrame, method: str, setting: str, families: Sequence[str]) -> list[np.ndarray]:
    rows = frame[(frame["method"] == method) & (frame["setting"] == setting)]
    return [rows.loc[rows["family"] == f].sort_values("seed")["normalised"].to_numpy() for f in families]


IQM_COLUMNS = ("method", "setting", "n_families", "n_runs", "min_runs_per_family", "iqm", "ci_low", "ci_high")


def interquartile_means(scores: pd.DataFrame, config: StatisticsConfig | None = None) -> pd.DataFrame:
    """Per (method, setting): the IQM of normalised scores over all of the method's runs x families
    (`interquartile_mean`), with a stratified bootstrap CI (families are the strata). The CI is NaN if some
    family has a single run. ``n_families`` says over which families; compare methods with equal counts."""
    config = config or StatisticsConfig()
    frame = normalise_scores(scores, config.normalisation)
    rows = []
    for setting in sort_settings(frame["setting"]):
        for method in sort_methods(frame["method"]):
            present = frame[(frame["method"] == method) & (frame["setting"] == setting)]
            if present.empty:
                continue
            families = sort_families(present["family"])
            strata = _strata(frame, method, setting, families)
            rng = _generator(config.seed, "iqm", method, setting)
            low, high = _interval(config, [strata], _iqm_statistic, rng)
            rows.append({"method": method, "setting": setting, "n_families": len(families),
                         "n_runs": int(sum(len(s) for s in strata)),
                         "min_runs_per_family": int(min(len(s) for s in strata)),
                         "iqm": interquartile_mean(strata), "ci_low": low, "ci_high": high})
    return sort_frame(pd.DataFrame(rows, columns=list(IQM_COLUMNS)))


IMPROVEMENT_COLUMNS = ("setting", "method", "other", "n_families", "min_runs_per_family", "probability",
                       "ci_low", "ci_high")


def probabilities_of_improvement(scores: pd.DataFrame, config: StatisticsConfig | None = None) -> pd.DataFrame:
    """Per (setting, other method): P(reference > other) over the families both have runs on
    (`probability_of_improvement`), with a stratified bootstrap CI that resamples each method's runs within
    each family independently (as rliable does for a pair). The CI is NaN if some stratum has a single run.
    The statistic is rank-based and computed within a family, so normalisation does not change it."""
    config = config or StatisticsConfig()
    frame = normalise_scores(scores, config.normalisation)
    rows = []
    for setting in sort_settings(frame["setting"]):
        in_setting = frame[frame["setting"] == setting]
        reference_families = set(in_setting.loc[in_setting["method"] == config.reference, "family"])
        if not reference_families:
            continue
        for other in sort_methods(in_setting["method"]):
            if other == config.reference:
                continue
            other_families = set(in_setting.loc[in_setting["method"] == other, "family"])
            families = sort_families(reference_families & other_families)
            if not families:
                continue
            x = _strata(frame, config.reference, setting, families)
            y = _strata(frame, other, setting, families)
            rng = _generator(config.seed, "improvement", config.reference, other, setting)
            low, high = _interval(config, [x, y], _improvement_statistic, rng)
            rows.append({"setting": setting, "method": config.reference, "other": other,
                         "n_families": len(families), "min_runs_per_family": int(min(len(s) for s in x + y)),
                         "probability": probability_of_improvement(x, y), "ci_low": low, "ci_high": high})
    return sort_frame(pd.DataFrame(rows, columns=list(IMPROVEMENT_COLUMNS)))


@dataclass(frozen=True)
class StatisticsResult:
    """Every statistics output of one set of run scores (frames as returned by the functions named)."""

    config: StatisticsConfig
    seeds: pd.DataFrame
    """`seed_summary`."""
    comparisons: pd.DataFrame
    """`compare_to_reference`."""
    normalisation: pd.DataFrame
    """`normalisation_references`."""
    iqm: pd.DataFrame
    """`interquartile_means`."""
    improvement: pd.DataFrame
    """`probabilities_of_improvement`."""


def compute_statistics(scores: pd.DataFrame, config: StatisticsConfig | None = None) -> StatisticsResult:
    """All four outputs (and the normalisation used) for a run-scores frame."""
    config = config or StatisticsConfig()
    frame = validate_run_scores(scores)
    return StatisticsResult(
        config=config,
        seeds=seed_summary(frame, config),
        comparisons=compare_to_reference(frame, config),
        normalisation=normalisation_references(frame, config.normalisation),
        iqm=interquartile_means(frame, config),
        improvement=probabilities_of_improvement(frame, config),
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


def statistics_markdown(result: StatisticsResult, labels: Mapping[str, str] | None = None) -> str:
    """``stats.md``: the settings used, then the four outputs as Markdown tables, with the rules under them."""
    config = result.config
    level = f"{100 * config.confidence:g} %"
    reference = method_label(config.reference, labels)
    holm_scope = ("every (" + ", ".join(config.holm_by) + ")") if config.holm_by else "all comparisons together"
    lines = [
        "# Statistics", "",
        (f"Percentile bootstrap with {config.bootstrap_reps} repetitions, root seed {config.seed}; {level} "
         f"intervals; Holm correction at α = {config.alpha:g} within {holm_scope}. Runs with fewer than two "
         "seeds get no tests, no intervals and the verdict \"inconclusive (n<2)\"."), "",
        "## Mean over seeds", "",
    ]
    lines += _markdown_table(
        ["Family", "Setting", "Method", "n", "Mean", "Std", f"{level} CI"],
        [[family_short_name(r.family), _setting(r.setting), method_label(r.method, labels), str(r.n),
          _num(r.mean), _num(r.std), _ci(r.ci_low, r.ci_high)] for r in result.seeds.itertuples(index=False)])
    lines += ["", f"## {reference} against each other method", ""]
    lines += _markdown_table(
        ["Family", "Setting", "Other", "n", "Δ mean", f"{level} CI", "Welch p (Holm)", "MWU p (Holm)",
         "Hedges' g", f"P({reference} > other)", "Verdict"],
        [[family_short_name(r.family), _setting(r.setting), method_label(r.other, labels),
          f"{r.n_method} vs {r.n_other}", _num(r.difference), _ci(r.ci_low, r.ci_high), f"{_p(r.welch_p)} ({_p(r.welch_p_holm)})",
          f"{_p(r.mwu_p)} ({_p(r.mwu_p_holm)})", _num(r.hedges_g), _num(r.prob_superiority), r.verdict]
         for r in result.comparisons.itertuples(index=False)])
    lines += ["", "Verdict on \"" + reference + " > other\": held if Δ > 0, Holm-corrected Welch p < "
              f"{config.alpha:g} and the CI lies above 0; not held if Δ <= 0 and the CI lies at or below 0; "
              "inconclusive otherwise.", "",
              "## Across families", "",
              f"Normalisation: {config.normalisation.describe()}; normalised = (score − offset) / scale.", ""]
    lines += _markdown_table(
        ["Family", "Offset", "Scale"],
        [[family_short_name(r.family), _num(r.offset), _num(r.scale)]
         for r in result.normalisation.itertuples(index=False)])
    lines += ["", ("Interquartile mean (rliable): trim_mean(normalised scores of all runs x families, 0.25), "
                   "stratified bootstrap over runs within each family."), ""]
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


def statistics_files(result: StatisticsResult, labels: Mapping[str, str] | None = None) -> dict[str, str]:
    """File name -> text for every file of `STATISTICS_FILES`."""
    texts = {
        "stats.md": statistics_markdown(result, labels),
        "stats_seeds.csv": frame_csv(result.seeds),
        "stats_comparisons.csv": frame_csv(result.comparisons),
        "stats_normalisation.csv": frame_csv(result.normalisation),
        "stats_iqm.csv": frame_csv(result.iqm),
        "stats_improvement.csv": frame_csv(result.improvement),
    }
    return {name: texts[name] for name in STATISTICS_FILES}


def write_statistics(result: StatisticsResult, directory: str | os.PathLike[str],
                     labels: Mapping[str, str] | None = None) -> list[Path]:
    """Write `STATISTICS_FILES` into ``directory`` atomically; return the paths in that order."""
    paths = []
    for name, text in statistics_files(result, labels).items():
        path = Path(directory) / name
        atomic_write_text(path, text)
        paths.append(path)
    return paths
