"""A table's record: its row count and sha256, written beside it by the stage that writes it and checked by every
command that reads it, so that a table edited or cut after its stage ran (even keeping its shape) is refused in
one line instead of giving verdicts from numbers no run produced.

The record is ``<table>.sha256`` (JSON: ``rows``, ``sha256``); `dvc repro` rewrites both together.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from benchmark.common.errors import CatalBenchError
from benchmark.common.io import atomic_write_text

RECORD_SUFFIX = ".sha256"


def record_path(table: str | os.PathLike[str]) -> Path:
    return Path(f"{table}{RECORD_SUFFIX}")


def _record(text: str) -> dict[str, object]:
    return {"rows": max(text.count("\n") - 1, 0), "sha256": hashlib.sha256(text.encode("utf-8")).hexdigest()}


def write_recorded_table(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` and its record beside it (each atomically; the table first, so that a kill
    between the two leaves a record that refuses the new table rather than one that vouches for an old one)."""
    atomic_write_text(path, text)
    atomic_write_text(record_path(path), json.dumps(_record(text), sort_keys=True) + "\n")


def check_recorded_table(path: str | os.PathLike[str], stage: str) -> None:
    """Refuse ``path`` in one line unless it is exactly what its stage wrote (its record's rows and sha256)."""
    record = record_path(path)
    rerun = f"rerun its stage (dvc repro {stage})"
    try:
        expected = json.loads(record.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CatalBenchError(f"{path}: no record {record.name} of what the {stage} stage wrote; {rerun}") from None
    except json.JSONDecodeError:
        raise CatalBenchError(f"{record}: not a table record (JSON with rows and sha256); {rerun}") from None
    actual = _record(Path(path).read_bytes().decode("utf-8", errors="replace"))
    if actual != expected:
        what = (f"{actual['rows']} rows where the {stage} stage wrote {expected.get('rows')}"
                if actual["rows"] != expected.get("rows") else "its content differs from what the stage wrote")
        raise CatalBenchError(f"{path}: {what} (edited or damaged since, {record.name}); {rerun}")
