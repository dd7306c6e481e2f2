"""Library versions recorded beside every result, because simulator versions change trajectories."""

from __future__ import annotations

import importlib.metadata

TRACKED_LIBRARIES = ("gymnasium", "mujoco", "numpy", "torch")


def library_versions() -> dict[str, str]:
    """Installed versions of the libraries that decide what a result is."""
    return {name: importlib.metadata.version(name) for name in TRACKED_LIBRARIES}


def cpu_capability() -> str:
    """The instruction set torch's CPU kernels dispatch to here (``AVX512``, ``AVX2``, ``DEFAULT``...): the same
    seed gives other rounding, and so other SAC data, on another one. Imports torch, so only code that already
    does calls it (the collection's workers)."""
    import torch

    return str(torch.backends.cpu.get_cpu_capability())
