"""What every figure shares: its look, the colour of each grid entry, deterministic bytes, and the family of
the halfcheetah figures (`HALFCHEETAH`).

- Missing data never raises: a panel without runs says "no runs" (`_no_data`).
- Style: seaborn's ``whitegrid`` style and ``paper`` context (`SEABORN_WHITEGRID`, `SEABORN_PAPER`) at 7-8 pt in
  DejaVu Sans (bundled with matplotlib, so the same glyphs on every machine), widths `COLUMN_WIDTH` (3.3 in) or
  `TEXT_WIDTH` (7 in), `DPI` 300. No global matplotlib state is changed (`figure_style` is a context; figures
  are `matplotlib.figure.Figure` objects, not pyplot's). No two texts (titles, axis labels, tick labels,
  legends) overlap, and all lie inside the figure; the tests check every figure's boxes.
- Colours: one fixed colour per grid entry, the same in every figure (`method_colours`). The paper's methods
  take `METHOD_COLOURS`, nine distinct colours of seaborn's ``colorblind`` palette (its grey left out, its
  yellow darkened to read on white), in the grid's order; a method the suite does not know takes the next of
  `EXTRA_COLOURS`, in name order. The reference policies (`REFERENCE_STYLES`: task-blind, oracle, and a random
  policy where one is drawn) are bounds, not competitors, and look like it: dashed, in grey (task-blind, random)
  or black (oracle), outlined rather than filled where a method's mark is a filled bar, with no confidence band
  of their own in Fig. 5. Every mark of a grid entry carries the entry's id as its ``gid``, so that a test can
  find it.
- Bytes: PNG without the ``Software`` chunk, PDF (TrueType/Type 42 fonts, as AAAI asks; no Type 3) without
  ``Creator``, ``Producer`` and ``CreationDate`` (`figure_bytes`, `save_figure`);
  identical inputs give identical files on one installation (the tests build each figure twice).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from benchmark.analysis.claims import ORACLE, TASK_BLIND
from benchmark.common.io import atomic_write_bytes

FORMATS = ("png", "pdf")
COLUMN_WIDTH = 3.3
"""Inches: one column of the paper (AAAI)."""
TEXT_WIDTH = 7.0
"""Inches: both columns."""
DPI = 300
PNG_METADATA: dict[str, str | None] = {"Software": None}
PDF_METADATA: dict[str, str | None] = {"Creator": None, "Producer": None, "CreationDate": None}

NO_RUNS = "no runs"

HALFCHEETAH = "halfcheetah-vel"
"""The family of the paper's halfcheetah figures (Figs. 2 and 3)."""

METHOD_COLOURS: dict[str, str] = {
    "pearl": "#cc78bc",
    "focal": "#de8f05",
    "corro": "#0173b2",
    "csro": "#029e73",
    "catal": "#d55e00",
    "catal-icr": "#ca9161",
    "catal-c": "#fbafe4",
    "catal-i": "#b8a300",
    "catal-r": "#56b4e9",
}
"""The colour of each of the paper's methods, in the grid's order: seaborn's ``colorblind`` palette without its
grey (grey is a reference's colour), its yellow darkened; CATAL vermilion and CORRO blue as in every figure
before."""
EXTRA_COLOURS = ("#7b3294", "#1b7837", "#8c510a", "#c51b7d", "#2166ac", "#b2182b", "#35978f", "#e08214")
"""Colours of methods that `METHOD_COLOURS` does not name (a plug-in), taken in name order; none is a grey, and
none repeats one of `METHOD_COLOURS`."""

RANDOM = "random"


@dataclass(frozen=True)
class ReferenceStyle:
    colour: str
    linestyle: str


REFERENCE_STYLES: dict[str, ReferenceStyle] = {
    TASK_BLIND: ReferenceStyle("#808080", "--"),
    ORACLE: ReferenceStyle("#000000", "--"),
    RANDOM: ReferenceStyle("#b3b3b3", ":"),
}
"""How a reference policy is drawn: the lower bound grey, the upper bound black, both dashed; a random policy,
where one is drawn, light grey and dotted."""


# seaborn 0.13's ``axes_style("whitegrid")`` and ``plotting_context("paper", font_scale=0.8)``, written out: importing
# seaborn for them imported scipy.stats too, 0.9 s of every figure's process, and nothing else of seaborn is used.
# Equal to seaborn 0.13.2's values to the bit: every figure of mini and of the studies regenerated the same bytes.
SEABORN_WHITEGRID: dict[str, Any] = {
    "figure.facecolor": "white", "axes.facecolor": "white", "axes.edgecolor": ".8", "axes.grid": True,
    "axes.axisbelow": True, "axes.labelcolor": ".15", "text.color": ".15", "grid.color": ".8", "grid.linestyle": "-",
    "xtick.color": ".15", "ytick.color": ".15", "xtick.direction": "out", "ytick.direction": "out",
    "xtick.top": False, "ytick.right": False, "xtick.bottom": False, "ytick.left": False,
    "axes.spines.left": True, "axes.spines.bottom": True, "axes.spines.right": True, "axes.spines.top": True,
    "lines.solid_capstyle": "round", "patch.edgecolor": "w", "patch.force_edgecolor": True,
    "font.family": ["sans-serif"],
    "font.sans-serif": ["Arial", "DejaVu Sans", "Liberation Sans", "Bitstream Vera Sans", "sans-serif"],
    "image.cmap": "rocket"}
