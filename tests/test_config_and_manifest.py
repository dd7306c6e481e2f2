"""Malformed params files and manifests are refused with errors that name the file, the field and the rule."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from repo_paths import REPO

from benchmark.common.errors import ConfigError
from benchmark.pipeline.config import load_params
from benchmark.tasks.families import get_family
from benchmark.tasks.manifest import make_task, manifest_text, read_manifest, read_manifests, write_manifest
from benchmark.tasks.splits import build_family_tasks


def test_project_params_define_every_profile(params):
    assert {"smoke", "mini", "paper"} <= set(params.profiles)
    assert params.profile == "smoke"
    paper = params.selected("paper").splits
    assert (paper.n_train, paper.n_recombination, paper.n_id, paper.n_ood) == (20, 20, 20, 20)


def write_params(tmp_path: Path, mutate) -> Path:
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    mutate(raw)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_every_param_a_dvc_stage_reads_is_in_every_profile():
    """DVC refuses a stage whose params key is missing from params.yaml, even where the dataclass has a
    default: every key dvc.yaml names under ``profiles.${profile}`` must be written out in each profile."""
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    for name, stage in stages.items():
        for key in stage.get("do", stage).get("params", []):
            for profile in raw["profiles"]:
                node = raw
                for part in key.replace("${profile}", profile).split("."):
                    assert isinstance(node, dict) and part in node, (
                        f"dvc.yaml stage {name} reads {key}, which profile {profile} does not set")
                    node = node[part]


@pytest.mark.parametrize("mutate,message", [
    (lambda r: r["profiles"]["smoke"]["splits"].update(n_train="four"),
     r"profiles\.smoke\.splits\.n_train: must be an integer \(got 'four'\)"),
    (lambda r: r["profiles"]["smoke"]["splits"].update(n_trian=4),
     r"profiles\.smoke\.splits\.n_trian: unknown key; allowed: decimals, n_id"),
    (lambda r: r["profiles"]["smoke"]["splits"].update(n_ood=-1),
     r"profiles\.smoke\.splits\.n_ood: must be a non-negative integer \(got -1\)"),
    (lambda r: r.update(families=["halfcheetah-vel", "cheetah"]),
     r"families\[1\]: unknown family \(got 'cheetah'\); allowed: ant-dir"),
    (lambda r: r.update(profile="huge"), r"profile: must name a defined profile \(got 'huge'\)"),
    (lambda r: r["profiles"].pop("mini"), r"profiles: profile 'mini' is missing"),
    (lambda r: r["profiles"]["smoke"]["splits"]["probes"]["mass-scale"].update(vary=["mass"]),
     r"probes\.mass-scale: give exactly one of 'values' or 'vary'"),
    (lambda r: r["profiles"]["smoke"]["splits"]["probes"]["mass-scale"].update(families=["moon"]),
     r"probes\.mass-scale\.families\[0\]: unknown family"),
    (lambda r: r["profiles"]["smoke"].update(seed=1.5), r"profiles\.smoke\.seed: must be an integer"),
    (lambda r: r["profiles"]["smoke"]["splits"].pop("n_train"),
     r"profiles\.smoke\.splits\.n_train: is required \(a missing size would silently be the paper's 20 tasks\)"),
    (lambda r: r["profiles"]["mini"].update(identifiability_steps=0),
     r"profiles\.mini\.identifiability_steps: must be at least 1 \(0 would score untrained encoders"),
    (lambda r: r["profiles"]["smoke"]["metatrain"].update(seed_batch=0),
     r"profiles\.smoke\.metatrain\.seed_batch: must be at least 1"),
    (lambda r: r["profiles"]["mini"].update(familywise="bonferroni"), r"profiles.mini.familywise: must be 'holm' or 'bh'"),
    (lambda r: r["profiles"]["mini"]["metatrain"].update(device="tpu"),
     r"profiles\.mini\.metatrain\.device: must be 'cpu', 'cuda' or 'cuda:N' \(got 'tpu'\)"),
    (lambda r: r["profiles"]["paper"]["collect"].update(device="gpu"),
     r"profiles\.paper\.collect\.device: must be 'cpu', 'cuda' or 'cuda:N'"),
])
def test_bad_params_are_refused(tmp_path, mutate, message):
    path = write_params(tmp_path, mutate)
    with pytest.raises(ConfigError, match=message) as info:
        load_params(path)
    assert str(path) in str(info.value)


def test_too_few_sac_steps_are_refused_unless_every_family_can_end_its_episodes_early(tmp_path):
    """200-step episodes that never end early need n_trajectories x 200 steps; walker's falls may need fewer, and
    the collector refuses a task that completed too few."""
    def short(families):
        def mutate(raw):
            raw["families"] = families
            raw["profiles"]["smoke"]["collect"].update(sac_steps=300, warmup_steps=200, n_trajectories=2)
        return mutate
    with pytest.raises(ConfigError, match=r"profiles\.smoke\.collect\.sac_steps: must be at least n_trajectories x 200"):
        load_params(write_params(tmp_path, short(["walker-params", "hopper-params"])))
    assert load_params(write_params(tmp_path, short(["walker-params"]))).profiles["smoke"].collect.sac_steps == 300


def test_a_derived_profile_merges_its_parent_and_overrides_only_what_it_names(tmp_path):
    """YAML merge keys: ``paper-shapes`` is ``paper`` with step counts cut, so every size it does not name is
    paper's (and cannot drift); a key repeated beside the merge is an override, a key repeated twice is refused."""
    params = load_params(REPO / "params.yaml")
    paper, shapes = params.profiles["paper"], params.profiles["paper-shapes"]
    assert shapes.splits == paper.splits and shapes.seeds == paper.seeds == 5
    assert shapes.collect.n_trajectories == 200 and shapes.collect.sac == paper.collect.sac
    assert (shapes.metatrain.meta_batch_tasks, shapes.metatrain.batch_per_task, shapes.metatrain.brac) == (
        paper.metatrain.meta_batch_tasks, paper.metatrain.batch_per_task, paper.metatrain.brac)
    assert shapes.metatrain.meta_steps < paper.metatrain.meta_steps
    assert shapes.collect.sac_steps - shapes.collect.warmup_steps < paper.collect.sac_steps
    path = tmp_path / "params.yaml"
    text = (REPO / "params.yaml").read_text()
    path.write_text(text.replace("      meta_steps: 60\n", "      meta_steps: 60\n      meta_steps: 70\n"))
    with pytest.raises(ConfigError, match=r"duplicate key 'meta_steps'"):
        load_params(path)


