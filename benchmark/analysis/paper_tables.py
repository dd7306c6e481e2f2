"""The paper's own Tables 1–2, as printed (``benchmark/analysis/paper_data/published_tables.csv``), keyed like
the tables rebuilt from our runs (`benchmark.analysis.tables`) so that the two can be set side by side."""

from __future__ import annotations

import io
from importlib import resources

import pandas as pd

from benchmark.analysis.tables import METHOD_LABELS, PAPER_FAMILIES, TABLES
from benchmark.common.errors import DataIntegrityError
from benchmark.tasks.manifest import TEST_SETS

PUBLISHED_COLUMNS = ("table", "method", "label", "family", "setting", "mean", "std")


def published_tables() -> pd.DataFrame:
    """The paper's Tables 1–2 (``benchmark/analysis/paper_data/published_tables.csv``) as a tidy frame.

    Keyed like our data so that the two can be joined: ``table`` (``table1``/``table2``), ``method`` (registry
    id, through `METHOD_LABELS`), ``family`` (the paper's short name, ``hopper``; map ours with
    `family_short_name`), ``setting`` (lower case: ``id``/``ood``); then ``label`` (the paper's method name),
    ``mean`` and ``std`` as printed. CATAL appears in both tables, as in the paper.

    Raises:
        DataIntegrityError: the shipped file has unexpected columns, an unknown method or a duplicate key.
    """
    source = "benchmark/analysis/paper_data/published_tables.csv"
    text = resources.files("benchmark.analysis.paper_data").joinpath("published_tables.csv").read_text(encoding="utf-8")
    raw = pd.read_csv(io.StringIO(text))
    expected = ["table", "method", "env", "setting", "mean", "std"]
    if list(raw.columns) != expected:
        raise DataIntegrityError(f"{source}: columns must be {','.join(expected)}, got {','.join(raw.columns)}")
    ids = {label: method for method, label in METHOD_LABELS.items()}
    unknown = sorted(set(raw["method"]) - set(ids))
    if unknown:
        raise DataIntegrityError(f"{source}: unknown method '{unknown[0]}'; known: {', '.join(ids)}")
    frame = pd.DataFrame({
        "table": raw["table"].astype(str),
        "method": raw["method"].map(ids),
        "label": raw["method"].astype(str),
        "family": raw["env"].astype(str),
        "setting": raw["setting"].astype(str).str.lower(),
        "mean": raw["mean"].astype(float),
        "std": raw["std"].astype(float),
    })
    for column, allowed in (("table", tuple(TABLES)), ("family", PAPER_FAMILIES), ("setting", ("id", "ood"))):
        odd = sorted(set(frame[column]) - set(allowed))
        if odd:
            raise DataIntegrityError(f"{source}: unexpected {column} '{odd[0]}'; allowed: {', '.join(allowed)}")
    if frame.duplicated(["table", "method", "family", "setting"]).any():
        raise DataIntegrityError(f"{source}: a (table, method, env, setting) appears twice")
    table_rank = {name: i for i, name in enumerate(TABLES)}
    method_rank = {name: {m: i for i, m in enumerate(spec.methods)} for name, spec in TABLES.items()}
    frame = frame.assign(
        __t=frame["table"].map(table_rank),
        __m=[method_rank[t][m] for t, m in zip(frame["table"], frame["method"])],
        __f=frame["family"].map(list(PAPER_FAMILIES).index),
        __s=frame["setting"].map(list(TEST_SETS).index),
    )
    ordered = frame.sort_values(["__t", "__m", "__f", "__s"], kind="mergesort")
    return ordered.loc[:, list(PUBLISHED_COLUMNS)].reset_index(drop=True)
