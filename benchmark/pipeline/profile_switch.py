"""A profile switch that cannot leak: ``with-profile`` journals the params file before it changes it.

``with-profile`` sets ``profile:`` for one command and puts the file back afterwards. A ``kill -9`` gives it
no chance to, so before the switch it writes a journal beside the params file: its own process id, the file's
original text and both profile names. The next command of the suite that reads the params file (`recover`)
finds a journal whose process is gone and undoes the switch, saying what it did:

- the file is as the switch left it: the original text comes back;
- the file was edited since (by the user): nothing is touched, and every command refuses in one line that says
  so and how to resolve it (`use-profile` keeps the edits, sets the profile and clears the journal: `discard`);
- the command is a stage of a ``dvc repro`` (DVC sets ``DVC_STAGE``): nothing is touched and the stage fails in
  one line, because DVC has already read the switched profile's parameters, and a file changed under it would
  leave ``dvc.lock`` disagreeing with ``params.yaml``.

While the process lives (its own stages read the file too), the journal is left alone.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from benchmark.common.errors import CatalBenchError
from benchmark.common.io import atomic_write_text

PROFILE_LINE = re.compile(r"^profile:[ \t]*\S+[ \t]*$", re.MULTILINE)
"""The params file's top-level ``profile: NAME`` line, the one line a switch changes."""


def with_profile(text: str, name: str) -> str:
    """``text`` with its ``profile:`` line set to ``name`` (comments and layout kept)."""
    return PROFILE_LINE.sub(f"profile: {name}", text, count=1)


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


def begin(params: str | Path, original: str, original_profile: str, profile: str) -> None:
    """Journal ``original`` (the params file's text before the switch from ``original_profile`` to ``profile``)
    for this process; refused while another live ``with-profile`` holds the same file."""
    journal = journal_path(params)
    if journal.exists():
        holder = json.loads(journal.read_text(encoding="utf-8"))["pid"]
        if holder != os.getpid() and _alive(holder):
            raise CatalBenchError(f"{params}: another with-profile (process {holder}) has switched this file; "
                                  f"wait for it, or remove {journal} if that process is not the suite's")
    atomic_write_text(journal, json.dumps({"pid": os.getpid(), "original": original,
                                           "original_profile": original_profile, "profile": profile}) + "\n")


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
        before, switched = str(record["original_profile"]), str(record["profile"])
    except (ValueError, KeyError, TypeError) as exc:
        raise CatalBenchError(f"{journal}: unreadable with-profile journal ({exc}); restore {params} from git "
                              f"(git checkout -- {params}) and remove the journal") from None
    if pid == os.getpid() or _alive(pid):
        return None
    if os.environ.get("DVC_STAGE"):
        raise CatalBenchError(f"{params}: an interrupted with-profile (process {pid}) left profile '{switched}' "
                              f"selected instead of '{before}', and this dvc repro read it; stop, then run "
                              "`python -m benchmark use-profile NAME` with the profile you mean, and repro again")
    current = Path(params).read_text(encoding="utf-8")
    if current == with_profile(original, switched) or current == original:
        atomic_write_text(params, original)
        journal.unlink()
        return f"{params}: restored after an interrupted with-profile (process {pid} ended without restoring it)"
    changed = _changed_lines(with_profile(original, switched), current)
    raise CatalBenchError(f"{params}: edited since an interrupted with-profile (process {pid}) switched its profile "
                          f"from {before} to {switched} ({changed}); nothing was restored, so that no edit is "
                          f"lost: `python -m benchmark use-profile {before}` keeps the edits, sets the profile and "
                          f"clears the journal {journal.name}")


def _changed_lines(expected: str, current: str) -> str:
    """Which lines of ``current`` differ from ``expected``, in words (the first few line numbers)."""
    a, b = expected.splitlines(), current.splitlines()
    numbers = [i + 1 for i in range(max(len(a), len(b))) if (a[i] if i < len(a) else None) != (b[i] if i < len(b)
                                                                                               else None)]
    shown = ", ".join(str(n) for n in numbers[:3]) + (", ..." if len(numbers) > 3 else "")
    return (f"lines {shown} differ" if len(numbers) > 1 else f"line {shown} differs") + " from what the switch wrote"


def discard(params: str | Path) -> str | None:
    """Drop the journal of a with-profile that is gone, keeping the file as it is (`use-profile`'s resolution of
    an edited file): the line saying so, or None when there was none."""
    journal = journal_path(params)
    if not journal.exists():
        return None
    try:
        pid = int(json.loads(journal.read_text(encoding="utf-8"))["pid"])
    except (ValueError, KeyError, TypeError):
        pid = -1
    if pid > 0 and (pid == os.getpid() or _alive(pid)):
        return None
    journal.unlink()
    return f"{params}: cleared the journal of an interrupted with-profile; the file's edits are kept"
