"""Tables 1 and 2 of the paper, rebuilt from our per-run scores (the paper's own numbers:
`benchmark.analysis.paper_tables`).

The contract has two frames (both tidy, one row per observation):

- *episode scores* (``results/<profile>/scores.csv``): ``method, family, setting, seed, task_id, episode,
  return`` at the last evaluation, plus any provenance columns (ignored here);
- *run scores*: ``method, family, setting, seed, score``, one row per run and test set, made from the first by
  `run_scores` under the score rule `SCORE_RULE`.

``method`` is a registry id (``catal-icr``), ``family`` a `benchmark.tasks.families.FamilySpec.name`
(``halfcheetah-vel``) and ``setting`` one of `benchmark.tasks.manifest.TEST_SETS` in lower case. Tables print the
paper's names instead: `METHOD_LABELS` for methods, the family's ``short_name`` for columns and
`SETTING_LABELS` for settings.

A cell is "mean ± std" over seeds, as the paper prints it. The standard deviation is the sample one
(``ddof=1``), the estimate of the spread between seeds; with a single seed it is undefined, and the cell reads
``mean ± n/a`` with a footnote, rather than a misleading ``± 0.0``. Every rendering is deterministic: fixed
decimals, rows in table order, columns in the paper's family order, families that the paper does not have
appended in name order.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.common.errors import ConfigError
from benchmark.common.io import atomic_write_text
from benchmark.tasks.families import FAMILIES
from benchmark.tasks.manifest import TEST_SETS

SCORE_RULE = "mean return over test tasks and episodes at the last evaluation"
"""The documented score of a run (docs/protocol.md, "Evaluation and scoring"); every table states it."""

EPISODE_COLUMNS = ("method", "family", "setting", "seed", "task_id", "episode", "return")
"""Columns an episode-scores frame must have (others, such as library versions, are carried but unused)."""
RUN_COLUMNS = ("method", "family", "setting", "seed", "score")
"""Columns of a run-scores frame, in this order."""
RUN_KEY = ("method", "family", "setting", "seed")

METHOD_LABELS: dict[str, str] = {
    "pearl": "Offline PEARL",
    "focal": "FOCAL",
    "corro": "CORRO",
    "csro": "CSRO",
    "catal": "CATAL",
    "catal-icr": "CATAL-ICR",
    "catal-c": "CATAL-C",
    "catal-i": "CATAL-I",
    "catal-r": "CATAL-R",
    "task-blind": "Task-blind",
    "oracle": "Oracle",
}
"""Registry id -> the name the paper prints, in the order of reports (Table 1's rows, then Table 2's ablations),
then the reference policies' names (they are not in the paper).

This is the one place the paper's names live: the published tables are keyed through it, and
`benchmark.learning.registry` registers the same labels (a test checks that they agree). A method the paper does not
have is printed under its registry id unless a ``labels`` mapping says otherwise.
"""

PAPER_FAMILIES = ("halfcheetah", "ant", "hopper", "walker")
"""The paper's column order, by `FamilySpec.short_name`."""

SETTING_LABELS: dict[str, str] = {"recombination": "Recomb.", "id": "ID", "ood": "OOD"}
"""Lower-case setting (our data) -> the paper's column header."""

NOT_AVAILABLE = "n/a"
MISSING_CELL = "–"
"""A (method, family, setting) that has no runs at all; distinct from `NOT_AVAILABLE` (one run, no spread)."""


@dataclass(frozen=True)
class TableSpec:
    """Which rows and columns a table has.

    Attributes:
        name: file stem and LaTeX label (``table1``).
        title: the caption's first words (``Table 1``).
        caption: what the table shows, printed after the title.
        methods: row order, by registry id; a method without runs still gets a row, of `MISSING_CELL`.
        settings: the settings shown under each family, lower case, in column order.
        bounds: rows printed after the methods and never bold: the reference policies (task-blind, oracle).
    """

    name: str
    title: str
    caption: str
    methods: tuple[str, ...]
    settings: tuple[str, ...] = ("id", "ood")
    bounds: tuple[str, ...] = ()

    @property
    def rows(self) -> tuple[str, ...]:
        return (*self.methods, *self.bounds)

    def extended(self, grid: Sequence[str], references: Sequence[str]) -> TableSpec:
        """This table for a grid: the paper's rows first, then the grid's methods that no paper table has
        (plug-ins), then the grid's reference policies as bounds."""
        paper = {m for spec in TABLES.values() for m in spec.methods}
        extra = tuple(m for m in grid if m not in paper and m not in references and self is TABLE1)
        bounds = tuple(m for m in grid if m in references)
        return dataclasses.replace(self, methods=(*self.methods, *extra), bounds=bounds)


