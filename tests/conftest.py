from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch
from repo_paths import REPO

from benchmark.pipeline.config import Params, load_params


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

