"""Stacked seeds against separate runs: the same initial weights, the same losses to rounding, and the same
run directories (resumable, evaluable) as separate runs write."""

from __future__ import annotations

import csv
import dataclasses

import pytest
import torch
from test_training import METHOD_OVERRIDES, run_files
from tiny_data import tiny_hopper_family

from benchmark.common.errors import ConfigError
from benchmark.common.run_files import LOSSES_NAME, SCORE_NAME
from benchmark.learning.config import BRACConfig, MetaTrainConfig
from benchmark.learning.registry import METHODS, parse_method_config
from benchmark.learning.stacked_seeds import StackedSeedsTrainer
from benchmark.pipeline.grid import seed_groups
from benchmark.pipeline.runs import build_trainer, evaluate_run, is_evaluated, load_trained

SEEDS = 3
# At least 50 iterations (PEARL has no pretraining phase), crossing every phase: generator (CORRO) or encoder
# pretraining, behaviour cloning, BRAC.
FIFTY_STEPS = MetaTrainConfig(pretrain_steps=10, behaviour_steps=10, meta_steps=40, meta_batch_tasks=3,
                              context_size=8, batch_per_task=8, eval_every=20, eval_episodes=1, score_last_k=1,
                              checkpoint_every=100, log_every=1, brac=BRACConfig(hidden_sizes=(16, 16)),
                              seed_batch=SEEDS)
LOSS_TOLERANCE = 1e-4
"""Largest allowed |stacked - separate| / (|separate| + 1e-3) of any logged loss over the 50 steps. Stacked and
separate runs differ only in the summation order of matrix products (float32 rounding, ~1e-7 relative per
step); measured over all nine methods: at most 1e-5."""
METHOD_CASES = [(name, None) for name in METHODS] + [("catal", {"dual_alpha": True, "alpha": 0.5})]


@pytest.fixture(scope="module")
def hopper(tmp_path_factory):
    store = tmp_path_factory.mktemp("stacked") / "store"
    return tiny_hopper_family(store), store


def runs_of(hopper, root, method="catal", config=FIFTY_STEPS, seeds=range(SEEDS)):
    tasks, store = hopper
    method_config = parse_method_config(method, METHOD_OVERRIDES.get(method))
    return [build_trainer(method, method_config, tasks, store, config, profile_seed=0, seed_index=s,
                          run_dir=root / f"seed{s}", curve_sets=("id",)) for s in seeds]


def losses(run_dir) -> dict[tuple[str, str], float]:
    with open(run_dir / LOSSES_NAME) as handle:
        return {(row["iteration"], row["loss"]): float(row["value"]) for row in csv.DictReader(handle)}


def test_each_stacked_seed_starts_from_the_weights_of_its_separate_run(hopper, tmp_path):
    separate = runs_of(hopper, tmp_path / "separate")
    stacked = StackedSeedsTrainer(runs_of(hopper, tmp_path / "stacked"))
    names = [name for name, _ in stacked.networks.named_parameters()]
    assert len(names) > 20 and set(names) == set(stacked.stacked_parameters)
    for index, run in enumerate(separate):
        own = dict(run.encoder.named_parameters(prefix="encoder")) | dict(run.brac.named_parameters(prefix="brac"))
        for name in names:
            assert torch.equal(stacked.stacked_parameters[name][index], own[name]), name
    # Different seeds do start from different weights.
    assert not torch.equal(*(stacked.stacked_parameters["brac.actor.net.0.weight"][i] for i in (0, 1)))


@pytest.mark.parametrize(("method", "brac_overrides"), METHOD_CASES,
                         ids=[m if o is None else f"{m}-dual-alpha" for m, o in METHOD_CASES])
def test_stacked_seeds_log_the_losses_of_separate_runs_over_50_steps(hopper, tmp_path, method, brac_overrides):
    config = FIFTY_STEPS
    if brac_overrides is not None:
        config = dataclasses.replace(config, brac=dataclasses.replace(config.brac, **brac_overrides))
    for run in runs_of(hopper, tmp_path / "separate", method, config):
        run.train()
    StackedSeedsTrainer(runs_of(hopper, tmp_path / "stacked", method, config)).train()
    for seed in range(SEEDS):
        separate, stacked = losses(tmp_path / "separate" / f"seed{seed}"), losses(tmp_path / "stacked" / f"seed{seed}")
        assert stacked.keys() == separate.keys()
        first_fifty = {k: v for k, v in separate.items() if int(k[0]) < 50}
        assert {int(i) for i, _ in first_fifty} == set(range(50))
        worst = max(abs(stacked[k] - v) / (abs(v) + 1e-3) for k, v in first_fifty.items())
        assert worst < LOSS_TOLERANCE, (seed, worst)