TABLE1 = TableSpec(
    name="table1",
    title="Table 1",
    caption=("Returns of CATAL and the baselines on in-distribution (ID) and out-of-distribution (OOD) "
             "test tasks."),
    methods=("pearl", "focal", "corro", "csro", "catal"),
)
TABLE2 = TableSpec(
    name="table2",
    title="Table 2",
    caption="Ablations: CATAL without independence (I), consistency (C) and remapping (R), alone and together.",
    methods=("catal-icr", "catal-c", "catal-i", "catal-r", "catal"),
)
TABLES: dict[str, TableSpec] = {TABLE1.name: TABLE1, TABLE2.name: TABLE2}


# --------------------------------------------------------------------------------------------------------------
# Names and orders shared with benchmark.analysis.statistics


def method_label(method: str, labels: Mapping[str, str] | None = None) -> str:
    """The printed name of ``method``: ``labels`` first, then `METHOD_LABELS`, then the id itself."""
    if labels is not None and method in labels:
        return labels[method]
    return METHOD_LABELS.get(method, method)


def family_short_name(family: str) -> str:
    """The paper's column name of a family (``halfcheetah-vel`` -> ``halfcheetah``).

    A family that `FAMILIES` does not know (a user's experiment) keeps its own name, so that a table of it can
    still be printed.
    """
    spec = FAMILIES.get(family)
    return spec.short_name if spec is not None else family


def _rank(order: Sequence[str], value: str) -> tuple[int, str]:
    # Known values in their given order, then everything else alphabetically: total and deterministic.
    return (order.index(value), "") if value in order else (len(order), value)


def sort_methods(methods: Iterable[str]) -> list[str]:
    """Unique method ids in report order: `METHOD_LABELS`' order, then unknown ids alphabetically."""
    return sorted(set(methods), key=lambda m: _rank(list(METHOD_LABELS), m))


def sort_families(families: Iterable[str]) -> list[str]:
    """Unique family names (``FamilySpec.name``) in the paper's column order, then the others by short name."""
    return sorted(set(families), key=lambda f: _rank(PAPER_FAMILIES, family_short_name(f)) + (f,))


def sort_settings(settings: Iterable[str]) -> list[str]:
    """Unique settings in `TEST_SETS` order (recombination, id, ood), then others alphabetically."""
    return sorted(set(settings), key=lambda s: _rank(TEST_SETS, s))


def sort_frame(frame: pd.DataFrame, extra: Sequence[str] = ()) -> pd.DataFrame:
    """Rows of ``frame`` in report order: family, setting, method (those columns that exist), then ``extra``.

    Sorting by rank rather than by string keeps the paper's orders; the index is reset, so two frames with the
    same rows render identically however they were built.
    """
    keys: list[str] = []
    ranked = frame.copy()
    orders = {"family": sort_families, "setting": sort_settings, "method": sort_methods}
    for column in ("family", "setting", "method", "other"):
        if column in ranked.columns:
            order = orders["method" if column == "other" else column](ranked[column].astype(str))
            ranked[f"__rank_{column}"] = ranked[column].map({value: i for i, value in enumerate(order)})
            keys.append(f"__rank_{column}")
    keys += [column for column in extra if column in ranked.columns]
    if keys:
        ranked = ranked.sort_values(keys, kind="mergesort")
    return ranked.drop(columns=[k for k in keys if k.startswith("__rank_")]).reset_index(drop=True)


# --------------------------------------------------------------------------------------------------------------
# Score frames


def _require_columns(frame: pd.DataFrame, columns: Sequence[str], what: str, source: str | None) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ConfigError(f"{what}: columns", f"missing column '{missing[0]}'", allowed=columns, source=source)


