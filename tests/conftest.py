from __future__ import annotations

from pathlib import Path

import pytest

from benchmark.config import Params, load_params

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def params() -> Params:
    """The project's own params.yaml, parsed."""
    return load_params(REPO / "params.yaml")
