"""Figures 2-6 and the aggregate figure from synthetic inputs: each builds, its PNG and PDF bytes are stable across
two builds, missing pieces give "no runs" panels instead of errors, Fig. 4 is drawn from CATAL's own names, no two
texts of a figure overlap, and every grid entry has its own colour, the reference policies drawn as bounds."""

from __future__ import annotations

import math

import matplotlib as mpl
import numpy as np
import pandas as pd
import pytest
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.text import Text
from matplotlib.transforms import Bbox
from scipy import stats

from benchmark.analysis.claims import REFERENCE_POLICIES
from benchmark.analysis.figures import (
    FIGURE_NAMES,
    across_seeds,
    aggregate,
    embedding,
    fig2,
    fig3,
    fig4,
    fig5,
    fig6,
    style,
)
from benchmark.analysis.run_codes import RunCodes, load_codes
from benchmark.analysis.tables import method_label
from benchmark.data.store import npz_bytes
from benchmark.learning.config import MetaTrainConfig
from benchmark.learning.framework import describe_method
from benchmark.learning.registry import build_encoder
from benchmark.learning.training import phase_schedule

FACTORS = {"halfcheetah-vel": ("velocity", "mass", "friction"), "ant-dir": ("direction", "mass", "friction")}
OTHER_FACTORS = {"hopper-params": ("mass", "damping", "friction"), "walker-params": ("mass", "damping", "friction"),
                 "dmc-cheetah-vel": ("velocity", "mass", "friction")}
PROBES = {"probe-mass-friction": ("mass", "friction"), "probe-velocity-only": ("velocity",),
          "probe-mass-only": ("mass",), "probe-velocity-mass": ("velocity", "mass"),
          "probe-velocity-mass-friction": ("velocity", "mass", "friction")}


def _codes_arrays(family: str, seed: int, n_tasks: int = 4, episodes: int = 2) -> dict[str, np.ndarray]:
    """A codes.npz's arrays: test sets, the mass-scale probe and (halfcheetah) the factor probes."""
    rng = np.random.default_rng([seed, len(family)])
    names = {**FACTORS, **OTHER_FACTORS}[family]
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
            for k, (set_name, _, _) in enumerate(fig3.FIG3_SETS):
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
    _built_twice(tmp_path, lambda out: fig2.figure2(codes, out))
    assert {p.name for p in (tmp_path / "a").iterdir()} == {"fig2.png", "fig2.pdf"}


def test_figure3_bytes_are_stable_and_matplotlib_state_is_left_alone(tmp_path):
    before = dict(mpl.rcParams)
    _built_twice(tmp_path, lambda out: fig3.figure3(_episodes(), out))
    assert dict(mpl.rcParams) == before


def test_figure4_bytes_are_stable(tmp_path):
    _built_twice(tmp_path, lambda out: fig4.figure4(fig4.FrameworkSpec.from_dict(describe_method("catal")), out))


def test_figure5_bytes_are_stable(tmp_path):
    _built_twice(tmp_path, lambda out: fig5.figure5(_curves(), out))


def test_figure6_bytes_are_stable(tmp_path, codes):
    _built_twice(tmp_path, lambda out: fig6.figure6(codes, out))


# ---------------------------------------------------------------------------------------------------- content


def test_figure2_panels(codes):
    fig = fig2.build_figure2(codes)
    titles = [ax.get_title(loc="left") for ax in fig.axes if ax.get_title(loc="left")]
    assert titles == ["(a) CORRO: mass + friction vary", "(b) CATAL: mass + friction vary",
                      "(c) CORRO: velocity vary", "(d) CORRO: mass vary"]
    assert style.NO_RUNS not in _texts(fig)
    # Without CORRO, its three panels say so and CATAL's is still drawn.
    fig = fig2.build_figure2([r for r in codes if r.method == "catal"])
    assert _texts(fig).count(style.NO_RUNS) == 3
    # A seed that CORRO does not have: every CORRO panel is empty, nothing raises.
    assert _texts(fig2.build_figure2(codes, seed=1)).count(style.NO_RUNS) == 3
    assert _texts(fig2.build_figure2([])).count(style.NO_RUNS) == 4


def test_figure3_scores_and_missing_method():
    scores = fig3.factor_count_scores(_episodes())
    # seed 0 of CORRO on 1 factor: returns 0, 1 per task -> mean 0.5.
    row = scores[(scores["method"] == "corro") & (scores["seed"] == 0) & (scores["n_factors"] == 1)]
    assert row["score"].tolist() == [0.5]
    assert sorted(scores["n_factors"].unique()) == [1, 2, 3]
    fig = fig3.build_figure3(_episodes(methods=("catal",), seeds=1))
    assert "CORRO (no runs)" in _texts(fig)
    assert style.NO_RUNS in _texts(fig3.build_figure3(_episodes().iloc[0:0]))
    # The episode frame may name its set column "set" (as returns.csv does).
    assert not fig3.factor_count_scores(_episodes().rename(columns={"setting": "set"})).empty


