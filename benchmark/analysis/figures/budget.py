"""The budget study's figure (not a figure of the paper; `build_budget_figure`): what each resource buys per
core-minute, from ``results/budget/budget.csv`` (`benchmark.studies.budget`).
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from benchmark.analysis.figures.style import (
    TEXT_WIDTH,
    _new_figure,
    _panel_grid,
    figure_style,
    qualitative_colours,
    save_figure,
)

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
        resources = list(dict.fromkeys(points["resource"]))
        palette = dict(zip(resources, qualitative_colours(max(1, len(resources)))))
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
