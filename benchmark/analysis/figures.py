"""Figures 2-6 of the paper, regenerated from our runs.

Every figure has a ``build_figureN(...) -> Figure`` that draws it from data and a ``figureN(..., out_dir)``
that draws it and writes ``figN.png`` and ``figN.pdf`` into ``out_dir`` (`save_figure`). Inputs:

- task codes: `benchmark.analysis.disentanglement.RunCodes`, one per run (`benchmark.analysis.disentanglement.load_codes`);
- learning curves (Fig. 5): a tidy frame ``method, family, seed, step, set, task_id, episode, return``
  (`CURVE_COLUMNS`; `load_curves` builds it from the runs' ``curve.csv``);
- final returns (Fig. 3): the episode-scores frame of `benchmark.analysis.tables` (``method, family, setting, seed,
  task_id, episode, return``).

What each figure shows:

- Fig. 2 (`build_figure2`): 2-D embeddings of halfcheetah task codes, coloured by the true factors: (a) CORRO
  and (b) CATAL under joint mass and friction variation (``probe-mass-friction``; colour = mass, marker =
  friction tercile), (c) CORRO under velocity-only and (d) under mass-only variation.
- Fig. 3 (`build_figure3`): CATAL and CORRO returns on halfcheetah as the number of simultaneously varying
  factors grows (``probe-velocity-only`` = 1, ``probe-velocity-mass`` = 2, ``probe-velocity-mass-friction``
  = 3), with the reference policies' means as bounds where they have runs.
- Fig. 4 (`build_figure4`): the framework diagram, drawn from the implementation itself (`framework_spec`):
  stages from `benchmark.learning.training.phase_schedule`, modules from the encoder's sub-modules, loss terms and
  weights from its `Objective` list, the policy's input from ``policy_input``; nothing is typed in by hand
  but one-line glosses of known names (`LOSS_GLOSSES`, `PHASE_GLOSSES`).
- Fig. 5 (`build_figure5`): recombination learning curves, a panel per family, every method; the reference
  policies in every row.
- Fig. 6 (`build_figure6`): t-SNE of task codes for mass 0.5x / 1.0x / 1.5x (``probe-mass-scale``), a
  panel per family, CATAL by default.

Rules shared by all figures:

- A run's score at a step is the mean over tasks of each task's mean over episodes (`SCORE_RULE` of
  `benchmark.analysis.tables`). Across seeds: the mean and a 95 % Student-t interval, ``mean ± t_{0.975, n−1} s/√n``
  (`mean_ci`); with one seed there is no interval (no band, no error bar), never a zero-width one. The t
  interval needs no random draws and does not pretend to more certainty than 3-5 seeds give; stats.md's
  percentile-bootstrap CIs of the same means are narrower at such n, so the two need not coincide.
- Embeddings: every episode's code of the set is one point; t-SNE (``sklearn.manifold.TSNE``, exact gradient, ``init="pca"``, ``random_state`` fixed,
  perplexity ``min(30, (n − 1)/3)``) on one seed's codes (the lowest seed unless one is given; codes of two
  seeds live in different spaces), run with one BLAS/OpenMP thread; PCA when there are fewer than 5 points.
- Missing data never raises: a panel without runs says "no runs".
- Style: seaborn ``whitegrid`` / ``paper`` context at 7-8 pt in DejaVu Sans (bundled with matplotlib, so the
  same glyphs on every machine), widths `COLUMN_WIDTH` (3.3 in) or `TEXT_WIDTH` (7 in), `DPI` 300. No global
  matplotlib state is changed (`figure_style` is a context; figures are `matplotlib.figure.Figure` objects, not
  pyplot's). No two texts (titles, axis labels, tick labels, legends) overlap, and all lie inside the figure;
  the tests check every figure's boxes.
- Colours: one fixed colour per grid entry, the same in every figure (`method_colours`). The paper's methods
  take `METHOD_COLOURS`, nine distinct colours of seaborn's ``colorblind`` palette (its grey left out, its
  yellow darkened to read on white), in the grid's order; a method the suite does not know takes the next of
  `EXTRA_COLOURS`, in name order. The reference policies (`REFERENCE_STYLES`: task-blind, oracle, and a random
  policy where one is drawn) are bounds, not competitors, and look like it: dashed, in grey (task-blind, random)
  or black (oracle), outlined rather than filled where a method's mark is a filled bar, with no confidence band
  of their own in Fig. 5. Every mark of a grid entry carries the entry's id as its ``gid``, so that a test can
  find it.
- Bytes: PNG without the ``Software`` chunk, PDF (TrueType/Type 42 fonts, as AAAI asks; no Type 3) without
  ``Creator``, ``Producer`` and ``CreationDate``;
  identical inputs give identical files on one installation (the tests build each figure twice).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import textwrap
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, Patch
from scipy import stats

from benchmark.analysis.claims import ORACLE, REFERENCE_POLICIES, TASK_BLIND
from benchmark.analysis.disentanglement import RunCodes
from benchmark.analysis.tables import (
    SETTING_LABELS,
    family_short_name,
    method_label,
    run_scores,
    sort_families,
    sort_methods,
)
from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_bytes

FIGURE_NAMES = ("fig2", "fig3", "fig4", "fig5", "fig6", "aggregate")
FORMATS = ("png", "pdf")
COLUMN_WIDTH = 3.3
"""Inches: one column of the paper (AAAI)."""
TEXT_WIDTH = 7.0
"""Inches: both columns."""
DPI = 300
PNG_METADATA: dict[str, str | None] = {"Software": None}
PDF_METADATA: dict[str, str | None] = {"Creator": None, "Producer": None, "CreationDate": None}

CONFIDENCE = 0.95
CI_RULE = ("mean over seeds with a 95 % Student-t interval (mean ± t_{0.975, n−1} · s / √n); "
           "no interval with one seed")
NO_RUNS = "no runs"

CURVE_COLUMNS = ("method", "family", "seed", "step", "set", "task_id", "episode", "return")
EPISODE_COLUMNS = ("method", "family", "setting", "seed", "task_id", "episode", "return")

HALFCHEETAH = "halfcheetah-vel"

FIG2_PANELS = (
    ("a", "corro", "probe-mass-friction", "mass", "friction"),
    ("b", "catal", "probe-mass-friction", "mass", "friction"),
    ("c", "corro", "probe-velocity-only", "velocity", None),
    ("d", "corro", "probe-mass-only", "mass", None),
)
"""(letter, method, set, colour factor, marker factor) of each panel of Fig. 2, as in the paper."""

FIG3_SETS = (
    ("probe-velocity-only", 1, "velocity"),
    ("probe-velocity-mass", 2, "+ mass"),
    ("probe-velocity-mass-friction", 3, "+ friction"),
)
"""(set, number of varying factors, tick label) of Fig. 3's x axis."""

