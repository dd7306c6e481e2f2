"""Fig. 6 of the paper (`build_figure6`): t-SNE of task codes for mass 0.5x / 1.0x / 1.5x
(``probe-mass-scale``), a panel per family, CATAL by default.

Input: task codes, `benchmark.analysis.run_codes.RunCodes`, one per run, embedded by
`benchmark.analysis.figures.embedding`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from benchmark.analysis.figures.embedding import _embedding_axes, _pick_run, embed_codes
from benchmark.analysis.figures.style import (
    TEXT_WIDTH,
    _new_figure,
    _no_data,
    _panel_grid,
    figure_style,
    save_figure,
    sequential_colours,
)
from benchmark.analysis.run_codes import RunCodes
from benchmark.analysis.tables import family_short_name, method_label, sort_families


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
    palette = dict(zip(values, sequential_colours(max(len(values), 1))))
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
