"""Statistics on fixed synthetic scores against hand-checked values and scipy."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from benchmark.analysis import across_families as AF
from benchmark.analysis import claims as C
from benchmark.analysis import comparisons as CMP
from benchmark.analysis import csv_format as CSV
from benchmark.analysis import intervals as IV
from benchmark.analysis import null_simulation as NS
from benchmark.analysis import statistics as S
from benchmark.analysis import statistics_config as SC
from benchmark.analysis import statistics_report as SR
from benchmark.analysis import testability as T
from benchmark.analysis import verdicts as V
from benchmark.common.errors import ConfigError

FAST = SC.StatisticsConfig(bootstrap_reps=2000, null_reps=2000, seed=11)


def _frame(cells: dict[tuple[str, str, str], list[float]]) -> pd.DataFrame:
    rows = [{"method": m, "family": f, "setting": s, "seed": seed, "score": v}
            for (m, f, s), values in cells.items() for seed, v in enumerate(values)]
    return pd.DataFrame(rows)


def _synthetic(n_seeds: int = 5, seed: int = 0) -> pd.DataFrame:
    """Four families on very different scales; CATAL a little better than the rest everywhere."""
    rng = np.random.default_rng(seed)
    scale = {"halfcheetah-vel": (-200.0, 15.0), "ant-dir": (100.0, 20.0), "hopper-params": (250.0, 25.0),
             "walker-params": (300.0, 25.0)}
    cells = {}
    for method in ("pearl", "focal", "corro", "csro", "catal", "catal-i"):
        for family, (centre, spread) in scale.items():
            for setting in ("id", "ood"):
                shift = 2.0 * spread if method == "catal" else 0.0
                cells[(method, family, setting)] = list(rng.normal(centre + shift, spread, size=n_seeds))
    return _frame(cells)


def _with_references(scores: pd.DataFrame, below: float = 10.0, gap: float = 30.0) -> pd.DataFrame:
    """``scores`` plus the two reference policies in every (family, setting): task-blind at CATAL's per-seed
    scores minus ``below`` times the cell's CATAL spread, the oracle ``gap`` spreads above it, so every cell with
    2 seeds or more is testable (the same seeds, so their pooled std is CATAL's)."""
    catal = scores[scores["method"] == "catal"]
    spread = catal.groupby(["family", "setting"])["score"].std(ddof=1).fillna(1.0)
    unit = np.array([spread[(f, s)] for f, s in zip(catal["family"], catal["setting"], strict=True)])
    blind = catal.assign(method=C.TASK_BLIND, score=catal["score"].to_numpy() - below * unit)
    oracle = blind.assign(score=blind["score"].to_numpy() + gap * unit, method=C.ORACLE)
    return pd.concat([scores, blind, oracle], ignore_index=True)


# ----------------------------------------------------------------------------------------------------------------
# Building blocks


def test_seed_summary_hand_checked() -> None:
    frame = _frame({("catal", "hopper-params", "id"): [0.0, 2.0], ("catal", "hopper-params", "ood"): [3.0, 3.0, 3.0],
                    ("catal", "ant-dir", "id"): [7.0]})
    summary = S.seed_summary(frame, FAST).set_index(["method", "family", "setting"])
    two = summary.loc[("catal", "hopper-params", "id")]
    assert (two["n"], two["mean"]) == (2, 1.0)
    assert two["std"] == pytest.approx(math.sqrt(2.0))
    # Resampled means of {0, 2} are 0, 1, 2 with probabilities 1/4, 1/2, 1/4: the 2.5 % and 97.5 % quantiles are
    # the extremes.
    assert (two["ci_low"], two["ci_high"]) == (0.0, 2.0)
    constant = summary.loc[("catal", "hopper-params", "ood")]
    assert (constant["std"], constant["ci_low"], constant["ci_high"]) == (0.0, 3.0, 3.0)
    single = summary.loc[("catal", "ant-dir", "id")]
    assert single["mean"] == 7.0 and all(math.isnan(single[c]) for c in ("std", "ci_low", "ci_high"))
    # Report order: the paper's family order (ant before hopper), then settings.
    assert summary.index.get_level_values("family").tolist() == ["ant-dir", "hopper-params", "hopper-params"]


def test_bootstrap_mean_ci_is_near_the_normal_interval() -> None:
    values = np.random.default_rng(5).normal(10.0, 2.0, size=200)
    low, high = IV.bootstrap_mean_ci(values, reps=4000, rng=np.random.default_rng(1))
    half_width = 1.96 * values.std(ddof=1) / math.sqrt(len(values))
    assert low == pytest.approx(values.mean() - half_width, abs=0.05)
    assert high == pytest.approx(values.mean() + half_width, abs=0.05)


def test_holm_on_a_hand_computed_example() -> None:
    # Sorted: 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 = 0.04 -> running max 0.06.
    assert V.holm_correction([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    # NaN is not a hypothesis: m = 2.
    adjusted = V.holm_correction([0.01, math.nan, 0.04])
    assert adjusted[0] == pytest.approx(0.02) and math.isnan(adjusted[1]) and adjusted[2] == pytest.approx(0.04)
    assert V.holm_correction([0.5, 0.6]).tolist() == [1.0, 1.0]
    assert V.holm_correction([]).tolist() == []
    # Ties keep their order and get the same adjusted value.
    assert V.holm_correction([0.02, 0.02]).tolist() == [0.04, 0.04]


def test_effect_sizes_hand_checked() -> None:
    a, b = [1.0, 2.0, 3.0], [3.0, 4.0, 5.0]
    assert IV.cohens_d(a, b) == pytest.approx(-2.0)  # pooled sd 1
    # J(4) = Γ(2) / (sqrt(2) Γ(1.5)) = 1 / (sqrt(2) * sqrt(pi) / 2)
    assert IV.hedges_g(a, b) == pytest.approx(-2.0 * 2.0 / (math.sqrt(2.0) * math.sqrt(math.pi)))
    assert IV.hedges_g(a, b) == pytest.approx(-2.0 * (1 - 3 / (4 * 4 - 1)), rel=0.01)
    assert math.isnan(IV.cohens_d([1.0], b)) and math.isnan(IV.cohens_d([1.0, 1.0], [2.0, 2.0]))


def test_interquartile_mean_equals_scipy_trim_mean() -> None:
    rng = np.random.default_rng(2)
    by_family = [rng.normal(size=5), rng.normal(size=5) + 3.0, rng.normal(size=7)]
    expected = scipy_stats.trim_mean(np.concatenate(by_family), 0.25)
    assert IV.interquartile_mean(by_family) == pytest.approx(expected, abs=1e-12)
    # Hand case: sorted -100, 1, 2, 3, 4, 5, 6, 100; 2 cut at each end; mean of 2, 3, 4, 5 across the families.
    assert IV.interquartile_mean([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 100.0, -100.0]]) == 3.5


def test_probability_of_improvement_hand_cases() -> None:
    assert IV.probability_of_improvement([[5.0, 6.0], [10.0]], [[1.0, 2.0], [3.0, 4.0]]) == 1.0
    assert IV.probability_of_improvement([[1.0, 2.0], [3.0]], [[1.0, 2.0], [3.0]]) == 0.5
    assert IV.probability_of_improvement([[1.0, 2.0]], [[5.0, 6.0]]) == 0.0
    # Family A: x > y in 2 of 3 pairs; family B: a tie (1/2); average (2/3 + 1/2) / 2 = 7/12.
    x, y = [[1.0, 3.0, 5.0], [1.0]], [[2.0], [1.0]]
    assert IV.probability_of_improvement(x, y) == pytest.approx(7 / 12)
    via_scipy = np.mean([scipy_stats.mannwhitneyu(xk, yk).statistic / (len(xk) * len(yk)) for xk, yk in zip(x, y)])
    assert IV.probability_of_improvement(x, y) == pytest.approx(via_scipy)


def test_stratified_bootstrap_resamples_within_strata_only() -> None:
    strata = [np.arange(0.0, 4.0), np.arange(100.0, 106.0), np.array([1000.0, 1001.0])]
    resampled = IV.stratified_resample(strata, reps=500, rng=np.random.default_rng(0))
    assert [r.shape for r in resampled] == [(500, 4), (500, 6), (500, 2)]
    for original, draws in zip(strata, resampled):
        assert set(np.unique(draws)) <= set(original)  # nothing crosses strata
        assert len(set(map(tuple, draws))) > 1  # and it is a resample, not a copy
    # Through the interval: a statistic that counts values of the second stratum sees exactly 6 every time.
    counts = []

    def count_second(groups):  # type: ignore[no-untyped-def]
        pooled = np.concatenate(list(groups[0]), axis=-1)
        counts.append(((pooled >= 100) & (pooled < 1000)).sum(axis=-1))
        return pooled.mean(axis=-1)

    IV.bootstrap_interval([strata], count_second, 300, 0.95, np.random.default_rng(1))
    assert np.all(counts[0] == 6)


def test_verdict_rule() -> None:
    assert V.verdict_from(5.0, 1.0, 9.0, 2.0) == V.HELD
    assert V.verdict_from(5.0, -1.0, 9.0, 2.0) == V.INCONCLUSIVE
    assert V.verdict_from(-5.0, -9.0, -2.5, 2.0) == V.CONTRADICTED  # the interval lies beyond the margin
    # The point estimate beyond the margin is not enough: the interval reaches inside it.
    assert V.verdict_from(-5.0, -9.0, -1.0, 2.0) == V.INCONCLUSIVE
    assert V.verdict_from(-1.0, -1.5, -0.5, 2.0) == V.EQUIVALENT  # significant but below the margin
    assert V.verdict_from(-1.5, -3.0, -0.5, 2.0) == V.INCONCLUSIVE  # below the margin, interval too wide
    assert V.verdict_from(-5.0, -9.0, -1.0, math.nan) == V.INCONCLUSIVE  # no margin, never contradicted
    assert V.verdict_from(0.1, -0.5, 0.5, 1.0) == V.EQUIVALENT
    assert V.verdict_from(5.0, math.nan, math.nan, 1.0) == V.INCONCLUSIVE


def test_holm_levels_decide_as_the_adjusted_p_values() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        p = rng.uniform(0, 0.08, size=int(rng.integers(1, 7)))
        levels = V.holm_levels(p, 0.05)
        assert ((p < levels) == (V.holm_correction(p) < 0.05)).all()


def test_benjamini_hochberg_levels_decide_as_its_adjusted_p_values() -> None:
    # Sorted 0.005, 0.01, 0.03, 0.04 against 0.0125, 0.025, 0.0375, 0.05: all four rejected.
    assert V.bh_correction([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.02, 0.04, 0.04, 0.02])
    assert V.bh_levels([0.01, 0.04, 0.03, 0.005], 0.05) == pytest.approx([0.05] * 4)
    # Only the smallest passes its step (0.001 < 0.0167; 0.04 > 0.0333): one rejected at α/3, the rest at 2α/3.
    assert V.bh_levels([0.04, 0.001, 0.5], 0.05) == pytest.approx([0.05 * 2 / 3, 0.05 / 3, 0.05 * 2 / 3])
    rng = np.random.default_rng(4)
    for _ in range(200):
        p = rng.uniform(0, 0.1, size=int(rng.integers(1, 9)))
        assert ((p < V.bh_levels(p, 0.05)) == (V.bh_correction(p) < 0.05)).all()
        # BH rejects at least what Holm does.
        assert ((V.holm_correction(p) < 0.05) <= (V.bh_correction(p) < 0.05)).all()


def test_tests_match_scipy_and_intervals_match_the_tests() -> None:
    a, b = np.array([3.0, 5.0, 4.5, 6.0]), np.array([1.0, 4.0, 2.0, 5.5])
    paired = V.difference_test(a, b, [0, 1, 2, 3], [0, 1, 2, 3])
    assert paired.kind == "paired"
    assert paired.one_sided_p(True) == pytest.approx(scipy_stats.ttest_rel(a, b, alternative="greater").pvalue)
    # Matched by seed, not by position.
    assert V.difference_test(a, b[::-1], [0, 1, 2, 3], [3, 2, 1, 0]).one_sided_p(True) == \
        pytest.approx(paired.one_sided_p(True))
    welch = V.difference_test(a, b, [0, 1, 2, 3], [0, 1, 2, 4])
    assert welch.kind == "welch"
    assert welch.one_sided_p(False) == pytest.approx(
        scipy_stats.ttest_ind(a, b, equal_var=False, alternative="less").pvalue)
    for judgement in V.judge_claims([paired, welch], [0.1, 0.1], 0.05):
        assert (judgement.ci_low > 0) == (judgement.p_holm_greater < 0.05)
        assert (judgement.ci_high < 0) == (judgement.p_holm_less < 0.05)


def test_power_against_the_textbook_value() -> None:
    # Paired t, d = 1, one-sided α = 0.05, 80 % power: 8 pairs (Cohen's tables).
    assert V.seeds_needed(1.0, 1.0, 0.05) == 8
    assert V.seeds_needed(0.5, 1.0, 0.05) > V.seeds_needed(1.0, 1.0, 0.05)
    detectable = V.minimum_detectable_effect(1.0, 8, 0.05)
    assert 0.9 < detectable < 1.0  # 8 seeds reach 80 % a little below d = 1
    assert math.isnan(V.seeds_needed(math.nan, 1.0, 0.05)) and math.isnan(V.minimum_detectable_effect(1.0, 1, 0.05))


def test_comparisons_are_paired_and_holm_corrected_per_cell() -> None:
    scores = _with_references(_synthetic())
    comparisons = CMP.compare_to_reference(scores, FAST)
    assert list(comparisons.columns) == list(CMP.COMPARISON_COLUMNS)
    assert len(comparisons) == 5 * 4 * 2 and set(comparisons["method"]) == {"catal"}
    assert set(comparisons["test"]) == {"paired"}
    assert set(comparisons["group"]) == {"Table 1", "Table 2"}
    # The primary rule: Table 1's and Table 2's paper claims of one cell are one Holm family (they share CATAL's
    # runs); the per-table rule's verdicts are what Holm per claim group gives.
    for keys, rule in ((["source", "family", "setting"], "verdict"), (["group", "family", "setting"],
                                                                       "verdict_per_table")):
        for _, group in comparisons.groupby(keys):
            tests = [V.difference_test(*_pair(scores, r.family, r.setting, r.other))
                     for r in group.itertuples(index=False)]
            if rule == "verdict":
                greater = [t.one_sided_p(True) for t in tests]
                assert group["p_holm_greater"].to_numpy() == pytest.approx(V.holm_correction(greater))
            expected = [j.verdict for j in V.judge_claims(tests, group["margin"].tolist(), FAST.alpha)]
            assert group[rule].tolist() == expected, (rule, keys)
    assert comparisons.groupby(["family", "setting"])["group"].nunique().max() == 2  # the rules differ here
    # Welch's t per cell: the same families, the tests unpaired.
    for _, group in comparisons.groupby(["source", "family", "setting"]):
        tests = [V.difference_test(*_pair(scores, r.family, r.setting, r.other)[:2])
                 for r in group.itertuples(index=False)]
        assert group["verdict_welch"].tolist() == [j.verdict for j in V.judge_claims(
            tests, group["margin"].tolist(), FAST.alpha)]
    # A 2-sd advantage with 5 seeds is held somewhere; every verdict follows from its own interval.
    assert V.HELD in set(comparisons["verdict"]) and comparisons["testable"].all()
    for row in comparisons.itertuples(index=False):
        assert row.verdict == V.verdict_from(row.difference, row.ci_low, row.ci_high, row.margin)
        assert row.equivalence_half_width == pytest.approx((row.ci_high - row.ci_low) / 2)
    # The family-wise rule decides every paper claim as one family: never more held than per cell.
    paper = comparisons[comparisons["source"] == C.PAPER]
    assert (paper["verdict_all_claims"] == V.HELD).sum() <= (paper["verdict"] == V.HELD).sum()
    assert set(comparisons.loc[comparisons["source"] != C.PAPER, "verdict_all_claims"]) <= {CMP.NOT_A_PAPER_CLAIM}


def test_power_rests_on_the_pooled_std_not_on_a_three_seed_paired_sd() -> None:
    """Two paired claims whose methods have the same pooled std get the same power at the same paper effect,
    however tightly their seeds pair (at mini a paired sd of 6 % of the pooled one gave a contradicted claim
    power 1.0); the SE reading's effect is √5 smaller."""
    catal, seeds = np.array([1.0, 3.0, -1.0]), [0, 1, 2]
    tight = np.array([0.0, 2.0, -2.0])   # paired differences all 1: paired sd 0
    loose = np.array([2.0, -2.0, 0.0])   # the same values, shuffled against CATAL's seeds
    pooled = V.pooled_seed_std(catal, tight)
    assert pooled == pytest.approx(V.pooled_seed_std(catal, loose))
    columns = [CMP._power_columns(V.difference_test(catal, other, seeds, seeds), 1.2, pooled, 0.05 / 8)
               for other in (tight, loose)]
    assert columns[0] == columns[1]
    assert columns[0]["power_at_paper_effect"] == pytest.approx(
        V.power(1.2 * pooled, math.sqrt(2) * pooled, 3, 0.05 / 8))
    assert columns[0]["power_at_paper_effect_if_se"] == pytest.approx(
        V.power(1.2 / math.sqrt(C.SE_READING_SEEDS) * pooled, math.sqrt(2) * pooled, 3, 0.05 / 8))
    assert columns[0]["power_at_paper_effect_if_se"] < columns[0]["power_at_paper_effect"] < 0.9


def _pair(scores: pd.DataFrame, family: str, setting: str, other: str) -> tuple[np.ndarray, ...]:
    def cell(method: str) -> pd.DataFrame:
        rows = (scores["method"] == method) & (scores["family"] == family) & (scores["setting"] == setting)
        return scores[rows].sort_values("seed")
    a, b = cell("catal"), cell(other)
    return a["score"].to_numpy(), b["score"].to_numpy(), a["seed"].tolist(), b["seed"].tolist()


def test_one_seed_is_untestable_not_a_crash() -> None:
    scores = _with_references(_synthetic(n_seeds=1))
    result = S.compute_statistics(scores, FAST)
    comparisons = result.comparisons
    assert set(comparisons["verdict"]) == {V.UNTESTABLE}
    assert set(comparisons["reason"]) == {T.REASON_NO_REFERENCES}
    for column in ("p_holm", "ci_low", "ci_high", "cohens_d", "hedges_g", "min_detectable"):
        assert comparisons[column].isna().all(), column
    assert comparisons["prob_superiority"].isin([0.0, 0.5, 1.0]).all()  # still descriptive
    assert result.seeds["std"].isna().all() and result.seeds["ci_low"].isna().all()
    # No testable cell: no scale, no aggregate run, and every aggregate claim is untestable.
    assert result.iqm.empty and result.improvement.empty and result.normalised_runs.empty
    assert set(result.aggregate["verdict"]) == {V.UNTESTABLE}
    assert result.null.claims == 0 and result.null.primary.held.mean == 0.0 and result.null.sign.q975 == 0


def test_mixed_seed_counts_only_skip_what_cannot_be_tested() -> None:
    cells = {("catal", "hopper-params", "id"): [5.0, 6.0, 7.0], ("pearl", "hopper-params", "id"): [1.0],
             ("focal", "hopper-params", "id"): [1.0, 2.5, 3.0]}
    comparisons = CMP.compare_to_reference(_with_references(_frame(cells)), FAST).set_index("other")
    assert comparisons.loc["pearl", "verdict"] == V.INCONCLUSIVE
    # focal's p is corrected as the only hypothesis of the cell (pearl's NaN is not counted).
    test = V.difference_test([5.0, 6.0, 7.0], [1.0, 2.5, 3.0], [0, 1, 2], [0, 1, 2])
    assert comparisons.loc["focal", "p_holm"] == pytest.approx(test.one_sided_p(True))


def test_iqm_and_improvement_against_direct_computation() -> None:
    scores = _with_references(_synthetic())
    result = S.compute_statistics(scores, FAST)
    normalised = AF.normalise_scores(scores, FAST.normalisation)
    assert set(result.iqm["setting"]) == {"id", "ood", AF.OVERALL}
    for row in result.iqm.itertuples(index=False):
        pooled = normalised["setting"] == row.setting if row.setting != AF.OVERALL else normalised["setting"].notna()
        runs = normalised.loc[pooled & (normalised["method"] == row.method), "normalised"].to_numpy()
        assert row.iqm == pytest.approx(scipy_stats.trim_mean(runs, 0.25))
        strata = 4 if row.setting != AF.OVERALL else 8  # families, or families x settings
        assert (row.n_families, row.n_runs) == (strata, 5 * strata)
        assert row.ci_low <= row.iqm <= row.ci_high
    for row in result.improvement[result.improvement["setting"] != AF.OVERALL].itertuples(index=False):
        terms = []
        for family in _synthetic()["family"].unique():
            cell = (scores["family"] == family) & (scores["setting"] == row.setting)
            x = scores.loc[cell & (scores["method"] == "catal"), "score"]
            y = scores.loc[cell & (scores["method"] == row.other), "score"]
            terms.append(scipy_stats.mannwhitneyu(x, y).statistic / (len(x) * len(y)))
        assert row.probability == pytest.approx(np.mean(terms))
        assert row.ci_low <= row.probability <= row.ci_high


def test_normalisation_choices() -> None:
    cells = {("catal", "hopper-params", "id"): [10.0, 30.0], ("pearl", "hopper-params", "ood"): [20.0],
             ("catal", "ant-dir", "id"): [5.0, 5.0]}
    scores = _frame(cells)
    observed = AF.normalise_scores(scores, SC.Normalisation()).set_index(["method", "family", "setting", "seed"])
    assert observed.loc[("catal", "hopper-params", "id", 1), "normalised"] == 1.0
    assert observed.loc[("pearl", "hopper-params", "ood", 0), "normalised"] == 0.5
    assert observed.loc[("catal", "ant-dir", "id", 0), "normalised"] == 0.0  # zero range: scale 1, not a division by 0
    random_policy = SC.Normalisation(low={"hopper-params": 0.0})
    given = AF.normalise_scores(scores, random_policy).set_index(["method", "family", "setting", "seed"])
    assert given.loc[("catal", "hopper-params", "id", 0), "normalised"] == pytest.approx(1 / 3)
    z = AF.normalise_scores(scores, SC.Normalisation(kind="z-score"))
    hopper = z.loc[z["family"] == "hopper-params", "normalised"]
    assert hopper.mean() == pytest.approx(0.0) and hopper.std(ddof=0) == pytest.approx(1.0)
    assert AF.normalise_scores(scores, SC.Normalisation(kind="none"))["normalised"].equals(
        AF.normalise_scores(scores, SC.Normalisation(kind="none"))["score"])
    with pytest.raises(ConfigError, match="must not be below low"):
        AF.normalisation_references(scores, SC.Normalisation(low={"ant-dir": 10.0}, high={"ant-dir": 1.0}))
    with pytest.raises(ConfigError, match="unknown normalisation"):
        SC.Normalisation(kind="rank")  # type: ignore[arg-type]


def test_normalisation_makes_the_iqm_scale_free() -> None:
    # Multiplying one family's returns by 1000 must not change normalised aggregates (it would change raw ones).
    scores = _with_references(_synthetic(n_seeds=3))
    scaled = scores.assign(score=np.where(scores["family"] == "walker-params", 1000.0, 1.0) * scores["score"])
    config = SC.StatisticsConfig(bootstrap_reps=500, null_reps=2000)
    pd.testing.assert_frame_equal(AF.interquartile_means(scores, config), AF.interquartile_means(scaled, config))
    raw = SC.StatisticsConfig(bootstrap_reps=500, null_reps=2000, normalisation=SC.Normalisation(kind="none"))
    assert not AF.interquartile_means(scores, raw)["iqm"].equals(AF.interquartile_means(scaled, raw)["iqm"])


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="bootstrap_reps"):
        SC.StatisticsConfig(bootstrap_reps=0, null_reps=2000)
    with pytest.raises(ConfigError, match="confidence"):
        SC.StatisticsConfig(confidence=1.5)
    with pytest.raises(ConfigError, match="holm_by"):
        SC.StatisticsConfig(holm_by=("method",))
    with pytest.raises(ConfigError, match="reference method has no runs"):
        CMP.compare_to_reference(_synthetic(2), SC.StatisticsConfig(reference="nobody"))


# ----------------------------------------------------------------------------------------------------------------
# Determinism and files


def test_outputs_are_byte_identical_and_independent_of_row_order(tmp_path) -> None:  # type: ignore[no-untyped-def]
    scores = _synthetic(n_seeds=3)
    first = SR.statistics_files(S.compute_statistics(scores, FAST))
    shuffled = scores.sample(frac=1.0, random_state=7).reset_index(drop=True)
    assert SR.statistics_files(S.compute_statistics(shuffled, FAST)) == first
    paths = SR.write_statistics(S.compute_statistics(scores, FAST), tmp_path)
    assert [p.name for p in paths] == list(SR.STATISTICS_FILES)
    assert {p.name: p.read_text(encoding="utf-8") for p in paths} == first
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary files left
    # Another seed moves the intervals.
    another = SC.StatisticsConfig(bootstrap_reps=2000, null_reps=2000, seed=12)
    assert SR.statistics_files(S.compute_statistics(scores, another)) != first


def test_an_interval_depends_only_on_its_own_data() -> None:
    scores = _synthetic(n_seeds=3)
    alone = S.seed_summary(scores[scores["method"] == "catal"], FAST)
    together = S.seed_summary(scores, FAST)
    pd.testing.assert_frame_equal(alone, together[together["method"] == "catal"].reset_index(drop=True))


def test_csv_format_is_fixed_and_reads_back() -> None:
    result = S.compute_statistics(_synthetic(n_seeds=1), FAST)
    text = CSV.frame_csv(result.comparisons)
    assert "\r" not in text and text.endswith("\n")
    first_row = text.splitlines()[1].split(",")
    assert first_row[:5] == ["halfcheetah-vel", "id", "catal", "pearl", "paper"] and "nan" in first_row
    back = pd.read_csv(pd.io.common.StringIO(text))
    assert back["p_holm"].isna().all() and back["verdict"].eq(V.UNTESTABLE).all()


def test_runs_all_worse_than_the_random_policy_still_normalise():
    """Every run below the given random-policy score: the scale spans [best run, random], scores stay ordered."""
    from benchmark.analysis.across_families import normalise_scores
    from benchmark.analysis.statistics_config import Normalisation

    scores = pd.DataFrame({"method": ["catal", "focal"], "family": ["hopper-params"] * 2, "setting": ["id"] * 2,
                           "seed": [0, 0], "score": [2.0, 1.0]})
    frame = normalise_scores(scores, Normalisation(low={"hopper-params": 5.0}))
    assert dict(zip(frame["method"], frame["normalised"], strict=True)) == {"catal": -1.0, "focal": -4.0 / 3.0}


# ----------------------------------------------------------------------------------------------------------------
# The claim set and the false-verdict rates


def _paper_grid(rng: np.random.Generator, n_seeds: int = 3, shift: float = 0.0) -> pd.DataFrame:
    """The paper's grid and more: all nine methods, a plug-in, the four families and dm_control, the three
    settings and Fig. 3's probe sets; every method identical (plus ``shift`` for CATAL) up to a seed effect
    shared by all methods (what pairing by seed removes) and independent run noise."""
    families = ("halfcheetah-vel", "ant-dir", "hopper-params", "walker-params", "dmc-cheetah-vel")
    settings = ("recombination", "id", "ood", *C.FIG3_SETS)
    methods = (*C.BASELINES, "catal", *C.ABLATIONS, "plug-in")
    rows = []
    for family in families:
        for setting in settings:
            if setting in C.FIG3_SETS and family != C.FIG3_FAMILY:
                continue
            seed_effect = rng.normal(0.0, 1.0, size=n_seeds)
            for method in methods:
                noise = rng.normal(0.0, 1.0, size=n_seeds)
                for seed in range(n_seeds):
                    rows.append({"method": method, "family": family, "setting": setting, "seed": seed,
                                 "score": seed_effect[seed] + noise[seed] + (shift if method == "catal" else 0.0)})
    return pd.DataFrame(rows)


def test_claims_csv_holds_exactly_the_papers_claims() -> None:
    scores = _paper_grid(np.random.default_rng(0))
    result = S.compute_statistics(scores, SC.StatisticsConfig(bootstrap_reps=100, null_reps=2000))
    claims = SR.claims_table(result.comparisons)
    assert list(claims.columns) == list(SR.CLAIMS_COLUMNS)
    paper = claims[claims["source"] == C.PAPER]
    keys = sorted(zip(paper["family"], paper["setting"], paper["method"]))
    assert keys == sorted(C.paper_claim_keys(sorted(set(scores["family"]))))
    assert len(keys) == 4 * (8 + 8 + 4) + 3
    beyond = claims[claims["source"] == C.BEYOND]
    assert set(beyond["family"]) >= {"dmc-cheetah-vel"} and "plug-in" in set(beyond["method"])
    assert set(claims["verdict"]) <= set(V.VERDICTS)


def test_reference_policies_are_bounds_not_claims() -> None:
    scores = _paper_grid(np.random.default_rng(1))
    bounds = scores[scores["method"] == "catal"].assign(method=C.TASK_BLIND, score=lambda f: f["score"] - 10.0)
    oracle = bounds.assign(method=C.ORACLE, score=lambda f: f["score"] + 30.0)
    frame = pd.concat([scores, bounds, oracle], ignore_index=True)
    config = SC.StatisticsConfig(bootstrap_reps=100, null_reps=2000,
                                 normalisation=SC.Normalisation(kind="reference-policies"))
    result = S.compute_statistics(frame, config)
    assert not set(result.comparisons["other"]) & set(C.REFERENCE_POLICIES)
    assert set(result.margins["basis"]) == {T.MARGIN_BASIS_REFERENCE}
    assert result.margins["margin"].to_numpy() == pytest.approx(0.05 * 30.0)
    normalised = result.normalised_runs.groupby("method")["normalised"].mean()
    assert normalised[C.TASK_BLIND] == pytest.approx(0.0) and normalised[C.ORACLE] == pytest.approx(1.0)


def test_a_cell_whose_references_do_not_separate_tests_nothing_and_has_no_scale() -> None:
    """Where oracle − task-blind is below 1.25 pooled seed std, normalising by it would blow every difference
    up and its margin would be noise: the cell is untestable, with no scale and no margin, and no other
    scale (a random policy's, which may beat every method) takes its place."""
    cells = {("catal", "hopper-params", "id"): [100.0, 110.0, 120.0],
             ("focal", "hopper-params", "id"): [90.0, 100.0, 110.0],
             (C.TASK_BLIND, "hopper-params", "id"): [95.0, 105.0, 115.0],
             (C.ORACLE, "hopper-params", "id"): [96.0, 106.0, 116.0],  # 1 above task-blind, std 10
             ("catal", "halfcheetah-vel", "id"): [-100.0, -98.0, -96.0],
             ("focal", "halfcheetah-vel", "id"): [-110.0, -108.0, -106.0],
             (C.TASK_BLIND, "halfcheetah-vel", "id"): [-150.0, -148.0, -146.0],
             (C.ORACLE, "halfcheetah-vel", "id"): [-90.0, -88.0, -86.0]}  # 60 above, std 2
    frame = _frame(cells)
    assert not T.references_separate(frame, "hopper-params", "id")
    assert T.references_separate(frame, "halfcheetah-vel", "id")
    config = SC.StatisticsConfig(bootstrap_reps=100, null_reps=2000)
    cells_ = T.cell_testability(frame, config).set_index("family")
    assert not cells_.loc["hopper-params", "testable"] and "0.10 of their pooled seed std" in \
        cells_.loc["hopper-params", "reason"]
    assert cells_.loc["halfcheetah-vel", "testable"] and cells_.loc["halfcheetah-vel", "gap_in_noise"] == 30.0
    scales = AF.normalisation_references(frame, config.normalisation, T.cell_testability(frame, config))
    scales = scales.set_index("family")
    assert scales.loc["hopper-params", "kind"] == V.UNTESTABLE and math.isnan(scales.loc["hopper-params", "scale"])
    assert (scales.loc["halfcheetah-vel", "offset"], scales.loc["halfcheetah-vel", "scale"]) == (-148.0, 60.0)
    margins = T.practical_margins(frame, config).set_index("family")
    assert margins.loc["hopper-params", "basis"] == T.MARGIN_BASIS_NONE
    assert math.isnan(margins.loc["hopper-params", "margin"])
    assert margins.loc["halfcheetah-vel", "margin"] == pytest.approx(0.05 * 60.0)
    comparisons = CMP.compare_to_reference(frame, config).set_index("family")
    assert comparisons.loc["hopper-params", "verdict"] == V.UNTESTABLE
    assert comparisons.loc["halfcheetah-vel", "verdict"] != V.UNTESTABLE
    # A family whose data carries no behaviour tests nothing, however far apart its references are.
    no_data = SC.StatisticsConfig(bootstrap_reps=100, null_reps=2000, data_carries_behaviour={"halfcheetah-vel": False})
    cell = T.cell_testability(frame, no_data).set_index("family").loc["halfcheetah-vel"]
    assert not cell["testable"] and cell["reason"] == T.REASON_NO_BEHAVIOUR
    # An oracle that does not beat standing still or acting at random on the cell's own test tasks shows no gait
    # to infer (ant-dir at mini), however far above task-blind it is; one just above does.
    for floor, testable in ((-87.9, False), (-88.1, True)):
        fixed = SC.StatisticsConfig(bootstrap_reps=100, null_reps=2000,
                                    fixed_policy_scores={("halfcheetah-vel", "id"): floor})
        cell = T.cell_testability(frame, fixed).set_index("family").loc["halfcheetah-vel"]
        assert bool(cell["testable"]) is testable
        if not testable:
            assert cell["reason"].startswith(T.REASON_ORACLE_BELOW_FIXED) and "oracle -88.00" in cell["reason"]


def test_no_scale_or_margin_is_built_from_a_random_policy() -> None:
    assert "random_policy" not in {f.name for f in dataclasses.fields(SC.StatisticsConfig)}
    assert "random_policy" not in {f.name for f in dataclasses.fields(SC.Normalisation)}
    config = SC.StatisticsConfig(bootstrap_reps=50, null_reps=2000)
    result = S.compute_statistics(_with_references(_synthetic(n_seeds=3)), config)
    assert set(result.normalisation["kind"]) <= {"reference-policies", V.UNTESTABLE}
    assert set(result.margins["basis"]) <= {T.MARGIN_BASIS_REFERENCE, T.MARGIN_BASIS_NONE}


def _documented_bar_table() -> dict[tuple[int, float], list[float]]:
    """docs/statistics.md's table of pass probabilities: (seeds, bar) -> the figures at true gaps 0, 1, 2, 3."""
    import re

    from repo_paths import REPO

    rows = {}
    for line in (REPO / "docs" / "statistics.md").read_text(encoding="utf-8").splitlines():
        found = re.match(r"\| testable at (\d) seeds, bar ([\d.]+) [^|]*\|(.*)\|$", line)
        if found:
            rows[(int(found[1]), float(found[2]))] = [float(v) for v in found[3].split("|")]
    return rows


def test_the_documented_pass_probabilities_are_the_noncentral_t_and_the_level_is_the_bars() -> None:
    table = _documented_bar_table()
    assert set(table) == {(3, 1.25), (5, 1.25), (3, 2.0)}
    for (seeds, bar), figures in table.items():
        for gap, figure in zip((0.0, 1.0, 2.0, 3.0), figures, strict=True):
            assert round(T.pass_probability(gap, seeds, bar), 3) == figure, (seeds, bar, gap)
    # At no true gap, the pass probability is the level of a one-sided two-sample t-test at t >= bar·√(n/2).
    for seeds, alpha in ((3, 0.100), (5, 0.042)):
        t = T.REFERENCE_SEPARATION * math.sqrt(seeds / 2)
        assert round(float(scipy_stats.t.sf(t, 2 * seeds - 2)), 3) == alpha
        assert T.pass_probability(0.0, seeds) == pytest.approx(scipy_stats.t.sf(t, 2 * seeds - 2))


@pytest.mark.parametrize("seeds", [3, 5])
def test_the_testable_bar_passes_as_often_as_its_formula_says(seeds: int) -> None:
    """Simulated references with normal seed noise, one cell per draw, through `cell_testability`: the rate of
    testable cells at true gaps 0, 1 and 3 seed std matches `pass_probability` within 4 binomial SEs."""
    rng = np.random.default_rng(4 + seeds)
    draws = 1500

    def testable_rate(true_gap: float) -> float:
        blind, oracle = rng.normal(0.0, 1.0, (draws, seeds)), rng.normal(true_gap, 1.0, (draws, seeds))
        rows = [{"method": m, "family": "hopper-params", "setting": f"cell{i}", "seed": k, "score": v}
                for m, values in ((C.TASK_BLIND, blind), (C.ORACLE, oracle))
                for i in range(draws) for k, v in enumerate(values[i])]
        return float(T.cell_testability(pd.DataFrame(rows), SC.StatisticsConfig())["testable"].mean())

    for gap in (0.0, 1.0, 3.0):
        expected = T.pass_probability(gap, seeds)
        assert abs(testable_rate(gap) - expected) <= 4 * math.sqrt(expected * (1 - expected) / draws) + 1e-3


def _null_grid(rng: np.random.Generator, n_seeds: int = 3) -> pd.DataFrame:
    """`_paper_grid` under identical methods, with references that separate in every cell by a gap far below
    the methods' noise: every cell is testable and its margin (5 % of the gap) is about 0, so "contradicted"
    is tested as strictly as the one-sided test allows."""
    scores = _paper_grid(rng, n_seeds)
    keys = scores[["family", "setting"]].drop_duplicates()
    rows = [{"method": m, "family": f, "setting": s, "seed": k, "score": base + 0.01 * rng.normal()}
            for f, s in keys.itertuples(index=False, name=None)
            for m, base in ((C.TASK_BLIND, 0.0), (C.ORACLE, 0.1)) for k in range(n_seeds)]
    return pd.concat([scores, pd.DataFrame(rows)], ignore_index=True)


def false_verdict_rates(n_simulations: int, alpha: float = 0.05, seed: int = 0) -> dict[str, float]:
    """Identical methods through `compare_to_reference`: the fraction of families of paper claims (one cell: a
    family and setting) with at least one "held", and with at least one "contradicted"; the mean number of held
    and contradicted paper claims per grid, and the fraction of grids with at least one of each."""
    rng = np.random.default_rng(seed)
    held = contradicted = families = held_claims = contradicted_claims = any_held = any_contradicted = 0
    for _ in range(n_simulations):
        config = SC.StatisticsConfig(bootstrap_reps=1, null_reps=2000, alpha=alpha)
        comparisons = CMP.compare_to_reference(_null_grid(rng), config)
        paper = comparisons[comparisons["source"] == C.PAPER]
        held_claims += int((paper["verdict"] == V.HELD).sum())
        contradicted_claims += int((paper["verdict"] == V.CONTRADICTED).sum())
        any_held += int((paper["verdict"] == V.HELD).any())
        any_contradicted += int((paper["verdict"] == V.CONTRADICTED).any())
        for _, group in paper.groupby(["family", "setting"]):
            families += 1
            held += int((group["verdict"] == V.HELD).any())
            contradicted += int((group["verdict"] == V.CONTRADICTED).any())
    return {"held": held / families, "contradicted": contradicted / families, "families": families,
            "held_per_grid": held_claims / n_simulations, "contradicted_per_grid": contradicted_claims / n_simulations,
            "any_held": any_held / n_simulations, "any_contradicted": any_contradicted / n_simulations}


def test_identical_methods_through_the_whole_statistics() -> None:
    """40 null grids through `compare_to_reference` (about 20 s, so one test reads them twice): Holm keeps each
    family's false rate at α, and `null_decisions` predicts the false decisions they give."""
    rates = false_verdict_rates(40)
    _false_rates_are_at_most_alpha_per_family(rates)
    _expected_false_decisions_match_a_direct_simulation(rates)


def _false_rates_are_at_most_alpha_per_family(rates: dict[str, float]) -> None:
    assert rates["families"] == 40 * 15  # one family per cell: the paper's 83 claims sit in 15 cells
    # Holm's bound is α per family; the simulated rate carries Monte-Carlo error (2 binomial SEs, about 0.018).
    tolerance = 2 * math.sqrt(0.05 * 0.95 / rates["families"])
    assert rates["held"] <= 0.05 + tolerance and rates["contradicted"] <= 0.05 + tolerance
    # Not vacuous: a real advantage is found by the same code.
    scores = _null_grid(np.random.default_rng(5), n_seeds=5)
    scores.loc[scores["method"] == "catal", "score"] += 4.0
    comparisons = CMP.compare_to_reference(scores, SC.StatisticsConfig(bootstrap_reps=1, null_reps=2000))
    assert (comparisons["verdict"] == V.HELD).mean() > 0.5


@pytest.mark.parametrize(("test", "correction"), [("paired", "holm"), ("welch", "holm"), ("paired", "bh")])
def test_the_vectorised_null_decides_as_the_rule_does_on_every_draw(test: str, correction: str) -> None:
    rng = np.random.default_rng(8)
    reference, others = rng.standard_normal((300, 3)), rng.standard_normal((300, 4, 3))
    margins = [0.0, 0.2, 0.5, math.nan]
    held, contradicted = NS.false_decisions(reference, others, margins, 0.05, test, correction)
    seeds = [0, 1, 2] if test == "paired" else None
    for r in range(300):
        tests = [V.difference_test(reference[r], others[r, j], seeds, seeds) for j in range(4)]
        assert {t.kind for t in tests} == {test}
        verdicts = [j.verdict for j in V.judge_claims(tests, margins, 0.05, correction)]
        assert (held[r], contradicted[r]) == (verdicts.count(V.HELD), verdicts.count(V.CONTRADICTED))
    assert held.sum() > 0 and contradicted.sum() > 0  # the draws reach both verdicts


SHARED_CELLS = (8, 4, 1)
"""A claim set with the data's sharing: cells of 8, 4 and 1 claims, each cell's claims comparing one CATAL."""
SHARED_MARGINS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.5, 1.0, math.nan, 0.0, 0.2, 0.4, 0.8, 0.3)


