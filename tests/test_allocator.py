"""The allocator settings of the suite's processes (benchmark.common.allocator)."""

from __future__ import annotations

import os
import subprocess
import sys

from repo_paths import REPO


def test_the_allocator_settings_reach_every_process_of_the_suite():
    """The CLI and every executor worker tune the allocator; the settings change no number (module docstring of
    `benchmark.common.allocator`), and CATAL_BENCH_MALLOC=default keeps the C library's own."""
    code = ("import os\nfrom benchmark.common import allocator, executors\n"
            "executors._limit_threads(1)\nprint(allocator._tuned)\n")
    tuned = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    default = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True,
                             env={**os.environ, "CATAL_BENCH_MALLOC": "default"})
    assert (tuned.stdout.strip(), default.stdout.strip()) == ("True", "False")


def test_the_speed_ups_change_no_number():
    """A short run of a method with the allocator settings and foreach Adam, and one without either: the same
    weights, bit for bit (the benchmark's ``before`` and ``after``, tests/perf/mini_run.py)."""
    import json

    script = REPO / "tests" / "perf" / "mini_run.py"
    digests = []
    for variant in ([], ["--before"]):
        done = subprocess.run([sys.executable, str(script), "csro", "--scale", "0.01", *variant], capture_output=True,
                              text=True, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        digests.append(json.loads(done.stdout.strip().splitlines()[-1])["weights_sha256"])
    assert digests[0] == digests[1]
