"""``results/<profile>/method_sources.json``: each method's own source files and their digest.

DVC's code deps in dvc.yaml are fixed paths, and a plug-in method lives in the user's own package, outside
them. The ``method-sources`` stage (always run; it reads only source files, without importing torch) writes
this record, and the cell stage depends on it: a changed plug-in changes the record, DVC reruns the cell, and
the cell retrains only the runs whose identity changed (`benchmark.pipeline.runs.training_code_digest`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmark.common.io import atomic_write_text
from benchmark.common.source_digest import files_digest, method_source_files
from benchmark.learning import registry

REPOSITORY = Path(__file__).resolve().parents[2]


def method_sources_record(methods: Sequence[str]) -> dict[str, Any]:
    """Per method: its source files (relative to the repository where they lie in it) and their digest."""
    record = {}
    for name in methods:
        files = method_source_files(registry.method(name).source_module)
        record[name] = {"files": [str(f.relative_to(REPOSITORY)) if f.is_relative_to(REPOSITORY) else str(f)
                                  for f in files],
                        "sha256": files_digest(files, REPOSITORY)}
    return record


def write_method_sources(path: str | Path, methods: Sequence[str]) -> Path:
    atomic_write_text(path, json.dumps(method_sources_record(methods), indent=1, sort_keys=True) + "\n")
    return Path(path)
