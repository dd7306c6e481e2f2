"""Figures 2-6 from small synthetic inputs: each builds, its PNG and PDF bytes are stable across two builds, missing
pieces give "no runs" panels instead of errors, and Fig. 4 is drawn from CATAL's own names (issue 7, "Tests")."""

from __future__ import annotations

import math

import matplotlib as mpl
import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.text import Text
from scipy import stats

from benchmark.analysis import figures as F
from benchmark.analysis.disentanglement import RunCodes, load_codes
from benchmark.data.store import npz_bytes
from benchmark.learning.config import MetaTrainConfig
from benchmark.learning.framework import describe_method
from benchmark.learning.registry import build_encoder
from benchmark.learning.training import phase_schedule

FACTORS = {"halfcheetah-vel": ("velocity", "mass", "friction"), "ant-dir": ("direction", "mass", "friction")}
PROBES = {"probe-mass-friction": ("mass", "friction"), "probe-velocity-only": ("velocity",),
          "probe-mass-only": ("mass",), "probe-velocity-mass": ("velocity", "mass"),
          "probe-velocity-mass-friction": ("velocity", "mass", "friction")}


def _codes_arrays(family: str, seed: int, n_tasks: int = 4, episodes: int = 2) -> dict[str, np.ndarray]:
    """A codes.npz's arrays: test sets, the mass-scale probe and (halfcheetah) the factor probes."""
    rng = np.random.default_rng([seed, len(family)])
    names = FACTORS[family]
    sets = {"recombination": names, "id": names, "probe-mass-scale": ("mass",)}
    if family == "halfcheetah-vel":
        sets.update(PROBES)
    task_id, set_, episode, factors = [], [], [], []
    for set_name, vary in sets.items():
        for t in range(3 if set_name == "probe-mass-scale" else n_tasks):
            values = dict.fromkeys(names, 1.0)
            for name in vary:
                values[name] = ((0.5, 1.0, 1.5)[t] if set_name == "probe-mass-scale"
                                else round(float(rng.uniform(0.7, 1.3)), 4))
            for e in range(episodes):
                task_id.append(f"{family}/{set_name}/{t:03d}")
                set_.append(set_name)
                episode.append(e)
                factors.append([values[n] for n in names])
    factors_array = np.array(factors)
    z = np.hstack([factors_array + 0.05 * rng.normal(size=factors_array.shape), rng.normal(size=(len(factors), 2))])
    return {"task_id": np.array(task_id), "set": np.array(set_), "episode": np.array(episode, dtype=np.int32),
            "z": z.astype(np.float32), "policy_dims": np.arange(2, 5, dtype=np.int32),
            "factor_names": np.array(names), "factors": factors_array}


@pytest.fixture(scope="module")
def codes(tmp_path_factory) -> list[RunCodes]:
    """Synthetic codes.npz files, loaded as the pipeline loads them: CATAL (2 seeds) and CORRO (1 seed)."""
    root = tmp_path_factory.mktemp("codes")
    paths = {}
    for method, seeds in (("catal", (0, 1)), ("corro", (0,))):
        for family in FACTORS:
            for seed in seeds:
                path = root / f"{method}-{family}-{seed}.npz"
                path.write_bytes(npz_bytes(_codes_arrays(family, seed + 7 * len(method))))
                paths[(method, family, seed)] = path
    return load_codes(paths)


def _curves(methods=("pearl", "corro", "catal", "catal-i"), seeds=3) -> pd.DataFrame:
    rows = []
    for m, method in enumerate(methods):
        for family in FACTORS:
            for seed in range(1 if method == "pearl" else seeds):
                rng = np.random.default_rng([m, seed])
                for step in (0, 500, 1000):
                    for task in range(2):
                        for episode in range(2):
                            rows.append({"method": method, "family": family, "seed": seed, "step": step,
                                         "set": "recombination", "task_id": f"{family}/recombination/{task}",
                                         "episode": episode, "return": step / 10 + 40 * m + 5 * rng.normal()})
    return pd.DataFrame(rows)


def _episodes(methods=("corro", "catal"), seeds=3) -> pd.DataFrame:
    rows = []
    for m, method in enumerate(methods):
        for seed in range(seeds):
            for k, (set_name, _, _) in enumerate(F.FIG3_SETS):
                for task in range(2):
                    for episode in range(2):
                        rows.append({"method": method, "family": "halfcheetah-vel", "setting": set_name,
                                     "seed": seed, "task_id": f"h/{set_name}/{task}", "episode": episode,
                                     "return": -100.0 * k + 50 * m + 10 * seed + episode})
    return pd.DataFrame(rows)


def _texts(fig) -> list[str]:
    return [t.get_text() for t in fig.findobj(Text)]


