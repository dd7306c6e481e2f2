"""The rule every figure's bars and bands follow across seeds, and the check of the tidy frames they read.

A run's score at a step is the mean over tasks of each task's mean over episodes (`SCORE_RULE` of
`benchmark.analysis.tables`). Across seeds: the mean and a 95 % Student-t interval,
``mean ± t_{0.975, n−1} s/√n`` (`mean_ci`); with one seed there is no interval (no band, no error bar), never a
zero-width one. The t interval needs no random draws and does not pretend to more certainty than 3-5 seeds
give; stats.md's percentile-bootstrap CIs of the same means are narrower at such n, so the two need not
coincide.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats

from benchmark.common.errors import ConfigError

CONFIDENCE = 0.95
CI_RULE = ("mean over seeds with a 95 % Student-t interval (mean ± t_{0.975, n−1} · s / √n); "
           "no interval with one seed")


def mean_ci(values: Sequence[float], confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """(mean, low, high): the Student-t interval of the mean (`CI_RULE`); low = high = NaN for n < 2."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if x.size < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return mean, mean - half, mean + half


def _require(frame: pd.DataFrame, columns: Sequence[str], what: str) -> pd.DataFrame:
    if "setting" in columns and "setting" not in frame.columns and "set" in frame.columns:
        frame = frame.rename(columns={"set": "setting"})
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ConfigError(f"{what}: columns", f"missing column '{missing[0]}'", allowed=columns)
    return frame
