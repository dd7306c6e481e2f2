from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
import torch
from repo_paths import REPO

from benchmark.pipeline.config import Params, load_params


def _expected_seconds(item: pytest.Item) -> float:
    mark = item.get_closest_marker("slow")
    return float(mark.kwargs.get("seconds", 0)) if mark is not None else 0.0


def _balanced_order(slow: list[pytest.Item], lanes: int) -> list[pytest.Item]:
    """``slow`` in the order that gives each of ``lanes`` workers about the same seconds when they are handed out
    one by one in turn: longest first, each to the lane with the fewest seconds so far, then the lanes
    interleaved."""
    queues: list[list[pytest.Item]] = [[] for _ in range(lanes)]
    loads = [0.0] * lanes
    for item in sorted(slow, key=lambda i: -_expected_seconds(i)):
        lane = loads.index(min(loads))
        queues[lane].append(item)
        loads[lane] += _expected_seconds(item)
    order = []
    for turn in range(max(map(len, queues), default=0)):
        order += [queue[turn] for queue in queues if turn < len(queue)]
    return order


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests marked ``slow(seconds=N)`` first, spread evenly over pytest-xdist's workers. xdist hands its
    first items out one by one to the workers in turn, so the end-to-end runs (minutes each) start at once, one
    chain per core, instead of last, or two long ones on one core while the other has run dry; every other test
    keeps pytest's order, which groups the tests that share a module's fixtures. The order is the same in every
    worker, as xdist needs (it runs this hook in each)."""
    lanes = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    slow = [item for item in items if _expected_seconds(item) > 0]
    rest = [item for item in items if _expected_seconds(item) == 0]
    items[:] = _balanced_order(slow, lanes) + rest


@pytest.fixture(scope="session")
def params() -> Params:
    """The project's own params.yaml, parsed."""
    return load_params(REPO / "params.yaml")


@pytest.fixture(autouse=True, scope="session")
def one_torch_thread() -> Iterator[None]:
    """One torch thread per test process, as the pipeline runs (Makefile: OMP_NUM_THREADS=1). pytest-xdist
    already runs one process per core; with more threads, tiny ops such as CATAL's median search pay OpenMP
    start-up on every call and the encoder tests run several times slower."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)

