"""The building blocks of the statistics: percentile bootstrap intervals (plain and stratified), rliable's IQM
and probability of improvement, and the effect sizes (Cohen's d, Hedges' g, the probability of superiority).

rliable's definitions (Agarwal et al., "Deep RL at the Edge of the Statistical Precipice", 2021), re-implemented
on numpy/scipy because rliable does not import with pandas 3 (and ignores its ``random_state``); the tests
cross-check them against scipy where scipy has the same statistic. Each statistic works on ``(reps, n)``
arrays, so the point estimate and the bootstrap replicates are one computation. Every interval draws from its
own generator (`_generator`), seeded from the configured seed and the names of what it resamples.

These know nothing of claims, cells or families: `benchmark.analysis.statistics` (per seed),
`benchmark.analysis.comparisons` (per cell) and `benchmark.analysis.across_families` (the aggregates) apply them.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Sequence

import numpy as np
from scipy import special, stats

from benchmark.analysis.statistics_config import StatisticsConfig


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
