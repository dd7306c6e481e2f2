"""The command line: help for every command, tables, the tasks and rollout stages, and clean user errors."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys

import pytest
from repo_paths import REPO

from benchmark.cli import build_parser, main
from benchmark.tasks.manifest import read_manifest

COMMANDS = ["families", "tasks", "build-tasks", "rollout", "collect", "train", "evaluate", "run-cell", "aggregate",
            "tables", "statistics", "report", "use-profile", "cost", "speed"]


def test_every_command_has_help(capsys):
    for command in [[], *([c] for c in COMMANDS)]:
        with pytest.raises(SystemExit) as exit_info:
            build_parser().parse_args([*command, "--help"])
        assert exit_info.value.code == 0
        assert "usage:" in capsys.readouterr().out


def test_module_entry_point_runs():
    result = subprocess.run([sys.executable, "-m", "benchmark", "--help"], capture_output=True, text=True, cwd=REPO)
    assert result.returncode == 0 and "build-tasks" in result.stdout


def test_tasks_prints_the_requested_set(capsys):
    assert main(["tasks", "--params", str(REPO / "params.yaml"), "--family", "ant-dir", "--set", "ood"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["task_id", "set", "direction", "mass", "friction"]
    assert len(out) == 2 + 2 and all(" ood " in line for line in out[2:])


@pytest.mark.parametrize("argv,message", [
    (["tasks", "--family", "cheetah"], "--family: unknown family (got 'cheetah'); allowed: ant-dir"),
    (["tasks", "--family", "ant-dir", "--set", "holdout"], "--set: unknown task set (got 'holdout')"),
    (["tasks", "--family", "ant-dir", "--set", "probe-velocity-only"], "no tasks of family 'ant-dir'"),
    (["tasks", "--family", "ant-dir", "--profile", "huge"], "profile: unknown profile (got 'huge')"),
    (["use-profile", "huge"], "profile: unknown profile (got 'huge')"),
])
def test_user_errors_exit_2_with_one_line(capsys, argv, message):
    argv = [*argv, "--params", str(REPO / "params.yaml")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_build_tasks_then_rollout(tmp_path, capsys):
    params = str(REPO / "params.yaml")
    assert main(["build-tasks", "--params", params, "--family", "hopper-params", "--out-dir", str(tmp_path)]) == 0
    tasks = read_manifest(tmp_path / "hopper-params.csv")
    out = tmp_path / "rollouts.csv"
    assert main(["rollout", "--params", params, "--family", "hopper-params", "--tasks-dir", str(tmp_path),
                 "--out", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [r["task_id"] for r in rows] == [t.task_id for t in tasks]
    assert all(1 <= int(r["length"]) <= 200 for r in rows)
    first = out.read_bytes()
    assert main(["rollout", "--params", params, "--family", "hopper-params", "--tasks-dir", str(tmp_path),
                 "--out", str(out)]) == 0
    assert out.read_bytes() == first, "the rollout stage is deterministic"


def test_use_profile_rewrites_only_the_profile_line(tmp_path):
    path = tmp_path / "params.yaml"
    shutil.copy(REPO / "params.yaml", path)
    before = path.read_text()
    assert main(["use-profile", "mini", "--params", str(path)]) == 0
    after = path.read_text()
    assert "profile: mini" in after
    assert after.replace("profile: mini", "profile: smoke", 1) == before


def test_with_profile_publishes_the_lock_and_restores_the_params_file(tmp_path, monkeypatch) -> None:
    """make replicate's form: the option after PROFILE, then -- and the command; the command sees PROFILE."""
    shutil.copyfile(REPO / "params.yaml", tmp_path / "params.yaml")
    original = (tmp_path / "params.yaml").read_text()
    (tmp_path / "results" / "mini").mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    # The command writes the lock DVC would write, recording the profile it ran under.
    record = "import re; open('dvc.lock', 'w').write(re.search('^profile: (.*)$', open('params.yaml').read(), re.M)[1])"
    assert main(["with-profile", "mini", "--publish-lock", "--", sys.executable, "-c", record]) == 0
    assert (tmp_path / "results" / "mini" / "dvc.lock").read_text() == "mini"
    assert (tmp_path / "params.yaml").read_text() == original
    assert main(["with-profile", "mini", "--publish", "--", sys.executable, "-c", "pass"]) == 2


