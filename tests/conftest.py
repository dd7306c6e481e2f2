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


def _balanced_lanes(slow: list[pytest.Item], lanes: int) -> list[list[pytest.Item]]:
    """``slow`` split into ``lanes`` queues of about the same seconds: longest first, each to the lane with the
    fewest seconds so far."""
    queues: list[list[pytest.Item]] = [[] for _ in range(lanes)]
    loads = [0.0] * lanes
    for item in sorted(slow, key=lambda i: -_expected_seconds(i)):
        lane = loads.index(min(loads))
        queues[lane].append(item)
        loads[lane] += _expected_seconds(item)
    return queues


def _first_hand_out(items: int, lanes: int) -> list[int]:
    """How many items each worker gets first from pytest-xdist's ``worksteal`` scheduler (the Makefile's): each
    in turn takes the items left divided by the workers left, a contiguous run of the collection order."""
    sizes = []
    for left in range(lanes, 0, -1):
        sizes.append((items - sum(sizes)) // left)
    return sizes


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Each worker starts on its share of the tests marked ``slow(seconds=N)``, shared out so that the workers get
    about the same seconds of them. The ``worksteal`` scheduler hands each worker a contiguous run of the
    collection first, so each run begins with its lane of slow tests and goes on with every other test in
    pytest's order (which groups the tests that share a module's fixtures). A worker that runs dry takes the tail
    of another's queue, so the end-to-end runs (minutes each) start at once, one per core, and no core waits for
    the other at the end. The order is the same in every worker, as xdist needs (it runs this hook in each)."""
    lanes = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    slow = [item for item in items if _expected_seconds(item) > 0]
    rest = [item for item in items if _expected_seconds(item) == 0]
    order: list[pytest.Item] = []
    taken = 0
    for queue, size in zip(_balanced_lanes(slow, lanes), _first_hand_out(len(items), lanes), strict=True):
        fill = max(0, size - len(queue))
        order += queue + rest[taken:taken + fill]
        taken += fill
    items[:] = order + rest[taken:]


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