METHOD_COLOURS: dict[str, str] = {
    "pearl": "#cc78bc",
    "focal": "#de8f05",
    "corro": "#0173b2",
    "csro": "#029e73",
    "catal": "#d55e00",
    "catal-icr": "#ca9161",
    "catal-c": "#fbafe4",
    "catal-i": "#b8a300",
    "catal-r": "#56b4e9",
}
"""The colour of each of the paper's methods, in the grid's order: seaborn's ``colorblind`` palette without its
grey (grey is a reference's colour), its yellow darkened; CATAL vermilion and CORRO blue as in every figure
before."""
EXTRA_COLOURS = ("#7b3294", "#1b7837", "#8c510a", "#c51b7d", "#2166ac", "#b2182b", "#35978f", "#e08214")
"""Colours of methods that `METHOD_COLOURS` does not name (a plug-in), taken in name order; none is a grey, and
none repeats one of `METHOD_COLOURS`."""

RANDOM = "random"


@dataclass(frozen=True)
class ReferenceStyle:
    colour: str
    linestyle: str


REFERENCE_STYLES: dict[str, ReferenceStyle] = {
    TASK_BLIND: ReferenceStyle("#808080", "--"),
    ORACLE: ReferenceStyle("#000000", "--"),
    RANDOM: ReferenceStyle("#b3b3b3", ":"),
}
"""How a reference policy is drawn: the lower bound grey, the upper bound black, both dashed; a random policy,
where one is drawn, light grey and dotted."""

_MARKERS = ("o", "s", "^")


# --------------------------------------------------------------------------------------------------------------
# Style and writing


def _rc() -> dict[str, Any]:
    rc: dict[str, Any] = {}
    rc.update(sns.axes_style("whitegrid"))
    rc.update(sns.plotting_context("paper", font_scale=0.8))
    rc.update({
        "font.family": "sans-serif",
        "font.sans-serif": ["DejaVu Sans"],
        "font.monospace": ["DejaVu Sans Mono"],
        "mathtext.fontset": "dejavusans",
        "axes.titlesize": 7.5,
        "axes.labelsize": 7.0,
        "xtick.labelsize": 6.5,
        "ytick.labelsize": 6.5,
        "legend.fontsize": 6.5,
        "legend.title_fontsize": 6.5,
        "figure.dpi": DPI,
        "savefig.dpi": DPI,
        "pdf.fonttype": 42,
        "image.cmap": "viridis",
        "lines.linewidth": 1.2,
        "xtick.bottom": True,
        "ytick.left": True,
        "xtick.major.size": 2.0,
        "ytick.major.size": 2.0,
    })
    return rc


@contextlib.contextmanager
def figure_style() -> Iterator[None]:
    """The figures' matplotlib settings, for the duration of a ``with`` block only."""
    with mpl.rc_context(_rc()):
        yield


def _new_figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def is_reference(method: str) -> bool:
    """Whether ``method`` is a reference policy, drawn as a bound (`REFERENCE_STYLES`)."""
    return method in REFERENCE_STYLES


def method_colours(methods: Iterable[str]) -> dict[str, tuple[float, float, float]]:
    """The fixed colour (RGB) of each of ``methods``: `METHOD_COLOURS`, then `REFERENCE_STYLES`; other methods
    take `EXTRA_COLOURS` in name order (cycling only past eight unknown methods)."""
    methods = set(methods)
    known = {**METHOD_COLOURS, **{name: style.colour for name, style in REFERENCE_STYLES.items()}}
    colours = {m: known[m] for m in methods if m in known}
    for k, method in enumerate(sorted(methods - set(known))):
        colours[method] = EXTRA_COLOURS[k % len(EXTRA_COLOURS)]
    return {m: tuple(float(c) for c in mpl.colors.to_rgb(colour)) for m, colour in colours.items()}


def linestyle(method: str) -> str:
    """A method's lines are solid; a reference's dashed (`REFERENCE_STYLES`)."""
    return REFERENCE_STYLES[method].linestyle if is_reference(method) else "-"


