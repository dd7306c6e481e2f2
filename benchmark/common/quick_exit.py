"""A quicker end for the suite's processes: the cycle collector's last pass at exit is skipped.

When a Python process ends, the interpreter runs the cycle collector once more over every object still alive
before it tears the modules down. In a stage's process that is torch's, pandas' and matplotlib's module graphs:
0.2-0.5 CPU s of a 1.5-2.5 s analysis stage, paid by each of a pipeline's stage processes and pool workers
(docs/performance.md, "The test suite"). `skip_final_collection` freezes the heap at exit, after every other
``atexit`` handler, so that pass finds nothing to scan. Nothing else changes: the modules are still torn down, and
every object still alive is freed as before; only garbage cycles left at exit go unreclaimed, as the OS reclaims the
memory anyway. Every file the suite writes is closed before its command returns (`benchmark.common.io`), so none
relies on a collection at exit to be flushed.
"""

from __future__ import annotations

import atexit
import gc

_registered = False


def skip_final_collection() -> None:
    """Freeze the heap when this process exits (once per process; module docstring)."""
    global _registered
    if not _registered:
        # atexit runs its handlers last-in first-out: registered early, this one runs after the others.
        atexit.register(gc.freeze)
        _registered = True
