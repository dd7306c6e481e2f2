"""Where task inference breaks (not a figure of the paper; `build_inference_figure`): per family, each grid
entry's weighted decodability of the true factors against how much its policy uses its code, both over the
oracle's, from the inference stage's ``inference.csv`` (`benchmark.analysis.inference.relative_columns`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from benchmark.analysis.figures.style import (
    TEXT_WIDTH,
    _new_figure,
    _no_data,
    _panel_grid,
    figure_style,
    is_reference,
    method_colours,
    save_figure,
)
from benchmark.analysis.tables import family_short_name, method_label


def build_inference_figure(frame: pd.DataFrame, oracle: str = "oracle") -> Figure:
    """Decodability against usage, a panel per family: each grid entry's mean over seeds (a point) and its
    seeds' range (bars) of ``frame`` (`benchmark.analysis.inference.relative_columns`' rows) at x = its weighted
    test decodability over the oracle's (kernel probe) and y = the score its policy loses with a deranged code
    over what the oracle's loses. The references are the anchors: the oracle at (1, 1), task-blind near (0, 0).
    A method top right carries the task and uses it; bottom right carries it unused; left carries little."""
    families = list(dict.fromkeys(frame["family"]))
    colours = method_colours(frame["method"])
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 1.9 * max(1, math.ceil(len(families) / 4)) + 0.5)
        axes = _panel_grid(fig, len(families))
        if not families:
            _no_data(axes[0])
            return fig
        for ax, family in zip(axes, families, strict=False):
            rows = frame[frame["family"] == family]
            oracle_usage = rows.loc[rows["method"] == oracle, "usage_deranged"].mean()
            ax.set_title(family_short_name(family))
            ax.axhline(0.0, color="#b3b3b3", linewidth=0.6)
            ax.axvline(0.0, color="#b3b3b3", linewidth=0.6)
            for method, runs in rows.groupby("method", sort=False):
                x = runs["decodability_kernel"].to_numpy(dtype=float)
                y = (runs["usage_deranged"] / oracle_usage).to_numpy(dtype=float) if oracle_usage > 0 else \
                    np.full(len(runs), np.nan)
                if not (np.isfinite(x).any() and np.isfinite(y).any()):
                    continue
                cx, cy = float(np.nanmean(x)), float(np.nanmean(y))
                ax.errorbar([cx], [cy], xerr=[[cx - np.nanmin(x)], [np.nanmax(x) - cx]],
                            yerr=[[cy - np.nanmin(y)], [np.nanmax(y) - cy]], fmt="none",
                            ecolor=colours[method], elinewidth=0.5, alpha=0.6, zorder=2)
                marker = "D" if is_reference(method) else "o"
                ax.scatter([cx], [cy], s=22 if is_reference(method) else 16, marker=marker,
                           color=colours[method], edgecolor="white", linewidth=0.4, zorder=3,
                           label=method_label(method))
            ax.set_xlabel("weighted decodability / oracle's")
            ax.set_ylabel("deranged-code loss / oracle's")
        handles, labels = [], []
        for ax in axes:
            for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
                if label not in labels:
                    handles.append(handle)
                    labels.append(label)
        if handles:
            fig.legend(handles, labels, loc="outside lower center", ncol=min(6, len(labels)), frameon=False)
    return fig


def figure_inference(frame: pd.DataFrame, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``inference.png`` / ``inference.pdf`` (`build_inference_figure`)."""
    return save_figure(build_inference_figure(frame), out_dir, "inference")
