"""The variance study, part 2: where a claim's noise comes from, and what a core-minute buys against it.

Reads the episodes of `benchmark.studies.variance` (one row per evaluated episode). A claim is a paired difference
of two methods' scores in one cell (family x test set): Table 1's (CATAL against each baseline) and the
references' (oracle against task-blind). For each cell and contrast the variance of that difference splits into
(`components`), each estimated at the profile's sizes (``m`` test tasks per set, ``E`` episodes per task):

- ``evaluation``: the same checkpoint on the same tasks with other evaluation seeds (`EVAL_DRAWS`): the variance
  across draws within a run, pooled over runs. It scales as 1 / (m E);
- ``seed``: across training seeds on the same data, of the run's mean over its evaluation draws, less the
  evaluation part that mean still holds. Only this and the evaluation part are in the seed spread a paired test
  sees;
- ``tasks``: which tasks form the set, from the fresh tasks (8 per set) scored by every run: the task main effect
  of a task x run two-way layout, (MS_task − MS_residual) / runs, for a set of m tasks divided by m. Every seed of
  a root seed shares its tasks, so more seeds do not average it;
- ``data`` and ``bootstrap``: the difference between a data version's and the original's mean over the seeds they
  share (the re-collection's; the bootstrap's), less its seed noise (its own spread over those seeds), halved:
  the variance a new draw of the data adds, and what a bootstrap of the trajectories would stand in for it.
  Shared by every seed of a root seed too, unless each seed carries its own draw.

Components are pooled over contrasts and sets (the mean over all contrasts is the method-independent figure the
allocation may use) and reported per family with an approximate 95 % interval: the chi-square interval of the
leading mean square at the degrees of freedom of one cell (contrasts and sets share runs, so pooling narrows the
estimate but not, here, the interval), minus the point estimate of what it subtracts; components estimated below
0 are printed as measured and read as 0. Two more rows compare the seed spread of the last evaluation with that of
the mean of the last `LAST_K` learning-curve evaluations (the same draws at every checkpoint): the scoring rule.

`allocate` then searches seeds, tasks per set, episodes and a bootstrap per seed for the least of an objective
(`OBJECTIVES`: a claim's whole variance, or the difference its paired test detects) within a budget, each candidate
priced by a cost function (the variance report passes the pipeline's own cost model).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

EVAL_DRAWS = ("final", "redraw-1", "redraw-2")
LAST_K = 3
CONTRASTS = (("catal", "pearl"), ("catal", "focal"), ("catal", "corro"), ("catal", "csro"), ("oracle", "task-blind"))
"""(a, b): the difference a − b. Table 1's claims and the references' gap."""
COMPONENT_COLUMNS = ("family", "component", "variance", "low", "high", "df", "scales_with")


def _chi2_interval(estimate: float, df: float, subtract: float = 0.0) -> tuple[float, float]:
    """The 95 % interval of a variance read as a mean square of ``df`` degrees of freedom, less ``subtract``."""
    from scipy import stats

    square = estimate + subtract
    if not (np.isfinite(square) and square > 0 and df > 0):
        return math.nan, math.nan
    return (square * df / float(stats.chi2.ppf(0.975, df)) - subtract,
            square * df / float(stats.chi2.ppf(0.025, df)) - subtract)


def run_scores(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per run, set and evaluation: the mean episode return (the profile's score of that set)."""
    return episodes.groupby(["family", "version", "method", "seed", "set", "evaluation"], sort=False)["return"] \
        .mean().rename("score").reset_index()


def _paired(wide: pd.DataFrame, contrasts: Sequence[tuple[str, str]]) -> pd.DataFrame:
    """``wide``'s method columns turned into ``difference`` rows, one block per contrast whose two methods ran."""
    frames = [(wide[a] - wide[b]).dropna().rename("difference").reset_index().assign(contrast=f"{a} - {b}")
              for a, b in contrasts if a in wide.columns and b in wide.columns]
    return pd.concat(frames, ignore_index=True) if frames else \
        pd.DataFrame(columns=[*wide.index.names, "difference", "contrast"])


