"""pytest-benchmark cases for the task encoders: HSIC and one representation step per method, on one thread.

Run with ``.venv/bin/python -m pytest tests/perf/test_bench_encoders.py --benchmark-only`` (the project's
addopts skip benchmarks otherwise). Sizes are the protocol's: HSIC on n = 256 (the cap) and 512, d = 8
(CATAL's latent) and 16; a meta-batch of 16 tasks x 64 transitions (the protocol's context size, docs/protocol.md) with
HalfCheetah's sizes (17-d obs, 6-d actions) and every method's registered defaults.
"""

from __future__ import annotations

import pytest
import torch

from benchmark.learning.registry import METHODS, build_encoder
from benchmark.learning.task_encoder import TransitionBatch
from catal.hsic import independence_loss

OBS_DIM, ACTION_DIM, N_TASKS, N_TRANSITIONS = 17, 6, 16, 64


@pytest.fixture
def record_peak(matmul_peak: float, benchmark: object) -> None:
    """Attach the single-thread matmul peak of this session (tests/perf/conftest.py) to the case's extra_info."""
    benchmark.extra_info["matmul_peak"] = matmul_peak  # type: ignore[attr-defined]


@pytest.mark.parametrize("d", [8, 16])
@pytest.mark.parametrize("n", [256, 512])
def test_hsic_forward(benchmark: object, record_peak: None, n: int, d: int) -> None:
    samples = torch.randn(n, d, generator=torch.Generator().manual_seed(0))
    benchmark.group = "hsic-forward"  # type: ignore[attr-defined]
    result = benchmark(independence_loss, samples, n)  # type: ignore[operator]
    assert torch.isfinite(result)


@pytest.mark.parametrize("d", [8, 16])
@pytest.mark.parametrize("n", [256, 512])
def test_hsic_forward_backward(benchmark: object, record_peak: None, n: int, d: int) -> None:
    samples = torch.randn(n, d, generator=torch.Generator().manual_seed(0)).requires_grad_()

    def step() -> None:
        samples.grad = None
        independence_loss(samples, n).backward()

    benchmark.group = "hsic-forward-backward"  # type: ignore[attr-defined]
    benchmark(step)  # type: ignore[operator]
    assert samples.grad is not None and torch.isfinite(samples.grad).all()


@pytest.mark.parametrize("name", list(METHODS))
def test_representation_step_forward_backward(benchmark: object, record_peak: None, name: str) -> None:
    """Every objective of the method's encoder stage (or PEARL's KL), forward and backward, no optimiser step."""
    torch.manual_seed(0)
    encoder = build_encoder(name, OBS_DIM, ACTION_DIM)
    g = torch.Generator().manual_seed(0)
    shape = (N_TASKS, N_TRANSITIONS)
    batch = TransitionBatch(torch.randn(*shape, OBS_DIM, generator=g), torch.randn(*shape, ACTION_DIM, generator=g),
                            torch.randn(*shape, 1, generator=g), torch.randn(*shape, OBS_DIM, generator=g),
                            torch.randint(0, 20, (N_TASKS,), generator=g))
    objectives = [o for o in encoder.objectives() if o.phase.value != "generator"]

    def step() -> None:
        encoder.zero_grad(set_to_none=True)
        for objective in objectives:
            objective.total(objective.loss(batch)).backward()

    benchmark.group = "encoder-forward-backward"  # type: ignore[attr-defined]
    benchmark(step)  # type: ignore[operator]
