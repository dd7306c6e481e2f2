"""The whole run of each method at mini sizes, with and without the step's speed-ups, in one benchmark run.

Each case is one process of `mini_run.py` (the allocator's settings are per process): ``before`` keeps the C
allocator's own settings and steps Adam tensor by tensor, ``after`` is the suite as it is. The two of a
method run back to back, so their ratio is taken on the same machine state. ``extra_info`` carries the
script's seconds and updates per second by phase, and the weights' digest, which must be equal.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from benchmark.learning.registry import METHODS

SCRIPT = Path(__file__).with_name("mini_run.py")


@pytest.mark.parametrize("variant", ["before", "after"])
@pytest.mark.parametrize("method", list(METHODS))
def test_mini_run(benchmark, method: str, variant: str) -> None:
    argv = [sys.executable, str(SCRIPT), method, *(["--before"] if variant == "before" else [])]
    result: dict = {}

    def run() -> None:
        done = subprocess.run(argv, capture_output=True, text=True, check=True)
        result.update(json.loads(done.stdout.strip().splitlines()[-1]))

    benchmark.group = f"mini-run-{method}"
    benchmark.pedantic(run, rounds=1, iterations=1)
    benchmark.extra_info.update(result)
