"""The variance study's figure (not a figure of the paper; `build_variance_figure`): where a claim's noise comes
from, per family, from ``results/variance/components.csv`` (`benchmark.analysis.variance`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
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
from benchmark.analysis.tables import family_short_name

SOURCES = ("seed", "evaluation", "tasks", "data", "bootstrap")
LABELS = {"seed": "training seed", "evaluation": "evaluation draw", "tasks": "test tasks (per task)",
          "data": "data re-collected", "bootstrap": "data bootstrapped"}


def build_variance_figure(components: pd.DataFrame) -> Figure:
    """Per family a panel: each source's variance of a claim's paired difference (the mean over Table 1's
    contrasts, the references' and the test sets), as its standard deviation with its approximate 95 % interval;
    a source estimated below 0 sits at 0 with its interval's upper end."""
    families = list(dict.fromkeys(components["family"]))
    with figure_style():
        fig = _new_figure(TEXT_WIDTH, 2.2)
        axes = _panel_grid(fig, max(1, len(families)), max_cols=max(1, len(families)))
        colours = dict(zip(SOURCES, qualitative_colours(len(SOURCES)), strict=True))
        for ax, family in zip(axes, families, strict=False):
            rows = components[components["family"] == family].set_index("component")
            for i, source in enumerate(SOURCES):
                if source not in rows.index:
                    continue
                value, low, high = (float(rows.loc[source, c]) for c in ("variance", "low", "high"))
                sd = np.sqrt(max(value, 0.0))
                lo, hi = np.sqrt(max(low, 0.0)) if np.isfinite(low) else sd, np.sqrt(max(high, 0.0))
                ax.bar(i, sd, color=colours[source], label=LABELS[source])
                if np.isfinite(hi):
                    ax.errorbar([i], [sd], yerr=[[sd - lo], [max(hi - sd, 0.0)]], fmt="none", ecolor="black",
                                elinewidth=0.6, capsize=1.5)
            ax.set_xticks([])
            ax.set_title(family_short_name(family))
            ax.set_ylabel("sd of a claim's difference (return)")
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), frameon=False)
    return fig


def figure_variance(components: pd.DataFrame, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``variance.png`` / ``variance.pdf`` (`build_variance_figure`)."""
    return save_figure(build_variance_figure(components), out_dir, "variance")
