"""Which (family, setting) cells can test a claim at all, and the practical margin of each one.

A cell is testable when both reference policies ran 2 seeds or more, the family's offline data carries
behaviour (the signal stage's finding), the oracle beats both the random and the zero-action policy on the cell's
own test tasks (a family where nothing walks, such as ant-dir at mini, can otherwise pass on two references that
both stand still) and the oracle beats task-blind by `REFERENCE_SEPARATION` of their pooled seed std
(`cell_testability`); its practical margin is ``margin_fraction`` of oracle − task-blind
(`practical_margins`). Both are decided from the references' runs alone, never from the methods under test, so
adding or changing a method never moves a cell in or out.

This is the suite's one testability rule: every section of the report that says whether a family or setting can
test task inference speaks from `cell_testability`, and a sentence about a family only summarises its cells
(`family_testability`).

A module of its own because the per-cell claims (`benchmark.analysis.comparisons`), the normalisation and the
aggregates (`benchmark.analysis.across_families`) and the report (`benchmark.analysis.report`) all read the same
decision.
"""

from __future__ import annotations

import math

import pandas as pd
from scipy import stats

from benchmark.analysis.claims import ORACLE, REFERENCE_POLICIES, TASK_BLIND
from benchmark.analysis.statistics_config import StatisticsConfig
from benchmark.analysis.tables import sort_frame, validate_run_scores
from benchmark.analysis.verdicts import pooled_seed_std

REFERENCE_SEPARATION = 1.25
"""A (family, setting) can test a claim only where the oracle's mean beats task-blind's by at least this many of
the two references' pooled seed standard deviations (`cell_testability`). With n seeds each this is a one-sided
two-sample t-test of "the oracle beats task-blind" at t >= 1.25·√(n/2) on 2n − 2 degrees of freedom: α = 0.100 at
3 seeds, 0.042 at 5. Its pass probability at a true gap of δ seed std is the noncentral t's tail (`pass_probability`):
at 3 seeds 0.427 / 0.815 / 0.975 at δ = 1 / 2 / 3, so a cell whose references truly separate by 3x their noise
flips between testable and not with probability 0.025, where the former bar of 2 std flipped with 0.147
(docs/statistics.md, "Which cells can test a claim"; tests/test_statistics.py checks every figure)."""


def pass_probability(true_gap: float, seeds: int, bar: float = REFERENCE_SEPARATION) -> float:
    """The probability that references with ``seeds`` seeds each, normal seed noise and a true gap of
    ``true_gap`` seed std pass "gap >= bar x pooled std": the noncentral t's tail above bar·√(n/2)."""
    scale = math.sqrt(seeds / 2)
    return float(stats.nct.sf(bar * scale, 2 * seeds - 2, true_gap * scale))


MARGIN_BASIS_REFERENCE = "oracle − task-blind"
MARGIN_BASIS_NONE = "none (the cell is untestable)"
"""`practical_margins`' ``basis``: the range of which the margin is ``margin_fraction``."""

TESTABILITY_COLUMNS = ("family", "setting", "testable", "reason", "gap", "gap_in_noise")
"""`cell_testability`: ``gap`` is mean(oracle) − mean(task-blind), ``gap_in_noise`` the gap in units of the two
references' pooled seed standard deviation (their own noise, never the methods')."""
REASON_TESTABLE = ""
REASON_NO_REFERENCES = "the reference policies lack 2 seeds each here"
REASON_NO_BEHAVIOUR = "the offline data does not beat both the random and the zero-action policy"
REASON_ORACLE_BELOW_FIXED = "the oracle does not beat both the random and the zero-action policy on these test tasks"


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
    (``config.data_carries_behaviour``, when given); the oracle's mean beats the better of the random and the
    zero-action policy on the cell's test tasks (``config.fixed_policy_scores``, when given); and the references
    separate (`references_separate`).
    Each part is decided without the methods under test, so adding or changing a method never moves a cell
    in or out. ``reason`` says what failed first (empty where testable)."""
    frame = validate_run_scores(scores)
    behaviour = config.data_carries_behaviour
    fixed = config.fixed_policy_scores
    oracle = frame[frame["method"] == ORACLE].groupby(["family", "setting"])["score"].mean()
    rows = []
    for (family, setting), (gap, noise) in _reference_gaps(frame).items():
        ratio = gap / noise if math.isfinite(gap) and noise > 0 else (math.inf if gap > 0 else math.nan)
        floor = fixed.get((family, setting), math.nan) if fixed is not None else math.nan
        if not math.isfinite(gap):
            reason = REASON_NO_REFERENCES
        elif behaviour is not None and not behaviour.get(family, False):
            reason = REASON_NO_BEHAVIOUR
        elif math.isfinite(floor) and not float(oracle.get((family, setting), math.nan)) > floor:
            reason = (f"{REASON_ORACLE_BELOW_FIXED} (oracle {float(oracle[(family, setting)]):.2f}, the better "
                      f"fixed policy {floor:.2f})")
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


TEST_SETTINGS = ("recombination", "id", "ood")
"""The settings a family's claims are made in (the probe sets are Fig. 3's cells of halfcheetah)."""


def testable_settings(testability: pd.DataFrame, family: str) -> list[str]:
    """The test settings of ``family`` (`TEST_SETTINGS`, in that order) whose cell can test a claim."""
    rows = testability[(testability["family"] == family) & testability["testable"].astype(bool)]
    return [s for s in TEST_SETTINGS if s in set(rows["setting"])]


def family_testability(testability: pd.DataFrame, family: str) -> str:
    """What the cells of ``family`` say about whether it can test task inference, in words: a summary of its
    test settings' cells, never a rule of its own."""
    settings = testable_settings(testability, family)
    rows = testability[(testability["family"] == family) & testability["setting"].isin(TEST_SETTINGS)]
    if rows.empty:
        return "no test setting was scored"
    if not settings:
        return "no test setting's cell can test a claim"
    if len(settings) == len(rows):
        return "every test setting's cell can test a claim"
    names = [{"id": "ID", "ood": "OOD"}.get(s, s) for s in settings]
    return f"only the {' and '.join(names)} cell{'s' if len(names) > 1 else ''} can test a claim"
