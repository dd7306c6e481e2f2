"""MIG, DCI and SAP on synthetic codes, and the per-run tables built from codes.npz files."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from benchmark.analysis import disentanglement as D
from benchmark.analysis import run_codes as C
from benchmark.common.errors import ConfigError, DataIntegrityError
from benchmark.data.store import npz_bytes

N_TASKS, EPISODES = 100, 2


def _factors(seed: int = 0, n_tasks: int = N_TASKS) -> tuple[np.ndarray, np.ndarray]:
    """Three continuous factors per task, repeated over episodes; and the task id of each row."""
    rng = np.random.default_rng(seed)
    tasks = np.repeat(np.arange(n_tasks), EPISODES)
    return rng.uniform(0.5, 1.5, size=(n_tasks, 3))[tasks], tasks


def _identity(factors: np.ndarray, seed: int = 1) -> np.ndarray:
    """z = factors + small noise, plus two pure-noise dimensions (a code may be larger than the factors)."""
    rng = np.random.default_rng(seed)
    return np.hstack([factors + 0.01 * rng.normal(size=factors.shape), rng.normal(size=(len(factors), 2))])


def _rotation(factors: np.ndarray, seed: int = 1) -> np.ndarray:
    """The identity code with factors 0 and 1 mixed by a 45° rotation: both dimensions carry both factors."""
    z = _identity(factors, seed)
    c = s = math.sqrt(0.5)
    z[:, :2] = (z[:, :2] - 1.0) @ np.array([[c, s], [-s, c]])
    return z


@pytest.fixture(scope="module")
def data() -> dict[str, object]:
    factors, tasks = _factors()
    codes = {"identity": _identity(factors), "rotation": _rotation(factors),
             "random": np.random.default_rng(2).normal(size=(len(factors), 5))}
    return {"factors": factors, "tasks": tasks, "codes": codes,
            "scores": {name: D.score_codes(z, factors, tasks) for name, z in codes.items()}}


# ---------------------------------------------------------------------------------------------------- metrics


def test_identity_codes_score_near_one(data):
    scores = data["scores"]["identity"]
    # MIG's plug-in MI with 5 bins on 100 tasks loses a little to bin edges and estimation bias (module notes).
    assert scores["mig"] > 0.8
    for key in ("dci_disentanglement", "dci_completeness", "dci_informativeness", "sap"):
        assert scores[key] > 0.95, key


def test_rotation_of_two_factors_scores_clearly_lower(data):
    identity, rotation = data["scores"]["identity"], data["scores"]["rotation"]
    for key in ("mig", "dci_disentanglement", "dci_completeness", "sap"):
        assert rotation[key] < identity[key] - 0.25, key
    # A rotation is invertible: the factors stay predictable, only not from one dimension each.
    assert rotation["dci_informativeness"] > 0.9


def test_random_codes_score_near_zero(data):
    scores = data["scores"]["random"]
    assert scores["mig"] < 0.05
    assert scores["sap"] < 0.05
    assert scores["dci_disentanglement"] < 0.1
    assert scores["dci_completeness"] < 0.1
    assert scores["dci_informativeness"] < 0.1


@pytest.mark.parametrize("name", ["identity", "rotation"])
def test_scores_are_invariant_to_permuting_latent_dimensions(data, name):
    z = data["codes"][name]
    permutation = np.array([3, 0, 4, 2, 1])
    permuted = D.score_codes(z[:, permutation], data["factors"], data["tasks"])
    for key, value in data["scores"][name].items():
        assert permuted[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    a = D.dci(z, data["factors"], data["tasks"]).importance
    b = D.dci(z[:, permutation], data["factors"], data["tasks"]).importance
    np.testing.assert_allclose(b, a[permutation], rtol=1e-9, atol=1e-12)


def test_constant_factors_are_skipped(data):
    factors, tasks, z = data["factors"], data["tasks"], data["codes"]["identity"]
    with_constant = np.hstack([factors[:, :1], np.full((len(factors), 1), 1.0), factors[:, 1:]])
    assert D.varying_factors(with_constant).tolist() == [True, False, True, True]
    assert D.score_codes(z, with_constant, tasks) == pytest.approx(data["scores"]["identity"])
    assert D.dci(z, with_constant, tasks).factors_used == (0, 2, 3)
    nothing = D.score_codes(z, np.ones((len(z), 2)), tasks)
    assert all(math.isnan(v) for v in nothing.values())


def test_hand_checked_values():
    # A categorical factor with 4 evenly spaced levels falls into 4 distinct bins of 5: I = H exactly; a
    # constant second dimension carries nothing.
    v = np.repeat([0.0, 1.0, 2.0, 3.0], 5)[:, None]
    z = np.hstack([v, np.zeros_like(v)])
    assert D.mig(z, v) == pytest.approx(1.0)
    assert D.sap(z, v) == pytest.approx(1.0)
    assert D.mig(z[:, ::-1], v) == pytest.approx(1.0)
    # Importance matrices: diagonal -> (1, 1); uniform -> (0, 0); one code for both factors -> (0, 1).
    assert D.dci_from_importance(np.eye(3)) == pytest.approx((1.0, 1.0))
    assert D.dci_from_importance(np.full((3, 3), 1 / 3)) == pytest.approx((0.0, 0.0))
    assert D.dci_from_importance(np.array([[1.0, 1.0], [0.0, 0.0]])) == pytest.approx((0.0, 1.0))
    d, c = D.dci_from_importance(np.ones((3, 1)))
    assert math.isnan(d) and c == pytest.approx(0.0)
    # Squared correlation: an exact linear relation scores 1 whatever the scale; a constant dimension 0.
    x = np.linspace(0, 1, 11)
    np.testing.assert_allclose(D.squared_correlations(np.c_[-3 * x + 2, np.ones(11)], x), [[1.0], [0.0]])


def test_discretisation():
    assert D.histogram_discretise(np.array([0.0, 0.5, 1.0]), 2)[:, 0].tolist() == [0, 1, 1]
    assert len(set(D.histogram_discretise(np.array([2.0, 2.0, 2.0]), 5)[:, 0].tolist())) == 1  # one bin
    assert D.discretise_factors(np.array([0.9, 0.5, 0.9, 1.5]), 5)[:, 0].tolist() == [1, 0, 1, 2]
    assert np.unique(D.discretise_factors(np.linspace(0, 1, 50), 5)).tolist() == [0, 1, 2, 3, 4]


def test_the_counted_contingency_tables_give_sklearns_mutual_information_to_the_bit():
    """`mutual_information_matrix` counts each pair's table itself; sklearn's `mutual_info_score` on the labels
    builds it as a sparse matrix. Both must give the same bits: codes of every scale, a constant dimension,
    factors with few and many distinct values, one row per class."""
    from sklearn.metrics import mutual_info_score

    rng = np.random.default_rng(0)
    for trial in range(200):
        rows, dims, factors = int(rng.integers(2, 300)), int(rng.integers(1, 8)), int(rng.integers(1, 4))
        z = rng.normal(size=(rows, dims)) * rng.choice([1e-3, 1.0, 100.0])
        if trial % 5 == 0:
            z[:, 0] = 1.0
        v = np.stack([rng.choice(rng.normal(size=int(rng.integers(1, 30))), rows) for _ in range(factors)], 1)
        zd, vd = D.histogram_discretise(z, 5), D.discretise_factors(v, 5)
        from_labels = np.array([[mutual_info_score(vd[:, k], zd[:, l]) for k in range(factors)]
                                for l in range(dims)])
        assert D.mutual_information_matrix(z, v).tobytes() == from_labels.tobytes(), trial


def test_split_keeps_tasks_together_and_is_seeded():
    groups = np.repeat([f"t{i}" for i in range(10)], 3)
    train, test = D.split_by_group(groups, 0.3, seed=0)
    assert test.sum() == 9 and not set(groups[train]) & set(groups[test])
    again = D.split_by_group(groups, 0.3, seed=0)
    assert (again[1] == test).all()
    four = np.repeat(["a", "b", "c", "d"], 2)  # 30 % of 4 rounds to 1, but one task gives no R²: hold out 2
    assert len(set(four[D.split_by_group(four, 0.3, seed=0)[1]])) == 2
    assert len(set(four[:6][D.split_by_group(four[:6], 0.3, seed=0)[1]])) == 1  # three tasks: one held out
    train, test = D.split_by_group(groups[:6], 0.3, seed=0)  # two tasks: no split
    assert train.all() and not test.any()
    result = D.dci(np.random.default_rng(0).normal(size=(6, 2)), np.repeat([[1.0], [2.0]], 3, axis=0), groups[:6])
    assert result.n_test == 0 and math.isnan(result.informativeness)


def test_deterministic_and_other_regressor(data):
    factors, tasks, z = data["factors"], data["tasks"], data["codes"]["rotation"]
    assert D.score_codes(z, factors, tasks) == data["scores"]["rotation"]
    forest = D.score_codes(z, factors, tasks, D.DisentanglementConfig(regressor="random-forest", n_estimators=30))
    assert forest["dci_disentanglement"] < data["scores"]["identity"]["dci_disentanglement"] - 0.25


def test_config_is_checked():
    with pytest.raises(ConfigError, match="regressor"):
        D.DisentanglementConfig(regressor="lasso")
    with pytest.raises(ConfigError, match="bins"):
        D.DisentanglementConfig(bins=1)
    with pytest.raises(ConfigError, match="test_fraction"):
        D.DisentanglementConfig(test_fraction=1.0)
    assert "5 equal-width bins" in D.DisentanglementConfig().describe()


# ---------------------------------------------------------------------------------------------------- codes files


def _codes_arrays(seed: int, mixed: bool, n_tasks: int = 30) -> dict[str, np.ndarray]:
    factors, tasks = _factors(seed, n_tasks)
    rows = []
    for i, set_name in enumerate(("recombination", "id", "ood")):
        rows += [set_name] * (len(tasks) // 3 + (1 if i < len(tasks) % 3 else 0))
    probe = np.full((4, 3), 1.0)
    probe[:, 1] = [0.5, 0.5, 1.5, 1.5]  # a probe set: only mass varies (excluded by default)
    z = (_rotation if mixed else _identity)(np.vstack([factors, probe]), seed)
    return {
        "task_id": np.array([f"toy/{s}/{t:03d}" for s, t in zip(rows, tasks)] + ["toy/probe-mass-scale/000"] * 2
                            + ["toy/probe-mass-scale/001"] * 2),
        "set": np.array(rows + ["probe-mass-scale"] * 4),
        "episode": np.array(list(np.tile(np.arange(EPISODES), n_tasks)) + [0, 1, 0, 1], dtype=np.int32),
        "z": z.astype(np.float32),
        "policy_dims": np.array([0, 1, 2], dtype=np.int32),
        "factor_names": np.array(["velocity", "mass", "friction"]),
        "factors": np.vstack([factors, probe]),
    }


@pytest.fixture(scope="module")
def codes_files(tmp_path_factory) -> dict[tuple[str, str, int], object]:
    root = tmp_path_factory.mktemp("codes")
    paths = {}
    for method, mixed in (("corro", True), ("catal", False)):
        for seed in ((0, 1) if method == "catal" else (0,)):
            path = root / f"{method}-{seed}.npz"
            path.write_bytes(npz_bytes(_codes_arrays(seed, mixed)))
            paths[(method, "halfcheetah-vel", seed)] = path
    return paths


def test_load_codes_round_trip_and_order(codes_files):
    runs = C.load_codes(codes_files)
    assert [r.key for r in runs] == [("corro", "halfcheetah-vel", 0), ("catal", "halfcheetah-vel", 0),
                                     ("catal", "halfcheetah-vel", 1)]
    run = runs[1]
    assert run.factor_names == ("velocity", "mass", "friction") and run.z.shape == (64, 5)
    assert run.sets == ["id", "ood", "probe-mass-scale", "recombination"]
    probe = run.select(["probe-mass-scale"])
    assert probe.factor("mass").tolist() == [0.5, 0.5, 1.5, 1.5]
    assert run.codes("policy").shape == (64, 3)
    with pytest.raises(ConfigError, match="no factor 'damping'"):
        run.factor("damping")


def test_read_codes_rejects_bad_files(tmp_path):
    arrays = _codes_arrays(0, False)
    del arrays["factors"]
    (tmp_path / "missing.npz").write_bytes(npz_bytes(arrays))
    with pytest.raises(DataIntegrityError, match="missing array 'factors'"):
        C.read_codes(tmp_path / "missing.npz", "catal", "toy", 0)
    arrays = _codes_arrays(0, False)
    arrays["z"] = arrays["z"][:-1]
    (tmp_path / "short.npz").write_bytes(npz_bytes(arrays))
    with pytest.raises(DataIntegrityError, match="one row per episode"):
        C.read_codes(tmp_path / "short.npz", "catal", "toy", 0)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DataIntegrityError, match="cannot read"):
        C.read_codes(tmp_path / "junk.npz", "catal", "toy", 0)


def test_tables_from_runs(codes_files, tmp_path):
    runs = C.load_codes(codes_files)
    per_run = D.disentanglement_scores(runs)
    assert list(per_run.columns) == list(D.RUN_SCORE_COLUMNS)
    assert per_run[["method", "seed"]].values.tolist() == [["corro", 0], ["catal", 0], ["catal", 1]]
    assert (per_run["n_rows"] == 60).all() and (per_run["n_tasks"] == 30).all()  # probe rows left out
    assert (per_run["sets"] == "recombination+id+ood").all() and (per_run["factors"] == "velocity;mass;friction").all()
    catal = per_run[per_run["method"] == "catal"]
    corro = per_run[per_run["method"] == "corro"]
    assert (catal["dci_disentanglement"].to_numpy() > corro["dci_disentanglement"].iloc[0] + 0.2).all()

    summary = D.summarise_scores(per_run)
    assert list(summary.columns) == list(D.SUMMARY_COLUMNS)
    assert summary[["method", "n_seeds"]].values.tolist() == [["corro", 1], ["catal", 2]]
    assert math.isnan(summary.loc[0, "mig_std"]) and not math.isnan(summary.loc[1, "mig_std"])
    assert D.disentanglement_table(runs).equals(summary)

    probe = D.disentanglement_scores(runs, D.DisentanglementConfig(sets=("probe-mass-scale",), code_dims="policy"))
    assert (probe["factors"] == "mass").all() and (probe["n_codes"] == 3).all()
    assert probe["dci_disentanglement"].isna().all()  # one factor: nothing to disentangle from
    absent = D.disentanglement_scores(runs, D.DisentanglementConfig(sets=("probe-none",)))
    assert (absent["n_rows"] == 0).all() and absent["mig"].isna().all()

    text = D.disentanglement_csv(summary)
    assert text == D.disentanglement_csv(D.summarise_scores(D.disentanglement_scores(C.load_codes(codes_files))))
    path = D.write_disentanglement(summary, tmp_path / "out" / "disentanglement.csv")
    assert path.read_text() == text
    back = pd.read_csv(path)
    assert back["mig_mean"].to_numpy() == pytest.approx(summary["mig_mean"].to_numpy(), rel=1e-5)
    markdown = D.disentanglement_markdown(summary)
    assert markdown.splitlines()[0] == ("| Family | Method | Seeds | MIG | DCI-D | DCI-C | DCI-I | SAP | "
                                        "R² (unseen tasks) | random MIG | random DCI-D | random SAP | random R² |")
    # Both toy codes carry the factors, one axis-aligned (catal), one linearly mixed (corro): a linear read-out
    # recovers both, where DCI-D tells them apart; one random code per task recovers nothing.
    assert (per_run["decodability"] > 0.8).all() and (per_run["random_decodability"] < 0.2).all()
    assert "| halfcheetah | CORRO | 1 |" in markdown and " ± " in markdown.splitlines()[3]


def test_a_random_code_scores_near_chance_and_its_baseline_is_reproducible():
    rng = np.random.default_rng(0)
    task_ids = np.repeat(np.arange(40), 3)
    factors = rng.uniform(size=(40, 2))[task_ids]
    first = D.random_task_codes(task_ids, 8, ("seed", 0))
    assert np.array_equal(first, D.random_task_codes(task_ids, 8, ("seed", 0)))
    assert not np.array_equal(first, D.random_task_codes(task_ids, 8, ("seed", 1)))
    assert np.array_equal(first[0], first[2]) and not np.array_equal(first[0], first[3])  # one code per task
    random_scores = D.score_codes(first, factors, task_ids)
    informative = D.score_codes(np.concatenate([factors, rng.normal(size=(120, 6)) * 0.01], axis=1), factors,
                                task_ids)
    assert random_scores["mig"] < 0.2 < informative["mig"]


def test_scoring_the_runs_in_a_pool_gives_the_same_bytes_and_refuses_a_damaged_file(codes_files, tmp_path):
    from benchmark.common.executors import LocalExecutor
    from benchmark.pipeline.code_scores import score_runs

    config = D.DisentanglementConfig()
    in_one_process = D.disentanglement_csv(D.disentanglement_scores(C.load_codes(codes_files), config))
    backwards = dict(reversed(list(codes_files.items())))  # the report order must not come from the units' order
    assert D.disentanglement_csv(score_runs(backwards, config, LocalExecutor(2))) == in_one_process
    assert D.disentanglement_csv(score_runs(codes_files, config)) == in_one_process
    assert list(score_runs({}, config).columns) == list(D.RUN_SCORE_COLUMNS)

    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(DataIntegrityError, match=f"{junk}: cannot read task codes"):
        score_runs({**codes_files, ("focal", "halfcheetah-vel", 0): junk}, config, LocalExecutor(2))


def test_the_figure_claims_read_only_the_methods_the_stage_loads_for_them(codes_files, tmp_path):
    from benchmark.analysis.csv_format import frame_csv
    from benchmark.analysis.figure_claims import figure_claims, judge_figure_claims
    from benchmark.pipeline.commands.analysis import FIGURE_CLAIM_METHODS

    other = tmp_path / "focal-0.npz"
    other.write_bytes(npz_bytes(_codes_arrays(3, True)))
    every_run = C.load_codes({**codes_files, ("focal", "halfcheetah-vel", 0): other})
    loaded = [run for run in every_run if run.method in FIGURE_CLAIM_METHODS]
    assert len(loaded) < len(every_run)
    families = ["halfcheetah-vel"]
    assert (frame_csv(judge_figure_claims(figure_claims(loaded, families)))
            == frame_csv(judge_figure_claims(figure_claims(every_run, families))))