def _linewidth(method: str, base: float = 1.0) -> float:
    return base * 1.4 if method == "catal" else base


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """``fig`` rendered as ``png`` or ``pdf`` without timestamps or software names."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, not {fmt!r}")
    buffer = io.BytesIO()
    with figure_style():
        fig.savefig(buffer, format=fmt, dpi=DPI, metadata=PNG_METADATA if fmt == "png" else PDF_METADATA)
    return buffer.getvalue()


def save_figure(fig: Figure, out_dir: str | os.PathLike[str], name: str) -> list[Path]:
    """Write ``<name>.png`` and ``<name>.pdf`` into ``out_dir`` atomically; return the paths."""
    paths = []
    for fmt in FORMATS:
        path = Path(out_dir) / f"{name}.{fmt}"
        atomic_write_bytes(path, figure_bytes(fig, fmt))
        paths.append(path)
    return paths


def _no_data(ax: Axes, text: str = NO_RUNS) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.45", fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)


# --------------------------------------------------------------------------------------------------------------
# Numbers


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


def curve_summary(curves: pd.DataFrame, setting: str = "recombination") -> pd.DataFrame:
    """Per (method, family, step) of ``setting``: ``n`` seeds and `mean_ci` of the per-run score at that step.

    A run's score at a step: mean over tasks of the task's mean over episodes.
    """
    frame = _require(curves, CURVE_COLUMNS, "learning curves")
    frame = frame.loc[frame["set"].astype(str) == setting, list(CURVE_COLUMNS)]
    columns = ["method", "family", "step", "n", "mean", "low", "high"]
    if frame.empty:
        return pd.DataFrame(columns=columns)
    frame = frame.assign(**{"return": pd.to_numeric(frame["return"], errors="coerce").astype(float)})
    per_task = frame.groupby(["method", "family", "seed", "step", "task_id"], sort=True)["return"].mean()
    per_run = per_task.groupby(level=["method", "family", "seed", "step"], sort=True).mean().reset_index()
    rows = []
    for (method, family, step), group in per_run.groupby(["method", "family", "step"], sort=True):
        mean, low, high = mean_ci(group["return"].to_numpy())
        rows.append({"method": str(method), "family": str(family), "step": int(step), "n": len(group),
                     "mean": mean, "low": low, "high": high})
    return pd.DataFrame(rows, columns=columns)


def load_curves(paths_by_run: Mapping[tuple[str, str, int], str | os.PathLike[str]]) -> pd.DataFrame:
    """The tidy curve frame (`CURVE_COLUMNS`) from each run's ``curve.csv`` (``step, set, task_id, episode,
    return, length``), keyed by ``(method, family, seed)``; rows sorted by key, step, set, task, episode."""
    frames = []
    for (method, family, seed), path in sorted(paths_by_run.items(), key=lambda kv: (kv[0][1], kv[0][0], kv[0][2])):
        frame = pd.read_csv(path)
        missing = [c for c in ("step", "set", "task_id", "episode", "return") if c not in frame.columns]
        if missing:
            raise ConfigError(f"{path}: columns", f"missing column '{missing[0]}'")
        frames.append(frame.assign(method=method, family=family, seed=int(seed)).loc[:, list(CURVE_COLUMNS)])
    if not frames:
        return pd.DataFrame(columns=list(CURVE_COLUMNS))
    return pd.concat(frames, ignore_index=True).sort_values(
        ["family", "method", "seed", "step", "set", "task_id", "episode"], kind="mergesort").reset_index(drop=True)


# --------------------------------------------------------------------------------------------------------------
# Embeddings


def embed_codes(z: np.ndarray, embedding: str = "tsne", random_state: int = 0) -> np.ndarray:
    """Codes [n, L] -> 2-D points [n, 2], deterministically (module docstring, "Embeddings").

    ``embedding`` is ``tsne`` or ``pca``; t-SNE falls back to PCA below 5 points. Identical codes (or a single
    point) map to the origin; a one-dimensional code is padded with a zero column.
    """
    from sklearn.decomposition import PCA
    from sklearn.manifold import TSNE
    from threadpoolctl import threadpool_limits

    if embedding not in ("tsne", "pca"):
        raise ConfigError("embedding", "unknown embedding", got=embedding, allowed=("tsne", "pca"))
    x = np.asarray(z, dtype=np.float64)
    n = len(x)
    if n == 0:
        return np.zeros((0, 2))
    x = x.reshape(n, -1)
    if n < 2 or np.all(np.ptp(x, axis=0) == 0):
        return np.zeros((n, 2))
    if x.shape[1] < 2:
        x = np.hstack([x, np.zeros((n, 2 - x.shape[1]))])
    with threadpool_limits(limits=1):
        if embedding == "tsne" and n >= 5:
            tsne = TSNE(n_components=2, perplexity=min(30.0, (n - 1) / 3.0), init="pca", learning_rate="auto",
                        method="exact", random_state=random_state, max_iter=1000)
            return np.asarray(tsne.fit_transform(x), dtype=np.float64)
        points = PCA(n_components=min(2, n, x.shape[1]), svd_solver="full").fit_transform(x)
    if points.shape[1] < 2:
        points = np.hstack([points, np.zeros((n, 2 - points.shape[1]))])
    return np.asarray(points, dtype=np.float64)


def _pick_run(runs: Sequence[RunCodes], method: str, family: str, set_name: str,
              seed: int | None) -> RunCodes | None:
    """The run of ``method`` on ``family`` with rows in ``set_name``: seed ``seed``, else the lowest seed."""
    candidates = sorted((r for r in runs if r.method == method and r.family == family and set_name in r.sets),
                        key=lambda r: r.seed)
    if seed is not None:
        candidates = [r for r in candidates if r.seed == seed]
    return candidates[0].select([set_name]) if candidates else None


def _embedding_axes(ax: Axes, embedding: str) -> None:
    name = "t-SNE" if embedding == "tsne" else "PC"
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel(f"{name} 1", labelpad=1)
    ax.set_ylabel(f"{name} 2", labelpad=1)


def _levels(reference: np.ndarray, values: np.ndarray, n: int = 3) -> tuple[np.ndarray, list[str]]:
    """Level index 0..k−1 (k <= n) of each of ``values`` and a label per level, from the distinct values of
    ``reference``: those values themselves if there are at most ``n``, else terciles of them."""
    distinct = np.unique(reference)
    if distinct.size <= n:
        return np.searchsorted(distinct, values), [f"{v:g}" for v in distinct]
    edges = np.quantile(distinct, np.linspace(0, 1, n + 1)[1:-1])
    bounds = [float(distinct.min()), *(float(e) for e in edges), float(distinct.max())]
    labels = [f"{bounds[i]:.2f}–{bounds[i + 1]:.2f}" for i in range(n)]
    return np.searchsorted(edges, values, side="right"), labels


# --------------------------------------------------------------------------------------------------------------
# Fig. 2


def build_figure2(codes: Sequence[RunCodes], family: str = HALFCHEETAH, seed: int | None = None,
                  embedding: str = "tsne", random_state: int = 0,
                  panels: Sequence[tuple[str, str, str, str, str | None]] = FIG2_PANELS) -> Figure:
    """Fig. 2 from the runs' codes (`FIG2_PANELS`); ``seed``: which run of each method (default: the lowest)."""
    codes = list(codes)
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 2.15)
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        marker_labels: dict[str, list[str]] = {}
        marker_panels: dict[str, list[str]] = {}
        for ax, (letter, method, set_name, colour_factor, marker_factor) in zip(axes, panels):
            varying = colour_factor + (f" + {marker_factor}" if marker_factor else "") + " vary"
            ax.set_title(f"({letter}) {method_label(method)}: {varying}", loc="left")
            run = _pick_run(codes, method, family, set_name, seed)
            if run is None or not len(run.z):
                _no_data(ax)
                continue
            missing = [f for f in (colour_factor, marker_factor) if f is not None and f not in run.factor_names]
            if missing:
                _no_data(ax, f"no factor '{missing[0]}'")
                continue
            points = embed_codes(run.z, embedding, random_state)
            colour = run.factor(colour_factor)
            if marker_factor is not None:
                # Levels from every run's rows of the set, so that panels a and b share one marker legend.
                pooled = np.concatenate([r.select([set_name]).factor(marker_factor) for r in codes
                                         if r.family == family and set_name in r.sets])
                levels, marker_labels[marker_factor] = _levels(pooled, run.factor(marker_factor))
                marker_panels.setdefault(marker_factor, []).append(letter)
            else:
                levels = np.zeros(len(points), dtype=int)
            vmin, vmax = float(colour.min()), float(colour.max())
            if vmin == vmax:
                vmin, vmax = vmin - 0.5, vmax + 0.5
            scatter = None
            for level in np.unique(levels):
                mask = levels == level
                scatter = ax.scatter(points[mask, 0], points[mask, 1], c=colour[mask], cmap="viridis", vmin=vmin,
                                     vmax=vmax, s=14, marker=_MARKERS[int(level) % len(_MARKERS)],
                                     edgecolors="white", linewidths=0.3)
            _embedding_axes(ax, embedding)
            bar = fig.colorbar(scatter, ax=ax, shrink=0.85, pad=0.02, aspect=25)
            bar.set_label(colour_factor, labelpad=1)
            bar.ax.tick_params(labelsize=6, length=1.5)
        for factor, labels in marker_labels.items():
            handles = [Line2D([], [], linestyle="", marker=_MARKERS[i], color="0.35", markersize=4, label=label)
                       for i, label in enumerate(labels)]
            letters = ", ".join(marker_panels[factor])
            fig.legend(handles=handles, title=f"marker: {factor} (panels {letters})", loc="outside lower center",
                       ncols=len(handles), frameon=False)
    return fig


