"""A profile switch that cannot leak: ``with-profile`` journals the params file before it changes it.

``with-profile`` sets ``profile:`` for one command and puts the file back afterwards. A ``kill -9`` gives it
no chance to, so before the switch it writes a journal beside the params file: its own process id and the
file's original text. The next command of the suite that reads the params file (`recover`) finds a journal
whose process is gone, restores the original text and says so; while the process lives (its own stages read
the file too), the journal is left alone.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from benchmark.common.errors import CatalBenchError
from benchmark.common.io import atomic_write_text


def journal_path(params: str | Path) -> Path:
    """``.params.yaml.with-profile`` beside ``params.yaml``."""
    path = Path(params)
    return path.with_name(f".{path.name}.with-profile")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def begin(params: str | Path, original: str) -> None:
    """Journal ``original`` (the params file's text before the switch) for this process; refused while
    another live ``with-profile`` holds the same file."""
    journal = journal_path(params)
    if journal.exists():
        holder = json.loads(journal.read_text(encoding="utf-8"))["pid"]
        if holder != os.getpid() and _alive(holder):
            raise CatalBenchError(f"{params}: another with-profile (process {holder}) has switched this file; "
                                  f"wait for it, or remove {journal} if that process is not the suite's")
    atomic_write_text(journal, json.dumps({"pid": os.getpid(), "original": original}) + "\n")


def end(params: str | Path) -> None:
    """The switch is undone: drop the journal."""
    journal_path(params).unlink(missing_ok=True)


def recover(params: str | Path) -> str | None:
    """Undo a switch whose ``with-profile`` died (module docstring): the line saying so, or None when there was
    nothing to undo. A journal that cannot be read is refused, naming it, rather than guessed at."""
    journal = journal_path(params)
    if not journal.exists():
        return None
    try:
        record = json.loads(journal.read_text(encoding="utf-8"))
        pid, original = int(record["pid"]), str(record["original"])
    except (ValueError, KeyError, TypeError) as exc:
        raise CatalBenchError(f"{journal}: unreadable with-profile journal ({exc}); restore {params} from git "
                              f"(git checkout -- {params}) and remove the journal") from None
    if pid == os.getpid() or _alive(pid):
        return None
    atomic_write_text(params, original)
    journal.unlink()
    return f"{params}: restored after an interrupted with-profile (process {pid} ended without restoring it)"