def test_figure4_is_drawn_from_catal_own_names():
    encoder = build_encoder("catal", 17, 6)
    spec = fig4.FrameworkSpec.from_dict(describe_method("catal"))
    assert set(spec.loss_terms) == set(encoder.loss_weights)
    assert spec.phases == tuple(s.name for s in phase_schedule(encoder, MetaTrainConfig()))
    assert [name for name, _ in spec.modules] == [name for name, _ in encoder.named_children()]
    assert spec.latent_split == (("shared", 2), ("local", 4), ("global", 2))
    assert spec.policy_dims == tuple(range(2, 8))
    texts = _texts(fig4.build_figure4(spec))
    for name in (*encoder.loss_weights, *spec.phases, *(n for n, _ in spec.modules), "evaluate_run"):
        assert any(name in text for text in texts), name
    for term, weight in encoder.loss_weights.items():
        assert any(f"λ = {weight:g}" in text for text in texts), term
    # An ablation draws fewer losses: the diagram follows the code, not a drawing.
    ablation = fig4.FrameworkSpec.from_dict(describe_method("catal-icr"))
    assert set(ablation.loss_terms) == {"recon", "kl"}  # the prior p(z) stays in the base framework
    assert "indep" not in _texts(fig4.build_figure4(ablation))
    # Another method's stages: CORRO's generator phase comes first.
    assert fig4.FrameworkSpec.from_dict(describe_method("corro")).phases[0] == "generator:generator"
    assert "cvae_kl" in _texts(fig4.build_figure4(fig4.FrameworkSpec.from_dict(describe_method("corro"))))


def test_figure5_bands_and_single_seed():
    fig = fig5.build_figure5(_curves())
    panels = [ax for ax in fig.axes if ax.get_visible()]
    # Baselines and ablations in separate rows, CATAL in both.
    assert [ax.get_title() for ax in panels] == ["halfcheetah", "ant", "", ""]
    assert [ax.get_legend().get_title().get_text() for ax in panels if ax.get_legend()] == [
        "CATAL vs baselines", "CATAL vs ablations"]
    # A band per method with more than one seed (Offline PEARL has one): CORRO + CATAL, CATAL + CATAL-I.
    assert all(len([c for c in ax.collections if isinstance(c, PolyCollection)]) == 2 for ax in panels)
    # One seed everywhere: lines without bands; a requested family without runs says so.
    fig = fig5.build_figure5(_curves(seeds=1), families=["halfcheetah-vel", "ant-dir", "walker-params"],
                          methods=["catal", "csro"])
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert all(not [c for c in ax.collections if isinstance(c, PolyCollection)] for ax in panels)
    assert _texts(fig).count(style.NO_RUNS) == 1 and "CSRO (no runs)" in _texts(fig)
    assert style.NO_RUNS in _texts(fig5.build_figure5(_curves().iloc[0:0]))


def test_figure6_panels(codes):
    fig = fig6.build_figure6(codes)
    assert [ax.get_title() for ax in fig.axes if ax.get_visible()] == ["halfcheetah (CATAL)", "ant (CATAL)"]
    assert {"0.5×", "1.0×", "1.5×"} <= set(_texts(fig))
    assert _texts(fig6.build_figure6(codes, method="csro")).count(style.NO_RUNS) == 2
    assert _texts(fig6.build_figure6(codes, embedding="pca", families=["walker-params"])).count(style.NO_RUNS) == 1


# ---------------------------------------------------------------------------------------------------- helpers


def test_mean_ci_is_the_t_interval():
    values = [1.0, 2.0, 4.0]
    mean, low, high = across_seeds.mean_ci(values)
    expected = stats.t.interval(0.95, 2, loc=np.mean(values), scale=stats.sem(values))
    assert mean == pytest.approx(7 / 3) and (low, high) == pytest.approx(expected)
    mean, low, high = across_seeds.mean_ci([3.0])
    assert mean == 3.0 and math.isnan(low) and math.isnan(high)
    assert all(math.isnan(v) for v in across_seeds.mean_ci([]))