def figure2(codes: Sequence[RunCodes], out_dir: str | os.PathLike[str], **options: Any) -> list[Path]:
    """Write ``fig2.png`` / ``fig2.pdf`` (`build_figure2`'s options)."""
    return save_figure(build_figure2(codes, **options), out_dir, "fig2")


# --------------------------------------------------------------------------------------------------------------
# Fig. 3


def factor_count_scores(episodes: pd.DataFrame, family: str = HALFCHEETAH,
                        sets: Sequence[tuple[str, int, str]] = FIG3_SETS) -> pd.DataFrame:
    """Per-run scores of ``sets`` on ``family`` with ``n_factors``: ``method, seed, setting, n_factors, score``."""
    frame = _require(episodes, EPISODE_COLUMNS, "episode scores")
    wanted = {name: n for name, n, _ in sets}
    frame = frame[(frame["family"].astype(str) == family) & frame["setting"].astype(str).isin(wanted)]
    columns = ["method", "seed", "setting", "n_factors", "score"]
    if frame.empty:
        return pd.DataFrame(columns=columns)
    scores = run_scores(frame)
    scores["n_factors"] = scores["setting"].map(wanted).astype(int)
    return scores.loc[:, columns].sort_values(["n_factors", "method", "seed"], kind="mergesort").reset_index(drop=True)


def build_figure3(episodes: pd.DataFrame, family: str = HALFCHEETAH, methods: Sequence[str] = ("corro", "catal"),
                  sets: Sequence[tuple[str, int, str]] = FIG3_SETS,
                  references: Sequence[str] = REFERENCE_POLICIES) -> Figure:
    """Fig. 3: mean return over seeds (bars, 95 % t interval as error bars, seeds as dots) per number of varying
    factors, one bar per method; each of ``references`` that has runs as a dashed line across the group at its
    mean over seeds (a bound: no bar, no interval). The legend sits above the axes, off the data."""
    scores = factor_count_scores(episodes, family, sets)
    references = [r for r in references if r not in methods and (scores["method"] == r).any()]
    colours = method_colours([*methods, *references])
    with figure_style():
        fig = _new_figure(COLUMN_WIDTH, 2.5)
        ax = fig.subplots()
        if scores.empty:
            _no_data(ax)
            return fig
        width = 0.8 / max(1, len(methods))
        handles: list[Artist] = []
        for i, method in enumerate(methods):
            offset = (i - (len(methods) - 1) / 2) * width
            rows = scores[scores["method"] == method]
            label = method_label(method) + ("" if len(rows) else f" ({NO_RUNS})")
            xs, means, errors = [], [], [[], []]
            for _, n_factors, _ in sets:
                values = rows.loc[rows["n_factors"] == n_factors, "score"].to_numpy()
                if not values.size:
                    continue
                mean, low, high = mean_ci(values)
                xs.append(n_factors + offset)
                means.append(mean)
                errors[0].append(0.0 if math.isnan(low) else mean - low)
                errors[1].append(0.0 if math.isnan(high) else high - mean)
                ax.scatter(np.full(values.size, n_factors + offset), np.sort(values), s=5, color="0.15", zorder=3,
                           linewidths=0)
            ax.bar(xs, means, width=width * 0.92, color=colours[method], zorder=2, gid=method)
            handles.append(Patch(facecolor=colours[method], label=label))
            if xs:
                ax.errorbar(xs, means, yerr=errors, fmt="none", ecolor="0.15", elinewidth=0.8, capsize=2, zorder=4)
        for reference in references:
            rows = scores[scores["method"] == reference]
            for _, n_factors, _ in sets:
                values = rows.loc[rows["n_factors"] == n_factors, "score"].to_numpy()
                if values.size:
                    mean = float(values.mean())
                    ax.plot([n_factors - 0.45, n_factors + 0.45], [mean, mean], color=colours[reference],
                            linestyle=linestyle(reference), linewidth=1.1, zorder=5, gid=reference)
            handles.append(Line2D([], [], color=colours[reference], linestyle=linestyle(reference), linewidth=1.1,
                                  label=method_label(reference)))
        ax.set_xticks([n for _, n, _ in sets], [f"{n}\n{tick}" for _, n, tick in sets])
        ax.set_xlabel("varying factors")
        ax.set_ylabel("return")
        ax.axhline(0.0, color="0.5", linewidth=0.6, zorder=1)
        fig.legend(handles=handles, loc="outside upper center", ncols=min(len(handles), 4), frameon=False,
                   handlelength=1.8, columnspacing=1.2)
    return fig


def figure3(episodes: pd.DataFrame, out_dir: str | os.PathLike[str], **options: Any) -> list[Path]:
    """Write ``fig3.png`` / ``fig3.pdf`` (`build_figure3`'s options)."""
    return save_figure(build_figure3(episodes, **options), out_dir, "fig3")


# --------------------------------------------------------------------------------------------------------------
# Fig. 4


LOSS_GLOSSES = {
    "indep": "independence (HSIC)",
    "cons": "consistency (Î-gated)",
    "recon": "reconstruction of (s′, r)",
    "indicator_prior": "indicator prior",
    "kl": "KL to N(0, I)",
    "infonce": "InfoNCE",
    "metric": "distance metric",
    "club": "CLUB bound",
    "club_model": "CLUB network fit",
    "cvae_next_obs": "CVAE s′ NLL",
    "cvae_reward": "CVAE r NLL",
    "cvae_kl": "CVAE KL",
}
"""One-line glosses of loss-term names; a name without one is shown alone (it is always shown)."""
PHASE_GLOSSES = {
    "encoder": "context encoder training",
    "behaviour": "π_β by max. likelihood",
    "meta": "BRAC on meta-batches of tasks",
}


@dataclass(frozen=True)
class ObjectiveSpec:
    name: str
    phase: str
    terms: tuple[tuple[str, float], ...]
    """(loss-term name, weight), in the objective's order."""