def contrast_table(scores: pd.DataFrame, contrasts: Sequence[tuple[str, str]] = CONTRASTS) -> pd.DataFrame:
    """``scores``' rows turned into paired differences: one row per contrast, family, version, seed, set and
    evaluation, where both methods ran (methods of a seed share its evaluation draws)."""
    key = ["family", "version", "seed", "set", "evaluation"]
    return _paired(scores.pivot_table(index=key, columns="method", values="score", aggfunc="first"), contrasts)


def _fresh_differences(episodes: pd.DataFrame, contrasts: Sequence[tuple[str, str]]) -> pd.DataFrame:
    """Per run and fresh task, the contrasts' paired differences of the task's mean return."""
    fresh = episodes[episodes["evaluation"] == "fresh"]
    per_task = fresh.groupby(["family", "version", "method", "seed", "set", "task_id"])["return"].mean()
    return _paired(per_task.unstack("method"), contrasts)


@dataclass(frozen=True)
class CellComponents:
    """One (family, set, contrast) cell's estimates (variances of the paired difference at the study's sizes)."""

    evaluation: float
    evaluation_df: int
    seed: float
    seed_df: int
    tasks_per_task: float
    tasks_df: int
    data_gross: float
    data_noise: float
    bootstrap_gross: float
    bootstrap_noise: float
    last: float
    last_k: float


def cell_components(diffs: pd.DataFrame, fresh: pd.DataFrame, curve: pd.DataFrame) -> CellComponents:
    """The estimates of one cell (module docstring) from its paired differences: ``diffs`` (version, seed,
    evaluation, difference), ``fresh`` (version, seed, task_id, difference) and ``curve`` (version, seed, step,
    difference)."""
    draws = diffs[diffs["evaluation"].isin(EVAL_DRAWS)]
    by_run = draws.groupby(["version", "seed"])["difference"]
    evaluation = float(by_run.var(ddof=1).mean())
    evaluation_df = int((by_run.count() - 1).sum())
    run_mean = by_run.mean()
    n_draws = float(by_run.count().mean())
    original = run_mean.loc["original"]
    seed_spread = float(original.var(ddof=1))
    seed = seed_spread - evaluation / n_draws
    versions = {}
    for version in ("recollected", "bootstrap"):
        if version in run_mean.index.get_level_values(0):
            other = run_mean.loc[version]
            shared = other.index.intersection(original.index)
            gap = (other.loc[shared] - original.loc[shared]).to_numpy()
            # (squared mean gap, its noise part): their difference, halved, is the draw's variance.
            versions[version] = ((gap.mean() ** 2 / 2.0, gap.var(ddof=1) / len(gap) / 2.0)
                                 if len(gap) >= 2 else (math.nan, math.nan))
    table = fresh.pivot_table(index="task_id", columns=["version", "seed"], values="difference").dropna(axis=1)
    n_tasks, n_runs = table.shape
    tasks_per_task = math.nan
    if n_tasks >= 2 and n_runs >= 2:  # a study stopped early may hold one run of a contrast
        task_means, run_means = table.mean(axis=1), table.mean(axis=0)
        grand = float(table.to_numpy().mean())
        ms_task = n_runs * float(((task_means - grand) ** 2).sum()) / (n_tasks - 1)
        residual = table.to_numpy() - task_means.to_numpy()[:, None] - run_means.to_numpy()[None, :] + grand
        tasks_per_task = (ms_task - float((residual ** 2).sum()) / ((n_tasks - 1) * (n_runs - 1))) / n_runs
    last = diffs[(diffs["evaluation"] == "final") & (diffs["version"] == "original")]["difference"].var(ddof=1)
    steps = sorted(curve["step"].unique())[-LAST_K:]
    last_k = curve[curve["step"].isin(steps) & (curve["version"] == "original")].groupby("seed")["difference"] \
        .mean().var(ddof=1)
    return CellComponents(evaluation, evaluation_df, seed, len(original) - 1, tasks_per_task, n_tasks - 1, *versions.get("recollected", (math.nan, math.nan)),
                          *versions.get("bootstrap", (math.nan, math.nan)), float(last), float(last_k))


