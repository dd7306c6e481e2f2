"""The three lock files pin the whole environment: the Makefile installs them with ``--no-deps``, so a requirement
that no lock file pins would be missing on a fresh machine (setuptools once was: torch requires it at run time)."""

from __future__ import annotations

import importlib.util

from repo_paths import REPO


def _lock_writer():
    spec = importlib.util.spec_from_file_location("lock_requirements", REPO / "tools" / "lock_requirements.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_lock_files_are_what_make_lock_writes_from_this_environment():
    """Each file pins exactly the dependency closure its part of pyproject asks for, as installed here: nothing is
    missing, and nothing is pinned that no dependency needs."""
    writer = _lock_writer()
    for name, pins in writer.lock_pins().items():
        assert (REPO / name).read_text(encoding="utf-8") == writer.lock_text(name, pins), f"{name}: run `make lock`"
