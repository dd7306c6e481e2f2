"""Progress bars for long stages: shown on a terminal, silent in logs and CI."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable
from typing import TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


def progress_enabled() -> bool:
    """Bars appear only when stderr is a terminal; ``CATAL_BENCH_PROGRESS=0/1`` overrides."""
    forced = os.environ.get("CATAL_BENCH_PROGRESS")
    if forced is not None:
        return forced not in ("0", "", "false", "no")
    return sys.stderr.isatty()


def progress(iterable: Iterable[T], desc: str, unit: str = "it", total: int | None = None, **kwargs) -> Iterable[T]:
    """Wrap ``iterable`` in a tqdm bar when progress is enabled; otherwise return it unchanged."""
    if not progress_enabled():
        return iterable
    return tqdm(iterable, desc=desc, unit=unit, total=total, dynamic_ncols=True, **kwargs)
