"""The C allocator's settings for the suite's processes: keep freed memory instead of returning it each step.

A training step at the mini profile's sizes allocates and frees the same few hundred tensors of 100 kB to
1 MB every iteration. glibc's ``malloc`` serves blocks above its mmap threshold (128 kB at start) with fresh
``mmap`` pages and gives the heap's free top back to the kernel above its trim threshold, so every step
page-faults its activations in again: at mini sizes that was a sixth of a run's time, spent in the kernel.
`tune_allocator` raises both thresholds once per process, so those blocks are reused from the heap. It
changes where tensors live, never what is computed: every number stays bit-identical.

Set ``CATAL_BENCH_MALLOC=default`` to keep the C library's own settings (to measure the difference, or on a
machine where memory is tighter than time). On a C library other than glibc nothing is changed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

MMAP_THRESHOLD = 64 << 20
"""Blocks below 64 MiB come from the heap: every activation and gradient of the suite's networks."""
TRIM_THRESHOLD = 256 << 20
"""Up to 256 MiB of freed heap stays with the process between steps."""
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameter numbers (malloc.h)
_tuned = False


def tune_allocator() -> bool:
    """Apply the thresholds to this process (once; module docstring). Whether glibc took them."""
    global _tuned
    if _tuned or os.environ.get("CATAL_BENCH_MALLOC") == "default":
        return _tuned
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc: its allocator has its own policy
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    _tuned = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _tuned