@dataclass(frozen=True)
class FrameworkSpec:
    """What Fig. 4 draws, read off the implementation
    (`benchmark.learning.framework.describe_method`).

    Attributes:
        method: registry id.
        phases: the trainer's phases in order (`benchmark.learning.training.phase_schedule`).
        modules: (attribute, class name) of the encoder's sub-modules.
        objectives: every `Objective` of the encoder.
        latent_dim: size of z.
        policy_dims: the dimensions of z the policy sees (``policy_input``).
        latent_split: (name, size) of z's parts where the method has a split (CATAL: z_s, z_l, z_g).
        switches: the config's boolean switches (CATAL: independence, consistency, remapping).
        evaluation: the name of the meta-testing step (`benchmark.pipeline.runs.evaluate_run`).
    """

    method: str
    phases: tuple[str, ...]
    modules: tuple[tuple[str, str], ...]
    objectives: tuple[ObjectiveSpec, ...]
    latent_dim: int
    policy_dims: tuple[int, ...]
    latent_split: tuple[tuple[str, int], ...]
    switches: tuple[tuple[str, bool], ...]
    evaluation: str

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FrameworkSpec:
        """From `benchmark.learning.framework.describe_method`'s plain description of a method."""
        return cls(method=data["method"], phases=tuple(data["phases"]),
                   modules=tuple(tuple(m) for m in data["modules"]),
                   objectives=tuple(ObjectiveSpec(o["name"], o["phase"], tuple(tuple(w) for w in o["terms"]))
                                    for o in data["objectives"]),
                   latent_dim=int(data["latent_dim"]), policy_dims=tuple(data["policy_dims"]),
                   latent_split=tuple(tuple(s) for s in data["latent_split"]),
                   switches=tuple(tuple(s) for s in data["switches"]), evaluation=data["evaluation"])

    @property
    def loss_terms(self) -> tuple[str, ...]:
        return tuple(term for o in self.objectives for term, _ in o.terms)


def _box(ax: Axes, x: float, y: float, w: float, h: float, title: str, body: str = "", colour: str = "#eaf2fb",
         mono: bool = True, edge: str = "0.35", title_size: float = 6.5) -> None:
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0,rounding_size=0.012", facecolor=colour,
                                edgecolor=edge, linewidth=0.7, mutation_aspect=0.5))
    if body:
        ax.text(x + w / 2, y + h * 0.64, title, ha="center", va="center", fontsize=title_size,
                family="monospace" if mono else "sans-serif", weight="bold")
        ax.text(x + w / 2, y + h * 0.28, body, ha="center", va="center", fontsize=5.6, linespacing=1.1)
    else:
        ax.text(x + w / 2, y + h / 2, title, ha="center", va="center", fontsize=title_size,
                family="monospace" if mono else "sans-serif", weight="bold")


def _arrow(ax: Axes, start: tuple[float, float], end: tuple[float, float], label: str = "") -> None:
    ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=6, linewidth=0.8, color="0.25",
                                 shrinkA=1, shrinkB=1))
    if label:
        ax.text((start[0] + end[0]) / 2, (start[1] + end[1]) / 2 + 0.03, label, ha="center", va="bottom",
                fontsize=5.6, color="0.25")


def _stage(ax: Axes, x: float, w: float, title: str, phases: Sequence[str]) -> None:
    ax.add_patch(FancyBboxPatch((x, 0.03), w, 0.94, boxstyle="round,pad=0,rounding_size=0.015", facecolor="#f7f7f7",
                                edgecolor="0.55", linewidth=0.8, mutation_aspect=0.5))
    ax.text(x + 0.01, 0.93, title, ha="left", va="top", fontsize=7.2, weight="bold")
    if phases:
        ax.text(x + 0.01, 0.865, "phases: " + ", ".join(phases), ha="left", va="top", fontsize=5.8,
                family="monospace", color="0.3")


def _wrap(text: str, width: float, size: float) -> str:
    """``text`` broken into lines that fit ``width`` (a fraction of `TEXT_WIDTH`) at ``size`` points, reckoning
    0.6 em a character (DejaVu Sans averages less), so that no text runs out of its box."""
    chars = max(6, int(width * TEXT_WIDTH * 72 / (0.6 * size)))
    return "\n".join(textwrap.wrap(text, chars, break_on_hyphens=False)) if text else text


def _weight(value: float) -> str:
    return f"{value:g}"


def _z_text(spec: FrameworkSpec) -> str:
    if spec.latent_split:
        return "z = (" + " | ".join(f"z_{n[0]}: {size}" for n, size in spec.latent_split) + ")"
    return f"z ∈ R^{spec.latent_dim}"


def _dims_text(dims: Sequence[int], latent_dim: int) -> str:
    if list(dims) == list(range(latent_dim)):
        return "all of z"
    if dims and list(dims) == list(range(dims[0], dims[-1] + 1)):
        return f"z[{dims[0]}:{dims[-1] + 1}]"
    return "z[" + ", ".join(map(str, dims)) + "]"


