"""Where task inference breaks (not a figure of the paper; `build_inference_figure`): per family, each grid
entry's decodability of the true factors against how much its policy uses its code, from the inference stage's
``inference.csv`` (`benchmark.analysis.inference.method_means`).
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


def figure_inference(means: pd.DataFrame, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``inference.png`` / ``inference.pdf`` (`build_inference_figure`)."""
    return save_figure(build_inference_figure(means), out_dir, "inference")