def _built_twice(tmp_path, write) -> dict[str, bytes]:
    first, second = tmp_path / "a", tmp_path / "b"
    paths = write(first)
    write(second)
    assert len(paths) == 2 and {p.suffix for p in paths} == {".png", ".pdf"} and len({p.stem for p in paths}) == 1
    out = {}
    for path in paths:
        data = path.read_bytes()
        assert data == (second / path.name).read_bytes(), f"{path.name} differs between two builds"
        out[path.suffix] = data
    png, pdf = out[".png"], out[".pdf"]
    assert png.startswith(b"\x89PNG") and b"tEXt" not in png and b"Software" not in png
    assert pdf.startswith(b"%PDF") and b"/Producer" not in pdf and b"/CreationDate" not in pdf
    assert b"matplotlib" not in pdf.lower()
    return out


# ---------------------------------------------------------------------------------------------------- bytes


def test_figure2_bytes_are_stable(tmp_path, codes):
    _built_twice(tmp_path, lambda out: F.figure2(codes, out))
    assert {p.name for p in (tmp_path / "a").iterdir()} == {"fig2.png", "fig2.pdf"}


def test_figure3_bytes_are_stable_and_matplotlib_state_is_left_alone(tmp_path):
    before = dict(mpl.rcParams)
    _built_twice(tmp_path, lambda out: F.figure3(_episodes(), out))
    assert dict(mpl.rcParams) == before


def test_figure4_bytes_are_stable(tmp_path):
    _built_twice(tmp_path, lambda out: F.figure4(F.FrameworkSpec.from_dict(describe_method("catal")), out))


def test_figure5_bytes_are_stable(tmp_path):
    _built_twice(tmp_path, lambda out: F.figure5(_curves(), out))


def test_figure6_bytes_are_stable(tmp_path, codes):
    _built_twice(tmp_path, lambda out: F.figure6(codes, out))


# ---------------------------------------------------------------------------------------------------- content


def test_figure2_panels(codes):
    fig = F.build_figure2(codes)
    titles = [ax.get_title(loc="left") for ax in fig.axes if ax.get_title(loc="left")]
    assert titles == ["(a) CORRO: mass + friction vary", "(b) CATAL: mass + friction vary",
                      "(c) CORRO: velocity vary", "(d) CORRO: mass vary"]
    assert F.NO_RUNS not in _texts(fig)
    # Without CORRO, its three panels say so and CATAL's is still drawn.
    fig = F.build_figure2([r for r in codes if r.method == "catal"])
    assert _texts(fig).count(F.NO_RUNS) == 3
    # A seed that CORRO does not have: every CORRO panel is empty, nothing raises.
    assert _texts(F.build_figure2(codes, seed=1)).count(F.NO_RUNS) == 3
    assert _texts(F.build_figure2([])).count(F.NO_RUNS) == 4


def test_figure3_scores_and_missing_method():
    scores = F.factor_count_scores(_episodes())
    # seed 0 of CORRO on 1 factor: returns 0, 1 per task -> mean 0.5.
    row = scores[(scores["method"] == "corro") & (scores["seed"] == 0) & (scores["n_factors"] == 1)]
    assert row["score"].tolist() == [0.5]
    assert sorted(scores["n_factors"].unique()) == [1, 2, 3]
    fig = F.build_figure3(_episodes(methods=("catal",), seeds=1))
    assert "CORRO (no runs)" in _texts(fig)
    assert F.NO_RUNS in _texts(F.build_figure3(_episodes().iloc[0:0]))
    # The episode frame may name its set column "set" (as returns.csv does).
    assert not F.factor_count_scores(_episodes().rename(columns={"setting": "set"})).empty


def test_figure4_is_drawn_from_catal_own_names():
    encoder = build_encoder("catal", 17, 6)
    spec = F.FrameworkSpec.from_dict(describe_method("catal"))
    assert set(spec.loss_terms) == set(encoder.loss_weights)
    assert spec.phases == tuple(s.name for s in phase_schedule(encoder, MetaTrainConfig()))
    assert [name for name, _ in spec.modules] == [name for name, _ in encoder.named_children()]
    assert spec.latent_split == (("shared", 2), ("local", 4), ("global", 2))
    assert spec.policy_dims == tuple(range(2, 8))
    texts = _texts(F.build_figure4(spec))
    for name in (*encoder.loss_weights, *spec.phases, *(n for n, _ in spec.modules), "evaluate_run"):
        assert any(name in text for text in texts), name
    for term, weight in encoder.loss_weights.items():
        assert any(f"λ = {weight:g}" in text for text in texts), term
    # An ablation draws fewer losses: the diagram follows the code, not a drawing.
    ablation = F.FrameworkSpec.from_dict(describe_method("catal-icr"))
    assert set(ablation.loss_terms) == {"recon", "kl"}  # the prior p(z) stays in the base framework
    assert "indep" not in _texts(F.build_figure4(ablation))
    # Another method's stages: CORRO's generator phase comes first.
    assert F.FrameworkSpec.from_dict(describe_method("corro")).phases[0] == "generator:generator"
    assert "cvae_kl" in _texts(F.build_figure4(F.FrameworkSpec.from_dict(describe_method("corro"))))