def test_a_killed_with_profile_leaves_the_params_file_as_it_was(tmp_path) -> None:
    """kill -9 gives with-profile no chance to restore params.yaml: the next command of the suite does."""
    import os
    import signal
    import time

    shutil.copyfile(REPO / "params.yaml", tmp_path / "params.yaml")
    original = (tmp_path / "params.yaml").read_text()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    switch = subprocess.Popen([sys.executable, "-m", "benchmark", "with-profile", "mini", "--", sys.executable, "-c",
                               "import time; time.sleep(60)"], cwd=tmp_path, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while "profile: mini" not in (tmp_path / "params.yaml").read_text():
            assert time.monotonic() < deadline, "with-profile never switched the file"
            time.sleep(0.05)
        # While it runs, its own stages read the file: nothing is restored under them.
        busy = subprocess.run([sys.executable, "-m", "benchmark", "tasks", "--family", "ant-dir", "--set", "ood"],
                              cwd=tmp_path, env=env, capture_output=True, text=True)
        assert busy.returncode == 0 and "restored" not in busy.stderr
        assert "profile: mini" in (tmp_path / "params.yaml").read_text()
    finally:
        os.killpg(switch.pid, signal.SIGKILL)
        switch.wait()
    assert (tmp_path / "params.yaml").read_text() != original  # the kill left it switched ...
    after = subprocess.run([sys.executable, "-m", "benchmark", "tasks", "--family", "ant-dir", "--set", "ood"],
                           cwd=tmp_path, env=env, capture_output=True, text=True)
    assert after.returncode == 0, after.stderr
    assert "restored after an interrupted with-profile" in after.stderr
    assert (tmp_path / "params.yaml").read_text() == original  # ... and the next command put it back
    assert not (tmp_path / ".params.yaml.with-profile").exists()


def _dead_switch(tmp_path):
    """params.yaml switched to mini by a with-profile whose process is gone (its journal left behind)."""
    import json

    from benchmark.pipeline import profile_switch

    path = tmp_path / "params.yaml"
    shutil.copyfile(REPO / "params.yaml", path)
    original = path.read_text()
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    profile_switch.journal_path(path).write_text(json.dumps(
        {"pid": gone.pid, "original": original, "original_profile": "smoke", "profile": "mini"}))
    path.write_text(profile_switch.with_profile(original, "mini"))
    return path, original


def test_after_a_killed_with_profile_an_edit_made_since_is_never_overwritten(tmp_path, monkeypatch, capsys):
    """The journal holds the text from before the switch: restoring it over an edit made since would lose the
    edit. Every command refuses in one line instead, and use-profile resolves it, keeping the edit."""
    from benchmark.cli import main
    from benchmark.pipeline import profile_switch

    path, original = _dead_switch(tmp_path)
    edited = path.read_text().replace("familywise: holm", "familywise: bh", 1)
    path.write_text(edited)
    monkeypatch.chdir(tmp_path)
    assert main(["tasks", "--family", "ant-dir", "--set", "ood"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "edited since an interrupted with-profile" in err
    number = next(i for i, line in enumerate(edited.splitlines(), 1) if "familywise: bh" in line)
    assert "from smoke to mini" in err and "use-profile smoke" in err
    assert f"line {number} differs from what the switch wrote" in err
    assert path.read_text() == edited
    assert main(["use-profile", "smoke"]) == 0
    assert "cleared the journal" in capsys.readouterr().out
    assert path.read_text() == profile_switch.with_profile(edited, "smoke") != original
    assert not profile_switch.journal_path(path).exists()


def test_a_dvc_stage_after_a_killed_with_profile_fails_in_one_line_and_changes_nothing(tmp_path, monkeypatch):
    """DVC has read the switched profile's parameters by the time a stage runs: restoring the file under it would
    leave dvc.lock disagreeing with params.yaml, so the stage stops instead."""
    from benchmark.common.errors import CatalBenchError
    from benchmark.pipeline import profile_switch

    path, _ = _dead_switch(tmp_path)
    switched = path.read_text()
    monkeypatch.setenv("DVC_STAGE", "tasks@ant-dir")
    with pytest.raises(CatalBenchError, match="left profile 'mini' selected instead of 'smoke'") as raised:
        profile_switch.recover(path)
    assert "\n" not in str(raised.value) and path.read_text() == switched
    assert profile_switch.journal_path(path).exists()
