"""Shared fixtures of the pytest-benchmark suite.

Speeds on this machine class drift by 10-20 % from run to run (docs/performance.md), so a benchmark that claims a
fraction of the machine's peak measures that peak in the same session: `matmul_peak`.
"""

from __future__ import annotations

import time

import pytest
import torch


def measure_matmul_peak(size: int = 1024, repeats: int = 20) -> float:
    """Single-thread float32 matmul speed in FLOP/s: the best of ``repeats`` ``size x size`` products.

    One product is ``2 size^3`` FLOP. The best (not the mean) estimates what the core can do when nothing
    else disturbs it; the thread count is restored afterwards.
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        generator = torch.Generator().manual_seed(0)
        a = torch.randn(size, size, generator=generator)
        b = torch.randn(size, size, generator=generator)
        out = torch.empty(size, size)
        for _ in range(3):  # warm up MKL and the page cache of `out`
            torch.mm(a, b, out=out)
        best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            torch.mm(a, b, out=out)
            best = min(best, time.perf_counter() - start)
    finally:
        torch.set_num_threads(previous)
    return 2.0 * size**3 / best


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--bench-device", default="cpu",
                     help="where the stacked-seed and collector benchmarks run: cpu (default) or cuda (make gpu-check)")


@pytest.fixture(scope="session")
def bench_device(request: pytest.FixtureRequest) -> str:
    """``--bench-device``: the device of the stacked-seed and collector cases; cuda is skipped without a GPU."""
    device = request.config.getoption("--bench-device")
    if device.startswith("cuda") and not torch.cuda.is_available():
        pytest.skip("--bench-device cuda: no CUDA device here")
    return device


@pytest.fixture(scope="session")
def matmul_peak() -> float:
    """The machine's single-thread float32 matmul peak in FLOP/s, measured once per session."""
    return measure_matmul_peak()


@pytest.fixture(scope="session")
def matmul_peak_meter():
    """`measure_matmul_peak` itself, for a case that re-measures the peak right after its own run."""
    return measure_matmul_peak
