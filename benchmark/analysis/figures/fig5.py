"""Fig. 5 of the paper (`build_figure5`): recombination learning curves, a panel per family, every method; the
reference policies in every row.

Input: learning curves, a tidy frame ``method, family, seed, step, set, task_id, episode, return``
(`CURVE_COLUMNS`; `load_curves` builds it from the runs' ``curve.csv``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from benchmark.analysis.figures.across_seeds import _require, mean_ci
from benchmark.analysis.figures.style import (
    NO_RUNS,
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
from benchmark.analysis.tables import family_short_name, method_label, sort_families, sort_methods
from benchmark.common.errors import ConfigError

CURVE_COLUMNS = ("method", "family", "seed", "step", "set", "task_id", "episode", "return")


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
