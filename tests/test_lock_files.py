"""The three lock files pin the whole environment: the Makefile installs them with ``--no-deps``, so a requirement
that no lock file pins would be missing on a fresh machine (setuptools once was: torch requires it at run time)."""

from __future__ import annotations

import importlib.util
import re

from repo_paths import REPO

LOCK_FILES = ("requirements.lock", "requirements-test.lock", "requirements-ray.lock")


def _pins(name: str) -> dict[str, str]:
    lines = (REPO / name).read_text(encoding="utf-8").splitlines()
    return dict(line.split("==") for line in lines if line and not line.startswith("#"))


def _lock_writer():
    spec = importlib.util.spec_from_file_location("lock_requirements", REPO / "tools" / "lock_requirements.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_lock_files_are_what_make_lock_writes_from_this_environment():
    """Each file pins exactly the dependency closure its part of pyproject asks for, as installed here: nothing is
    missing, and nothing is pinned that no dependency needs."""
    writer = _lock_writer()
    project = writer.tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    runtime = writer.closure(project["dependencies"])
    test = {n: v for n, v in writer.closure(project["optional-dependencies"]["test"]).items() if n not in runtime}
    ray = {n: v for n, v in writer.closure(project["optional-dependencies"]["ray"]).items()
           if n not in runtime and n not in test}
    for name, expected in zip(LOCK_FILES, (runtime, test, ray), strict=True):
        pinned = {re.sub(r"[-_.]+", "-", package).lower(): version for package, version in _pins(name).items()}
        assert pinned == expected, f"{name}: run `make lock`"
