"""Library versions recorded beside every result, because simulator versions change trajectories."""

from __future__ import annotations

import importlib.metadata

TRACKED_LIBRARIES = ("gymnasium", "mujoco", "numpy", "torch")


def library_versions() -> dict[str, str]:
    """Installed versions of the libraries that decide what a result is."""
    return {name: importlib.metadata.version(name) for name in TRACKED_LIBRARIES}