def test_a_killed_stacked_group_resumes_to_the_files_of_an_uninterrupted_one(hopper, tmp_path):
    config = dataclasses.replace(FIFTY_STEPS, pretrain_steps=4, behaviour_steps=4, meta_steps=8, eval_every=4,
                                 checkpoint_every=3, seed_batch=2)
    StackedSeedsTrainer(runs_of(hopper, tmp_path / "whole", config=config, seeds=range(2))).train()

    def die_at_ten(iteration: int) -> None:
        if iteration == 10:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        StackedSeedsTrainer(runs_of(hopper, tmp_path / "killed", config=config, seeds=range(2))).train(die_at_ten)
    resumed = StackedSeedsTrainer(runs_of(hopper, tmp_path / "killed", config=config, seeds=range(2)))
    assert resumed.try_resume(log=lambda _: None) and resumed.iteration == 9
    resumed.train()
    for seed in range(2):
        assert run_files(tmp_path / "killed" / f"seed{seed}") == run_files(tmp_path / "whole" / f"seed{seed}")

    # Each member directory is an ordinary finished run: a separate trainer loads and evaluates it.
    run = load_trained(runs_of(hopper, tmp_path / "whole", config=config, seeds=[1])[0], log=lambda _: None)
    evaluate_run(run, *hopper)
    assert (tmp_path / "whole" / "seed1" / SCORE_NAME).exists() and is_evaluated(run)


def test_a_group_whose_checkpoints_disagree_starts_from_scratch(hopper, tmp_path):
    config = dataclasses.replace(FIFTY_STEPS, pretrain_steps=4, behaviour_steps=4, meta_steps=8, eval_every=4,
                                 checkpoint_every=3, seed_batch=2)
    StackedSeedsTrainer(runs_of(hopper, tmp_path, config=config, seeds=range(2))).train()
    for name in ("checkpoint.pt", "checkpoint.previous.pt"):  # as if killed between the members' first writes
        (tmp_path / "seed1" / name).unlink()
    messages: list[str] = []
    group = StackedSeedsTrainer(runs_of(hopper, tmp_path, config=config, seeds=range(2)))
    assert not group.try_resume(log=messages.append) and group.iteration == 0
    assert any("disagree" in m for m in messages)


def test_only_runs_that_differ_in_their_seed_are_stacked(hopper, tmp_path):
    catal = runs_of(hopper, tmp_path / "catal", seeds=[0])
    focal = runs_of(hopper, tmp_path / "focal", method="focal", seeds=[1])
    with pytest.raises(ValueError, match="differ in more than their seed"):
        StackedSeedsTrainer(catal + focal)


def test_a_cells_seeds_are_grouped_consecutively():
    assert seed_groups(5, 2) == [(0, 1), (2, 3), (4,)]
    assert seed_groups(3, 1) == [(0,), (1,), (2,)]
    assert seed_groups(3, 5) == [(0, 1, 2)]


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error of a machine without a GPU")
def test_a_gpu_device_on_a_machine_without_one_is_a_config_error(hopper, tmp_path):
    with pytest.raises(ConfigError, match="metatrain.device"):
        runs_of(hopper, tmp_path, config=dataclasses.replace(FIFTY_STEPS, device="cuda"), seeds=[0])


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("method", list(METHODS))
def test_every_training_path_runs_on_a_gpu(hopper, tmp_path, method):
    """Separate and stacked meta-training, and the evaluation, with ``device=cuda``."""
    config = dataclasses.replace(FIFTY_STEPS, device="cuda", seed_batch=2)
    separate = runs_of(hopper, tmp_path / "separate", method, config, seeds=[0])[0]
    separate.train()
    evaluate_run(separate, *hopper)
    StackedSeedsTrainer(runs_of(hopper, tmp_path / "stacked", method, config, seeds=range(2))).train()
    assert separate.brac.actor.net[0].weight.device.type == "cuda"
    assert (tmp_path / "stacked" / "seed1" / LOSSES_NAME).exists()


def test_the_train_command_trains_a_seeds_whole_stacked_group(hopper, tmp_path, capsys):
    import yaml
    from repo_paths import REPO

    from benchmark.cli import main
    from benchmark.tasks.manifest import write_manifest

    tasks, store = hopper
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    smoke = raw["profiles"]["smoke"]
    smoke["seeds"] = 3
    smoke["metatrain"].update(pretrain_steps=4, behaviour_steps=4, meta_steps=8, eval_every=4, seed_batch=2,
                              brac={"hidden_sizes": [16, 16]})
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    write_manifest(tmp_path / "tasks" / "hopper-params.csv", tasks)
    (tmp_path / "datasets").mkdir()
    (tmp_path / "datasets" / "hopper-params").symlink_to(store)  # the layout --store-dir expects
    run = ["--params", str(tmp_path / "params.yaml"), "--profile", "smoke", "--method", "focal",
           "--family", "hopper-params", "--tasks-dir", str(tmp_path / "tasks"), "--store-dir", str(tmp_path / "datasets"),
           "--runs-dir", str(tmp_path / "runs")]
    assert main(["train", *run, "--seed", "1"]) == 0
    out = capsys.readouterr().out
    runs = tmp_path / "runs" / "hopper-params" / "focal"
    assert "seed0: trained" in out and "seed1: trained" in out  # seeds 0 and 1 are one group
    assert not (runs / "seed2").exists()
    assert main(["evaluate", *run, "--seed", "0"]) == 0
    assert (runs / "seed0" / SCORE_NAME).exists()
