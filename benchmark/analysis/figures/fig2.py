"""Fig. 2 of the paper (`build_figure2`): 2-D embeddings of halfcheetah task codes, coloured by the true
factors: (a) CORRO and (b) CATAL under joint mass and friction variation (``probe-mass-friction``; colour =
mass, marker = friction tercile), (c) CORRO under velocity-only and (d) under mass-only variation.

Input: task codes, `benchmark.analysis.run_codes.RunCodes`, one per run
(`benchmark.analysis.run_codes.load_codes`), embedded by `benchmark.analysis.figures.embedding`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from benchmark.analysis.figures.embedding import _embedding_axes, _pick_run, embed_codes
from benchmark.analysis.figures.style import (
    HALFCHEETAH,
    TEXT_WIDTH,
    _new_figure,
    _no_data,
    figure_style,
    save_figure,
)
from benchmark.analysis.run_codes import RunCodes
from benchmark.analysis.tables import method_label

FIG2_PANELS = (
    ("a", "corro", "probe-mass-friction", "mass", "friction"),
    ("b", "catal", "probe-mass-friction", "mass", "friction"),
    ("c", "corro", "probe-velocity-only", "velocity", None),
    ("d", "corro", "probe-mass-only", "mass", None),
)
"""(letter, method, set, colour factor, marker factor) of each panel of Fig. 2, as in the paper."""

_MARKERS = ("o", "s", "^")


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
