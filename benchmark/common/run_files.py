"""The files of one run (one method, family and seed): the contract between the training that writes them and
the analysis that reads them (docs/architecture.md, "File contracts")."""

from __future__ import annotations

import os
from pathlib import Path

CHECKPOINT_NAME = "checkpoint.pt"
"""Networks, optimisers and random states at the last checkpoint (`benchmark.learning.training`)."""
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