def build_figure4(spec: FrameworkSpec) -> Figure:
    """Fig. 4: the framework as the code implements it (``spec``, read off the implementation by
    `benchmark.learning.framework.describe_method`)."""
    pre = [p for p in spec.phases if p.startswith("generator:") or p == "encoder"]  # `PhaseSpan.pretraining`
    post = [p for p in spec.phases if p not in pre]
    pre_objectives = [o for o in spec.objectives if o.phase in ("generator", "encoder")]
    meta_objectives = [o for o in spec.objectives if o.phase not in ("generator", "encoder")]
    with figure_style():
        fig = Figure(figsize=(TEXT_WIDTH, 2.9), dpi=DPI)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.axis("off")
        x1, w1, x2, w2, x3, w3 = 0.008, 0.555, 0.6, 0.2, 0.835, 0.157
        _stage(ax, x1, w1, f"(1) Context encoder training — {method_label(spec.method)}", pre)
        _stage(ax, x2, w2, "(2) Meta-training", post)
        _stage(ax, x3, w3, "(3) Meta-testing", [spec.evaluation])

        # Stage 1, top row: context -> first module -> z
        row_y, row_h = 0.64, 0.16
        _box(ax, x1 + 0.012, row_y, 0.1, row_h, "context", "{(s, a, r, s′)}\nof one task", colour="#ffffff",
             mono=False)
        modules = list(spec.modules)
        first = modules[0] if modules else ("encoder", "")
        _box(ax, x1 + 0.145, row_y, 0.16, row_h, first[0], first[1])
        seen = _dims_text(spec.policy_dims, spec.latent_dim)
        _box(ax, x1 + 0.34, row_y, 0.2, row_h, "task code", _z_text(spec) + f"\npolicy sees {seen}",
             colour="#fff4e0", mono=False)
        _arrow(ax, (x1 + 0.112, row_y + row_h / 2), (x1 + 0.145, row_y + row_h / 2))
        _arrow(ax, (x1 + 0.305, row_y + row_h / 2), (x1 + 0.34, row_y + row_h / 2))

        # Stage 1, middle row: the other modules
        others = modules[1:]
        mid_y, mid_h = 0.45, 0.13
        if others:
            width = (w1 - 0.024 - 0.01 * (len(others) - 1)) / len(others)
            for i, (name, cls) in enumerate(others):
                _box(ax, x1 + 0.012 + i * (width + 0.01), mid_y, width, mid_h, name, cls, colour="#eef6ee")
        if spec.switches:
            ax.text(x1 + 0.012, mid_y - 0.025, _wrap("switches: " + ", ".join(f"{n} {'on' if v else 'off'}"
                                                                               for n, v in spec.switches),
                                                     w1 - 0.024, 5.6),
                    ha="left", va="top", fontsize=5.6, color="0.3")

        # Stage 1, bottom row: every loss term of the pretraining objectives
        terms = [(o.name, term, weight) for o in pre_objectives for term, weight in o.terms]
        low_y, low_h = 0.07, 0.22
        if terms:
            width = (w1 - 0.024 - 0.008 * (len(terms) - 1)) / len(terms)
            for i, (objective, term, weight) in enumerate(terms):
                gloss = _wrap(LOSS_GLOSSES.get(term, ""), width, 5.6)
                body = (gloss + "\n" if gloss else "") + f"λ = {_weight(weight)}"
                _box(ax, x1 + 0.012 + i * (width + 0.008), low_y, width, low_h, term, body, colour="#fdecea",
                     title_size=6.2 if len(term) < 12 else 5.4)
            names = sorted({o for o, _, _ in terms})
            ax.text(x1 + 0.012, low_y + low_h + 0.012,
                    "L = Σ λ_k L_k   (objective" + ("s " if len(names) > 1 else " ") + ", ".join(names) + ")",
                    ha="left", va="bottom", fontsize=5.8, color="0.25")
        else:
            ax.text(x1 + w1 / 2, low_y + low_h / 2, "no pretraining losses", ha="center", va="center", fontsize=6,
                    color="0.45")

        # Stage 2: the phases after pretraining, and the objectives trained with the critic
        y = 0.62
        for phase in post:
            _box(ax, x2 + 0.01, y, w2 - 0.02, 0.18, phase, PHASE_GLOSSES.get(phase, ""), colour="#eaf2fb")
            y -= 0.22
        ax.text(x2 + w2 / 2, y + 0.15, f"π(a | s, z′), Q(s, a, z′)\nz′ = {seen}",
                ha="center", va="top", fontsize=5.8)
        for objective in meta_objectives:
            ax.text(x2 + w2 / 2, y - 0.02, f"+ {objective.name}: " + ", ".join(
                f"{t} (λ = {_weight(w)})" for t, w in objective.terms), ha="center", va="top", fontsize=5.0,
                family="monospace")
            y -= 0.06

        # Stage 3
        _box(ax, x3 + 0.01, 0.55, w3 - 0.02, 0.25, "unseen tasks", "recombination, ID, OOD\nz from one context\n"
             "trajectory per episode", colour="#ffffff", mono=False)
        _box(ax, x3 + 0.01, 0.22, w3 - 0.02, 0.2, "meta-policy", "π(a | s, z′) → return", colour="#eaf2fb",
             mono=False)
        _arrow(ax, (x3 + w3 / 2, 0.55), (x3 + w3 / 2, 0.42))

        _arrow(ax, (x1 + w1, 0.5), (x2, 0.5), "z")
        _arrow(ax, (x2 + w2, 0.5), (x3, 0.5), "π")
    return fig