def run_scores(episodes: pd.DataFrame, source: str | None = None) -> pd.DataFrame:
    """Per-run scores from per-episode returns, under `SCORE_RULE`.

    ``score(method, family, setting, seed) = (1/T) Σ_t (1/E_t) Σ_e return[t, e]``: the mean over the test tasks
    of each task's mean over its episodes, so that every task weighs the same even if one had fewer episodes
    (with equal episode counts this is the plain mean over all rows). The frame must hold the last evaluation
    only; it is not filtered here.

    Args:
        episodes: a frame with at least `EPISODE_COLUMNS`.
        source: the file it came from, for error messages.

    Returns:
        A run-scores frame with `RUN_COLUMNS`, rows in report order, ``seed`` as int and ``score`` as float.

    Raises:
        ConfigError: a required column is missing, a key is empty, or a return is not a finite number.
    """
    _require_columns(episodes, EPISODE_COLUMNS, "episode scores", source)
    frame = episodes.loc[:, list(EPISODE_COLUMNS)].copy()
    _check_keys(frame, RUN_KEY + ("task_id",), "episode scores", source)
    frame["return"] = _finite_numbers(frame["return"], "episode scores: return", source)
    per_task = frame.groupby([*RUN_KEY, "task_id"], sort=True)["return"].mean()
    per_run = per_task.groupby(level=list(RUN_KEY), sort=True).mean().rename("score").reset_index()
    return validate_run_scores(per_run, source)


AGGREGATE_AGAIN = "rerun the aggregate stage (dvc repro aggregate)"


def check_episode_grid(episodes: pd.DataFrame, source: str | None = None,
                       expected_runs: Sequence[tuple[str, str, int]] | None = None) -> None:
    """``scores.csv`` whole, before any verdict rests on it: every row has every column (a file cut mid-row has
    a short last row), every run of a family has as many episodes as the family's other runs (a file that lost
    rows has a short run), and, given ``expected_runs`` (method, family, seed), every one of them is there (a
    file that lost whole runs). The aggregate stage writes it whole; the direct commands would otherwise score a
    partial grid without a word.

    Raises:
        ConfigError: the first such defect, in one line naming the file and what to rerun.
    """
    incomplete = episodes.isna().any(axis=1).to_numpy()
    if incomplete.any():
        line = int(np.flatnonzero(incomplete)[0]) + 2  # line 1 is the header
        raise ConfigError(f"line {line}", f"has empty fields (the file was cut short?); {AGGREGATE_AGAIN}",
                          source=source)
    for family, rows in episodes.groupby("family", sort=True):
        counts = rows.groupby(["method", "seed"], sort=True).size()
        if counts.nunique() > 1:
            method, seed = counts.idxmin()
            raise ConfigError(str(family), f"run {method} seed {seed} has {counts.min()} episodes where the "
                              f"family's other runs have {counts.max()} (the file lost rows?); {AGGREGATE_AGAIN}",
                              source=source)
    if expected_runs is not None:
        present = set(zip(episodes["method"].astype(str), episodes["family"].astype(str),
                          pd.to_numeric(episodes["seed"]).astype(int), strict=True))
        missing = [run for run in expected_runs if run not in present]
        if missing:
            method, family, seed = missing[0]
            raise ConfigError("runs", f"{len(missing)} of params.yaml's runs have no episodes, the first "
                              f"{method} seed {seed} on {family}; {AGGREGATE_AGAIN}", source=source)


def validate_run_scores(scores: pd.DataFrame, source: str | None = None) -> pd.DataFrame:
    """Check a run-scores frame and return a clean copy (`RUN_COLUMNS` only, report order, int seeds).

    Raises:
        ConfigError: a missing column, an empty key, a non-finite score, or two rows for one run.
    """
    _require_columns(scores, RUN_COLUMNS, "run scores", source)
    frame = scores.loc[:, list(RUN_COLUMNS)].copy()
    _check_keys(frame, RUN_KEY, "run scores", source)
    frame["score"] = _finite_numbers(frame["score"], "run scores: score", source)
    duplicated = frame.duplicated(list(RUN_KEY), keep=False)
    if duplicated.any():
        first = frame.loc[duplicated].iloc[0]
        raise ConfigError("run scores", "more than one score for one run",
                          got="/".join(str(first[k]) for k in RUN_KEY), source=source)
    for column in ("method", "family", "setting"):
        frame[column] = frame[column].astype(str)
    return sort_frame(frame, extra=("seed",))


