"""Named random streams spawned from one root seed (docs/protocol.md, "Seeds").

A stream is identified by a path of names (``("tasks", "ant-dir", "ood")``). Each name is turned into a stable
integer with CRC-32 (Python's ``hash`` is salted per process), so the same path always gives the same stream,
and streams with different paths are independent: adding OOD tasks never moves the training tasks.
"""

from __future__ import annotations

import zlib

import numpy as np


def stream_key(*names: str | int) -> tuple[int, ...]:
    return tuple(n if isinstance(n, int) else zlib.crc32(n.encode("utf-8")) for n in names)


def seed_sequence(root_seed: int, *names: str | int) -> np.random.SeedSequence:
    """The seed sequence of the stream ``names`` under ``root_seed``."""
    return np.random.SeedSequence(entropy=root_seed, spawn_key=stream_key(*names))


def rng(root_seed: int, *names: str | int) -> np.random.Generator:
    """A numpy generator for the stream ``names`` under ``root_seed``."""
    return np.random.default_rng(seed_sequence(root_seed, *names))


def int_seed(root_seed: int, *names: str | int) -> int:
    """A 31-bit integer seed for libraries that take an int (gymnasium resets, torch.manual_seed)."""
    return int(seed_sequence(root_seed, *names).generate_state(1, dtype=np.uint32)[0] >> 1)
