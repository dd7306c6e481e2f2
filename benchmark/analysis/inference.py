"""How task inference stands, link by link, per family: ``inference.csv`` read with what each factor is worth.

The rows (one per family x grid entry x seed) come from `benchmark.pipeline.inference.measure_run`. Here they
gain what needs the whole table (`relative_columns`), in the unit of the family's references' pooled seed std of
the run score (``noise``):

- ``gain``: the run's score over the mean task-blind score of the family;
- ``usage_deranged`` / ``usage_mean``: the score lost when the policy gets another task's code or the mean code;
- ``decodability_<probe>``: the run's test R² per factor, each weighted by what knowing that factor is worth to
  the oracle (`factor_weights`: the oracle's loss when that one entry of its code is centred), over the oracle's
  own weighted R² of the same seed and probe. An R² below 0 counts as 0 (a read-out worse than the mean carries
  nothing, and one such factor must not outweigh the rest). An equal mean over factors would let two factors that
  pay nothing outvote the one that pays (the velocity of halfcheetah-vel, docs/protocol.md "Task inference").

`family_links` then judges each link per family from the mean over the learning methods (never one method's
rank), seed by seed, with a `CONFIDENCE` t-interval over seeds (the methods of a seed share its data and
evaluation draws): a link **holds** where the interval lies above its bar, **breaks** where it lies below, and is
**unresolved at these sizes** otherwise. The bars: decodability `CARRIES_TASK` of the oracle's, usage
`USES_CODE` of the oracle's own usage, gain `NOISE_MULTIPLE` x the noise. Every link is judged: none stops the
others. Where usage and gain hold and decodability does not, the probe misses what the policy uses. Where the
oracle does not pay (no testable cell, or no factor whose loss is clearly above 0) there are no weights and no
decodability verdict. Names of the references are passed in: this layer never imports the registry.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from benchmark.analysis.readout import PROBES
from benchmark.analysis.signal import NOISE_MULTIPLE
from benchmark.analysis.testability import family_testability, testable_settings
from benchmark.analysis.verdicts import pooled_seed_std

ID_COLUMNS = ("family", "method", "seed")
SCORE_COLUMNS = ("score_own", "score_deranged", "score_mean")
CARRIES_TASK = 0.5
"""A code carries the task when its weighted test decodability reaches this fraction of the oracle's."""
USES_CODE = 0.5
"""A policy uses its code when a deranged code costs it this fraction of what it costs the oracle's policy."""
CONFIDENCE = 0.90
"""The two-sided level of the seed intervals: each end is a one-sided 95 % bound."""
LINKS = ("decodability", "usage", "gain")


def factor_names(frame: pd.DataFrame, family: str) -> list[str]:
    """The family's factors, as the inference stage wrote them (``score_centred_<factor>`` columns that hold a
    value for the family's oracle, in file order)."""
    rows = frame[frame["family"] == family]
    names = [c.removeprefix("r2_ridge_test_") for c in frame.columns
             if c.startswith("r2_ridge_test_") and not c.endswith(("_lo", "_hi"))]
    return [n for n in names if rows[f"r2_ridge_test_{n}"].notna().any()]


def references_noise(frame: pd.DataFrame, family: str, task_blind: str, oracle: str) -> float:
    """The two references' pooled seed std of the run score on ``family`` (NaN without 2 seeds of each)."""
    rows = frame[frame["family"] == family]
    return pooled_seed_std(*(rows.loc[rows["method"] == m, "score_own"] for m in (task_blind, oracle)))


def seed_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """(mean, low, high): the `CONFIDENCE` t-interval of the mean of ``values`` (NaN ends with fewer than 2)."""
    from scipy import stats

    x = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    if len(x) == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if len(x) < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, len(x) - 1)) * float(x.std(ddof=1)) / math.sqrt(len(x))
    return mean, mean - half, mean + half


def factor_weights(frame: pd.DataFrame, family: str, noise: float, oracle: str = "oracle"
                   ) -> dict[str, tuple[float, float, float]]:
    """Per factor, what the oracle loses when that entry of its code is centred (``score_own −
    score_centred_<factor>``), in ``noise``: (mean over its seeds, `seed_interval`'s ends)."""
    rows = frame[(frame["family"] == family) & (frame["method"] == oracle)]
    return {name: seed_interval(((rows["score_own"] - rows[f"score_centred_{name}"]) / noise).tolist())
            for name in factor_names(frame, family)}