def figure4(spec: FrameworkSpec, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``fig4.png`` / ``fig4.pdf`` of the method ``spec`` describes."""
    return save_figure(build_figure4(spec), out_dir, "fig4")


# --------------------------------------------------------------------------------------------------------------
# Fig. 5


def _panel_grid(fig: Figure, n: int, max_cols: int = 4) -> list[Axes]:
    cols = max(1, min(max_cols, n))
    rows = max(1, math.ceil(n / cols))
    axes = list(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in axes[n:]:
        ax.set_visible(False)
    return axes[:max(n, 1)]


FIG5_PANEL_GROUPS = (("CATAL vs baselines", ("catal", "pearl", "focal", "corro", "csro")),
                     ("CATAL vs ablations", ("catal", "catal-icr", "catal-c", "catal-i", "catal-r")))
"""Fig. 5's rows: nine curves in one panel are unreadable, so the baselines and the ablations each get a row of
panels, CATAL in both; a method in neither group (a plug-in) is drawn in the first row. The reference policies
are drawn in every row, as the bounds of both comparisons."""


def build_figure5(curves: pd.DataFrame, setting: str = "recombination", methods: Sequence[str] | None = None,
                  families: Sequence[str] | None = None) -> Figure:
    """Fig. 5: learning curves on ``setting``, a column per family (those in ``curves`` unless given), a row per
    `FIG5_PANEL_GROUPS` group that has a method other than CATAL, a line per method (all in ``curves`` unless
    given), mean over seeds with a 95 % t band (`CI_RULE`); the reference policies as dashed lines without a
    band. The family names the column (the top row's titles); the group names the row (its legend's title), so
    that no title has to be wider than its panel."""
    summary = curve_summary(curves, setting)
    methods = list(methods) if methods is not None else sort_methods(summary["method"])
    families = list(families) if families is not None else sort_families(summary["family"])
    references = [m for m in methods if is_reference(m)]
    methods = [m for m in methods if not is_reference(m)]
    grouped = {m for _, members in FIG5_PANEL_GROUPS[1:] for m in members if m != "catal"}
    rows_of_methods = [(FIG5_PANEL_GROUPS[0][0], [m for m in methods if m not in grouped])]
    rows_of_methods += [(title, [m for m in methods if m in members]) for title, members in FIG5_PANEL_GROUPS[1:]]
    rows_of_methods = [(t, ms) for t, ms in rows_of_methods if any(m != "catal" for m in ms)] or \
        [(FIG5_PANEL_GROUPS[0][0], methods)]
    rows_of_methods = [(t, ms + references) for t, ms in rows_of_methods]
    colours = method_colours([*methods, *references])
    n_cols = max(1, len(families))
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 1.75 * len(rows_of_methods) + 0.6)
        grid = fig.subplots(len(rows_of_methods), n_cols, squeeze=False)
        if not families:
            _no_data(grid[0][0])
            return fig
        for row, (title, row_methods) in enumerate(rows_of_methods):
            drawn: set[str] = set()
            for column, family in enumerate(families):
                ax = grid[row][column]
                if row == 0:
                    ax.set_title(family_short_name(family))
                rows = summary[summary["family"] == family]
                if rows.empty or not rows["method"].isin(row_methods).any():
                    _no_data(ax)
                    continue
                for method in row_methods:
                    line = rows[rows["method"] == method].sort_values("step")
                    if line.empty:
                        continue
                    drawn.add(method)
                    ax.plot(line["step"].to_numpy(dtype=float), line["mean"].to_numpy(), color=colours[method],
                            linestyle=linestyle(method), linewidth=_linewidth(method),
                            marker="o" if len(line) == 1 else None, markersize=2.5, gid=method,
                            zorder=1.9 if is_reference(method) else 2.0)
                    band = line[line["n"] >= 2]
                    if not band.empty and not is_reference(method):
                        ax.fill_between(band["step"].to_numpy(dtype=float), band["low"].to_numpy(),
                                        band["high"].to_numpy(), color=colours[method], alpha=0.15, linewidth=0,
                                        gid=method)
                ax.set_xlabel("BRAC iteration")
                ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
            grid[row][0].set_ylabel("return")
            handles = [Line2D([], [], color=colours[m], linestyle=linestyle(m), linewidth=_linewidth(m, 1.2),
                              label=method_label(m) + ("" if m in drawn else f" ({NO_RUNS})")) for m in row_methods]
            grid[row][-1].legend(handles=handles, title=title, loc="center left", bbox_to_anchor=(1.04, 0.5),
                                 frameon=False, handlelength=1.8, alignment="left")
    return fig


def figure5(curves: pd.DataFrame, out_dir: str | os.PathLike[str], **options: Any) -> list[Path]:
    """Write ``fig5.png`` / ``fig5.pdf`` (`build_figure5`'s options)."""
    return save_figure(build_figure5(curves, **options), out_dir, "fig5")


# --------------------------------------------------------------------------------------------------------------
# Aggregate (rliable-style)

AGGREGATE_SETTINGS_SHOWN = ("recombination", "id", "ood", "overall")


def performance_profile(values: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """rliable's run-score distribution: the fraction of runs whose normalised score exceeds each threshold."""
    values = np.asarray(values, dtype=float)
    return (values[None, :] > thresholds[:, None]).mean(axis=1) if len(values) else np.full(len(thresholds),
                                                                                           np.nan)


def build_aggregate_figure(iqm: pd.DataFrame, normalised: pd.DataFrame) -> Figure:
    """Interval estimates (IQM with its stratified-bootstrap CI, a row per method) and performance profiles (a
    curve per method), one column per setting of `AGGREGATE_SETTINGS_SHOWN`. Written here because rliable does
    not import with pandas 3; ``iqm`` is ``stats_iqm.csv``, ``normalised`` ``stats_normalised_runs.csv``.

    A method's interval is a filled bar; a reference policy's an outlined, dashed one, its name in italics, and
    its profile dashed (`REFERENCE_STYLES`)."""
    settings = [s for s in AGGREGATE_SETTINGS_SHOWN if s in set(iqm["setting"])]
    methods = sort_methods(iqm["method"])
    methods = [m for m in methods if not is_reference(m)] + [m for m in methods if is_reference(m)]
    colours = method_colours(methods)
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 1.2 + 0.16 * len(methods) + 1.7)
        grid = fig.subplots(2, max(1, len(settings)), squeeze=False)
        if not settings:
            _no_data(grid[0][0])
            return fig
        values = normalised["normalised"].to_numpy(dtype=float)
        thresholds = np.linspace(min(0.0, float(values.min())), max(1.0, float(values.max())), 101)
        for column, setting in enumerate(settings):
            top, bottom = grid[0][column], grid[1][column]
            rows = iqm[iqm["setting"] == setting].set_index("method")
            for position, method in enumerate(reversed(methods)):
                if method not in rows.index:
                    continue
                r = rows.loc[method]
                if np.isfinite(r["ci_low"]) and np.isfinite(r["ci_high"]):
                    if is_reference(method):
                        bars = top.barh(position, r["ci_high"] - r["ci_low"], left=r["ci_low"], height=0.5,
                                        fill=False, edgecolor=colours[method], linestyle=linestyle(method),
                                        linewidth=0.9, gid=method)
                        for bar in bars:  # an interval has no base: the axis keeps its margins
                            bar.sticky_edges.x.clear()
                    else:
                        top.plot([r["ci_low"], r["ci_high"]], [position, position], color=colours[method],
                                 linewidth=3.0, alpha=0.6, solid_capstyle="butt", gid=method)
                top.plot([r["iqm"]], [position], marker="|", color="black", markersize=6)
            top.set_yticks(range(len(methods)))
            top.margins(x=0.08)
            if column == 0:
                top.set_yticklabels([method_label(m) for m in reversed(methods)])
                for label, method in zip(top.get_yticklabels(), reversed(methods)):
                    if is_reference(method):
                        label.set_fontstyle("italic")
            else:
                top.set_yticklabels([])
                top.tick_params(axis="y", length=0)
            top.set_title(SETTING_LABELS.get(setting, setting))
            top.set_xlabel("IQM (normalised)")
            runs = normalised[normalised["setting"] == setting]
            for method in methods:
                method_runs = runs.loc[runs["method"] == method, "normalised"].to_numpy(dtype=float)
                if len(method_runs):
                    bottom.plot(thresholds, performance_profile(method_runs, thresholds), color=colours[method],
                                linestyle=linestyle(method), linewidth=_linewidth(method, 0.9),
                                label=method_label(method), gid=method)
            bottom.set_xlabel("normalised score τ")
            if column == 0:
                bottom.set_ylabel("fraction of runs > τ")
        handles = [Line2D([], [], color=colours[m], linestyle=linestyle(m), linewidth=_linewidth(m, 1.2),
                          label=method_label(m)) for m in methods]
        grid[1][-1].legend(handles=handles, loc="center left", bbox_to_anchor=(1.04, 0.5), frameon=False,
                           handlelength=1.8)
    return fig


def figure_aggregate(iqm: pd.DataFrame, normalised: pd.DataFrame, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``aggregate.png`` / ``aggregate.pdf`` (`build_aggregate_figure`)."""
    return save_figure(build_aggregate_figure(iqm, normalised), out_dir, "aggregate")


# --------------------------------------------------------------------------------------------------------------
# Where task inference breaks (not a figure of the paper)


def build_inference_figure(means: pd.DataFrame) -> Figure:
    """Decodability against usage, a panel per family: each grid entry's mean over seeds
    (`benchmark.analysis.inference.method_means`) at x = its linear test decodability over the oracle's and
    y = the score its policy loses with a deranged code, in the references' seed std. The references are the
    anchors: the oracle at (1, what its policy loses), task-blind near (0, 0). A method top right carries the
    task and uses it; bottom right carries it unused; left carries little."""
    families = list(dict.fromkeys(means["family"]))
    colours = method_colours(means["method"])
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 1.9 * max(1, math.ceil(len(families) / 4)) + 0.5)
        axes = _panel_grid(fig, len(families))
        if not families:
            _no_data(axes[0])
            return fig
        for ax, family in zip(axes, families, strict=False):
            rows = means[means["family"] == family]
            ax.set_title(family_short_name(family))
            ax.axhline(0.0, color="#b3b3b3", linewidth=0.6)
            ax.axvline(0.0, color="#b3b3b3", linewidth=0.6)
            for r in rows.itertuples(index=False):
                x, y = r.r2_ridge_test_mean_vs_oracle, r.usage_deranged
                if not (np.isfinite(x) and np.isfinite(y)):
                    continue
                marker = "D" if is_reference(r.method) else "o"
                ax.scatter([x], [y], s=22 if is_reference(r.method) else 16, marker=marker,
                           color=colours[r.method], edgecolor="white", linewidth=0.4, zorder=3,
                           label=method_label(r.method))
            ax.set_xlabel("decodability / oracle's")
            ax.set_ylabel("loss with a deranged code (seed std)")
        handles, labels = [], []
        for ax in axes:
            for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
                if label not in labels:
                    handles.append(handle)
                    labels.append(label)
        if handles:
            fig.legend(handles, labels, loc="outside lower center", ncol=min(6, len(labels)), frameon=False)
    return fig


BUDGET_PANELS = (("gain", "methods' gain over task-blind (seed std)"),
                 ("decodability_vs_oracle", "methods' decodability / oracle's"),
                 ("usage_deranged", "methods' loss with a deranged code (seed std)"))


def build_budget_figure(points: pd.DataFrame) -> Figure:
    """The budget study (``results/budget/budget.csv``): per resource, a line through its points from the
    cheapest to the dearest, at x = the point's core-minutes and y = the mean over every grid method of each
    link of task inference: the steeper a line, the more that resource buys per core-minute."""
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 2.3)
        axes = _panel_grid(fig, len(BUDGET_PANELS), max_cols=len(BUDGET_PANELS))
        palette = dict(zip(dict.fromkeys(points["resource"]), sns.color_palette("colorblind",
                                                                                 max(1, points["resource"].nunique()))))
        for ax, (column, label) in zip(axes, BUDGET_PANELS, strict=True):
            for resource, rows in points.groupby("resource", sort=False):
                rows = rows.sort_values("core_minutes")
                ax.plot(rows["core_minutes"], rows[column], marker="o", markersize=3, color=palette[resource],
                        label=resource)
                for r in rows.itertuples(index=False):
                    ax.annotate(f"{r.value:g}", (r.core_minutes, getattr(r, column)), fontsize=5,
                                xytext=(2, 2), textcoords="offset points")
            ax.set_xlabel("core-minutes per point")
            ax.set_ylabel(label)
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside lower center", ncol=min(6, len(labels)), frameon=False)
    return fig


def figure_budget(points: pd.DataFrame, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``budget.png`` / ``budget.pdf`` (`build_budget_figure`)."""
    return save_figure(build_budget_figure(points), out_dir, "budget")


def build_paper_pilot_figure(rows: pd.DataFrame) -> Figure:
    """The data pilot at the paper's budget (``results/paper-pilot/data.csv``): per task, the learning curve of
    the data's return under each collector; for ant-dir the speed along the target instead, which its return
    only sums."""
    tasks = list(dict.fromkeys(zip(rows["family"], rows["task_id"], rows["label"])))
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 1.9 * max(1, math.ceil(len(tasks) / 3)) + 0.4)
        axes = _panel_grid(fig, max(1, len(tasks)), max_cols=3)
        if not tasks:
            _no_data(axes[0])
            return fig
        palette = dict(zip(dict.fromkeys(rows["collector"]), sns.color_palette("colorblind")))
        for ax, (family, task_id, label) in zip(axes, tasks, strict=False):
            task = rows[rows["task_id"] == task_id]
            column = "target_speed" if family == "ant-dir" else "mean_return"
            for collector, curve in task.groupby("collector", sort=False):
                ax.plot(curve["env_steps"] / 1000, curve[column], color=palette[collector], label=collector)
            ax.set_title(f"{family_short_name(family)}: {label}")
            ax.set_xlabel("environment steps (k)")
            ax.set_ylabel("speed along target (m/s)" if family == "ant-dir" else "episode return")
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), frameon=False)
    return fig