def test_curve_summary_weighs_tasks_equally():
    frame = pd.DataFrame({"method": "catal", "family": "toy", "seed": 0, "step": 0, "set": "recombination",
                          "task_id": ["a", "a", "b"], "episode": [0, 1, 0], "return": [0.0, 2.0, 10.0]})
    summary = fig5.curve_summary(frame)
    assert summary[["n", "mean"]].values.tolist() == [[1, 5.5]] and math.isnan(summary.loc[0, "low"])
    assert fig5.curve_summary(frame, setting="ood").empty


def test_load_curves(tmp_path):
    paths = {}
    for seed in (1, 0):
        path = tmp_path / f"curve{seed}.csv"
        path.write_text("step,set,task_id,episode,return,length\n0,recombination,t/0,0,1.5,200\n"
                        "1000,recombination,t/0,0,2.5,200\n")
        paths[("catal", "toy", seed)] = path
    frame = fig5.load_curves(paths)
    assert list(frame.columns) == list(fig5.CURVE_COLUMNS) and frame["seed"].tolist() == [0, 0, 1, 1]
    assert fig5.load_curves({}).empty


def test_embedding_is_seeded_and_handles_small_inputs():
    z = np.random.default_rng(0).normal(size=(12, 4))
    a, b = embedding.embed_codes(z), embedding.embed_codes(z)
    assert a.shape == (12, 2) and np.array_equal(a, b)
    assert embedding.embed_codes(z[:3]).shape == (3, 2)  # PCA below 5 points
    assert embedding.embed_codes(z[:, :1]).shape == (12, 2)
    assert np.array_equal(embedding.embed_codes(np.ones((6, 3))), np.zeros((6, 2)))
    assert embedding.embed_codes(np.zeros((0, 3))).shape == (0, 2)


def test_method_colours_are_fixed():
    one, two = style.method_colours(["catal", "corro"]), style.method_colours(["corro", "pearl", "catal", "mine"])
    assert one["catal"] == two["catal"] and one["corro"] == two["corro"] and one["catal"] != one["corro"]
    assert "mine" in two


def test_aggregate_figure_is_byte_identical_and_profiles_fall():
    iqm = pd.DataFrame({"method": ["catal", "corro"], "setting": ["id", "id"], "n_families": 4, "n_runs": 12,
                        "min_runs_per_family": 3, "iqm": [0.8, 0.6], "ci_low": [0.7, 0.5], "ci_high": [0.9, 0.7]})
    runs = pd.DataFrame({"setting": "id", "method": ["catal"] * 3 + ["corro"] * 3, "family": "hopper-params",
                         "seed": [0, 1, 2] * 2, "normalised": [0.7, 0.8, 0.9, 0.5, 0.6, 0.7]})
    first = style.figure_bytes(aggregate.build_aggregate_figure(iqm, runs), "png")
    assert first == style.figure_bytes(aggregate.build_aggregate_figure(iqm, runs), "png")
    profile = aggregate.performance_profile(np.array([0.7, 0.8, 0.9]), np.array([0.0, 0.75, 0.95]))
    assert profile.tolist() == pytest.approx([1.0, 2 / 3, 0.0])


# ---------------------------------------------------------------------------------------------------- layout

FAMILIES = ("halfcheetah-vel", "ant-dir", "hopper-params", "walker-params", "dmc-cheetah-vel")
GRID = ("pearl", "focal", "corro", "csro", "catal", "catal-icr", "catal-c", "catal-i", "catal-r", "task-blind",
        "oracle")
"""The mini profile's grid: five families, nine methods and the two reference policies."""


def _wide_curves() -> pd.DataFrame:
    rows = []
    for m, method in enumerate(GRID):
        for f, family in enumerate(FAMILIES):
            for seed in range(3):
                rng = np.random.default_rng([m, f, seed])
                for step in (500, 1000, 1500, 2000, 2500):
                    for task in range(2):
                        rows.append({"method": method, "family": family, "seed": seed, "step": step,
                                     "set": "recombination", "task_id": f"{family}/recombination/{task}",
                                     "episode": 0, "return": -400.0 * f + step / 20 + 15 * m + 30 * rng.normal()})
    return pd.DataFrame(rows)


def _wide_statistics() -> tuple[pd.DataFrame, pd.DataFrame]:
    rng = np.random.default_rng(3)
    iqm, runs = [], []
    for setting in ("recombination", "id", "ood", "overall"):
        for m, method in enumerate(GRID):
            centre = 0.8 if method == "oracle" else -0.5 if method == "task-blind" else 0.05 * m - 0.3
            iqm.append({"method": method, "setting": setting, "n_families": 5, "n_runs": 15,
                        "min_runs_per_family": 3, "iqm": centre, "ci_low": centre - 0.2, "ci_high": centre + 0.25})
            for family in FAMILIES:
                for seed in range(3):
                    runs.append({"setting": setting, "method": method, "family": family, "seed": seed,
                                 "normalised": centre + 0.8 * rng.normal()})
    return pd.DataFrame(iqm), pd.DataFrame(runs)


