from __future__ import annotations

import pytest
from repo_paths import REPO

from benchmark.config import Params, load_params


@pytest.fixture(scope="session")
def params() -> Params:
    """The project's own params.yaml, parsed."""
    return load_params(REPO / "params.yaml")
