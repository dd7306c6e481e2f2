"""Every run's disentanglement scores, one run per unit of an executor.

Scoring is the analysis layer's (`benchmark.analysis.disentanglement`); this module only spreads it over
processes. At the paper's shapes a run's codes hold about 12k rows of 20 dimensions, and its DCI fits 100
boosted trees per factor twice (the codes and a random code of their size): about 18 s of one core per run, so
the 275 runs of a grid took more than half an hour in one process. The runs are independent, so each unit
reads one run's ``codes.npz`` in its worker (no codes cross a pipe) and returns its one-row table; the rows
are put in report order afterwards, so the file's bytes do not depend on the executor or on which unit
finished first.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import pandas as pd

from benchmark.analysis.disentanglement import DisentanglementConfig, disentanglement_scores
from benchmark.analysis.run_codes import load_codes
from benchmark.analysis.tables import sort_frame
from benchmark.common.executors import Executor, LocalExecutor
from benchmark.common.progress import progress

RunKey = tuple[str, str, int]
"""(method, family, seed)."""


@dataclass(frozen=True)
class CodeScoreUnit:
    """One run to score: its key, its ``codes.npz`` and the scores' settings."""

    key: RunKey
    path: str
    config: DisentanglementConfig


def score_unit(unit: CodeScoreUnit) -> pd.DataFrame:
    """The one-row `disentanglement_scores` table of ``unit``'s run (its codes checked by `load_codes`)."""
    return disentanglement_scores(load_codes({unit.key: unit.path}), unit.config)


def score_runs(paths_by_run: Mapping[RunKey, str | os.PathLike[str]], config: DisentanglementConfig,
               executor: Executor | None = None) -> pd.DataFrame:
    """`disentanglement_scores` of every run in ``paths_by_run``, computed by ``executor``'s workers (default:
    in this process), with a progress bar on a terminal; rows in report order (family, method, seed)."""
    units = [CodeScoreUnit(key, str(path), config) for key, path in paths_by_run.items()]
    frames = [frame for _, frame in progress((executor or LocalExecutor(1)).imap_unordered(score_unit, units),
                                             desc="disentanglement", unit="run", total=len(units))]
    if not frames:
        return disentanglement_scores([], config)
    return sort_frame(pd.concat(frames, ignore_index=True), extra=("seed",))


__all__ = ["CodeScoreUnit", "score_runs", "score_unit"]