def _check_keys(frame: pd.DataFrame, keys: Sequence[str], what: str, source: str | None) -> None:
    for key in keys:
        if frame[key].isna().any() or (frame[key].astype(str) == "").any():
            raise ConfigError(f"{what}: {key}", "has an empty value", source=source)
    try:
        seeds = pd.to_numeric(frame["seed"], errors="raise")
    except (TypeError, ValueError):
        raise ConfigError(f"{what}: seed", "must be an integer", source=source) from None
    if not np.all(np.asarray(seeds, dtype=float) == np.round(np.asarray(seeds, dtype=float))):
        raise ConfigError(f"{what}: seed", "must be an integer", source=source)
    frame["seed"] = np.asarray(seeds, dtype=np.int64)


def _finite_numbers(values: pd.Series, field: str, source: str | None) -> pd.Series:
    numbers = pd.to_numeric(values, errors="coerce").astype(float)
    bad = ~np.isfinite(numbers.to_numpy())
    if bad.any():
        raise ConfigError(field, "must be a finite number", got=values[bad].iloc[0], source=source)
    return numbers


# --------------------------------------------------------------------------------------------------------------
# Cells


def table_cells(scores: pd.DataFrame, spec: TableSpec, ddof: int = 1) -> pd.DataFrame:
    """Mean and standard deviation over seeds for every (method, family, setting) the table shows.

    ``mean = (1/n) Σ_i score_i``; ``std = sqrt(Σ_i (score_i − mean)² / (n − ddof))``, NaN when ``n <= ddof``
    (one seed with the default ``ddof=1``). Families are those present in ``scores`` for the table's methods
    and settings; a method of ``spec`` without runs in a family has ``n_seeds = 0`` and NaN statistics.

    Returns:
        Columns ``method, family, setting, n_seeds, mean, std`` (``family`` is ``FamilySpec.name``), rows in
        table order: methods as in ``spec``, then families and settings in column order.
    """
    frame = validate_run_scores(scores)
    frame = frame[frame["method"].isin(spec.rows) & frame["setting"].isin(spec.settings)]
    families = sort_families(frame["family"])
    grouped = frame.groupby(["method", "family", "setting"])["score"]
    stats = {key: (int(group.size), float(group.mean()),
                   float(group.std(ddof=ddof)) if group.size > ddof else math.nan) for key, group in grouped}
    rows = []
    for method in spec.rows:
        for family in families:
            for setting in spec.settings:
                n, mean, std = stats.get((method, family, setting), (0, math.nan, math.nan))
                rows.append({"method": method, "family": family, "setting": setting, "n_seeds": n,
                             "mean": mean, "std": std})
    return pd.DataFrame(rows, columns=["method", "family", "setting", "n_seeds", "mean", "std"])


def _fmt(value: float, digits: int) -> str:
    # "-0.0" would read as a different number from "0.0"; a rounded zero is printed without a sign.
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


@dataclass(frozen=True)
class _PrintedCell:
    """One cell as printed; ``std`` is `NOT_AVAILABLE` for a single seed."""

    mean: str
    std: str
    bold: bool


@dataclass(frozen=True)
class _Layout:
    """A table resolved to printed strings: the one source of its Markdown and LaTeX renderings."""

    spec: TableSpec
    families: tuple[str, ...]
    rows: tuple[tuple[str, tuple[_PrintedCell | None, ...]], ...]
    """(printed method name, cells in column order); ``None`` is a cell without runs."""
    any_single_seed: bool
    any_missing: bool