def weighted_r2(rows: pd.DataFrame, probe: str, weights: Mapping[str, float]) -> pd.Series:
    """Per row, Σ_f w_f · max(R²_f, 0) / Σ_f w_f of the test read-out (NaN without positive weight)."""
    total = sum(max(w, 0.0) for w in weights.values())
    if not total > 0:
        return pd.Series(math.nan, index=rows.index)
    return sum(max(w, 0.0) * rows[f"r2_{probe}_test_{name}"].clip(lower=0.0)
               for name, w in weights.items()) / total


def relative_columns(frame: pd.DataFrame, task_blind: str = "task-blind", oracle: str = "oracle") -> pd.DataFrame:
    """``frame`` plus ``noise``, ``gain``, ``usage_deranged``, ``usage_mean`` and ``decodability_<probe>``
    (module docstring)."""
    out = frame.copy()
    noise = {f: references_noise(frame, f, task_blind, oracle) for f in frame["family"].unique()}
    blind = frame[frame["method"] == task_blind].groupby("family")["score_own"].mean()
    out["noise"] = out["family"].map(noise)
    with np.errstate(divide="ignore", invalid="ignore"):
        out["gain"] = (out["score_own"] - out["family"].map(blind)) / out["noise"]
        out["usage_deranged"] = (out["score_own"] - out["score_deranged"]) / out["noise"]
        out["usage_mean"] = (out["score_own"] - out["score_mean"]) / out["noise"]
    for probe in PROBES:
        out[f"decodability_{probe}"] = math.nan
    for family in frame["family"].unique():
        mine = out["family"] == family
        weights = {name: mean for name, (mean, _, _) in factor_weights(frame, family, noise[family], oracle).items()}
        for probe in PROBES:
            weighted = weighted_r2(out[mine], probe, weights)
            own = weighted[out.loc[mine, "method"] == oracle]
            by_seed = dict(zip(out.loc[own.index, "seed"], own, strict=True))
            reference = out.loc[mine, "seed"].map(by_seed)
            out.loc[mine, f"decodability_{probe}"] = weighted / reference.where(reference > 0)
    return out


def method_means(frame: pd.DataFrame) -> pd.DataFrame:
    """Per family and method, the mean over seeds of every measured and relative column."""
    numeric = [c for c in frame.columns if c not in ID_COLUMNS and pd.api.types.is_numeric_dtype(frame[c])]
    return frame.groupby(["family", "method"], sort=False)[numeric].mean().reset_index()


@dataclass(frozen=True)
class Link:
    """One link of one family: the learners' mean with its seed interval, its bar, and the verdict."""

    mean: float
    low: float
    high: float
    bar: float
    verdict: str
    """``holds``, ``breaks``, ``unresolved`` (at these sizes) or ``not judged`` (``why`` says why)."""
    why: str = ""


def judge(values: Sequence[float], bar: float) -> Link:
    mean, low, high = seed_interval(values)
    if not np.isfinite(low):
        return Link(mean, low, high, bar, "unresolved", "fewer than 2 seeds")
    verdict = "holds" if low >= bar else "breaks" if high < bar else "unresolved"
    return Link(mean, low, high, bar, verdict)


@dataclass(frozen=True)
class FamilyLinks:
    """Everything the family's sentence says (`family_links`)."""

    family: str
    testable: bool
    cells: str
    weights: dict[str, tuple[float, float, float]]
    probe: str
    links: dict[str, Link]
    oracle_usage: tuple[float, float, float]
    probe_misses: bool