@pytest.fixture(scope="module")
def wide_codes(tmp_path_factory) -> list[RunCodes]:
    """CATAL's codes on all five families (Fig. 6 draws a panel per family)."""
    root = tmp_path_factory.mktemp("wide-codes")
    paths = {}
    for family in FAMILIES:
        path = root / f"catal-{family}.npz"
        path.write_bytes(npz_bytes(_codes_arrays(family, len(family), n_tasks=6)))
        paths[("catal", family, 0)] = path
    return load_codes(paths)


def _build(name: str, codes, wide_codes):
    if name == "fig2":
        return fig2.build_figure2(codes)
    if name == "fig3":
        return fig3.build_figure3(_episodes(methods=("corro", "catal", "task-blind", "oracle")))
    if name == "fig4":
        return fig4.build_figure4(fig4.FrameworkSpec.from_dict(describe_method("catal")))
    if name == "fig5":
        return fig5.build_figure5(_wide_curves())
    if name == "fig6":
        return fig6.build_figure6(wide_codes)
    return aggregate.build_aggregate_figure(*_wide_statistics())


def _drawn(fig):
    """``fig`` drawn in the figures' style (ticks are made at draw time) and the renderer that drew it."""
    canvas = FigureCanvasAgg(fig)
    with style.figure_style():
        canvas.draw()
    return canvas.get_renderer()


def _shown(text: Text) -> bool:
    return text.get_visible() and bool(text.get_text().strip())


def _one_line(text: Text) -> str:
    return " ".join(text.get_text().split())


def _tick_labels(ax, which: str) -> list[Text]:
    """The tick labels of ``ax``'s ``which`` axis that are drawn: non-empty, at a tick inside the view."""
    axis = ax.xaxis if which == "x" else ax.yaxis
    locs = axis.get_majorticklocs()
    low, high = sorted(axis.get_view_interval())
    span = (high - low) or 1.0
    return [tick.label1 for tick, loc in zip(axis.get_major_ticks(len(locs)), locs)
            if low - 1e-9 * span <= loc <= high + 1e-9 * span and _shown(tick.label1)]


def _text_elements(fig, renderer) -> list[tuple[str, Bbox]]:
    """(name, window extent) of every text a reader reads: suptitles, axes titles, axis labels, tick labels,
    free texts and legends (one box each)."""
    found: list[tuple[str, Bbox]] = []
    for number, ax in enumerate(a for a in fig.axes if a.get_visible()):
        where = f"axes {number}"
        for loc in ("left", "center", "right"):
            if ax.get_title(loc=loc):
                where = f"axes {number} ('{ax.get_title(loc=loc)}')"
                break
        for title in (ax._left_title, ax.title, ax._right_title):
            if _shown(title):
                found.append((f"{where} title", title.get_window_extent(renderer)))
        if ax.axison:
            for which, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
                if axis.get_visible() and _shown(axis.label):
                    found.append((f"{where} {which} label '{axis.label.get_text()}'",
                                  axis.label.get_window_extent(renderer)))
                for label in _tick_labels(ax, which):
                    found.append((f"{where} {which} tick label '{label.get_text()}'",
                                  label.get_window_extent(renderer)))
        for text in ax.texts:
            if _shown(text):
                found.append((f"{where} text '{_one_line(text)}'", text.get_window_extent(renderer)))
        legend = ax.get_legend()
        if legend is not None and legend.get_visible():
            found.append((f"{where} legend", legend.get_window_extent(renderer)))
    for sub in (fig, *fig.subfigs):
        if sub._suptitle is not None and _shown(sub._suptitle):
            found.append((f"suptitle '{sub._suptitle.get_text()}'", sub._suptitle.get_window_extent(renderer)))
        for text in sub.texts:
            if _shown(text) and text is not sub._suptitle:
                found.append((f"figure text '{_one_line(text)}'", text.get_window_extent(renderer)))
        for k, legend in enumerate(sub.legends):
            found.append((f"figure legend {k}", legend.get_window_extent(renderer)))
    return found


def _overlap(a: Bbox, b: Bbox, tolerance: float = 0.5) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > tolerance) and (min(a.y1, b.y1) - max(a.y0, b.y0) > tolerance)


