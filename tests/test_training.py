"""Meta-training and meta-testing: determinism, resume, the NaN guard, BRAC's KL, and every method end to end."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from tiny_data import tiny_hopper_family

from benchmark.analysis.aggregate import gather
from benchmark.common.errors import DataIntegrityError, TrainingDivergedError
from benchmark.common.run_files import CHECKPOINT_NAME, CURVE_NAME, LOSSES_NAME, PREVIOUS_CHECKPOINT_NAME
from benchmark.learning.brac import BRAC, TanhGaussianPolicy, kl_estimate
from benchmark.learning.config import BRACConfig, MetaTrainConfig
from benchmark.learning.optim import Adam
from benchmark.learning.registry import METHODS, parse_method_config
from benchmark.pipeline.runs import (
    CODES_NAME,
    RETURNS_NAME,
    SCORE_NAME,
    build_trainer,
    evaluate_run,
    is_evaluated,
    load_trained,
)

TINY_TRAIN = MetaTrainConfig(pretrain_steps=4, behaviour_steps=4, meta_steps=8, meta_batch_tasks=3, context_size=8,
                             batch_per_task=8, eval_every=4, eval_episodes=1, score_last_k=2, checkpoint_every=3,
                             log_every=1, brac=BRACConfig(hidden_sizes=(16, 16)))
# Tiny networks for every method, so the whole registry trains in seconds.
SMALL = {"hidden_sizes": [16, 16]}
METHOD_OVERRIDES = {
    **{name: {**SMALL, "decoder_hidden_sizes": [16, 16]} for name in METHODS if name.startswith("catal")},
    "pearl": SMALL, "focal": SMALL, "csro": {**SMALL, "club_hidden_sizes": [16, 16]},
    "corro": {"generator_steps": 3},
}


@pytest.fixture(scope="module")
def smoke_family(tmp_path_factory):
    """Hopper tasks (3 train, 1 per test set) with tiny offline datasets."""
    store = tmp_path_factory.mktemp("family") / "store"
    return tiny_hopper_family(store), store


def trainer_for(smoke_family, run_dir, method="catal", config=TINY_TRAIN, seed_index=0):
    tasks, store = smoke_family
    method_config = parse_method_config(method, METHOD_OVERRIDES.get(method))
    return build_trainer(method, method_config, tasks, store, config, profile_seed=0, seed_index=seed_index,
                         run_dir=run_dir, curve_sets=("recombination", "id", "ood"))


def run_files(run_dir):
    return {p.name: p.read_bytes() for p in sorted(run_dir.iterdir())}


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_trains_and_evaluates(smoke_family, tmp_path, method):
    trainer = trainer_for(smoke_family, tmp_path, method)
    trainer.train()
    scores = evaluate_run(trainer, *smoke_family)
    assert set(scores) == {"recombination", "id", "ood"}
    assert all(np.isfinite(v["last"]) and np.isfinite(v["mean_last_k"]) for v in scores.values())
    for name in (CHECKPOINT_NAME, LOSSES_NAME, CURVE_NAME, RETURNS_NAME, CODES_NAME, SCORE_NAME):
        assert (tmp_path / name).exists()
    phases = {line.split(",")[1] for line in (tmp_path / LOSSES_NAME).read_text().splitlines()[1:]}
    assert {"behaviour", "meta"} <= phases
    with np.load(tmp_path / CODES_NAME) as codes:
        episodes = codes["episode"] >= 0
        assert codes["z"][episodes].shape == (3, trainer.encoder.latent_dim)  # one per test task and episode
        # and at least one code per test task from its offline data cut into disjoint contexts
        assert set(codes["task_id"][~episodes]) == set(codes["task_id"][episodes])
        assert len(codes["policy_dims"]) == trainer.encoder.policy_input_dim


def test_final_evaluation_equals_the_curves_last_point(smoke_family, tmp_path):
    trainer = trainer_for(smoke_family, tmp_path)
    trainer.train()
    evaluate_run(trainer, *smoke_family)
    final = {line.split(",")[1]: float(line.split(",")[3]) for line in
             (tmp_path / RETURNS_NAME).read_text().splitlines()[1:]}
    last = {line.split(",")[2]: float(line.split(",")[4]) for line in
            (tmp_path / CURVE_NAME).read_text().splitlines()[1:] if line.startswith(f"{TINY_TRAIN.meta_steps},")}
    assert last == final


def test_two_runs_with_one_seed_are_identical(smoke_family, tmp_path):
    for name in ("a", "b"):
        trainer = trainer_for(smoke_family, tmp_path / name)
        trainer.train()
        evaluate_run(trainer, *smoke_family)
    assert run_files(tmp_path / "a") == run_files(tmp_path / "b")
    other = trainer_for(smoke_family, tmp_path / "c", seed_index=1)
    other.train()
    assert (tmp_path / "c" / CHECKPOINT_NAME).read_bytes() != (tmp_path / "a" / CHECKPOINT_NAME).read_bytes()


class Killed(Exception):
    pass


@pytest.mark.parametrize("kill_at", [2, 5, 7, 11])  # before any checkpoint, pretraining, cloning, BRAC
def test_resume_after_a_kill_equals_an_uninterrupted_run(smoke_family, tmp_path, kill_at):
    uninterrupted = trainer_for(smoke_family, tmp_path / "full", "pearl")
    uninterrupted.train()

    def kill(iteration):
        if iteration == kill_at:
            raise Killed

    interrupted = trainer_for(smoke_family, tmp_path / "killed", "pearl")
    with pytest.raises(Killed):
        interrupted.train(on_iteration=kill)
    torch.manual_seed(12345)  # whatever the process did meanwhile must not matter
    resumed = trainer_for(smoke_family, tmp_path / "killed", "pearl")
    checkpoints = {i for i in range(1, kill_at + 1) if i % TINY_TRAIN.checkpoint_every == 0} | \
        {span.stop for span in resumed.schedule if span.stop <= kill_at}
    assert resumed.try_resume(lambda _: None) == bool(checkpoints)
    assert resumed.iteration == max(checkpoints, default=0)
    resumed.train()
    assert run_files(tmp_path / "killed") == run_files(tmp_path / "full")


@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_a_damaged_checkpoint_falls_back_to_the_previous_one(smoke_family, tmp_path, damage):
    """A damaged last checkpoint is reported in one line; the run resumes from the one before and still ends
    with the files of an undisturbed run."""
    full = trainer_for(smoke_family, tmp_path / "full", "pearl")
    full.train()

    def kill(iteration):
        if iteration == 7:
            raise Killed

    with pytest.raises(Killed):
        trainer_for(smoke_family, tmp_path / "run", "pearl").train(on_iteration=kill)
    last = tmp_path / "run" / CHECKPOINT_NAME
    last.write_bytes(last.read_bytes()[:100] if damage == "truncated" else b"not a checkpoint")
    messages = []
    resumed = trainer_for(smoke_family, tmp_path / "run", "pearl")
    assert resumed.try_resume(messages.append)
    assert "unreadable checkpoint" in messages[0] and PREVIOUS_CHECKPOINT_NAME in messages[0]
    assert len(messages[0].splitlines()) == 1
    assert resumed.iteration < 7
    resumed.train()
    assert run_files(tmp_path / "run") == run_files(tmp_path / "full")

    (tmp_path / "run" / CHECKPOINT_NAME).write_bytes(b"x")
    (tmp_path / "run" / PREVIOUS_CHECKPOINT_NAME).write_bytes(b"y")
    messages.clear()
    assert not trainer_for(smoke_family, tmp_path / "run", "pearl").try_resume(messages.append)
    assert "from scratch" in messages[-1]


def test_a_damaged_finished_run_is_redone_and_aggregate_refuses_it(smoke_family, tmp_path):
    """A finished run whose returns are truncated is not up to date (the message names the file), aggregate
    refuses it, and re-evaluating from the final checkpoint restores every file byte for byte."""
    run_dir = tmp_path / "runs" / "hopper-params" / "catal" / "seed0"
    trainer = trainer_for(smoke_family, run_dir)
    trainer.train()
    evaluate_run(trainer, *smoke_family)
    intact = run_files(run_dir)
    returns = run_dir / RETURNS_NAME
    returns.write_text("".join(returns.read_text().splitlines(keepends=True)[:2]))
    (run_dir / CURVE_NAME).unlink()

    with pytest.raises(DataIntegrityError, match="returns.csv does not match the checksum"):
        gather(tmp_path / "runs", ["hopper-params"], ["catal"], seeds=1)
    again = trainer_for(smoke_family, run_dir)
    notes = []
    assert not is_evaluated(again, log=notes.append)
    assert "curve.csv is missing" in notes[0] and "returns.csv does not match" in notes[0]
    assert again.try_resume(lambda _: None) and again.iteration == again.total_iterations
    evaluate_run(again, *smoke_family)
    assert run_files(run_dir) == intact
    assert is_evaluated(trainer_for(smoke_family, run_dir))
    scores, _ = gather(tmp_path / "runs", ["hopper-params"], ["catal"], seeds=1)
    assert len(scores) == len(returns.read_text().splitlines()) - 1


def test_a_checkpoint_of_another_configuration_is_not_resumed(smoke_family, tmp_path):
    trainer_for(smoke_family, tmp_path).train()
    changed = trainer_for(smoke_family, tmp_path, config=dataclasses.replace(TINY_TRAIN, meta_steps=9))
    messages = []
    assert not changed.try_resume(messages.append)
    assert "different configuration" in messages[0]


def test_a_run_is_up_to_date_only_once_evaluated_under_the_same_identity(smoke_family, tmp_path, monkeypatch):
    trainer = trainer_for(smoke_family, tmp_path)
    trainer.train()
    assert not is_evaluated(trainer)
    evaluate_run(trainer, *smoke_family)
    assert is_evaluated(trainer_for(smoke_family, tmp_path))
    assert not is_evaluated(trainer_for(smoke_family, tmp_path, config=dataclasses.replace(TINY_TRAIN, meta_steps=9)))
    # Changed training code is a different run too: neither reused nor resumed.
    monkeypatch.setattr("benchmark.pipeline.runs.training_code_digest", lambda method: "0" * 64)
    changed_code = trainer_for(smoke_family, tmp_path)
    assert not is_evaluated(changed_code)
    assert not changed_code.try_resume(lambda _: None)


def test_the_code_digest_covers_exactly_the_cell_stages_code_deps():
    import yaml
    from repo_paths import REPO

    from benchmark.pipeline.runs import METHOD_SOURCES, SHARED_TRAINING_SOURCES

    deps = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]["cell"]["do"]["deps"]
    assert sorted(d for d in deps if not d.startswith("results/")) == sorted(SHARED_TRAINING_SOURCES + METHOD_SOURCES)
    assert "results/${profile}/method_sources.json" in deps


def test_a_methods_code_digest_covers_its_own_files_and_not_the_others():
    from benchmark.common.source_digest import method_source_files
    from benchmark.learning.registry import method

    assert {p.name for p in method_source_files(method("csro").source_module)} == {"csro.py", "focal.py"}
    assert {p.name for p in method_source_files(method("catal-icr").source_module)} >= {"method.py", "hsic.py"}
    assert {p.name for p in method_source_files(method("oracle").source_module)} == {"references.py"}


def test_evaluating_an_untrained_run_is_refused(smoke_family, tmp_path):
    from benchmark.common.errors import CatalBenchError

    with pytest.raises(CatalBenchError, match="run `train` first"):
        load_trained(trainer_for(smoke_family, tmp_path), log=lambda _: None)


def test_a_nan_loss_stops_the_run_naming_the_iteration_and_loss(smoke_family, tmp_path):
    own = dataclasses.replace(TINY_TRAIN, brac=dataclasses.replace(TINY_TRAIN.brac))  # not shared with others
    trainer = trainer_for(smoke_family, tmp_path, "focal", config=own)
    # The config refuses a non-finite reward scale, so poison this trainer's own copy once it is built: the
    # critic's TD target becomes NaN at the first BRAC iteration.
    assert trainer.brac.config is own.brac
    object.__setattr__(own.brac, "reward_scale", float("nan"))
    meta_start = trainer.schedule[-1].start
    with pytest.raises(TrainingDivergedError, match=f"iteration {meta_start} \\(phase 'meta'\\): loss 'critic' = nan"):
        trainer.train()


def test_kl_is_zero_for_equal_policies_and_positive_otherwise():
    torch.manual_seed(0)
    policy = TanhGaussianPolicy(5, 3, (16,), -5.0, 2.0)
    other = TanhGaussianPolicy(5, 3, (16,), -5.0, 2.0)
    x = torch.randn(64, 5)
    actions, log_prob = policy.sample(x, n_samples=256)
    same = kl_estimate(log_prob, policy.log_prob(x.expand(256, *x.shape), actions))
    torch.testing.assert_close(same, torch.zeros(64), atol=2e-4, rtol=0)
    different = kl_estimate(log_prob, other.log_prob(x.expand(256, *x.shape), actions))
    assert (different > 0.01).all()


class PushFirstActionUp(torch.nn.Module):
    """A stand-in critic for both heads: Q(s, a, z) = 50 a_0, maximised by pushing a_0 to +1."""

    def __init__(self, obs_dim=6):
        super().__init__()
        self.obs_dim = obs_dim

    def forward(self, x, detach_weights=False):
        q = 50.0 * x[..., self.obs_dim]
        return torch.stack((q, q))


def minimise(optimizer: Adam, loss: torch.Tensor) -> None:
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()


def test_a_large_alpha_keeps_the_actor_near_the_behaviour_policy():
    """After cloning π_β, BRAC with α large pulls the actor onto π_β against a critic that wants a_0 = +1;
    with α = 0 the actor follows the critic away from the data."""
    torch.manual_seed(0)
    obs = torch.randn(4, 32, 6)
    actions = torch.tanh(obs[..., :2] * 0.8)
    task_index = torch.arange(4)
    gaps, kls = {}, {}
    for alpha in (0.0, 100.0):
        torch.manual_seed(1)
        config = BRACConfig(hidden_sizes=(32, 32), alpha=alpha, kl_samples=8)
        brac = BRAC(6, 2, 0, 4, config)
        behaviour_optimizer = Adam(brac.behaviour.parameters(), lr=config.behaviour_learning_rate)
        for _ in range(300):
            minimise(behaviour_optimizer, brac.behaviour_loss(obs, actions, task_index))
        flat_obs, z = obs.reshape(-1, 6), torch.zeros(128, 0)
        behaviour_input = brac.behaviour_input(obs, task_index).reshape(128, -1)
        brac.critic = PushFirstActionUp()
        actor_optimizer = Adam(brac.actor.parameters(), lr=config.actor_learning_rate)
        kls[alpha] = []
        for _ in range(600):
            loss, terms = brac.actor_loss_terms(flat_obs, z, behaviour_input)
            minimise(actor_optimizer, loss)
            kls[alpha].append(float(terms["kl"].detach()))
        with torch.no_grad():
            gaps[alpha] = float((brac.actor.deterministic(flat_obs) - brac.behaviour.deterministic(behaviour_input))
                                .abs().mean())
    assert gaps[100.0] < 0.1 < 0.5 < gaps[0.0]
    assert kls[100.0][-1] < kls[100.0][0] / 10 and kls[0.0][-1] > kls[0.0][0]


def test_disjoint_contexts_cover_every_trajectory_once():
    from benchmark.learning.evaluation import disjoint_contexts

    groups = disjoint_contexts(np.array([30, 40, 10, 70, 5]), 64)
    assert groups == [[0, 1], [2, 3, 4]]  # the short remainder joins the last group
    assert disjoint_contexts(np.array([10, 10]), 64) == [[0, 1]]
    assert sorted(i for g in disjoint_contexts(np.arange(1, 30), 50) for i in g) == list(range(29))


def test_tensorboard_mirrors_the_loss_log_and_the_curve_without_changing_a_file(smoke_family, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from benchmark.pipeline.tensorboard_log import TensorBoardLog

    plain = trainer_for(smoke_family, tmp_path / "plain")
    plain.train()
    logged = trainer_for(smoke_family, tmp_path / "logged")
    board = TensorBoardLog(tmp_path / "tb", logged)
    logged.train(on_iteration=lambda _: board.update())
    board.close()
    assert run_files(tmp_path / "logged") == run_files(tmp_path / "plain")
    events = EventAccumulator(str(tmp_path / "tb" / "hopper-params" / "catal" / "seed0"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"return/id", "return/ood", "return/recombination"} <= tags
    assert any(tag.startswith("loss/meta/") for tag in tags)
    assert len(events.Scalars("return/id")) == len({row[0] for row in logged.curve_rows})
    # One step axis, the training iteration: losses at losses.csv's iteration, returns at the iterations done.
    meta = logged.schedule[-1]
    assert [e.step for e in events.Scalars("return/id")] == [meta.start + step for step in (4, 8)]
    critic_steps = [e.step for e in events.Scalars("loss/meta/critic")]
    assert critic_steps == list(range(meta.start, meta.stop))


def test_tensorboard_writes_a_finished_runs_events_from_its_files_as_training_wrote_them(smoke_family, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from benchmark.pipeline.tensorboard_log import TensorBoardLog

    def scalars(folder):
        events = EventAccumulator(str(folder / "hopper-params" / "catal" / "seed0"))
        events.Reload()
        return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}

    trainer = trainer_for(smoke_family, tmp_path / "run")
    board = TensorBoardLog(tmp_path / "live", trainer)
    trainer.train(on_iteration=lambda _: board.update())
    board.close()
    for _ in range(2):  # the folder holds the latest call's events only: never a point twice
        with TensorBoardLog(tmp_path / "files", trainer_for(smoke_family, tmp_path / "run")) as later:
            later.write_run_files()
        assert scalars(tmp_path / "files") == scalars(tmp_path / "live")


def test_aggregate_writes_a_learning_curve_per_family_and_set_with_a_line_per_method(smoke_family, tmp_path):
    """The curves of `dvc plots show` (dvc.yaml's ``plots:``): one file per family and set, ``step`` and a
    column per method in the grid's order, each the mean over seeds of the run's mean return at that step."""
    import pandas as pd

    from benchmark.analysis.aggregate import LEARNING_CURVES, write_aggregates

    methods = ["focal", "catal"]
    for method in methods:
        for seed in (0, 1):
            trainer = trainer_for(smoke_family, tmp_path / "runs" / "hopper-params" / method / f"seed{seed}",
                                  method, seed_index=seed)
            trainer.train()
            evaluate_run(trainer, *smoke_family, log=lambda _: None)
    stale = tmp_path / "out" / LEARNING_CURVES / "ant-dir.id.csv"  # a family no longer in the grid
    stale.parent.mkdir(parents=True)
    stale.write_text("step\n")
    write_aggregates(tmp_path / "runs", tmp_path / "out", ["hopper-params"], methods, seeds=2)
    folder = tmp_path / "out" / LEARNING_CURVES
    assert sorted(p.name for p in folder.iterdir()) == [f"hopper-params.{s}.csv" for s in ("id", "ood",
                                                                                          "recombination")]
    frame = pd.read_csv(folder / "hopper-params.ood.csv")
    assert list(frame.columns) == ["step", "focal", "catal"] and list(frame["step"]) == [4, 8]
    curve = pd.read_csv(tmp_path / "runs" / "hopper-params" / "catal" / "seed1" / CURVE_NAME)
    other = pd.read_csv(tmp_path / "runs" / "hopper-params" / "catal" / "seed0" / CURVE_NAME)
    expected = [(curve[(curve.step == s) & (curve.set == "ood")]["return"].mean() +
                 other[(other.step == s) & (other.set == "ood")]["return"].mean()) / 2 for s in (4, 8)]
    assert np.allclose(frame["catal"], expected, rtol=1e-12)