def family_links(frame: pd.DataFrame, family: str, learners: Sequence[str], testability: pd.DataFrame,
                 task_blind: str = "task-blind", oracle: str = "oracle") -> FamilyLinks | None:
    """The three links of ``family`` from the mean over ``learners`` per seed (module docstring); None where a
    reference did not run."""
    relative = relative_columns(frame[frame["family"] == family], task_blind, oracle)
    if not {task_blind, oracle} <= set(relative["method"]):
        return None
    noise = float(relative["noise"].iloc[0])
    learned = relative[relative["method"].isin(learners)]
    per_seed = learned.groupby("seed").mean(numeric_only=True)
    own = relative[relative["method"] == oracle].set_index("seed")
    oracle_usage = seed_interval(own["usage_deranged"].tolist())
    weights = factor_weights(frame, family, noise, oracle)
    testable = bool(testable_settings(testability, family))
    pays = testable and any(np.isfinite(low) and low > 0 for _, low, _ in weights.values())
    probe = max(PROBES, key=lambda p: float(np.nan_to_num(per_seed[f"decodability_{p}"].mean(), nan=-np.inf)))
    if pays:
        decodability = judge(per_seed[f"decodability_{probe}"].tolist(), CARRIES_TASK)
    else:
        decodability = Link(*seed_interval(per_seed[f"decodability_{probe}"].tolist()), CARRIES_TASK, "not judged",
                            "no cell can test a claim" if not testable else "no factor clearly pays the oracle")
    if np.isfinite(oracle_usage[1]) and oracle_usage[1] > 0:
        usage = judge((per_seed["usage_deranged"] / oracle_usage[0]).tolist(), USES_CODE)
    else:
        usage = Link(*seed_interval((per_seed["usage_deranged"] / oracle_usage[0]).tolist()), USES_CODE,
                     "not judged", "the oracle's own usage is not clearly above 0")
    gain = judge(per_seed["gain"].tolist(), NOISE_MULTIPLE)
    links = {"decodability": decodability, "usage": usage, "gain": gain}
    misses = usage.verdict == "holds" and gain.verdict == "holds" and decodability.verdict in ("breaks", "unresolved")
    return FamilyLinks(family, testable, family_testability(testability, family), weights, probe, links,
                       oracle_usage, misses)


def _span(link: Link, digits: int) -> str:
    if not np.isfinite(link.mean):
        return "n/a"
    if not np.isfinite(link.low):
        return f"{link.mean:.{digits}f}"
    return f"{link.mean:.{digits}f} [{link.low:.{digits}f}, {link.high:.{digits}f}]"


def _link_words(name: str, link: Link, detail: str) -> str:
    verdict = {"holds": "holds", "breaks": "breaks", "unresolved": "unresolved at these sizes",
               "not judged": f"not judged ({link.why})"}[link.verdict]
    return f"{name} {verdict}: {detail}"


def link_sentence(links: FamilyLinks, name: str) -> str:
    """The family's sentence: every link's verdict, with its numbers and interval (module docstring)."""
    if not links.testable:
        return f"{name}: {links.cells}, so no method can show task inference here."
    worth = ", ".join(f"{factor} {mean:.1f} [{low:.1f}, {high:.1f}]" if np.isfinite(low) else f"{factor} {mean:.1f}"
                      for factor, (mean, low, high) in links.weights.items())
    d, u, g = (links.links[k] for k in LINKS)
    parts = [
        _link_words("decodability", d, f"the methods' weighted test R² is {_span(d, 2)} of the oracle's "
                                       f"({links.probe} probe; bar {d.bar:g})"),
        _link_words("usage", u, f"a deranged code costs the methods {_span(u, 2)} of what it costs the oracle "
                                f"(whose own cost is {links.oracle_usage[0]:.1f} seed std; bar {u.bar:g})"),
        _link_words("gain", g, f"{_span(g, 1)} seed std over task-blind (bar {g.bar:g})"),
    ]
    verdicts = [links.links[k].verdict for k in LINKS]
    if all(v == "holds" for v in verdicts):
        summary = "the chain holds"
    elif links.probe_misses:
        summary = "the policies use the code and it pays, so the probe misses what the policy uses"
    else:
        broken = [k for k in LINKS if links.links[k].verdict == "breaks"]
        open_ = [k for k in LINKS if links.links[k].verdict in ("unresolved", "not judged")]
        summary = "; ".join(filter(None, [f"{' and '.join(broken)} {'breaks' if len(broken) == 1 else 'break'}"
                                          if broken else "", f"{' and '.join(open_)} open" if open_ else ""]))
    return (f"{name}: {summary}; {links.cells}. What each factor is worth to the oracle (its loss with that entry "
            f"centred, seed std, 90 % interval): {worth}. " + "; ".join(parts).capitalize()[:1] + "; ".join(parts)[1:]
            + ".")


def break_points(frame: pd.DataFrame, learners: Sequence[str], testability: pd.DataFrame,
                 short_names: Mapping[str, str] | None = None, task_blind: str = "task-blind",
                 oracle: str = "oracle") -> list[str]:
    """One sentence per family of ``inference.csv``'s rows (`link_sentence`). ``testability`` is
    ``stats_testability.csv``: a family none of whose test settings' cells can test a claim is said to be so."""
    lines = []
    for family in frame["family"].unique():
        name = (short_names or {}).get(family, family)
        links = family_links(frame, family, learners, testability, task_blind, oracle)
        if links is None:
            lines.append(f"{name}: the reference policies did not run, so no link can be judged.")
        else:
            lines.append(link_sentence(links, name))
    return lines
