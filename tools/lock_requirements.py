"""Write the three lock files from the installed virtual environment (`make lock`).

- ``requirements.lock``: what the suite needs to run, the dependency closure of pyproject's ``dependencies``;
- ``requirements-test.lock``: what the ``test`` extra adds on top of it;
- ``requirements-ray.lock``: what the ``ray`` extra adds on top of both.

Each file pins exact versions (``name==version``), sorted by name, so a fresh machine installs what was tested.
The closures follow each distribution's declared requirements, with environment markers evaluated for this
interpreter and the extras that the roots ask for.
"""

from __future__ import annotations

import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
HEADERS = {
    "requirements.lock": "# What catal-bench needs to run (pyproject's dependencies), pinned; written by `make lock`.\n",
    "requirements-test.lock": "# The [test] extra on top of requirements.lock (pytest and its plugins); written by "
                              "`make lock`.\n",
    "requirements-ray.lock": "# The [ray] extra on top of requirements.lock: the Ray executor for grids on a cluster "
                             "(make test installs it,\n# because the executor's tests start a two-node Ray cluster on "
                             "loopback); written by `make lock`.\n",
}


INSTALLER_PACKAGES = {"pip"}
"""Left out: the virtual environment brings its own installer. setuptools and wheel are pinned like any other
package when something requires them. torch requires setuptools >= 77 at run time and a new venv brings 65, so
while the lock left setuptools out (as `pip freeze` does), pip took whichever version the index offered. The
Makefile installs the lock files with ``--no-deps``, so a lock that misses a requirement fails `pip check` (and
tests/test_lock_files.py) instead of pulling an unpinned version."""


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def closure(roots: list[str]) -> dict[str, str]:
    """name -> installed version of ``roots`` and everything they require, transitively."""
    found: dict[str, str] = {}
    pending = [Requirement(r) for r in roots]
    while pending:
        requirement = pending.pop()
        name = _canonical(requirement.name)
        extras = sorted(requirement.extras)
        key = f"{name}[{','.join(extras)}]"
        if key in found:
            continue
        try:
            distribution = metadata.distribution(requirement.name)
        except metadata.PackageNotFoundError:
            sys.exit(f"error: {requirement.name} is required but not installed in this environment")
        found[key] = distribution.version
        for text in distribution.requires or []:
            child = Requirement(text)
            environments = [{"extra": extra} for extra in extras] or [{"extra": ""}]
            if child.marker is None or any(child.marker.evaluate(env) for env in environments):
                pending.append(child)
    return {key.split("[")[0]: version for key, version in found.items()
            if key.split("[")[0] not in INSTALLER_PACKAGES}


def lock_pins() -> dict[str, dict[str, str]]:
    """Each lock file's pins (name -> version), from pyproject and this environment."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    runtime = closure(project["dependencies"])
    test = {n: v for n, v in closure(project["optional-dependencies"]["test"]).items() if n not in runtime}
    ray = {n: v for n, v in closure(project["optional-dependencies"]["ray"]).items()
           if n not in runtime and n not in test}
    return {"requirements.lock": runtime, "requirements-test.lock": test, "requirements-ray.lock": ray}


def lock_text(name: str, pins: dict[str, str]) -> str:
    """The lock file ``name`` as `main` writes it: its header, then one ``package==version`` line per pin, sorted."""
    return HEADERS[name] + "".join(f"{package}=={version}\n" for package, version in sorted(pins.items()))


def main() -> None:
    for name, pins in lock_pins().items():
        (ROOT / name).write_text(lock_text(name, pins), encoding="utf-8")
        print(f"{name}: {len(pins)} packages")


if __name__ == "__main__":
    main()
