"""``results/<profile>/method_sources.json``: each method's own source files and their digest.

DVC's code deps in dvc.yaml are fixed paths, and a plug-in method lives in the user's own package, outside
them. The ``method-sources`` stage (always run; it reads only source files, without importing torch) writes
this record, and the cell stage depends on it: a changed plug-in changes the record, DVC reruns the cell, and
the cell retrains only the runs whose identity changed (`benchmark.pipeline.runs.training_code_digest`).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmark.common.io import atomic_write_text
from benchmark.common.source_digest import files_digest, method_source_files
from benchmark.learning import registry

REPOSITORY = Path(__file__).resolve().parents[2]


def portable_path(file: Path) -> str:
    """``file`` relative to the repository when it lies in it, else relative to the import root it is imported
    from (``mymethods/mean_decoder.py``): the record is the same on every machine and checkout."""
    if file.is_relative_to(REPOSITORY):
        return file.relative_to(REPOSITORY).as_posix()
    roots = [Path(entry or ".").resolve() for entry in sys.path]
    containing = [root for root in roots if file.is_relative_to(root)]
    return file.relative_to(max(containing, key=lambda r: len(r.parts))).as_posix() if containing else file.name


def method_sources_record(methods: Sequence[str]) -> dict[str, Any]:
    """Per method: its source files (`portable_path`) and their digest."""
    record = {}
    for name in methods:
        files = method_source_files(registry.method(name).source_module)
        record[name] = {"files": [portable_path(f) for f in files], "sha256": files_digest(files, REPOSITORY)}
    return record


def write_method_sources(path: str | Path, methods: Sequence[str]) -> Path:
    atomic_write_text(path, json.dumps(method_sources_record(methods), indent=1, sort_keys=True) + "\n")
    return Path(path)
