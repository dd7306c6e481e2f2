"""The aggregate stage: every run's files of a profile gathered into two tidy tables.

- ``scores.csv``: one row per (method, family, setting, seed, task, episode) of the final evaluation, with
  the library versions the runs recorded (`benchmark.analysis.tables.SCORE_RULE` turns it into scores);
- ``curves.csv``: one row per (method, family, seed, evaluation step, set, task, episode) of the learning
  curves.

Rows are sorted in the grid's order (methods and families as params.yaml lists them), so the files are
byte-identical for identical runs.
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

SCORE_COLUMNS = ("method", "family", "setting", "seed", "task_id", "episode", "return", "length",
                 *(f"{name}_version" for name in TRACKED_LIBRARIES))
CURVE_COLUMNS = ("method", "family", "seed", "step", "setting", "task_id", "episode", "return", "length")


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
                versions = json.loads(_read_text(run / SCORE_NAME))["versions"]
                problems = damaged_files(run)
                if problems:  # a truncated returns.csv must not silently shrink the table
                    raise DataIntegrityError(f"{run}: {'; '.join(problems)}; rerun its cell (python -m benchmark "
                                             f"run-cell --family {family} --method {method}) to re-evaluate it")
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


def write_aggregates(runs_root: str | os.PathLike[str], out_dir: str | os.PathLike[str], families: Sequence[str],
                     methods: Sequence[str], seeds: int) -> tuple[Path, Path, Path]:
    scores, curves = gather(runs_root, families, methods, seeds)
    out = Path(out_dir)
    atomic_write_text(out / "scores.csv", frame_text(scores))
    atomic_write_text(out / "curves.csv", frame_text(curves))
    atomic_write_text(out / "metrics.json", json.dumps(score_metrics(scores), indent=1, sort_keys=True) + "\n")
    return out / "scores.csv", out / "curves.csv", out / "metrics.json"
