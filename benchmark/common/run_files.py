"""The files of one run (one method, family and seed): the contract between the training that writes them and
the analysis that reads them (docs/architecture.md, "File contracts").

Integrity. A checkpoint carries its own sha256 (`seal_checkpoint`), so that a damaged one is never loaded. A
finished run's `SCORE_NAME` records the sha256 of every other file of the run (`VERIFIED_FILES`) and of its
own values (`RECORD_CHECKSUM`), so that a damaged run is never taken as done (`damaged_files`).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

CHECKPOINT_NAME = "checkpoint.pt"
"""Networks, optimisers and random states at the last checkpoint (`benchmark.learning.training`)."""
PREVIOUS_CHECKPOINT_NAME = "checkpoint.previous.pt"
"""The last good checkpoint before `CHECKPOINT_NAME`, so that a damaged last checkpoint costs one interval, not
the run."""
LOSSES_NAME = "losses.csv"
"""Every ``log_every``-th iteration's named losses."""
CURVE_NAME = "curve.csv"
"""The learning curve: mean return per test set at every evaluation."""
RUN_NAME = "run.json"
"""The run's identity (method, config, sizes, tasks, seed, code digest)."""
RETURNS_NAME = "returns.csv"
"""The final evaluation: one row per test or probe task and episode."""
CODES_NAME = "codes.npz"
"""Task codes of the final evaluation's contexts (the disentanglement scores and Figs. 2, 6 read them)."""
SCORE_NAME = "score.json"
"""The run's score and the library versions it ran with; written last, so it marks a finished run."""


def run_directory(root: str | os.PathLike[str], family: str, method: str, seed_index: int) -> Path:
    """``<root>/<family>/<method>/seed<k>``."""
    return Path(root) / family / method / f"seed{seed_index}"


VERIFIED_FILES = (RUN_NAME, CHECKPOINT_NAME, LOSSES_NAME, CURVE_NAME, RETURNS_NAME, CODES_NAME)
"""The files whose sha256 `SCORE_NAME` records, so that a damaged finished run is never taken as done."""
RECORD_CHECKSUM = "record_sha256"
"""The field of `SCORE_NAME` that holds the sha256 of the record's other fields (`record_checksum`)."""


def file_checksums(run_dir: str | os.PathLike[str]) -> dict[str, str]:
    """sha256 of each of `VERIFIED_FILES` in ``run_dir`` (for `SCORE_NAME`'s ``files``)."""
    return {name: hashlib.sha256((Path(run_dir) / name).read_bytes()).hexdigest() for name in VERIFIED_FILES}


def record_checksum(record: Mapping[str, Any]) -> str:
    """sha256 of a `SCORE_NAME` record without its `RECORD_CHECKSUM` field (canonical JSON: sorted keys)."""
    rest = {k: v for k, v in record.items() if k != RECORD_CHECKSUM}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()


def score_text(record: Mapping[str, Any]) -> str:
    """``record`` as the text of `SCORE_NAME`, with its `RECORD_CHECKSUM`."""
    return json.dumps({**record, RECORD_CHECKSUM: record_checksum(record)}, indent=1, sort_keys=True) + "\n"


def damaged_files(run_dir: str | os.PathLike[str], names: Sequence[str] = VERIFIED_FILES) -> list[str]:
    """What is wrong with a finished run's files (``names``, all of `VERIFIED_FILES` unless given, and the
    values of `SCORE_NAME`), one phrase each naming the file (empty: intact). A run whose `SCORE_NAME` is
    missing is unfinished, not damaged, and yields ``[]``; check for it first."""
    run = Path(run_dir)
    try:
        record = json.loads((run / SCORE_NAME).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return []
    except (json.JSONDecodeError, UnicodeDecodeError):
        return [f"{SCORE_NAME} is unreadable"]
    if not isinstance(record, dict) or record.get(RECORD_CHECKSUM) != record_checksum(record):
        return [f"{SCORE_NAME}'s values do not match its checksum"]
    recorded = record.get("files")
    if not isinstance(recorded, dict):
        return [f"{SCORE_NAME} records no checksums"]
    problems = []
    for name in names:
        path = run / name
        if not path.exists():
            problems.append(f"{name} is missing")
        elif hashlib.sha256(path.read_bytes()).hexdigest() != recorded.get(name):
            problems.append(f"{name} does not match the checksum in {SCORE_NAME}")
    return problems


# A checkpoint is the zip archive torch.save writes, with the sha256 of that archive as the zip comment: still
# a file torch.load reads, and one whose every byte is checked before it is used (torch checks no CRC).
_END_OF_ARCHIVE = b"PK\x05\x06"
"""The signature of a zip archive's end-of-central-directory record (22 bytes, then the comment)."""
_SEAL = b"catal-bench checkpoint sha256 "
_SEAL_LENGTH = len(_SEAL) + 64


def seal_checkpoint(archive: bytes) -> bytes:
    """``archive`` (torch.save's bytes) with its sha256 as the zip comment: the bytes of a checkpoint file."""
    if len(archive) < 22 or archive[-22:-18] != _END_OF_ARCHIVE or archive[-2:] != b"\0\0":
        raise ValueError("not a zip archive without a comment (torch.save's format)")
    comment = _SEAL + hashlib.sha256(archive).hexdigest().encode()
    return archive[:-2] + len(comment).to_bytes(2, "little") + comment


def unseal_checkpoint(data: bytes) -> bytes:
    """The archive of a checkpoint file's bytes, checked against its seal.

    Raises:
        ValueError: the file has no seal (truncated, or not a checkpoint of this suite) or its bytes do not
            match it (changed after it was written); the message says which.
    """
    comment, head = data[-_SEAL_LENGTH:], data[:-_SEAL_LENGTH]
    if (len(data) < 22 + _SEAL_LENGTH or not comment.startswith(_SEAL) or head[-22:-18] != _END_OF_ARCHIVE
            or head[-2:] != _SEAL_LENGTH.to_bytes(2, "little")):
        raise ValueError("no checksum seal: truncated, or not a checkpoint of this suite")
    archive = head[:-2] + b"\0\0"
    if hashlib.sha256(archive).hexdigest().encode() != comment[len(_SEAL):]:
        raise ValueError("its bytes do not match its checksum: changed after it was written")
    return archive
