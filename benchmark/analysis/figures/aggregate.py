"""The aggregate figure (rliable-style, `build_aggregate_figure`): IQM interval estimates and performance
profiles of the normalised scores, drawn from the statistics stage's ``stats_iqm.csv`` and
``stats_normalised_runs.csv``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from benchmark.analysis.figures.style import (
    TEXT_WIDTH,
    _linewidth,
    _new_figure,
    _no_data,
    figure_style,
    is_reference,
    linestyle,
    method_colours,
    save_figure,
)
from benchmark.analysis.tables import SETTING_LABELS, method_label, sort_methods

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