def _layout(cells: pd.DataFrame, spec: TableSpec, digits: int, labels: Mapping[str, str] | None) -> _Layout:
    families = tuple(sort_families(cells["family"]))
    lookup = {(r.method, r.family, r.setting): r for r in cells.itertuples(index=False) if r.n_seeds > 0}
    # Bold compares the printed means, so that two cells that read the same are both bold (a tie as shown);
    # the bounds are not contenders.
    best: dict[tuple[str, str], float] = {}
    for (method, family, setting), row in lookup.items():
        if method in spec.methods:
            best[(family, setting)] = max(best.get((family, setting), -math.inf), float(_fmt(row.mean, digits)))
    rows = []
    single = missing = False
    for method in spec.rows:
        printed: list[_PrintedCell | None] = []
        for family in families:
            for setting in spec.settings:
                row = lookup.get((method, family, setting))
                if row is None:
                    printed.append(None)
                    missing = True
                    continue
                single = single or math.isnan(row.std)
                mean = _fmt(row.mean, digits)
                std = NOT_AVAILABLE if math.isnan(row.std) else _fmt(row.std, digits)
                printed.append(_PrintedCell(mean, std, float(mean) == best.get((family, setting))
                                            and method in spec.methods))
        rows.append((method_label(method, labels), tuple(printed)))
    return _Layout(spec, families, tuple(rows), single, missing)


def _notes(layout: _Layout, score_rule: str, ddof: int) -> list[str]:
    notes = [f"Score: {score_rule}.",
             f"Cells: mean ± standard deviation over seeds (ddof={ddof}); bold: the best mean of each column."]
    if layout.any_single_seed:
        notes.append(f"{NOT_AVAILABLE}: a single seed, so the standard deviation is undefined.")
    if layout.any_missing:
        notes.append(f"{MISSING_CELL}: no runs.")
    if layout.spec.bounds:
        notes.append("The last rows are reference policies, bounds rather than methods: a constant task code "
                     "(task-blind) and the true factors (oracle).")
    return notes


def _column_labels(layout: _Layout) -> list[tuple[str, str]]:
    return [(family_short_name(family), SETTING_LABELS.get(setting, setting))
            for family in layout.families for setting in layout.spec.settings]


# --------------------------------------------------------------------------------------------------------------
# Renderings


def render_markdown(cells: pd.DataFrame, spec: TableSpec, score_rule: str = SCORE_RULE, *, digits: int = 1,
                    ddof: int = 1, labels: Mapping[str, str] | None = None) -> str:
    """The table as GitHub Markdown: a title line, one header row ``<family> <setting>``, the notes under it."""
    layout = _layout(cells, spec, digits, labels)
    header = ["Method", *(f"{family} {setting}" for family, setting in _column_labels(layout))]
    lines = [f"**{spec.title}.** {spec.caption}", "",
             "| " + " | ".join(header) + " |", "|" + "|".join(["---", *(":---:" for _ in header[1:])]) + "|"]
    for label, printed in layout.rows:
        texts = []
        for cell in printed:
            text = MISSING_CELL if cell is None else f"{cell.mean} ± {cell.std}"
            texts.append(f"**{text}**" if cell is not None and cell.bold else text)
        lines.append("| " + " | ".join([label, *texts]) + " |")
    lines += ["", " ".join(_notes(layout, score_rule, ddof))]
    return "\n".join(lines) + "\n"


_LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
                  "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
                  "±": r"$\pm$", "–": "--"}