@pytest.mark.parametrize("name", FIGURE_NAMES)
def test_no_text_overlaps_and_all_text_lies_in_the_figure(name, codes, wide_codes):
    fig = _build(name, codes, wide_codes)
    renderer = _drawn(fig)
    elements = _text_elements(fig, renderer)
    assert len(elements) > 3
    page = fig.bbox
    problems = [f"{first} overlaps {second}" for i, (first, a) in enumerate(elements)
                for second, b in elements[i + 1:] if _overlap(a, b)]
    problems += [f"{label} lies outside the figure" for label, box in elements
                 if box.x0 < page.x0 - 1 or box.y0 < page.y0 - 1 or box.x1 > page.x1 + 1 or box.y1 > page.y1 + 1]
    assert not problems, f"{name}: " + "; ".join(problems[:8]) + (f" (and {len(problems) - 8} more)"
                                                                 if len(problems) > 8 else "")


def _marks(fig) -> dict[str, list]:
    """The artists of each grid entry (their ``gid``), over all axes."""
    marks: dict[str, list] = {}
    for ax in fig.axes:
        for artist in (*ax.lines, *ax.patches, *ax.collections):
            if artist.get_gid() in GRID:
                marks.setdefault(artist.get_gid(), []).append(artist)
    return marks


def _colour(artist) -> tuple[float, ...]:
    if isinstance(artist, Line2D):
        return mpl.colors.to_rgb(artist.get_color())
    if isinstance(artist, Rectangle):
        return mpl.colors.to_rgb(artist.get_facecolor() if artist.get_fill() else artist.get_edgecolor())
    return mpl.colors.to_rgb(artist.get_facecolor()[0])


def _legend_entries(fig) -> dict[str, Artist]:
    legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend() is not None)]
    return {text.get_text(): handle for legend in legends
            for text, handle in zip(legend.get_texts(), legend.legend_handles)}


@pytest.mark.parametrize("name", ["fig3", "fig5", "aggregate"])
def test_every_grid_entry_has_its_own_colour_and_references_are_dashed(name, codes, wide_codes):
    fig = _build(name, codes, wide_codes)
    marks = _marks(fig)
    expected = {"fig3": {"corro", "catal", "task-blind", "oracle"}}.get(name, set(GRID))
    assert set(marks) == expected
    colours = {}
    for entry, artists in marks.items():
        seen = {_colour(a) for a in artists}
        assert len(seen) == 1, f"{name}: {entry} is drawn in {len(seen)} colours"
        colours[entry] = seen.pop()
        assert colours[entry] == style.method_colours([entry])[entry]
        lines = [a for a in artists if isinstance(a, (Line2D, Rectangle))]
        styles = {a.get_linestyle() for a in lines if not (isinstance(a, Rectangle) and a.get_fill())}
        if style.is_reference(entry):
            assert lines and styles == {"--"}, f"{name}: {entry} is drawn {styles}, not dashed"
        else:
            assert styles <= {"-"}, f"{name}: {entry} is drawn {styles}"
    same = [(a, b) for a in colours for b in colours if a < b and np.allclose(colours[a], colours[b], atol=0.02)]
    assert not same, f"{name}: these entries share a colour: {same}"
    assert colours["task-blind"] == mpl.colors.to_rgb("#808080") and colours["oracle"] == (0.0, 0.0, 0.0)
    # The legend shows each entry as it is drawn.
    legend = _legend_entries(fig)
    for entry, colour in colours.items():
        handle = legend[method_label(entry)]
        shown = mpl.colors.to_rgb(handle.get_color() if isinstance(handle, Line2D) else handle.get_facecolor())
        assert shown == colour, f"{name}: the legend shows {entry} in another colour"
        if isinstance(handle, Line2D):
            assert handle.get_linestyle() == ("--" if style.is_reference(entry) else "-"), entry


def test_colours_are_fixed_distinct_and_references_grey_and_black():
    grid = style.method_colours(GRID)
    assert len(set(grid.values())) == len(GRID)
    assert set(REFERENCE_POLICIES) <= set(style.REFERENCE_STYLES)
    # The same entry has the same colour whatever else the figure shows.
    assert style.method_colours(["catal", "oracle"]) == {m: grid[m] for m in ("catal", "oracle")}
    # Methods the suite does not know get colours of their own, none a reference's or a method's.
    extra = style.method_colours([*GRID, "mine", "yours"])
    assert len(set(extra.values())) == len(GRID) + 2
    # No method is grey: grey and black are the references'.
    for method in GRID[:-2]:
        r, g, b = grid[method]
        assert max(r, g, b) - min(r, g, b) > 0.15, f"{method} is a grey"
