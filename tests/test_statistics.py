"""Statistics on fixed synthetic scores against hand-checked values and scipy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from benchmark.analysis import across_families as AF
from benchmark.analysis import claims as C
from benchmark.analysis import comparisons as CMP
from benchmark.analysis import csv_format as CSV
from benchmark.analysis import intervals as IV
from benchmark.analysis import statistics as S
from benchmark.analysis import statistics_config as SC
from benchmark.analysis import statistics_report as SR
from benchmark.analysis import testability as T
from benchmark.analysis import verdicts as V
from benchmark.common.errors import ConfigError

FAST = SC.StatisticsConfig(bootstrap_reps=2000, seed=11)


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


def test_comparisons_are_paired_and_holm_corrected_per_claim_group() -> None:
    scores = _with_references(_synthetic())
    comparisons = CMP.compare_to_reference(scores, FAST)
    assert list(comparisons.columns) == list(CMP.COMPARISON_COLUMNS)
    assert len(comparisons) == 5 * 4 * 2 and set(comparisons["method"]) == {"catal"}
    assert set(comparisons["test"]) == {"paired"}
    assert set(comparisons["group"]) == {"Table 1", "Table 2"}
    for _, group in comparisons.groupby(["group", "family", "setting"]):
        greater = [V.difference_test(*_pair(scores, r.family, r.setting, r.other)).one_sided_p(True)
                   for r in group.itertuples(index=False)]
        assert group["p_holm_greater"].to_numpy() == pytest.approx(V.holm_correction(greater))
    # A 2-sd advantage with 5 seeds is held somewhere; every verdict follows from its own interval.
    assert V.HELD in set(comparisons["verdict"]) and comparisons["testable"].all()
    for row in comparisons.itertuples(index=False):
        assert row.verdict == V.verdict_from(row.difference, row.ci_low, row.ci_high, row.margin)
    # The family-wise rule decides every paper claim as one family: never more held than per group.
    paper = comparisons[comparisons["source"] == C.PAPER]
    assert (paper["verdict_all_claims"] == V.HELD).sum() <= (paper["verdict"] == V.HELD).sum()
    assert set(comparisons.loc[comparisons["source"] != C.PAPER, "verdict_all_claims"]) <= {CMP.NOT_A_PAPER_CLAIM}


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
    assert result.null.claims == 0 and result.null.expected_held == 0.0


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
    config = SC.StatisticsConfig(bootstrap_reps=500)
    pd.testing.assert_frame_equal(AF.interquartile_means(scores, config), AF.interquartile_means(scaled, config))
    raw = SC.StatisticsConfig(bootstrap_reps=500, normalisation=SC.Normalisation(kind="none"))
    assert not AF.interquartile_means(scores, raw)["iqm"].equals(AF.interquartile_means(scaled, raw)["iqm"])


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="bootstrap_reps"):
        SC.StatisticsConfig(bootstrap_reps=0)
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
    assert SR.statistics_files(S.compute_statistics(scores, SC.StatisticsConfig(bootstrap_reps=2000, seed=12))) \
        != first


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
    result = S.compute_statistics(scores, SC.StatisticsConfig(bootstrap_reps=100))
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
    config = SC.StatisticsConfig(bootstrap_reps=100, normalisation=SC.Normalisation(kind="reference-policies"))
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
    config = SC.StatisticsConfig(bootstrap_reps=100)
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
    no_data = SC.StatisticsConfig(bootstrap_reps=100, data_carries_behaviour={"halfcheetah-vel": False})
    cell = T.cell_testability(frame, no_data).set_index("family").loc["halfcheetah-vel"]
    assert not cell["testable"] and cell["reason"] == T.REASON_NO_BEHAVIOUR


def test_no_scale_or_margin_is_built_from_a_random_policy() -> None:
    assert "random_policy" not in {f.name for f in dataclasses.fields(SC.StatisticsConfig)}
    assert "random_policy" not in {f.name for f in dataclasses.fields(SC.Normalisation)}
    result = S.compute_statistics(_with_references(_synthetic(n_seeds=3)), SC.StatisticsConfig(bootstrap_reps=50))
    assert set(result.normalisation["kind"]) <= {"reference-policies", V.UNTESTABLE}
    assert set(result.margins["basis"]) <= {T.MARGIN_BASIS_REFERENCE, T.MARGIN_BASIS_NONE}


def test_the_testable_bar_is_stable_at_three_seeds_where_references_truly_separate() -> None:
    """Simulated references with normal seed noise, one cell per draw: where the oracle is truly 3 seed std
    above task-blind, a cell is testable with probability above 95 % at 3 seeds (it flips less than 5 % of
    the time); where they are equal, it passes about 10 % of the time (docs/statistics.md)."""
    rng = np.random.default_rng(4)
    draws = 1000

    def testable_rate(true_gap: float) -> float:
        rows = []
        for i in range(draws):
            blind, oracle = rng.normal(0.0, 1.0, 3), rng.normal(true_gap, 1.0, 3)
            rows += [{"method": m, "family": "hopper-params", "setting": f"cell{i}", "seed": k, "score": v}
                     for m, values in ((C.TASK_BLIND, blind), (C.ORACLE, oracle)) for k, v in enumerate(values)]
        return float(T.cell_testability(pd.DataFrame(rows), SC.StatisticsConfig())["testable"].mean())

    assert testable_rate(3.0) > 0.95
    assert 0.07 < testable_rate(0.0) < 0.13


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
    """Identical methods through `compare_to_reference`: the fraction of families of paper claims (one claim
    group on one family and setting) with at least one "held", and with at least one "contradicted", and the
    mean number of held and contradicted paper claims per grid."""
    rng = np.random.default_rng(seed)
    held = contradicted = families = held_claims = contradicted_claims = 0
    for _ in range(n_simulations):
        comparisons = CMP.compare_to_reference(_null_grid(rng), SC.StatisticsConfig(bootstrap_reps=1, alpha=alpha))
        paper = comparisons[comparisons["source"] == C.PAPER]
        held_claims += int((paper["verdict"] == V.HELD).sum())
        contradicted_claims += int((paper["verdict"] == V.CONTRADICTED).sum())
        for _, group in paper.groupby(["group", "family", "setting"]):
            families += 1
            held += int((group["verdict"] == V.HELD).any())
            contradicted += int((group["verdict"] == V.CONTRADICTED).any())
    return {"held": held / families, "contradicted": contradicted / families, "families": families,
            "held_per_grid": held_claims / n_simulations, "contradicted_per_grid": contradicted_claims / n_simulations}


@pytest.fixture(scope="module")
def null_rates() -> dict[str, float]:
    """`false_verdict_rates` on 40 null grids, shared by the tests that read it (about 30 s)."""
    return false_verdict_rates(40)


def test_identical_methods_are_falsely_held_or_contradicted_at_most_alpha_per_family(null_rates) -> None:
    rates = null_rates
    assert rates["families"] == 40 * 23
    # Holm's bound is α per family; the simulated rate carries Monte-Carlo error (2 binomial SEs, about 0.014).
    tolerance = 2 * math.sqrt(0.05 * 0.95 / rates["families"])
    assert rates["held"] <= 0.05 + tolerance and rates["contradicted"] <= 0.05 + tolerance
    # Not vacuous: a real advantage is found by the same code.
    scores = _null_grid(np.random.default_rng(5), n_seeds=5)
    scores.loc[scores["method"] == "catal", "score"] += 4.0
    comparisons = CMP.compare_to_reference(scores, SC.StatisticsConfig(bootstrap_reps=1))
    assert (comparisons["verdict"] == V.HELD).mean() > 0.5


def test_the_vectorised_null_decides_as_the_rule_does_on_every_draw() -> None:
    rng = np.random.default_rng(8)
    reference, others = rng.standard_normal((300, 3)), rng.standard_normal((300, 4, 3))
    margins = [0.0, 0.2, 0.5, math.nan]
    held, contradicted = V.false_decisions(reference, others, margins, 0.05)
    for r in range(300):
        tests = [V.difference_test(reference[r], others[r, j], [0, 1, 2], [0, 1, 2]) for j in range(4)]
        verdicts = [j.verdict for j in V.judge_claims(tests, margins, 0.05)]
        assert (held[r], contradicted[r]) == (verdicts.count(V.HELD), verdicts.count(V.CONTRADICTED))
    assert held.sum() > 0 and contradicted.sum() > 0  # the draws reach both verdicts


def test_the_expected_false_decisions_match_a_direct_simulation(null_rates) -> None:
    """`null_decisions` on one null grid predicts the mean number of false verdicts that running the whole
    statistics on fresh null grids gives."""
    scores = _null_grid(np.random.default_rng(9))
    config = SC.StatisticsConfig(bootstrap_reps=1, null_reps=4000)
    null = S.null_decisions(scores, CMP.compare_to_reference(scores, config), config)
    assert null.claims == 83
    direct = null_rates
    # 40 grids of 83 claims: the direct mean count has a Monte-Carlo SE of about 0.15.
    assert null.expected_held == pytest.approx(direct["held_per_grid"], abs=0.45)
    assert null.expected_contradicted == pytest.approx(direct["contradicted_per_grid"], abs=0.45)
    assert 0 < null.p_any_held < 1 and 0 < null.expected_held < 0.05 * 2 * 83