def test_unparsable_and_missing_params(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("profile: [smoke\n")
    with pytest.raises(ConfigError, match="is not valid YAML"):
        load_params(path)
    with pytest.raises(ConfigError, match="file not found"):
        load_params(tmp_path / "absent.yaml")


def test_probe_with_a_factor_the_family_lacks_is_refused(tmp_path):
    def mutate(raw):
        raw["profiles"]["smoke"]["splits"]["probes"]["bad"] = {"families": ["hopper-params"], "vary": ["velocity"],
                                                              "n_tasks": 2}
    with pytest.raises(ConfigError, match=r"probes\.bad\.vary\.velocity: unknown factor"):
        load_params(write_params(tmp_path, mutate))
    # The split generator refuses it too, for a config built without params.yaml.
    from benchmark.tasks.config import ProbeConfig, SplitConfig

    splits = SplitConfig(probes={"bad": ProbeConfig(families=("hopper-params",), vary=("velocity",), n_tasks=2)})
    with pytest.raises(Exception, match="no factor 'velocity'"):
        build_family_tasks(get_family("hopper-params"), splits, 0)


@pytest.fixture
def manifest(tmp_path, params):
    profile = params.selected("smoke")
    tasks = build_family_tasks(get_family("ant-dir"), profile.splits, profile.seed)
    path = tmp_path / "ant-dir.csv"
    write_manifest(path, tasks)
    return path, tasks


def test_manifest_round_trip_is_exact(manifest):
    path, tasks = manifest
    assert read_manifest(path) == tasks
    assert manifest_text(read_manifest(path)) == path.read_text()


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("old,new,message", [
    ("task_id,family,set", "id,family,set", r"header: must start with task_id,family,set"),
    ("direction,mass,friction", "direction,mass,damping", r"header: factor columns of 'ant-dir' must be"),
    (",1.0,", ",heavy,", r"row \d+: mass: must be a number \(got 'heavy'\)"),
    (",1.0,", ",-1.0,", r"row \d+: mass: factor 'mass' is a multiplier and must be a positive number"),
    (",1.0,", ",nan,", r"mass: factor 'mass' must be finite"),
    ("ant-dir/train/001,ant-dir,train", "ant-dir/train/000,ant-dir,train", r"row 3: task_id: duplicate task id"),
    ("ant-dir/train/001,ant-dir,train", "ant-dir/train/001,ant-dir,holdout", r"row 3: set: unknown task set"),
    ("ant-dir/train/001,ant-dir,", "ant-dir/train/001,hopper-params,", r"row 3: family: a manifest holds one"),
])
def test_malformed_manifest_is_refused(manifest, old, new, message):
    path, _ = manifest
    edit(path, old, new)
    with pytest.raises(ConfigError, match=message) as info:
        read_manifest(path)
    assert str(path) in str(info.value)


def test_truncated_manifest_rows_are_refused(manifest):
    path, _ = manifest
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:3] + [lines[3].rsplit(",", 1)[0]]) + "\n")
    with pytest.raises(ConfigError, match=r"row 4: has 5 cells, the header has 6"):
        read_manifest(path)
    path.write_text(lines[0] + "\n")
    with pytest.raises(ConfigError, match="header but no tasks"):
        read_manifest(path)


def test_task_ids_must_be_unique_across_manifests(manifest, tmp_path):
    path, _ = manifest
    copy = tmp_path / "copy.csv"
    copy.write_text(path.read_text())
    with pytest.raises(ConfigError, match="task id appears in two manifests"):
        read_manifests([path, copy])


@pytest.mark.parametrize("factors,message", [
    ({"velocity": 1.0, "mass": 1.0}, "missing factor 'friction'"),
    ({"velocity": 1.0, "mass": 1.0, "friction": 1.0, "gravity": 2.0}, "unknown factor 'gravity'"),
    ({"velocity": 1.0, "mass": 0.0, "friction": 1.0}, "must be a positive number"),
])
def test_make_task_validates_factors(factors, message):
    with pytest.raises(ConfigError, match=message):
        make_task("halfcheetah-vel", "train", 0, factors)
