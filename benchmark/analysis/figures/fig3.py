"""Fig. 3 of the paper (`build_figure3`): CATAL and CORRO returns on halfcheetah as the number of
simultaneously varying factors grows (``probe-velocity-only`` = 1, ``probe-velocity-mass`` = 2,
``probe-velocity-mass-friction`` = 3), with the reference policies' means as bounds where they have runs.

Input: final returns, the episode-scores frame of `benchmark.analysis.tables` (``method, family, setting,
seed, task_id, episode, return``; `EPISODE_COLUMNS`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.artist import Artist
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from benchmark.analysis.claims import REFERENCE_POLICIES
from benchmark.analysis.figures.across_seeds import _require, mean_ci
from benchmark.analysis.figures.style import (
    COLUMN_WIDTH,
    HALFCHEETAH,
    NO_RUNS,
    _new_figure,
    _no_data,
    figure_style,
    linestyle,
    method_colours,
    save_figure,
)
from benchmark.analysis.tables import method_label, run_scores

EPISODE_COLUMNS = ("method", "family", "setting", "seed", "task_id", "episode", "return")

FIG3_SETS = (
    ("probe-velocity-only", 1, "velocity"),
    ("probe-velocity-mass", 2, "+ mass"),
    ("probe-velocity-mass-friction", 3, "+ friction"),
)
"""(set, number of varying factors, tick label) of Fig. 3's x axis."""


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
