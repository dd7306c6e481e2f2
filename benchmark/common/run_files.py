"""The files of one run (one method, family and seed): the contract between the training that writes them and
the analysis that reads them (docs/architecture.md, "File contracts")."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

CHECKPOINT_NAME = "checkpoint.pt"
"""Networks, optimisers and random states at the last checkpoint (`benchmark.learning.training`)."""
PREVIOUS_CHECKPOINT_NAME = "checkpoint.previous.pt"
"""The checkpoint before the last, kept so that a damaged last checkpoint costs one interval, not the run."""
LOSSES_NAME = "losses.csv"
"""Every ``log_every``-th iteration's named losses."""
CURVE_NAME = "curve.csv"
"""The learning curve: mean return per test set at every evaluation."""
RUN_NAME = "run.json"
"""The run's identity (method, config, sizes, tasks, seed, code digest)."""
RETURNS_NAME = "returns.csv"
"""The final evaluation: one row per test or probe task and episode."""
CODES_NAME = "codes.npz"
"""Task codes of the final evaluation's contexts (the disentanglement scores and Figs. 2, 6 read them)."""
SCORE_NAME = "score.json"
"""The run's score and the library versions it ran with; written last, so it marks a finished run."""


def run_directory(root: str | os.PathLike[str], family: str, method: str, seed_index: int) -> Path:
    """``<root>/<family>/<method>/seed<k>``."""
    return Path(root) / family / method / f"seed{seed_index}"


VERIFIED_FILES = (LOSSES_NAME, CURVE_NAME, RETURNS_NAME, CODES_NAME)
"""The files whose sha256 `SCORE_NAME` records, so that a damaged finished run is never taken as done."""


def file_checksums(run_dir: str | os.PathLike[str]) -> dict[str, str]:
    """sha256 of each of `VERIFIED_FILES` in ``run_dir`` (for `SCORE_NAME`'s ``files``)."""
    return {name: hashlib.sha256((Path(run_dir) / name).read_bytes()).hexdigest() for name in VERIFIED_FILES}


def damaged_files(run_dir: str | os.PathLike[str]) -> list[str]:
    """What is wrong with a finished run's files, one phrase each (empty: intact). A run whose `SCORE_NAME`
    is missing is unfinished, not damaged, and yields ``[]``; check for it first."""
    run = Path(run_dir)
    try:
        recorded = json.loads((run / SCORE_NAME).read_text(encoding="utf-8"))["files"]
    except FileNotFoundError:
        return []
    except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError):
        return [f"{SCORE_NAME} is unreadable or records no checksums"]
    problems = []
    for name in VERIFIED_FILES:
        path = run / name
        if not path.exists():
            problems.append(f"{name} is missing")
        elif hashlib.sha256(path.read_bytes()).hexdigest() != recorded.get(name):
            problems.append(f"{name} does not match the checksum in {SCORE_NAME}")
    return problems
