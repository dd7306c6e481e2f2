"""Plug-in methods are first-class on every command: trained and evaluated one run at a time, scored by the
identifiability stage, recorded with portable paths, and a plug-in that exits or fails to import is named."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from repo_paths import REPO
from test_pipeline import write_readme_plugin

PARAMS = yaml.safe_load((REPO / "params.yaml").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> Path:
    """A params file that loads the README's plug-in, its package, and a tiny collected hopper store with a
    3-task mass probe (the identifiability stage scores codes on probe sets)."""
    from tiny_data import TINY_COLLECT

    from benchmark.data.collect import collect
    from benchmark.tasks.config import ProbeConfig, SplitConfig
    from benchmark.tasks.families import get_family
    from benchmark.tasks.manifest import write_manifest
    from benchmark.tasks.splits import build_family_tasks

    root = tmp_path_factory.mktemp("plugin-project")
    write_readme_plugin(root / "userpkg")
    params = dict(PARAMS, plugins=["mymethods.mean_decoder"], methods=[*PARAMS["methods"], "mean-decoder"])
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False), encoding="utf-8")
    probes = {"mass-scale": ProbeConfig(families=("all",), values={"mass": (0.5, 1.0, 1.5)})}
    tasks = build_family_tasks(get_family("hopper-params"),
                               SplitConfig(n_train=3, n_recombination=1, n_id=1, n_ood=1, probes=probes), seed=0)
    collect(tasks, TINY_COLLECT, seed=0, store=root / "datasets" / "hopper-params", log=lambda _: None)
    write_manifest(root / "tasks" / "hopper-params.csv", tasks)
    return root


def run(project: Path, *argv: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(project / "userpkg"), str(REPO)]),
           "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "benchmark", *argv, "--params", str(project / "params.yaml")],
                          cwd=project, env=env, capture_output=True, text=True)


def paths(project: Path) -> list[str]:
    return ["--tasks-dir", str(project / "tasks"), "--store-dir", str(project / "datasets")]


def test_a_plugin_method_trains_and_evaluates_one_run_at_a_time(project):
    one_run = ["--method", "mean-decoder", "--family", "hopper-params", *paths(project),
               "--runs-dir", str(project / "runs")]
    trained = run(project, "train", *one_run)
    assert trained.returncode == 0, trained.stderr
    evaluated = run(project, "evaluate", *one_run)
    assert evaluated.returncode == 0, evaluated.stderr
    score = json.loads((project / "runs" / "hopper-params" / "mean-decoder" / "seed0" / "score.json").read_text())
    assert score["scores"], score


def test_the_identifiability_stage_scores_a_plugin_method(project):
    out = project / "identifiability.csv"
    result = run(project, "identifiability", "--method", "mean-decoder", "--family", "hopper-params",
                 "--no-synthetic", *paths(project), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "\nhopper-params,probe,mean-decoder,0," in out.read_text()


def test_the_synthetic_testbed_scores_a_plugin_method_in_pool_workers(project):
    """The README's recipe on a machine with more than one core: the testbed's units run in two pool workers,
    fresh processes that must import the plug-in themselves (they once failed with 'unknown method')."""
    out = project / "identifiability-pool.csv"
    result = run(project, "identifiability", "--method", "mean-decoder", "--no-families", "--workers", "2",
                 "--selection-dir", str(REPO / "results" / "testbed-selection"), "--out", str(out))
    assert result.returncode == 0, result.stderr
    rows = [line for line in out.read_text().splitlines() if ",mean-decoder," in line]
    assert rows and any(line.startswith("synthetic/") for line in rows), rows


def test_method_sources_record_a_plugin_by_its_import_path_not_this_machines(project, monkeypatch):
    monkeypatch.syspath_prepend(str(project / "userpkg"))
    from benchmark.learning.registry import METHODS, load_plugins
    from benchmark.pipeline.method_sources import method_sources_record

    try:
        load_plugins(["mymethods.mean_decoder"])
        record = method_sources_record(["mean-decoder", "focal"])
        assert record["mean-decoder"]["files"] == ["mymethods/mean_decoder.py"]
        assert record["focal"]["files"] == ["baselines/focal.py"]
    finally:
        # The registry is this process's: a later test in the same worker registers the README's method itself.
        METHODS.pop("mean-decoder", None)
        for module in ("mymethods.mean_decoder", "mymethods"):
            sys.modules.pop(module, None)


def write_package(project: Path, name: str, code: str) -> None:
    (project / "userpkg" / name).mkdir(parents=True, exist_ok=True)
    (project / "userpkg" / name / "__init__.py").write_text(code)


@pytest.mark.parametrize("code,expected", [
    ("import sys\nsys.exit(3)\n", "plugins[0]: cannot be imported (SystemExit: 3) (got 'exiting_plugin')"),
    ("import no_such_dependency\n", "plugins[0]: cannot be imported (ModuleNotFoundError"),
])
def test_a_plugin_that_exits_or_fails_to_import_is_one_line_naming_it(tmp_path, code, expected):
    write_package(tmp_path, "exiting_plugin", code)
    params = dict(PARAMS, plugins=["exiting_plugin"])
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False), encoding="utf-8")
    result = run(tmp_path, "tables")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], result.stderr
    assert str(tmp_path / "params.yaml") in lines[0]


def test_a_plugin_that_exits_while_training_is_one_line_naming_its_file(project):
    source = (project / "userpkg" / "mymethods" / "mean_decoder.py").read_text()
    exiting = source.replace('"mean-decoder", "Mean decoder"', '"exiting-decoder", "Exiting decoder"').replace(
        '        return {"recon": gaussian_nll(', '        raise SystemExit("plug-in gave up")\n'
        '        return {"recon": gaussian_nll(')
    assert exiting != source
    (project / "userpkg" / "mymethods" / "exiting_decoder.py").write_text(exiting)
    params = yaml.safe_load((project / "params.yaml").read_text())
    params["plugins"] = [*params["plugins"], "mymethods.exiting_decoder"]
    (project / "exiting.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(project / "userpkg"), str(REPO)])}
    result = subprocess.run([sys.executable, "-m", "benchmark", "train", "--params", str(project / "exiting.yaml"),
                             "--method", "exiting-decoder", "--family", "hopper-params", *paths(project),
                             "--runs-dir", str(project / "exit-runs")], cwd=project, env=env, capture_output=True,
                            text=True)
    assert result.returncode == 2
    lines = [line for line in result.stderr.strip().splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and "exiting_decoder.py" in lines[0] and "sys.exit('plug-in gave up')" in lines[0], \
        result.stderr


def test_a_method_registered_by_a_path_that_does_not_import_is_one_line_naming_the_method_and_path():
    from benchmark.common.errors import ConfigError
    from benchmark.learning import registry

    spec = registry.MethodSpec(name="ghost-path", label="Ghost", config="no_such_package.method:Config",
                               build="no_such_package.method:Encoder")
    registry.register(spec)
    try:
        with pytest.raises(ConfigError) as raised:
            registry.parse_method_config("ghost-path")
        message = str(raised.value)
        assert "\n" not in message and "method 'ghost-path': its config cannot be imported" in message
        assert "no_such_package.method:Config" in message and "ModuleNotFoundError" in message
    finally:
        registry.METHODS.pop("ghost-path")
