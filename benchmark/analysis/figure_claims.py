"""The paper's qualitative claims (Figs. 2, 3, 6), each turned into a number measured on our runs.

The paper argues these with pictures; here each becomes a per-seed quantity and a one-sided claim with the
same verdict rule as the tables (`benchmark.analysis.statistics.claim_verdict`: Welch's test and a percentile
bootstrap CI over seeds; each claim is a single hypothesis, so no Holm correction):

- Fig. 2(a-b) "CATAL separates mass and friction; CORRO does not": DCI disentanglement of the codes of the
  halfcheetah ``probe-mass-friction`` set (only mass and friction vary), CATAL > CORRO.
- Fig. 2(c-d) "CORRO captures the target velocity but not the mass": CORRO's DCI informativeness (test R²)
  on ``probe-velocity-only`` > on ``probe-mass-only``.
- Fig. 3 "CATAL's advantage over CORRO grows with the number of varying factors": per seed, the slope of
  (CATAL − CORRO) mean return over 1, 2, 3 varying factors (``probe-velocity-only``, ``-velocity-mass``,
  ``-velocity-mass-friction``) > 0.
- Fig. 6 "CATAL's codes form separated clusters for mass 0.5x / 1.0x / 1.5x": per family and seed, the
  silhouette score of CATAL's ``probe-mass-scale`` codes labelled by mass > 0 (0: no cluster structure).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as scipy_stats
from sklearn.metrics import silhouette_score

from benchmark.analysis.disentanglement import DisentanglementConfig, RunCodes, score_codes
from benchmark.analysis.statistics import (
    bootstrap_interval,
    bootstrap_mean_ci,
    claim_verdict,
    difference_statistic,
)
from benchmark.analysis.tables import family_short_name

HALFCHEETAH = "halfcheetah-vel"
FACTOR_COUNT_SETS = ("probe-velocity-only", "probe-velocity-mass", "probe-velocity-mass-friction")
BOOTSTRAP_REPS = 10_000


@dataclass(frozen=True)
class Claim:
    figure: str
    claim: str
    measure: str
    values_a: tuple[float, ...]
    values_b: tuple[float, ...] | None
    """None for a claim against a fixed 0 (one-sample)."""

    def verdict(self, seed: int) -> dict[str, object]:
        a = np.array([v for v in self.values_a if math.isfinite(v)])
        rng = np.random.default_rng(seed)
        if self.values_b is None:
            b = np.zeros(0)
            difference = float(a.mean()) if len(a) else math.nan
            low, high = bootstrap_mean_ci(a, BOOTSTRAP_REPS, 0.95, rng) if len(a) >= 2 else (math.nan, math.nan)
            p = float(scipy_stats.ttest_1samp(a, 0.0, alternative="greater").pvalue) if len(a) >= 2 else math.nan
            n_b = len(a)
        else:
            b = np.array([v for v in self.values_b if math.isfinite(v)])
            difference = float(a.mean() - b.mean()) if len(a) and len(b) else math.nan
            low, high = (bootstrap_interval([[a], [b]], difference_statistic, BOOTSTRAP_REPS, 0.95, rng)
                         if min(len(a), len(b)) >= 2 else (math.nan, math.nan))
            p = (float(scipy_stats.ttest_ind(a, b, equal_var=False, alternative="greater").pvalue)
                 if min(len(a), len(b)) >= 2 else math.nan)
            n_b = len(b)
        return {"figure": self.figure, "claim": self.claim, "measure": self.measure, "difference": difference,
                "ci_low": low, "ci_high": high, "p": p, "n": f"{len(a)} vs {n_b}" if self.values_b is not None
                else str(len(a)), "verdict": claim_verdict(difference, low, high, p, len(a), n_b)}


def _runs(codes: Sequence[RunCodes], method: str, family: str) -> list[RunCodes]:
    return sorted((r for r in codes if r.method == method and r.family == family), key=lambda r: r.seed)


def _dci_score(run: RunCodes, set_name: str, score: str) -> float:
    rows = run.select([set_name])
    if len(rows.z) < 2:
        return math.nan
    return float(score_codes(rows.codes(), rows.factors, rows.task_id, DisentanglementConfig())[score])


def _silhouette(run: RunCodes, set_name: str, factor: str) -> float:
    rows = run.select([set_name])
    labels = rows.factor(factor)
    _, counts = np.unique(labels, return_counts=True)
    if len(counts) < 2 or counts.min() < 2:  # silhouette needs >= 2 clusters with >= 2 points each
        return math.nan
    return float(silhouette_score(rows.codes(), labels))


def _slope(episodes: pd.DataFrame, seed: int) -> float:
    frame = episodes[(episodes["family"] == HALFCHEETAH) & (episodes["seed"] == seed)]
    gaps = []
    for set_name in FACTOR_COUNT_SETS:
        means = frame[frame["setting"] == set_name].groupby("method")["return"].mean()
        if not {"catal", "corro"} <= set(means.index):
            return math.nan
        gaps.append(means["catal"] - means["corro"])
    return float(np.polyfit(np.arange(1, len(gaps) + 1), gaps, 1)[0])


def figure_claims(codes: Sequence[RunCodes], episodes: pd.DataFrame, families: Sequence[str]) -> list[Claim]:
    """Every qualitative claim, with its per-seed measurements (NaN where a run lacks the needed codes)."""
    catal, corro = _runs(codes, "catal", HALFCHEETAH), _runs(codes, "corro", HALFCHEETAH)
    claims = [
        Claim("Fig. 2a-b", "CATAL separates mass and friction; CORRO does not",
              "DCI-D on halfcheetah probe-mass-friction, CATAL vs CORRO",
              tuple(_dci_score(r, "probe-mass-friction", "dci_disentanglement") for r in catal),
              tuple(_dci_score(r, "probe-mass-friction", "dci_disentanglement") for r in corro)),
        Claim("Fig. 2c-d", "CORRO captures the target velocity but not the mass",
              "CORRO's DCI informativeness (R²): probe-velocity-only vs probe-mass-only",
              tuple(_dci_score(r, "probe-velocity-only", "dci_informativeness") for r in corro),
              tuple(_dci_score(r, "probe-mass-only", "dci_informativeness") for r in corro)),
        Claim("Fig. 3", "CATAL's advantage over CORRO grows with the number of varying factors",
              "slope of (CATAL − CORRO) return over 1-3 varying factors, per seed, > 0",
              tuple(_slope(episodes, s) for s in sorted(episodes["seed"].unique())), None),
    ]
    for family in families:
        claims.append(Claim(
            "Fig. 6", f"CATAL's codes cluster by mass (0.5x / 1.0x / 1.5x) on {family_short_name(family)}",
            "silhouette of CATAL's probe-mass-scale codes labelled by mass, > 0",
            tuple(_silhouette(r, "probe-mass-scale", "mass") for r in _runs(codes, "catal", family)), None))
    return claims


def claims_table(claims: Sequence[Claim], seed: int) -> pd.DataFrame:
    return pd.DataFrame([c.verdict(seed) for c in claims])
