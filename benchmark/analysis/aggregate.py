"""The aggregate stage: every run's files of a profile gathered into two tidy tables.

- ``scores.csv``: one row per (method, family, setting, seed, task, episode) of the final evaluation, with
  the library versions the runs recorded (`benchmark.analysis.tables.SCORE_RULE` turns it into scores);
- ``curves.csv``: one row per (method, family, seed, evaluation step, set, task, episode) of the learning
  curves;
- ``learning_curves/<family>.<set>.csv``: the curves for ``dvc plots show`` (dvc.yaml, ``plots:``), one file per
  family and test set, a column per method (`curve_means`).

Rows are sorted in the grid's order (methods and families as params.yaml lists them), so the files are
byte-identical for identical runs. A run is gathered only if its files match the checksums in its
``score.json`` (`benchmark.common.run_files.damaged_files`); a damaged one is refused, naming the file.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from benchmark.common.errors import DataIntegrityError
from benchmark.common.io import atomic_write_text, csv_text
from benchmark.common.provenance import TRACKED_LIBRARIES
from benchmark.common.run_files import CURVE_NAME, RETURNS_NAME, SCORE_NAME, damaged_files, run_directory
from benchmark.common.table_records import write_recorded_table
from benchmark.tasks.manifest import TEST_SETS

SCORE_COLUMNS = ("method", "family", "setting", "seed", "task_id", "episode", "return", "length",
                 *(f"{name}_version" for name in TRACKED_LIBRARIES))
CURVE_COLUMNS = ("method", "family", "seed", "step", "setting", "task_id", "episode", "return", "length")
LEARNING_CURVES = "learning_curves"
"""The folder of `curve_means`' files, below the profile's results."""


def _read(path: Path) -> pd.DataFrame:
    return pd.read_csv(io.StringIO(_read_text(path)), keep_default_na=False)


def gather(runs_root: str | os.PathLike[str], families: Sequence[str], methods: Sequence[str], seeds: int
           ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(scores, curves) of every run of the grid."""
    score_parts, curve_parts = [], []
    for method in methods:
        for family in families:
            for seed in range(seeds):
                run = run_directory(runs_root, family, method, seed)
                problems = damaged_files(run)
                if problems:  # a truncated returns.csv must not silently shrink the table
                    raise DataIntegrityError(f"{run}: {'; '.join(problems)}; rerun its cell (python -m benchmark "
                                             f"run-cell --family {family} --method {method}) to redo it")
                versions = json.loads(_read_text(run / SCORE_NAME))["versions"]
                returns = _read(run / RETURNS_NAME).rename(columns={"set": "setting"})
                returns.insert(0, "seed", seed)
                returns.insert(0, "family", family)
                returns.insert(0, "method", method)
                for name in TRACKED_LIBRARIES:
                    returns[f"{name}_version"] = versions[name]
                score_parts.append(returns[list(SCORE_COLUMNS)])
                curve = _read(run / CURVE_NAME).rename(columns={"set": "setting"})
                curve.insert(0, "seed", seed)
                curve.insert(0, "family", family)
                curve.insert(0, "method", method)
                curve_parts.append(curve[list(CURVE_COLUMNS)])
    return pd.concat(score_parts, ignore_index=True), pd.concat(curve_parts, ignore_index=True)


def _read_text(path: Path) -> str:
    if not path.exists():
        raise DataIntegrityError(f"{path}: missing; the run has not been evaluated (run its grid cell)")
    return path.read_text(encoding="utf-8")


def frame_text(frame: pd.DataFrame) -> str:
    return csv_text(list(frame.columns), frame.itertuples(index=False, name=None))


def score_metrics(scores: pd.DataFrame) -> dict[str, dict[str, dict[str, float]]]:
    """``metrics.json`` (for ``dvc metrics show / diff``): method -> family -> setting -> the mean over seeds of
    the runs' scores (a run's score: its mean return over the setting's tasks and episodes)."""
    runs = scores.groupby(["method", "family", "setting", "seed"], sort=True)["return"].mean()
    means = runs.groupby(level=["method", "family", "setting"]).mean()
    metrics: dict[str, dict[str, dict[str, float]]] = {}
    for (method, family, setting), value in means.items():
        metrics.setdefault(method, {}).setdefault(family, {})[setting] = round(float(value), 4)
    return metrics


def curve_means(curves: pd.DataFrame, methods: Sequence[str]) -> dict[tuple[str, str], pd.DataFrame]:
    """Per (family, setting): a frame with ``step`` and one column per method of ``methods`` (in that order),
    the mean over seeds of the run's score at that step (its mean over tasks of the mean over episodes)."""
    keys = ["method", "family", "setting", "seed", "step", "task_id"]
    per_task = curves.groupby(keys, sort=True)["return"].mean()
    per_run = per_task.groupby(level=["method", "family", "setting", "seed", "step"], sort=True).mean()
    means = per_run.groupby(level=["method", "family", "setting", "step"], sort=True).mean()
    order = {name: index for index, name in enumerate(TEST_SETS)}
    families = list(dict.fromkeys(curves["family"]))  # the grid's order (`gather`)
    settings = sorted(set(curves["setting"]), key=lambda name: (order.get(name, len(order)), name))
    groups = dict(list(means.groupby(level=["family", "setting"], sort=False)))
    frames = {}
    for key in [(family, setting) for family in families for setting in settings if (family, setting) in groups]:
        wide = groups[key].droplevel(["family", "setting"]).unstack("method")
        frames[key] = wide.reindex(columns=list(methods)).sort_index().rename_axis(columns=None).reset_index()
    return frames


def write_aggregates(runs_root: str | os.PathLike[str], out_dir: str | os.PathLike[str], families: Sequence[str],
                     methods: Sequence[str], seeds: int) -> tuple[Path, ...]:
    """Write ``scores.csv`` (with its record, `benchmark.common.table_records`), ``curves.csv``, ``metrics.json``
    and the `LEARNING_CURVES` folder (earlier files of a family or setting no longer in the grid are removed);
    returns their paths."""
    scores, curves = gather(runs_root, families, methods, seeds)
    out = Path(out_dir)
    write_recorded_table(out / "scores.csv", frame_text(scores))
    atomic_write_text(out / "curves.csv", frame_text(curves))
    atomic_write_text(out / "metrics.json", json.dumps(score_metrics(scores), indent=1, sort_keys=True) + "\n")
    folder = out / LEARNING_CURVES
    written = set()
    for (family, setting), frame in curve_means(curves, methods).items():
        path = folder / f"{family}.{setting}.csv"
        rows = [["" if pd.isna(v) else v for v in row] for row in frame.itertuples(index=False, name=None)]
        atomic_write_text(path, csv_text(list(frame.columns), rows))
        written.add(path.name)
    for stale in folder.glob("*.csv"):
        if stale.name not in written:
            stale.unlink()
    return out / "scores.csv", out / "curves.csv", out / "metrics.json", folder
