"""The DVC pipeline end to end: the smoke profile from nothing, determinism, and granular re-runs.

Each test works in a fresh copy of the project (code, dvc.yaml, params.yaml and the testbed selection) so that
it never touches the working tree's results. The smoke profile runs once on every family with every baseline,
CATAL, CATAL-ICR and both references; CATAL-I, -C and -R are left out, because they are CATAL's code with a
switch off, which CATAL and CATAL-ICR already run (`make verify` runs the whole grid, twice). Determinism and
re-run granularity use a one-family, two-method grid written into the copy's params.yaml, which exercises the
same stages in a fraction of the time.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from dvc_project import dvc, make_project, tree_hashes
from repo_paths import REPO

from benchmark.analysis.csv_format import FLOAT_FORMAT
from benchmark.pipeline.published_codes import archive_runs, readout_of

pytestmark = pytest.mark.slow


def small_grid(params: dict) -> None:
    params["families"] = ["hopper-params"]
    params["methods"] = ["focal", "catal"]


def without_single_ablations(params: dict) -> None:
    params["methods"] = [m for m in params["methods"] if m not in ("catal-i", "catal-c", "catal-r")]


@pytest.mark.slow(seconds=300)
def test_smoke_pipeline_end_to_end(tmp_path):
    project = make_project(tmp_path, without_single_ablations)
    dvc(project, "repro")
    results = project / "results" / "smoke"
    report = (results / "REPORT.md").read_text()
    assert "# Replication report: profile `smoke`" in report
    for label in ("Offline PEARL", "FOCAL", "CORRO", "CSRO", "CATAL-ICR"):
        assert label in report
    assert "CATAL > CORRO on hopper OOD" in report
    for name in ("table1.md", "table1.tex", "table1.csv", "table2.md"):
        assert (results / "tables" / name).exists()
    assert (results / "statistics" / "stats.md").exists()
    for figure in ("fig2", "fig3", "fig4", "fig5", "fig6"):
        for fmt in ("png", "pdf"):
            assert (project / "paper_figures" / "smoke" / f"{figure}.{fmt}").stat().st_size > 0
    assert "## The figures' claims on task codes, measured" in report and "## Disentanglement of the task codes" in report
    signal = (results / "signal.csv").read_text().splitlines()
    assert signal[0] == ("family,random,zero_action,data,task_blind,oracle,methods_mean,seed_std,spread_over_noise,"
                         "reference_noise")
    assert len(signal) == 1 + 5 and (results / "zero_rollouts" / "ant-dir.csv").exists()
    header = (results / "scores.csv").read_text().splitlines()[0]
    assert header.startswith("method,family,setting,seed,task_id,episode,return") and "mujoco_version" in header
    # dvc.yaml's plots: a learning-curve plot per family and test set, a line per method of the grid.
    params = yaml.safe_load((project / "params.yaml").read_text())
    plots = json.loads(dvc(project, "plots", "show", "--json").stdout)["data"]
    curves = {k: v for k, v in plots.items() if "/learning_curves/" in k}
    sets = params["profiles"]["smoke"]["curve_sets"]
    assert set(curves) == {f"results/smoke/learning_curves/{f}.{s}.csv" for f in params["families"] for s in sets}
    for plot in curves.values():
        assert {row["field"] for row in plot[0]["content"]["data"]["values"]} == set(params["methods"])
        # One colour per method (the project's template), not per revision with the methods told apart by dash.
        assert plot[0]["content"]["encoding"]["color"]["field"] == "field"
    # The plots page draws offline: Vega is inlined (.dvc/plots_page.html), no script is fetched.
    dvc(project, "plots", "show", "-o", str(tmp_path / "page"))
    page = (tmp_path / "page" / "index.html").read_text()
    assert "<script src" not in page and "cdn." not in page and page.count("vegaEmbed(") >= len(curves)
    # Every run's codes are published, and give back its read-out without the run (one learner per family here;
    # tests/test_inference.py checks every column and row).
    inference = pd.read_csv(results / "inference.csv")
    for family in params["families"]:
        with np.load(results / "codes" / f"{family}.npz") as archive:
            arrays = dict(archive)
        mine = inference[inference["family"] == family]
        assert archive_runs(arrays) == sorted(zip(mine["method"], mine["seed"], strict=True))
        readout, _ = readout_of(arrays, family, "catal", 0)
        row = mine[mine["method"] == "catal"].iloc[0]
        written = {k: float(FLOAT_FORMAT % v) for k, v in readout.items()}  # as inference.csv writes them
        assert written == pytest.approx({k: row[k] for k in readout}, rel=0, abs=0, nan_ok=True)
    again = dvc(project, "repro").stdout
    # Only the always-run method-sources check runs again (it reads source files, about a second).
    assert re.findall(r"Running stage '([^']+)'", again) == ["method-sources"], again


@pytest.mark.slow(seconds=230)
def test_two_runs_from_clean_are_byte_identical_and_reruns_are_granular(tmp_path):
    project = make_project(tmp_path, small_grid)
    dvc(project, "repro")
    first = tree_hashes(project / "results" / "smoke") | tree_hashes(project / "paper_figures" / "smoke")
    shutil.rmtree(project / "results" / "smoke")
    shutil.rmtree(project / "paper_figures" / "smoke")
    dvc(project, "repro", "--force")
    assert tree_hashes(project / "results" / "smoke") | tree_hashes(project / "paper_figures" / "smoke") == first

    params = yaml.safe_load((project / "params.yaml").read_text())
    params["profiles"]["smoke"]["method_configs"]["focal"]["z_loss_weight"] = 5.0
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    changed = json.loads(dvc(project, "status", "--json").stdout)
    # The cell, and the identifiability scores that pretrain the same methods' encoders.
    assert set(changed) - {"method-sources"} == {"cell@hopper-params", "identifiability"}, changed
    runs = project / "results" / "smoke" / "runs" / "hopper-params"
    before = tree_hashes(runs)
    log = dvc(project, "repro", "cell@hopper-params").stdout
    assert "focal/seed0: trained and evaluated" in log and "catal/seed0: up to date" in log, log
    after = tree_hashes(runs)
    assert {k for k in before if before[k] != after[k]} == {f"focal/seed0/{name}" for name in (
        "checkpoint.pt", "checkpoint.previous.pt", "losses.csv", "curve.csv", "returns.csv", "codes.npz", "score.json",
        "run.json")}

    # Two seeds, trained as one stacked group per method: each seed still gets its own complete run directory.
    params["profiles"]["smoke"]["seeds"] = 2
    params["profiles"]["smoke"]["metatrain"]["seed_batch"] = 2
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    log = dvc(project, "repro", "cell@hopper-params").stdout
    assert log.count("trained and evaluated (2 stacked seeds)") == 2, log
    for method in ("focal", "catal"):
        for seed in (0, 1):
            assert (runs / method / f"seed{seed}" / "score.json").exists()

    # README's "Adding a method", in a package outside the project: only the new method trains, and a change
    # to its file (not one of dvc.yaml's code deps) retrains it alone.
    package = tmp_path / "userpkg"
    plugin = write_readme_plugin(package)
    params["plugins"] = ["mymethods.mean_decoder"]
    params["methods"] = [*params["methods"], "mean-decoder"]
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    log = dvc(project, "repro", "cell@hopper-params", pythonpath=package).stdout
    assert "mean-decoder/seed1: trained and evaluated" in log and "focal/seed0, " in log, log
    assert log.count("up to date") == 2, log  # focal's and catal's stacked groups
    plugin.write_text(plugin.read_text().replace("latent_dim: int = 4", "latent_dim: int = 3"))
    log = dvc(project, "repro", "cell@hopper-params", pythonpath=package).stdout
    assert "mean-decoder/seed1: trained and evaluated" in log and log.count("up to date") == 2, log
    dvc(project, "repro", "aggregate", pythonpath=package)
    assert "\nmean-decoder,hopper-params," in (project / "results" / "smoke" / "scores.csv").read_text()

    # Editing the plug-in reruns exactly the stages that depend on a method's code: every cell and the
    # identifiability stage, through method_sources.json; nothing else. (`dvc commit` records the present
    # files as up to date, which is all that dvc status compares against: no stage needs to run for it.)
    dvc(project, "commit", "--force", pythonpath=package)
    plugin.write_text(plugin.read_text().replace("latent_dim: int = 3", "latent_dim: int = 2"))
    dvc(project, "repro", "method-sources", pythonpath=package)
    changed = json.loads(dvc(project, "status", "--json", pythonpath=package).stdout)
    families = yaml.safe_load((project / "params.yaml").read_text())["families"]
    assert set(changed) - {"method-sources"} == {*(f"cell@{f}" for f in families), "identifiability"}, changed
    # That the identifiability stage's pool workers load the plug-in too (they once did not, and the stage failed
    # with "unknown method" on any machine with more than one core) is tests/test_plugins.py's check.


def write_readme_plugin(package: Path) -> Path:
    """The README's example method and its registration, as the module ``mymethods.mean_decoder``."""
    readme = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.DOTALL)
    method = next(b for b in blocks if b.startswith("# mymethods/mean_decoder.py"))
    registration = next(b for b in blocks if "register(MethodSpec(" in b)
    (package / "mymethods").mkdir(parents=True)
    (package / "mymethods" / "__init__.py").write_text("")
    path = package / "mymethods" / "mean_decoder.py"
    path.write_text(method + "\n\n" + registration)
    return path


def test_a_malformed_params_file_stops_before_any_stage(tmp_path):
    project = make_project(tmp_path, lambda p: p["profiles"]["smoke"]["metatrain"].update(meta_steps=-5))
    result = subprocess.run([sys.executable, "-m", "benchmark", "use-profile", "smoke"], cwd=project,
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert "params.yaml: profiles.smoke.metatrain.meta_steps: must be at least 1 (got -5)" in result.stderr
    assert not (project / "results" / "smoke").exists()
