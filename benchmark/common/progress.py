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


class _SilentBar:
    """Stands in for a tqdm bar when progress is disabled; counts so callers can compute increments."""

    def __init__(self, total: int | None = None, initial: int = 0, **_: object) -> None:
        self.total, self.n = total, initial

    def update(self, n: int = 1) -> None:
        self.n += n

    def __enter__(self) -> _SilentBar:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def progress_bar(total: int | None, desc: str, unit: str = "it", initial: int = 0, position: int = 0,
                 leave: bool = True):
    """A manual progress bar (``with progress_bar(...) as bar: bar.update(k)``), silent off a terminal."""
    if not progress_enabled():
        return _SilentBar(total=total, initial=initial)
    return tqdm(total=total, desc=desc, unit=unit, initial=initial, position=position, leave=leave,
                dynamic_ncols=True)
