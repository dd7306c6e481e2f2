"""The bad-input battery: every user mistake ends with exit status 2 and one line on stderr that names the file
(or the option), and leaves no partial output behind."""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from repo_paths import REPO

from benchmark.cli import main

PARAMS_TEXT = (REPO / "params.yaml").read_text(encoding="utf-8")


def _edited(edit: Callable[[dict], None]) -> str:
    """params.yaml with one structural edit (``edit`` mutates the parsed mapping)."""
    data = yaml.safe_load(PARAMS_TEXT)
    edit(data)
    return yaml.safe_dump(data, sort_keys=False)


def _smoke(data: dict) -> dict:
    return data["profiles"]["smoke"]


def _set(path: str, value: object) -> Callable[[dict], None]:
    """An edit that sets the dotted ``path`` below the smoke profile."""
    def edit(data: dict) -> None:
        node = _smoke(data)
        *parents, last = path.split(".")
        for key in parents:
            node = node[key]
        node[last] = value
    return edit


# (case id, params.yaml text, command line, what the one line must contain)
PARAMS_CASES = [
    ("yaml-syntax", PARAMS_TEXT.replace("families: [", "families: [[", 1), ["tables"], "is not valid YAML"),
    ("yaml-duplicate-key", PARAMS_TEXT.replace("profile: smoke", "profile: smoke\nprofile: mini", 1), ["tables"],
     "duplicate key 'profile'"),
    ("not-a-mapping", "- smoke\n- mini\n", ["tables"], "must be a mapping"),
    ("missing-profiles", _edited(lambda d: d.pop("profiles")), ["tables"], "profiles: is required"),
    ("unknown-top-key", _edited(lambda d: d.update(extra=1)), ["tables"], "extra: unknown key"),
    ("unknown-family", _edited(lambda d: d["families"].append("pong")), ["tables"],
     f"families[{len(yaml.safe_load(PARAMS_TEXT)['families'])}]: unknown family"),
    ("unknown-method", _edited(lambda d: d["methods"].append("maml")), ["tables"],
     f"methods[{len(yaml.safe_load(PARAMS_TEXT)['methods'])}]: unknown method"),
    ("undefined-profile", _edited(lambda d: d.update(profile="huge")), ["tables"], "profile: must name a defined"),
    ("missing-paper-profile", _edited(lambda d: d["profiles"].pop("paper")), ["tables"], "profile 'paper' is missing"),
    ("n-train-zero", _edited(_set("splits.n_train", 0)), ["tables"], "splits.n_train: must be at least 1"),
    ("n-levels-one", _edited(_set("splits.n_levels", 1)), ["tables"], "splits.n_levels: must be at least 2"),
    ("negative-split", _edited(_set("splits.n_ood", -1)), ["tables"], "splits.n_ood: must be a non-negative"),
    ("probe-both-forms", _edited(_set("splits.probes.mass-scale.vary", ["mass"])), ["tables"],
     "give exactly one of 'values' or 'vary'"),
    ("sac-steps-type", _edited(_set("collect.sac_steps", "many")), ["tables"], "collect.sac_steps: must be an integer"),
    ("warmup-too-long", _edited(_set("collect.warmup_steps", 10_000)), ["tables"], "collect.warmup_steps"),
    ("collect-device", _edited(_set("collect.device", "tpu")), ["tables"], "collect.device: must be 'cpu'"),
    ("seed-batch-zero", _edited(_set("metatrain.seed_batch", 0)), ["tables"], "metatrain.seed_batch"),
    ("eval-episodes-zero", _edited(_set("metatrain.eval_episodes", 0)), ["tables"], "metatrain.eval_episodes"),
    ("brac-gamma", _edited(_set("metatrain.brac.gamma", 1.5)), ["tables"], "brac.gamma: must lie in [0, 1)"),
    ("sac-learning-rate", _edited(_set("collect.sac.learning_rate", -1.0)), ["tables"], "sac.learning_rate"),
    ("seeds-zero", _edited(_set("seeds", 0)), ["tables"], "seeds: must be at least 1"),
    ("unknown-curve-set", _edited(_set("curve_sets", ["holdout"])), ["tables"], "curve_sets[0]: unknown test set"),
    ("method-config-not-mapping", _edited(_set("method_configs.catal", 5)), ["tables"],
     "method_configs.catal: must be a mapping"),
    ("plugin-not-importable", _edited(lambda d: d.update(plugins=["no_such_package.methods"])), ["tables"],
     "plugins[0]: cannot be imported"),
    ("method-config-unknown-field", _edited(_set("method_configs.catal", {"lambda_magic": 1.0})),
     ["run-cell", "--family", "ant-dir"], "method_configs.catal.lambda_magic: unknown key"),
    ("negative-width", _edited(_set("method_configs.focal", {"hidden_sizes": [-4, 16]})),
     ["run-cell", "--family", "ant-dir"], "method_configs.focal.hidden_sizes: every entry must be >= 1"),
    ("empty-widths", _edited(_set("method_configs.catal", {"hidden_sizes": []})),
     ["run-cell", "--family", "ant-dir"], "method_configs.catal.hidden_sizes: must list at least one entry"),
    ("negative-learning-rate", _edited(_set("method_configs.pearl", {"learning_rate": -1.0})),
     ["run-cell", "--family", "ant-dir"], "method_configs.pearl.learning_rate: must be > 0"),
    ("zero-latent", _edited(_set("method_configs.csro", {"latent_dim": 0})),
     ["run-cell", "--family", "ant-dir"], "method_configs.csro.latent_dim: must be >= 1"),
    ("nan-weight", _edited(_set("method_configs.catal", {"lambda_cons": float("nan")})),
     ["run-cell", "--family", "ant-dir"], "method_configs.catal.lambda_cons: must be a finite number"),
    ("method-config-fixed-switch", _edited(_set("method_configs.catal-i", {"independence": True})),
     ["run-cell", "--family", "ant-dir"], "method_configs.catal-i.independence: is fixed"),
    # Every list of names refuses a repeat (a repeated family doubled every row of scores.csv).
    ("duplicate-family", _edited(lambda d: d["families"].append(d["families"][0])), ["tables"],
     f"families[{len(yaml.safe_load(PARAMS_TEXT)['families'])}]: is listed twice"),
    ("duplicate-method", _edited(lambda d: d["methods"].append("focal")), ["tables"],
     f"methods[{len(yaml.safe_load(PARAMS_TEXT)['methods'])}]: is listed twice"),
    ("duplicate-plugin", _edited(lambda d: d.update(plugins=["a.b", "a.b"])), ["tables"], "plugins[1]: is listed twice"),
    ("duplicate-curve-set", _edited(_set("curve_sets", ["id", "id"])), ["tables"], "curve_sets[1]: is listed twice"),
    ("duplicate-probe-family", _edited(_set("splits.probes.velocity-only.families",
                                            ["halfcheetah-vel", "halfcheetah-vel"])), ["tables"],
     "velocity-only.families[1]: is listed twice"),
    ("duplicate-probe-value", _edited(_set("splits.probes.mass-scale.values", {"mass": [0.5, 0.5]})), ["tables"],
     "mass-scale.values.mass[1]: is listed twice"),
    # Every factor name is checked against its families (a misspelt one made the probe set vanish).
    ("probe-misspelt-value-factor", _edited(_set("splits.probes.mass-scale.values", {"masss": [0.5, 1.0]})),
     ["tables"], "mass-scale.values.masss: unknown factor of the probe's families"),
    ("probe-misspelt-vary-factor", _edited(_set("splits.probes.velocity-only.vary", ["velocty"])), ["tables"],
     "velocity-only.vary.velocty: unknown factor"),
    ("probe-empty-values", _edited(_set("splits.probes.mass-scale.values", {"mass": []})), ["tables"],
     "mass-scale.values.mass: must list at least one value"),
    # Every profile states its sections (an empty or missing one ran at the paper's sizes, 80 tasks a family).
    ("empty-profile", _edited(lambda d: d["profiles"].update(smoke={})), ["tables"],
     "profiles.smoke: must be a mapping that states"),
    ("missing-profile-section", _edited(lambda d: _smoke(d).pop("splits")), ["tables"],
     "profiles.smoke.splits: is required"),
    ("empty-profile-section", _edited(_set("metatrain", None)), ["tables"],
     "profiles.smoke.metatrain: must not be empty"),
    ("empty-collect-section", _edited(_set("collect", {})), ["tables"], "profiles.smoke.collect: must not be empty"),
    ("negative-root-seed", _edited(_set("seed", -1)), ["tables"], "profiles.smoke.seed: must be a non-negative"),
    ("empty-curve-sets", _edited(_set("curve_sets", [])), ["tables"], "curve_sets: must list at least one"),
    ("empty-test-set", _edited(_set("splits.n_id", 0)), ["tables"], "splits.n_id: must be at least 1"),
    ("negative-reward-scale", _edited(_set("metatrain.brac.reward_scale", -1.0)), ["tables"],
     "brac.reward_scale: must be positive"),
]