def latex_escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped, for names and notes (never for math)."""
    return "".join(_LATEX_SPECIAL.get(char, char) for char in text)


def render_latex(cells: pd.DataFrame, spec: TableSpec, score_rule: str = SCORE_RULE, *, digits: int = 1,
                 ddof: int = 1, labels: Mapping[str, str] | None = None) -> str:
    """The table as a LaTeX ``table`` with a booktabs ``tabular`` (needs ``\\usepackage{booktabs}``).

    Two header rows: the families over ``\\cmidrule``-d pairs of settings. The best mean of each column is set
    with ``\\boldmath`` (bold math, so the digits and the minus sign are bold together). The notes follow the
    tabular in ``\\footnotesize``.
    """
    layout = _layout(cells, spec, digits, labels)
    n_settings = len(spec.settings)
    columns = _column_labels(layout)
    lines = [f"% {spec.title}, generated by catal-bench (benchmark.analysis.tables); do not edit by hand.",
             r"\begin{table}[t]", r"\centering",
             rf"\caption{{{latex_escape(spec.title)}. {latex_escape(spec.caption)}}}",
             rf"\label{{tab:{spec.name}}}",
             r"\begin{tabular}{l" + "c" * len(columns) + "}", r"\toprule"]
    family_cells = [rf"\multicolumn{{{n_settings}}}{{c}}{{{latex_escape(family_short_name(f))}}}"
                    for f in layout.families]
    lines.append(" & ".join(["", *family_cells]) + r" \\")
    rules = [rf"\cmidrule(lr){{{2 + i * n_settings}-{1 + (i + 1) * n_settings}}}"
             for i in range(len(layout.families))]
    lines.append(" ".join(rules))
    lines.append(" & ".join(["Method", *(latex_escape(setting) for _, setting in columns)]) + r" \\")
    lines.append(r"\midrule")
    for label, printed in layout.rows:
        texts = []
        for cell in printed:
            if cell is None:
                texts.append("--")
                continue
            if cell.std == NOT_AVAILABLE:
                math_text = f"${cell.mean} \\pm{{}}$ {NOT_AVAILABLE}"
            else:
                math_text = f"${cell.mean} \\pm {cell.std}$"
            texts.append(f"{{\\boldmath {math_text}}}" if cell.bold else math_text)
        lines.append(" & ".join([latex_escape(label), *texts]) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\par\smallskip",
              r"{\footnotesize " + " ".join(map(latex_escape, _notes(layout, score_rule, ddof))) + "}",
              r"\end{table}"]
    return "\n".join(lines) + "\n"


CSV_COLUMNS = ("table", "method", "label", "family", "short_name", "setting", "n_seeds", "mean", "std", "cell")


def render_csv(cells: pd.DataFrame, spec: TableSpec, *, digits: int = 1,
               labels: Mapping[str, str] | None = None) -> str:
    """The table as tidy CSV, one row per cell in table order (`CSV_COLUMNS`).

    ``mean`` and ``std`` are written with 6 decimals (enough to recompute the printed cell, short enough to be
    stable); ``setting`` is lower case as in our data; ``cell`` is the printed text (bold is not marked); a
    missing std is empty, and a cell without runs has ``n_seeds`` 0 and empty statistics.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    order = {method: i for i, method in enumerate(spec.rows)}
    families = sort_families(cells["family"])
    ranked = cells.assign(__m=cells["method"].map(order), __f=cells["family"].map(families.index),
                          __s=cells["setting"].map(list(spec.settings).index))
    for row in ranked.sort_values(["__m", "__f", "__s"], kind="mergesort").itertuples(index=False):
        if row.n_seeds == 0:
            mean = std = ""
            cell = MISSING_CELL
        else:
            mean = f"{row.mean:.6f}"
            std = "" if math.isnan(row.std) else f"{row.std:.6f}"
            cell = f"{_fmt(row.mean, digits)} ± {_fmt(row.std, digits) if std else NOT_AVAILABLE}"
        writer.writerow([spec.name, row.method, method_label(row.method, labels), row.family,
                         family_short_name(row.family), row.setting, row.n_seeds,
                         mean, std, cell])
    return buffer.getvalue()


@dataclass(frozen=True)
class RenderedTable:
    """One table in its three formats."""

    name: str
    markdown: str
    latex: str
    csv: str


def build_table(scores: pd.DataFrame, spec: TableSpec | str, score_rule: str = SCORE_RULE, *, digits: int = 1,
                ddof: int = 1, labels: Mapping[str, str] | None = None) -> RenderedTable:
    """Table ``spec`` (a `TableSpec`, or ``"table1"`` / ``"table2"``) from run scores, in every format."""
    if isinstance(spec, str):
        if spec not in TABLES:
            raise ConfigError("table", "unknown table", got=spec, allowed=sorted(TABLES))
        spec = TABLES[spec]
    cells = table_cells(scores, spec, ddof=ddof)
    return RenderedTable(
        name=spec.name,
        markdown=render_markdown(cells, spec, score_rule, digits=digits, ddof=ddof, labels=labels),
        latex=render_latex(cells, spec, score_rule, digits=digits, ddof=ddof, labels=labels),
        csv=render_csv(cells, spec, digits=digits, labels=labels),
    )


def write_table(table: RenderedTable, directory: str | os.PathLike[str]) -> list[Path]:
    """Write ``<name>.md``, ``.tex`` and ``.csv`` into ``directory`` atomically; return the paths."""
    paths = []
    for suffix, text in ((".md", table.markdown), (".tex", table.latex), (".csv", table.csv)):
        path = Path(directory) / f"{table.name}{suffix}"
        atomic_write_text(path, text)
        paths.append(path)
    return paths
