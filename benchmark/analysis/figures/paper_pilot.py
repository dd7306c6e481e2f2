"""The figure of the data pilot at the paper's budget (not a figure of the paper; `build_paper_pilot_figure`):
each task's learning curve of the data under each collector, from ``results/paper-pilot/data.csv``
(`benchmark.studies.paper_pilot`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from benchmark.analysis.figures.style import (
    COLORBLIND,
    TEXT_WIDTH,
    _new_figure,
    _no_data,
    _panel_grid,
    figure_style,
    qualitative_colours,
    save_figure,
)
from benchmark.analysis.tables import family_short_name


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
        palette = dict(zip(dict.fromkeys(rows["collector"]), qualitative_colours(len(COLORBLIND))))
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