CLI_CASES = [
    ("unknown-command", ["explode"], "invalid choice: 'explode'"),
    ("identifiability-no-rows", ["identifiability", "--no-synthetic", "--no-families"],
     "--no-synthetic and --no-families together leave no rows to score"),
    ("selection-missing", ["identifiability", "--no-families", "--selection-dir", "nowhere"],
     "nowhere/chosen.json: missing; run `python -m benchmark testbed-select`"),
    ("selection-steps", ["testbed-select", "--steps", "0"], "--steps: must be an integer of at least 1 (got '0')"),
    ("unknown-option", ["tables", "--colour"], "unrecognized arguments: --colour"),
    ("missing-required", ["tasks"], "the following arguments are required: --family"),
    ("unknown-family-collect", ["collect", "--family", "pong"], "--family: unknown family (got 'pong')"),
    ("unknown-family-run-cell", ["run-cell", "--family", "pong"], "--family: unknown family (got 'pong')"),
    ("unknown-family-train", ["train", "--method", "catal", "--family", "pong", "--seed", "0"],
     "--family: unknown family (got 'pong')"),
    ("unknown-set", ["tasks", "--family", "ant-dir", "--set", "holdout"], "--set: unknown task set"),
    ("unknown-profile", ["tables", "--profile", "huge"], "profile: unknown profile (got 'huge')"),
    ("seed-out-of-range", ["train", "--method", "catal", "--family", "ant-dir", "--seed", "7"],
     "--seed: profile 'smoke' has seeds 0..0"),
    ("method-not-in-grid", ["run-cell", "--family", "ant-dir", "--method", "maml"], "--method"),
    ("unknown-figure", ["figure", "fig9"], "invalid choice: 'fig9'"),
    ("seed-not-integer", ["train", "--method", "catal", "--family", "ant-dir", "--seed", "one"],
     "argument --seed: must be a non-negative integer (got 'one')"),
    ("negative-seed", ["train", "--method", "catal", "--family", "ant-dir", "--seed", "-1"],
     "argument --seed: must be a non-negative integer"),
    # "Not given" is the only way to ask for a default: a given 0 or empty value is refused, never replaced.
    ("episodes-zero", ["rollout", "--episodes", "0"], "argument --episodes: must be an integer of at least 1"),
    # A negative count once ran no episode and wrote a header-only rollout CSV.
    ("episodes-negative", ["rollout", "--episodes", "-1"], "argument --episodes: must be an integer of at least 1"),
    ("empty-profile-option", ["tables", "--profile", ""], "argument --profile: must not be empty"),
    ("empty-tasks-dir", ["rollout", "--tasks-dir", ""], "argument --tasks-dir: must not be empty"),
    ("empty-out", ["rollout", "--out", " "], "argument --out: must not be empty"),
    ("empty-runs-dir", ["train", "--method", "catal", "--family", "ant-dir", "--runs-dir", ""],
     "argument --runs-dir: must not be empty"),
]