_PAPER = 0.8 * 0.8
"""The ``paper`` context scales seaborn's ``notebook`` sizes by 0.8, and ``font_scale`` by 0.8 again."""
SEABORN_PAPER: dict[str, Any] = {
    "axes.linewidth": 1.25 * 0.8, "grid.linewidth": 1.0 * 0.8, "lines.linewidth": 1.5 * 0.8,
    "lines.markersize": 6.0 * 0.8, "patch.linewidth": 1.0 * 0.8,
    "xtick.major.width": 1.25 * 0.8, "ytick.major.width": 1.25 * 0.8,
    "xtick.minor.width": 1.0 * 0.8, "ytick.minor.width": 1.0 * 0.8,
    "xtick.major.size": 6.0 * 0.8, "ytick.major.size": 6.0 * 0.8,
    "xtick.minor.size": 4.0 * 0.8, "ytick.minor.size": 4.0 * 0.8,
    **{key: size * _PAPER for key, size in (
        ("font.size", 12.0), ("axes.labelsize", 12.0), ("axes.titlesize", 12.0), ("xtick.labelsize", 11.0),
        ("ytick.labelsize", 11.0), ("legend.fontsize", 11.0), ("legend.title_fontsize", 12.0))}}
COLORBLIND = ("#0173b2", "#de8f05", "#029e73", "#d55e00", "#cc78bc", "#ca9161", "#fbafe4", "#949494", "#ece133",
              "#56b4e9")
"""seaborn's ``colorblind`` palette, for the studies' figures (`qualitative_colours`)."""


def qualitative_colours(n: int) -> list[tuple[float, float, float]]:
    """``n`` colours of `COLORBLIND` as RGB, in order, cycling past ten (as ``seaborn.color_palette``)."""
    return [mpl.colors.to_rgb(COLORBLIND[k % len(COLORBLIND)]) for k in range(n)]


def sequential_colours(n: int) -> list[tuple[float, float, float]]:
    """``n`` colours of viridis, evenly spaced without its two ends (as ``seaborn.color_palette("viridis", n)``)."""
    samples = mpl.colormaps["viridis"](np.linspace(0, 1, n + 2)[1:-1])[:, :3]
    return [mpl.colors.to_rgb(tuple(rgb)) for rgb in samples]


def _rc() -> dict[str, Any]:
    rc: dict[str, Any] = {**SEABORN_WHITEGRID, **SEABORN_PAPER}
    rc.update({
        "font.family": "sans-serif",
        "font.sans-serif": ["DejaVu Sans"],
        "font.monospace": ["DejaVu Sans Mono"],
        "mathtext.fontset": "dejavusans",
        "axes.titlesize": 7.5,
        "axes.labelsize": 7.0,
        "xtick.labelsize": 6.5,
        "ytick.labelsize": 6.5,
        "legend.fontsize": 6.5,
        "legend.title_fontsize": 6.5,
        "figure.dpi": DPI,
        "savefig.dpi": DPI,
        "pdf.fonttype": 42,
        "image.cmap": "viridis",
        "lines.linewidth": 1.2,
        "xtick.bottom": True,
        "ytick.left": True,
        "xtick.major.size": 2.0,
        "ytick.major.size": 2.0,
    })
    return rc


@contextlib.contextmanager
def figure_style() -> Iterator[None]:
    """The figures' matplotlib settings, for the duration of a ``with`` block only."""
    with mpl.rc_context(_rc()):
        yield


def _new_figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def is_reference(method: str) -> bool:
    """Whether ``method`` is a reference policy, drawn as a bound (`REFERENCE_STYLES`)."""
    return method in REFERENCE_STYLES


def method_colours(methods: Iterable[str]) -> dict[str, tuple[float, float, float]]:
    """The fixed colour (RGB) of each of ``methods``: `METHOD_COLOURS`, then `REFERENCE_STYLES`; other methods
    take `EXTRA_COLOURS` in name order (cycling only past eight unknown methods)."""
    methods = set(methods)
    known = {**METHOD_COLOURS, **{name: style.colour for name, style in REFERENCE_STYLES.items()}}
    colours = {m: known[m] for m in methods if m in known}
    for k, method in enumerate(sorted(methods - set(known))):
        colours[method] = EXTRA_COLOURS[k % len(EXTRA_COLOURS)]
    return {m: tuple(float(c) for c in mpl.colors.to_rgb(colour)) for m, colour in colours.items()}


def linestyle(method: str) -> str:
    """A method's lines are solid; a reference's dashed (`REFERENCE_STYLES`)."""
    return REFERENCE_STYLES[method].linestyle if is_reference(method) else "-"


def _linewidth(method: str, base: float = 1.0) -> float:
    return base * 1.4 if method == "catal" else base


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """``fig`` rendered as ``png`` or ``pdf`` without timestamps or software names."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, not {fmt!r}")
    buffer = io.BytesIO()
    with figure_style():
        fig.savefig(buffer, format=fmt, dpi=DPI, metadata=PNG_METADATA if fmt == "png" else PDF_METADATA)
    return buffer.getvalue()


def save_figure(fig: Figure, out_dir: str | os.PathLike[str], name: str) -> list[Path]:
    """Write ``<name>.png`` and ``<name>.pdf`` into ``out_dir`` atomically; return the paths."""
    paths = []
    for fmt in FORMATS:
        path = Path(out_dir) / f"{name}.{fmt}"
        atomic_write_bytes(path, figure_bytes(fig, fmt))
        paths.append(path)
    return paths


def _no_data(ax: Axes, text: str = NO_RUNS) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.45", fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)


def _panel_grid(fig: Figure, n: int, max_cols: int = 4) -> list[Axes]:
    cols = max(1, min(max_cols, n))
    rows = max(1, math.ceil(n / cols))
    axes = list(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in axes[n:]:
        ax.set_visible(False)
    return axes[:max(n, 1)]
