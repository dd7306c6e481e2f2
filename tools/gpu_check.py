"""``make gpu-check``: every CUDA path of the suite in one go, in under 10 minutes, its figures in one file.

1. every test marked ``cuda`` (training, stacked seeds and evaluation of every method; both collectors);
2. the stacked-seed and collector benchmarks on the device (``--bench-device``);
3. one paper-shapes cell: the test suite's reduced paper-shapes grid (walker, one method of each kind, two seeds,
   20 tasks per set, 200 trajectories per task, 16 x 64 meta-batches, 2 x 256 networks) collected and trained
   with ``device: cuda``, each command timed.

The figures go to ``results/gpu-check/gpu-check.json``. Without a GPU the script still runs: the CUDA tests and
benchmarks are skipped (and say so in the file) and the cell runs on the CPU, so the script itself stays tested on
the machines that have none. docs/performance.md, "On a GPU".
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import torch
import yaml

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "results" / "gpu-check"
PROFILE = "gpu-check"
"""The cell's profile: ``paper-shapes`` reduced as tests/test_paper_shapes.py reduces it, under its own name so
that its files (results/gpu-check/) never mix with ``make paper-shapes``'s."""
FAMILY = "walker-params"
METHODS = ["pearl", "corro", "catal", "task-blind", "oracle"]


def _run(command: list[str], env: dict[str, str] | None = None) -> dict[str, object]:
    """Run ``command`` in the repository, timed; its output is passed through."""
    start = time.perf_counter()
    result = subprocess.run(command, cwd=REPO, env=env, check=False)
    return {"command": " ".join(command), "seconds": round(time.perf_counter() - start, 2),
            "returncode": result.returncode}


def cuda_tests() -> dict[str, object]:
    report = OUT / "cuda-tests.xml"
    record = _run([sys.executable, "-m", "pytest", "-q", "-m", "cuda", "-p", "no:xdist", f"--junitxml={report}",
                   "tests"])
    suite = ET.parse(report).getroot().find("testsuite")
    counts = {k: int(suite.get(k, 0)) for k in ("tests", "failures", "errors", "skipped")}
    return {**record, **counts}


def benchmarks(device: str) -> dict[str, object]:
    report = OUT / "benchmarks.json"
    record = _run([sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "--benchmark-only",
                   f"--benchmark-json={report}", f"--bench-device={device}",
                   "tests/perf/test_bench_brac_envs.py::test_stacked_seeds_update", "tests/perf/test_bench_sac.py"])
    cases = json.loads(report.read_text())["benchmarks"] if report.exists() else []
    return {**record, "cases": [{"name": c["name"], "median_s": c["stats"]["median"], **c["extra_info"]}
                                for c in cases]}


def paper_shapes_cell(device: str) -> dict[str, object]:
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    profile = raw["profiles"]["paper-shapes"]
    profile["seeds"] = 2
    profile["collect"].update(sac_steps=8100, warmup_steps=8000, device=device)
    profile["metatrain"]["device"] = device
    raw.update(profile=PROFILE, families=[FAMILY], methods=METHODS)
    raw["profiles"][PROFILE] = profile
    params = OUT / "params.yaml"
    params.write_text(yaml.safe_dump(raw, sort_keys=False))
    common = ["--params", str(params), "--profile", PROFILE, "--family", FAMILY]
    steps = [_run([sys.executable, "-m", "benchmark", "build-tasks", *common]),
             _run([sys.executable, "-m", "benchmark", "collect", *common]),
             _run([sys.executable, "-m", "benchmark", "run-cell", *common])]
    return {"device": device, "family": FAMILY, "methods": METHODS, "seeds": 2, "steps": steps}


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    gpu = torch.cuda.is_available()
    device = "cuda" if gpu else "cpu"
    start = time.perf_counter()
    figures: dict[str, object] = {
        "device": torch.cuda.get_device_name(0) if gpu else "no CUDA device: CUDA tests and benchmarks skipped",
        "torch": torch.__version__, "cpu_count": os.cpu_count(),
        "cuda_tests": cuda_tests(), "benchmarks": benchmarks("cuda"), "paper_shapes_cell": paper_shapes_cell(device)}
    figures["seconds"] = round(time.perf_counter() - start, 1)
    path = OUT / "gpu-check.json"
    path.write_text(json.dumps(figures, indent=1) + "\n")
    print(path)
    failed = [k for k in ("cuda_tests", "benchmarks") if figures[k]["returncode"] not in (0, 5)]  # 5: none ran
    failed += [s["command"] for s in figures["paper_shapes_cell"]["steps"] if s["returncode"] != 0]
    if failed:
        print(f"gpu-check: failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