def _shared_null(reps: int, positive: int = 0, cells: Sequence[int] = SHARED_CELLS,
                 margins: Sequence[float] = SHARED_MARGINS, seeds: int = 3) -> NS.NullSummary:
    claim_cells = [c for c, size in enumerate(cells) for _ in range(size)]
    rule = NS.NullRule("one family per cell", tuple(claim_cells))
    return NS.null_summary([seeds] * len(cells), claim_cells, list(margins)[:len(claim_cells)], [rule], [(1, 1)],
                           positive, 0.05, reps, np.random.default_rng(21))


def _direct_null(reps: int, seeds: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An independent simulation of `SHARED_CELLS` through the verdict code itself: per replication and cell one
    CATAL draw shared by the cell's claims, each claim a `difference_test` decided by `judge_claims`. Returns the
    held, contradicted and positive-sign counts per replication."""
    rng = np.random.default_rng(99)
    ids = list(range(seeds))
    held, contradicted, positive = (np.zeros(reps, dtype=int) for _ in range(3))
    for r in range(reps):
        start = 0
        for size in SHARED_CELLS:
            catal = rng.normal(size=seeds)
            tests = [V.difference_test(catal, rng.normal(size=seeds), ids, ids) for _ in range(size)]
            verdicts = [j.verdict for j in V.judge_claims(tests, SHARED_MARGINS[start:start + size], 0.05)]
            start += size
            held[r] += verdicts.count(V.HELD)
            contradicted[r] += verdicts.count(V.CONTRADICTED)
            positive[r] += sum(t.difference > 0 for t in tests)
    return held, contradicted, positive


def _agree(simulated: float, direct_hits: np.ndarray) -> bool:
    """A simulated probability and a direct sample's rate agree within 4 of the direct rate's binomial SEs."""
    se = math.sqrt(max(simulated * (1 - simulated), 1e-4) / len(direct_hits))
    return abs(float(direct_hits.mean()) - simulated) <= 4 * se


def test_the_nulls_tails_match_an_independent_simulation_on_shared_runs() -> None:
    """The printed numbers (P(at least 1), P(at least k), the 95th percentile, the sign's 95 % range) of the
    vectorised null against a direct loop over the verdict code, on a claim set whose cells share CATAL's runs."""
    null = _shared_null(100_000, positive=10)
    held, contradicted, positive = _direct_null(800)
    h, c, sign = null.primary.held, null.primary.contradicted, null.sign
    assert 0.02 < h.p_any < 0.5 and 0.02 < c.p_any < 0.5  # neither tail is trivially 0 or 1
    assert _agree(h.p_any, held >= 1) and _agree(c.p_any, contradicted >= 1)
    assert _agree(h.p_at_most_q95, held <= h.q95)
    assert _agree(c.p_at_most_q95, contradicted <= c.q95) and c.p_at_most_q95 >= 0.95
    assert abs(held.mean() - h.mean) <= 4 * held.std(ddof=1) / math.sqrt(len(held))
    assert _agree(sign.p_at_least, positive >= 10) and _agree(sign.p_in_range, (positive >= sign.q025)
                                                              & (positive <= sign.q975))
    # The percentiles are the smallest counts reaching their level.
    assert h.p_at_most_q95 >= 0.95 and sign.p_in_range >= 0.95


def test_the_sign_count_on_shared_runs_is_wider_than_coins_by_the_exact_amount() -> None:
    """Two claims of one cell have mean differences correlated ½ (they share CATAL's mean), so their signs are
    correlated 1/3 (P(both > 0) = 1/4 + arcsin(½)/2π = 1/3): a cell of m claims has sign variance m/4 + m(m−1)/12.
    For cells of 8, 4 and 1 that is 8.92, against 3.25 for 13 independent coins."""
    null = _shared_null(100_000)
    counts = NS.simulate_counts([3] * 3, [c for c, size in enumerate(SHARED_CELLS) for _ in range(size)],
                                SHARED_MARGINS, [NS.NullRule("cell", (0,) * 13)], 0.05, 100_000,
                                np.random.default_rng(22))[1]
    exact = sum(m / 4 + m * (m - 1) / 12 for m in SHARED_CELLS)
    assert exact == pytest.approx(8.9167, abs=1e-4)
    assert counts.mean() == pytest.approx(6.5, abs=0.03) and counts.var() == pytest.approx(exact, rel=0.03)
    # Its 95 % range is wider than the binomial's.
    low, high = scipy_stats.binom.interval(0.95, 13, 0.5)
    assert null.sign.q025 < low and null.sign.q975 > high


def test_independent_single_claim_cells_give_the_exact_family_wise_rate() -> None:
    """Three cells of one claim each are three independent level-α tests: P(at least 1 held) = 1 − 0.95³."""
    null = _shared_null(200_000, cells=(1, 1, 1), margins=(0.2, 0.2, 0.2))
    held = null.primary.held
    assert held.mean == pytest.approx(3 * 0.05, abs=4 * held.mean_se)
    assert held.p_any == pytest.approx(1 - 0.95 ** 3, abs=4 * held.p_any_se)
    assert null.sign.mean == pytest.approx(1.5, abs=0.01)


def _expected_false_decisions_match_a_direct_simulation(direct: dict[str, float]) -> None:
    """`null_decisions` on one null grid predicts what running the whole statistics on fresh null grids gives,
    with the grid's own structure: 83 claims in 15 cells (23 claim groups) for the primary rule."""
    scores = _null_grid(np.random.default_rng(9))
    config = SC.StatisticsConfig(bootstrap_reps=1, null_reps=20_000)
    null = S.null_decisions(scores, CMP.compare_to_reference(scores, config), config)
    assert null.claims == 83 and null.primary.families == 15
    assert [r.families for r in null.rules] == [15, 23, 1, 15]
    # 40 grids of 83 claims: the direct mean count has a Monte-Carlo SE of about 0.15, P(at least 1) of 0.08.
    assert null.primary.held.mean == pytest.approx(direct["held_per_grid"], abs=0.45)
    assert null.primary.contradicted.mean == pytest.approx(direct["contradicted_per_grid"], abs=0.45)
    assert null.primary.held.p_any == pytest.approx(direct["any_held"], abs=0.3)
    assert 0 < null.primary.held.p_any < 1 and 0 < null.primary.held.mean < 0.05 * 2 * 15
