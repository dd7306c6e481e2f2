"""A stage process's end, with and without the quick exit (`benchmark.common.quick_exit`).

Each benchmark starts a fresh interpreter that imports what the analysis stages import (pandas, matplotlib,
scipy.stats and sklearn, torch through the run modules) and ends; the quick variant registers the quick exit first,
as `benchmark.cli.main` and the pool workers do. Both processes do the same work up to the exit, so the ratio of
their times is what the cycle collector's last pass over those libraries' objects costs each stage process.
``make bench`` writes the figures to .benchmarks/bench.json; compare the two means of one run.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from repo_paths import REPO

IMPORTS = ("import benchmark.analysis.report, benchmark.analysis.figures.fig5, benchmark.analysis.disentanglement, "
           "benchmark.pipeline.runs")
QUICK = "from benchmark.common.quick_exit import skip_final_collection; skip_final_collection(); "


def _start_and_end(code: str) -> None:
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, capture_output=True)


@pytest.mark.parametrize("variant", ["plain", "quick"])
def test_bench_a_stage_process_start_and_end(benchmark, variant):
    code = (QUICK if variant == "quick" else "") + IMPORTS
    _start_and_end(code)  # the page cache warm, as a pipeline's second stage finds it
    benchmark.pedantic(_start_and_end, args=(code,), rounds=7, iterations=1)
