"""A fresh DVC project made from a copy of this one, for the tests that run the pipeline end to end (they never
touch the working tree's results)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import yaml
from repo_paths import REPO

# .gitignore too: DVC refuses to write a dvc.lock that git ignores, and only the real rules show that.
COPIED = ("benchmark", "catal", "baselines", "dvc.yaml", "params.yaml", ".dvcignore", ".gitignore",
          "results/testbed-selection")


def dvc(project: Path, *args: str, pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "DVC_NO_ANALYTICS": "1", "OMP_NUM_THREADS": "1",
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    if pythonpath is not None:  # a user's own package, outside the project
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(pythonpath), os.environ.get("PYTHONPATH")]))
    result = subprocess.run([str(Path(sys.executable).parent / "dvc"), *args], cwd=project, env=env,
                            capture_output=True, text=True)
    assert result.returncode == 0, f"dvc {' '.join(args)} failed:\n{result.stdout}\n{result.stderr}"
    return result


def make_project(root: Path, mutate_params=None, workers: int = 1) -> Path:
    """A copy of the project under ``root``, its params changed by ``mutate_params``, its selected profile run by
    ``workers`` processes per stage (cells, collection, every pooled stage).

    One worker by default: the suite runs in two pytest-xdist workers, one per core, and a stage with one worker
    runs its units in its own process (`benchmark.common.executors.LocalExecutor`), so it neither starts a pool
    whose every process imports torch again nor puts two busy processes on one core. The pool's own behaviour is
    tested in tests/test_executors.py and beside the stages that use it; a test that needs it here asks for it."""
    project = root / "project"
    project.mkdir()
    for name in COPIED:
        source = REPO / name
        if source.is_dir():
            shutil.copytree(source, project / name, ignore=shutil.ignore_patterns("__pycache__"))
            continue
        (project / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(source, project / name)
    params = yaml.safe_load((project / "params.yaml").read_text())
    if mutate_params is not None:
        mutate_params(params)
    selected = params["profiles"][params["profile"]]
    selected["workers"] = workers
    selected["collect"]["workers"] = workers
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    subprocess.run(["git", "init", "-q"], cwd=project, check=True)
    dvc(project, "init", "-q")
    # The project's plot templates live in .dvc/, which `dvc init` has just made.
    shutil.copytree(REPO / ".dvc" / "plots", project / ".dvc" / "plots")
    shutil.copy(REPO / ".dvc" / "plots_page.html", project / ".dvc" / "plots_page.html")
    dvc(project, "config", "plots.html_template", "plots_page.html")
    dvc(project, "config", "core.analytics", "false")
    dvc(project, "config", "core.site_cache_dir", str(root / "site-cache"))
    return project


def tree_hashes(directory: Path) -> dict[str, str]:
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.rglob("*")) if p.is_file()}