def _one_line_error(capsys, argv: list[str], expected: str) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{captured.err}"
    assert lines[0].startswith("error: ") and "Traceback" not in captured.err
    assert expected in lines[0], lines[0]
    return lines[0]


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("text,argv,expected", [c[1:] for c in PARAMS_CASES], ids=[c[0] for c in PARAMS_CASES])
def test_a_bad_params_file_is_one_line_naming_it(tmp_path, monkeypatch, capsys, text, argv, expected):
    params = tmp_path / "params.yaml"
    params.write_text(text, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    before = _files(tmp_path)
    line = _one_line_error(capsys, [*argv, "--params", str(params)], expected)
    assert str(params) in line, f"the message must name the file: {line}"
    if "YAML" in expected:
        assert re.search(r"line \d+, column \d+", line), f"a syntax error names its line and column: {line}"
    assert _files(tmp_path) == before, "a refused command must write nothing"


@pytest.mark.parametrize("argv,expected", [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES])
def test_a_bad_command_line_is_one_line_naming_the_option(tmp_path, monkeypatch, capsys, argv, expected):
    params = tmp_path / "params.yaml"
    params.write_text(PARAMS_TEXT, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    before = _files(tmp_path)
    _one_line_error(capsys, [*argv, "--params", str(params)] if argv[0] not in {"explode"} else argv, expected)
    assert _files(tmp_path) == before


def _manifest(tmp_path: Path, rows: list[dict[str, str]], header: list[str]) -> Path:
    directory = tmp_path / "tasks"
    directory.mkdir()
    with (directory / "ant-dir.csv").open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=header)
        writer.writeheader()
        writer.writerows(rows)
    return directory


@pytest.fixture
def ant_manifest_rows(tmp_path, monkeypatch, capsys) -> tuple[list[dict[str, str]], list[str]]:
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "built"
    assert main(["build-tasks", "--params", str(REPO / "params.yaml"), "--family", "ant-dir",
                 "--out-dir", str(out)]) == 0
    capsys.readouterr()
    with (out / "ant-dir.csv").open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        return list(reader), list(reader.fieldnames or [])


MANIFEST_CASES = [
    ("missing-column", lambda rows, header: ([{k: v for k, v in r.items() if k != "mass"} for r in rows],
                                             [h for h in header if h != "mass"]), "mass"),
    ("non-numeric-factor", lambda rows, header: ([{**rows[0], "mass": "heavy"}, *rows[1:]], header), "heavy"),
    ("non-positive-multiplier", lambda rows, header: ([{**rows[0], "mass": "-1"}, *rows[1:]], header), "mass"),
    ("unknown-set", lambda rows, header: ([{**rows[0], "set": "holdout"}, *rows[1:]], header), "holdout"),
    ("no-train-rows", lambda rows, header: ([r for r in rows if r["set"] != "train"], header), "no 'train' rows"),
    ("no-test-rows", lambda rows, header: ([r for r in rows if r["set"] == "train"], header),
     "no 'recombination' rows"),
    ("no-ood-rows", lambda rows, header: ([r for r in rows if r["set"] != "ood"], header), "no 'ood' rows"),
    ("duplicate-task-id", lambda rows, header: ([rows[0], rows[0], *rows[1:]], header), "duplicate"),
]


@pytest.mark.parametrize("damage,expected", [c[1:] for c in MANIFEST_CASES], ids=[c[0] for c in MANIFEST_CASES])
def test_a_bad_manifest_is_one_line_naming_it(tmp_path, capsys, ant_manifest_rows, damage, expected):
    rows, header = damage(*ant_manifest_rows)
    directory = _manifest(tmp_path, rows, header)
    line = _one_line_error(capsys, ["tasks", "--params", str(REPO / "params.yaml"), "--family", "ant-dir",
                                    "--manifest-dir", str(directory)], expected)
    assert "ant-dir.csv" in line


def test_an_os_error_is_one_line_naming_the_path(tmp_path, monkeypatch, capsys):
    if os.geteuid() == 0:  # root writes through a read-only mode; use a path below a regular file instead
        target = tmp_path / "file"
        target.write_text("x")
        out_dir = target / "tasks"
    else:
        out_dir = tmp_path / "ro"
        out_dir.mkdir()
        out_dir.chmod(0o500)
    monkeypatch.chdir(tmp_path)
    line = _one_line_error(capsys, ["build-tasks", "--params", str(REPO / "params.yaml"), "--family", "ant-dir",
                                    "--out-dir", str(out_dir)], "")
    assert re.search(re.escape(str(tmp_path)), line), line




@pytest.fixture(scope="module")
def collected_hopper(tmp_path_factory) -> Path:
    """A root with ``tasks/hopper-params.csv`` and its tiny collected store ``datasets/hopper-params``."""
    from tiny_data import tiny_hopper_family

    from benchmark.tasks.manifest import write_manifest

    root = tmp_path_factory.mktemp("collected")
    tasks = tiny_hopper_family(root / "datasets" / "hopper-params")
    write_manifest(root / "tasks" / "hopper-params.csv", tasks)
    return root


def _damage_store_file(store: Path) -> None:
    victim = sorted(store.glob("*.npz"))[0]
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    victim.write_bytes(bytes(data))


RUN_CASES = [
    ("store-file-corrupt", lambda root: _damage_store_file(root / "datasets" / "hopper-params"), "train",
     "sha256 does not match"),
    ("store-manifest-missing", lambda root: (root / "datasets" / "hopper-params" / "manifest.json").unlink(),
     "train", "manifest.json"),
    ("store-file-missing", lambda root: sorted((root / "datasets" / "hopper-params").glob("*.npz"))[0].unlink(),
     "train", ".npz"),
    ("run-not-trained", lambda root: None, "evaluate", "no finished checkpoint of this run"),
    ("checkpoint-garbage", lambda root: ((root / "runs" / "hopper-params" / "focal" / "seed0").mkdir(parents=True),
                                         (root / "runs" / "hopper-params" / "focal" / "seed0" / "checkpoint.pt")
                                         .write_bytes(b"garbage")), "evaluate", "no finished checkpoint"),
]


@pytest.mark.parametrize("damage,command,expected", [c[1:] for c in RUN_CASES], ids=[c[0] for c in RUN_CASES])
def test_a_damaged_store_or_run_is_one_line_naming_it(tmp_path, capsys, collected_hopper, damage, command,
                                                      expected):
    import shutil

    root = tmp_path / "root"
    shutil.copytree(collected_hopper, root)
    damage(root)
    before = _files(root)
    line = _one_line_error(capsys, [command, "--params", str(REPO / "params.yaml"), "--method", "focal",
                                    "--family", "hopper-params", "--seed", "0", "--tasks-dir", str(root / "tasks"),
                                    "--store-dir", str(root / "datasets"), "--runs-dir", str(root / "runs")],
                           expected)
    assert str(root) in line, line
    assert [f for f in _files(root) if not f.endswith(".pt")] == [f for f in before if not f.endswith(".pt")]


def test_the_battery_has_at_least_thirty_cases():
    assert len(PARAMS_CASES) + len(CLI_CASES) + len(MANIFEST_CASES) + len(RUN_CASES) + 1 >= 30


def test_an_unallocatable_width_is_one_line_naming_the_params_file(tmp_path, capsys, collected_hopper):
    params = tmp_path / "params.yaml"
    params.write_text(_edited(_set("method_configs.focal", {"hidden_sizes": [10**11]})), encoding="utf-8")
    line = _one_line_error(capsys, ["train", "--params", str(params), "--method", "focal", "--family",
                                    "hopper-params", "--tasks-dir", str(collected_hopper / "tasks"),
                                    "--store-dir", str(collected_hopper / "datasets"), "--runs-dir",
                                    str(tmp_path / "runs")], "out of memory")
    assert str(params) in line and "hidden_sizes" in line
    assert not (tmp_path / "runs" / "hopper-params" / "focal" / "seed0" / "checkpoint.pt").exists()