def components(episodes: pd.DataFrame, contrasts: Sequence[tuple[str, str]] = CONTRASTS
               ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(per family, `COMPONENT_COLUMNS` rows pooled over contrasts and sets; the cells' own estimates)."""
    scores = run_scores(episodes)
    diffs = contrast_table(scores, contrasts)
    fresh = _fresh_differences(episodes, contrasts)
    curve_scores = scores[scores["evaluation"].str.startswith("curve-")].copy()
    curve_scores["step"] = curve_scores["evaluation"].str.removeprefix("curve-").astype(int)
    curve_diffs = contrast_table(curve_scores.assign(evaluation=curve_scores["step"]), contrasts) \
        .rename(columns={"evaluation": "step"})
    cells = []
    for (family, set_name, contrast), mine in diffs.groupby(["family", "set", "contrast"], sort=False):
        own_fresh = fresh[(fresh["family"] == family) & (fresh["set"] == set_name) & (fresh["contrast"] == contrast)]
        own_curve = curve_diffs[(curve_diffs["family"] == family) & (curve_diffs["set"] == set_name)
                                & (curve_diffs["contrast"] == contrast)]
        cell = cell_components(mine, own_fresh, own_curve)
        cells.append({"family": family, "set": set_name, "contrast": contrast, **cell.__dict__})
    cell_frame = pd.DataFrame(cells)
    rows = []
    for family, mine in cell_frame.groupby("family", sort=False):
        first = mine.iloc[0]
        pooled = {name: float(mine[name].mean()) for name in
                  ("evaluation", "seed", "tasks_per_task", "data_gross", "data_noise", "bootstrap_gross",
                   "bootstrap_noise", "last", "last_k")}
        for version in ("data", "bootstrap"):
            pooled[version] = pooled[f"{version}_gross"] - pooled[f"{version}_noise"]
        seed_low, seed_high = _chi2_interval(pooled["seed"], int(first.seed_df),
                                             pooled["evaluation"] / len(EVAL_DRAWS))
        task_low, task_high = _chi2_interval(pooled["tasks_per_task"], int(first.tasks_df))
        entries = [
            ("evaluation", pooled["evaluation"], *_chi2_interval(pooled["evaluation"], int(first.evaluation_df)),
             int(first.evaluation_df), "1 / (tasks x episodes)"),
            ("seed", pooled["seed"], seed_low, seed_high, int(first.seed_df), "1 / seeds"),
            ("tasks", pooled["tasks_per_task"], task_low, task_high, int(first.tasks_df), "1 / tasks (per task)"),
            ("data", pooled["data"], *_chi2_interval(pooled["data"], 1, pooled["data_noise"]), 1,
             "fixed per root seed"),
            ("bootstrap", pooled["bootstrap"], *_chi2_interval(pooled["bootstrap"], 1, pooled["bootstrap_noise"]), 1,
             "fixed per root seed"),
            ("seed spread, last evaluation", pooled["last"], *_chi2_interval(pooled["last"], int(first.seed_df)),
             int(first.seed_df), "scoring rule"),
            (f"seed spread, mean of last {LAST_K}", pooled["last_k"],
             *_chi2_interval(pooled["last_k"], int(first.seed_df)), int(first.seed_df), "scoring rule"),
        ]
        rows += [(family, *entry) for entry in entries]
    return pd.DataFrame(rows, columns=list(COMPONENT_COLUMNS)), cell_frame


@dataclass(frozen=True)
class Sizes:
    seeds: int
    tasks: int
    episodes: int
    own_draw: bool
    """Each seed trains on its own bootstrap of the data (as much of the data part as the bootstrap stands in for
    then averages over seeds)."""


def claim_variance(parts: Mapping[str, float], sizes: Sizes, study: Sizes) -> float:
    """The variance of a claim's paired difference (mean over seeds) at ``sizes``, from components measured at
    ``study``'s (components below 0 read as 0)."""
    part = {k: max(0.0, v) if np.isfinite(v) else 0.0 for k, v in parts.items()}
    # A seed's own bootstrap turns as much of the data draw as it stands in for into seed noise, which seeds average
    # and the test sees; the rest stays fixed per root seed.
    drawn = min(part["bootstrap"], part["data"]) if sizes.own_draw else 0.0
    fixed = part["tasks"] / sizes.tasks + part["data"] - drawn
    return seed_variance(parts, sizes, study) / sizes.seeds + fixed


def seed_variance(parts: Mapping[str, float], sizes: Sizes, study: Sizes) -> float:
    """The variance of one seed's paired difference at ``sizes``: the part a paired test over seeds sees."""
    part = {k: max(0.0, v) if np.isfinite(v) else 0.0 for k, v in parts.items()}
    evaluation = part["evaluation"] * (study.tasks * study.episodes) / (sizes.tasks * sizes.episodes)
    drawn = min(part["bootstrap"], part["data"]) if sizes.own_draw else 0.0
    return part["seed"] + evaluation + drawn


def detectable_difference(parts: Mapping[str, float], sizes: Sizes, study: Sizes, alpha: float = 0.05) -> float:
    """The paired difference a one-sided t-test over ``sizes.seeds`` seeds at level ``alpha`` detects half the
    time: t(1 − alpha, seeds − 1) · sqrt(seed variance / seeds). More seeds lower it twice, through the standard
    error and through the t quantile, which the variance alone does not see."""
    from scipy import stats

    if sizes.seeds < 2:
        return math.inf
    return float(stats.t.ppf(1 - alpha, sizes.seeds - 1)) * math.sqrt(seed_variance(parts, sizes, study) / sizes.seeds)


def linear_cost(seed: float, episode: float, task: float, fixed: float, study: Sizes) -> Callable[[Sizes], float]:
    """A cost model of four prices (core-seconds): a seed at the study's sizes, one more task-episode evaluated
    in every run of a seed, one more test task per set, and what no size changes. The variance report prices the
    levers with the pipeline's own cost model instead (`benchmark.cost.model.sized_family_seconds`)."""
    def cost(sizes: Sizes) -> float:
        extra = 3 * (sizes.tasks * sizes.episodes - study.tasks * study.episodes)
        return sizes.seeds * (seed + extra * episode) + 3 * (sizes.tasks - study.tasks) * task + fixed
    return cost


TASKS_PER_SET = (4, 6, 8)
"""Test tasks per set the allocation may choose: 16 training tasks on a 3-factor, 3-level grid leave 11 level
combinations for the recombination set, and a set larger than 8 would be most of them."""


OBJECTIVES = ("variance", "detectable")
"""What `allocate` minimises: a claim's whole variance (`claim_variance`: every source, the fixed ones included),
or the difference the paired test detects (`detectable_difference`: what decides claims)."""


def allocate(parts: Mapping[str, float], cost_of: Callable[[Sizes], float], budget: float, study: Sizes,
             seeds: Sequence[int] = range(2, 11), tasks: Sequence[int] = TASKS_PER_SET,
             episodes: Sequence[int] = (1, 2, 4, 8), objective: str = "variance") -> tuple[Sizes, float, float]:
    """The sizes of least ``objective`` (`OBJECTIVES`) whose cost (``cost_of``, core-seconds) fits ``budget``
    (ties: the cheaper), with the objective's value and the cost; `Sizes` with 0 seeds where nothing fits. A
    seed's own bootstrap is priced as nothing: drawing trajectories costs milliseconds."""
    measure = claim_variance if objective == "variance" else detectable_difference
    best: tuple[float, float, Sizes] | None = None
    for s in seeds:
        for m in tasks:
            for e in episodes:
                for own in (False, True):
                    sizes = Sizes(s, m, e, own)
                    cost = cost_of(Sizes(s, m, e, False))
                    if cost > budget:
                        continue
                    candidate = (measure(parts, sizes, study), cost, sizes)
                    if best is None or candidate[:2] < best[:2]:
                        best = candidate
    if best is None:
        return Sizes(0, study.tasks, study.episodes, False), math.nan, math.nan
    return best[2], best[0], best[1]