def test_figure5_bands_and_single_seed():
    fig = F.build_figure5(_curves())
    panels = [ax for ax in fig.axes if ax.get_visible()]
    # Baselines and ablations in separate rows, CATAL in both.
    assert [ax.get_title() for ax in panels] == ["halfcheetah: CATAL vs baselines", "ant: CATAL vs baselines",
                                                 "halfcheetah: CATAL vs ablations", "ant: CATAL vs ablations"]
    # A band per method with more than one seed (Offline PEARL has one): CORRO + CATAL, CATAL + CATAL-I.
    assert all(len([c for c in ax.collections if isinstance(c, PolyCollection)]) == 2 for ax in panels)
    # One seed everywhere: lines without bands; a requested family without runs says so.
    fig = F.build_figure5(_curves(seeds=1), families=["halfcheetah-vel", "ant-dir", "walker-params"],
                          methods=["catal", "csro"])
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert all(not [c for c in ax.collections if isinstance(c, PolyCollection)] for ax in panels)
    assert _texts(fig).count(F.NO_RUNS) == 1 and "CSRO (no runs)" in _texts(fig)
    assert F.NO_RUNS in _texts(F.build_figure5(_curves().iloc[0:0]))


def test_figure6_panels(codes):
    fig = F.build_figure6(codes)
    assert [ax.get_title() for ax in fig.axes if ax.get_visible()] == ["halfcheetah (CATAL)", "ant (CATAL)"]
    assert {"0.5×", "1.0×", "1.5×"} <= set(_texts(fig))
    assert _texts(F.build_figure6(codes, method="csro")).count(F.NO_RUNS) == 2
    assert _texts(F.build_figure6(codes, embedding="pca", families=["walker-params"])).count(F.NO_RUNS) == 1


# ---------------------------------------------------------------------------------------------------- helpers


def test_mean_ci_is_the_t_interval():
    values = [1.0, 2.0, 4.0]
    mean, low, high = F.mean_ci(values)
    expected = stats.t.interval(0.95, 2, loc=np.mean(values), scale=stats.sem(values))
    assert mean == pytest.approx(7 / 3) and (low, high) == pytest.approx(expected)
    mean, low, high = F.mean_ci([3.0])
    assert mean == 3.0 and math.isnan(low) and math.isnan(high)
    assert all(math.isnan(v) for v in F.mean_ci([]))


def test_curve_summary_weighs_tasks_equally():
    frame = pd.DataFrame({"method": "catal", "family": "toy", "seed": 0, "step": 0, "set": "recombination",
                          "task_id": ["a", "a", "b"], "episode": [0, 1, 0], "return": [0.0, 2.0, 10.0]})
    summary = F.curve_summary(frame)
    assert summary[["n", "mean"]].values.tolist() == [[1, 5.5]] and math.isnan(summary.loc[0, "low"])
    assert F.curve_summary(frame, setting="ood").empty


def test_load_curves(tmp_path):
    paths = {}
    for seed in (1, 0):
        path = tmp_path / f"curve{seed}.csv"
        path.write_text("step,set,task_id,episode,return,length\n0,recombination,t/0,0,1.5,200\n"
                        "1000,recombination,t/0,0,2.5,200\n")
        paths[("catal", "toy", seed)] = path
    frame = F.load_curves(paths)
    assert list(frame.columns) == list(F.CURVE_COLUMNS) and frame["seed"].tolist() == [0, 0, 1, 1]
    assert F.load_curves({}).empty


def test_embedding_is_seeded_and_handles_small_inputs():
    z = np.random.default_rng(0).normal(size=(12, 4))
    a, b = F.embed_codes(z), F.embed_codes(z)
    assert a.shape == (12, 2) and np.array_equal(a, b)
    assert F.embed_codes(z[:3]).shape == (3, 2)  # PCA below 5 points
    assert F.embed_codes(z[:, :1]).shape == (12, 2)
    assert np.array_equal(F.embed_codes(np.ones((6, 3))), np.zeros((6, 2)))
    assert F.embed_codes(np.zeros((0, 3))).shape == (0, 2)


def test_method_colours_are_fixed():
    one, two = F.method_colours(["catal", "corro"]), F.method_colours(["corro", "pearl", "catal", "mine"])
    assert one["catal"] == two["catal"] and one["corro"] == two["corro"] and one["catal"] != one["corro"]
    assert "mine" in two


def test_aggregate_figure_is_byte_identical_and_profiles_fall():
    iqm = pd.DataFrame({"method": ["catal", "corro"], "setting": ["id", "id"], "n_families": 4, "n_runs": 12,
                        "min_runs_per_family": 3, "iqm": [0.8, 0.6], "ci_low": [0.7, 0.5], "ci_high": [0.9, 0.7]})
    runs = pd.DataFrame({"setting": "id", "method": ["catal"] * 3 + ["corro"] * 3, "family": "hopper-params",
                         "seed": [0, 1, 2] * 2, "normalised": [0.7, 0.8, 0.9, 0.5, 0.6, 0.7]})
    first = F.figure_bytes(F.build_aggregate_figure(iqm, runs), "png")
    assert first == F.figure_bytes(F.build_aggregate_figure(iqm, runs), "png")
    profile = F.performance_profile(np.array([0.7, 0.8, 0.9]), np.array([0.0, 0.75, 0.95]))
    assert profile.tolist() == pytest.approx([1.0, 2 / 3, 0.0])