def figure_paper_pilot(rows: pd.DataFrame, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``data.png`` / ``data.pdf`` (`build_paper_pilot_figure`)."""
    return save_figure(build_paper_pilot_figure(rows), out_dir, "data")


def figure_inference(means: pd.DataFrame, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``inference.png`` / ``inference.pdf`` (`build_inference_figure`)."""
    return save_figure(build_inference_figure(means), out_dir, "inference")


# --------------------------------------------------------------------------------------------------------------
# Fig. 6


def _times(value: float) -> str:
    """A multiple as the paper prints it: 0.5×, 1.0×, 1.5×."""
    return f"{value:.1f}×" if round(value, 1) == value else f"{value:g}×"


def build_figure6(codes: Sequence[RunCodes], method: str = "catal", set_name: str = "probe-mass-scale",
                  factor: str = "mass", families: Sequence[str] | None = None, seed: int | None = None,
                  embedding: str = "tsne", random_state: int = 0) -> Figure:
    """Fig. 6: embedding of ``method``'s codes on ``set_name``, a panel per family (every family with that set in
    ``codes`` unless given), coloured by ``factor`` (one colour per value, as 0.5x / 1.0x / 1.5x)."""
    codes = list(codes)
    families = list(families) if families is not None else sort_families(
        r.family for r in codes if set_name in r.sets)
    values = sorted({float(v) for r in codes if r.family in families and set_name in r.sets
                     and factor in r.factor_names for v in r.select([set_name]).factor(factor)})
    palette = dict(zip(values, sns.color_palette("viridis", max(len(values), 1))))
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 1.75 * max(1, math.ceil(len(families) / 4)) + 0.45)
        axes = _panel_grid(fig, len(families))
        if not families:
            _no_data(axes[0])
            return fig
        for ax, family in zip(axes, families):
            ax.set_title(f"{family_short_name(family)} ({method_label(method)})")
            run = _pick_run(codes, method, family, set_name, seed)
            if run is None or not len(run.z) or factor not in run.factor_names:
                _no_data(ax)
                continue
            points = embed_codes(run.z, embedding, random_state)
            colour = run.factor(factor)
            for value in values:
                mask = colour == value
                if mask.any():
                    ax.scatter(points[mask, 0], points[mask, 1], color=palette[value], s=14, edgecolors="white",
                               linewidths=0.3)
            _embedding_axes(ax, embedding)
        handles = [Line2D([], [], linestyle="", marker="o", color=palette[v], markersize=4, label=_times(v))
                   for v in values]
        if handles:
            fig.legend(handles=handles, title=factor, loc="outside lower center", ncols=len(handles), frameon=False)
    return fig


def figure6(codes: Sequence[RunCodes], out_dir: str | os.PathLike[str], **options: Any) -> list[Path]:
    """Write ``fig6.png`` / ``fig6.pdf`` (`build_figure6`'s options)."""
    return save_figure(build_figure6(codes, **options), out_dir, "fig6")

