"""Damaged run files: each one is detected, then refused with one line naming it or repaired (and the output
says which), never silently used; a fallback keeps the last good checkpoint and says so on every command."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
from test_training import TINY_TRAIN, Killed, run_files, trainer_for
from tiny_data import tiny_hopper_family

from benchmark.analysis.aggregate import gather
from benchmark.common.errors import DataIntegrityError
from benchmark.common.run_files import (
    CHECKPOINT_NAME,
    CODES_NAME,
    CURVE_NAME,
    LOSSES_NAME,
    PREVIOUS_CHECKPOINT_NAME,
    RETURNS_NAME,
    RUN_NAME,
    SCORE_NAME,
    damaged_files,
    unseal_checkpoint,
)
from benchmark.pipeline.runs import evaluate_run, is_evaluated, load_trained

FAMILY, METHOD = "hopper-params", "focal"


@pytest.fixture(scope="module")
def hopper(tmp_path_factory):
    store = tmp_path_factory.mktemp("damaged") / "store"
    return tiny_hopper_family(store), store


def flip_byte(path: Path, at: float = 0.5) -> None:
    data = bytearray(path.read_bytes())
    data[int(len(data) * at)] ^= 0x01
    path.write_bytes(bytes(data))


DAMAGES = {
    "truncated": lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]),
    "garbage": lambda p: p.write_bytes(b"not a checkpoint"),
    "flipped-byte": flip_byte,  # torch.load itself would read this one: torch checks no CRC
}


def killed_at(hopper, run_dir: Path, iteration: int, method: str = "pearl") -> None:
    def kill(i: int) -> None:
        if i == iteration:
            raise Killed

    with pytest.raises(Killed):
        trainer_for(hopper, run_dir, method).train(on_iteration=kill)


# ------------------------------------------------------------------------------------------ checkpoints
@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_checkpoint_is_reported_and_never_loaded(hopper, tmp_path, damage):
    killed_at(hopper, tmp_path, 7)  # checkpoints at 3, 4 (end of pretraining) and 6
    DAMAGES[damage](tmp_path / CHECKPOINT_NAME)
    messages: list[str] = []
    resumed = trainer_for(hopper, tmp_path, "pearl")
    assert resumed.try_resume(messages.append)
    assert messages[0].startswith(f"{tmp_path / CHECKPOINT_NAME}: unreadable checkpoint (")
    assert messages[0].endswith(f"; falling back to {PREVIOUS_CHECKPOINT_NAME}")
    assert messages[1].startswith(f"{tmp_path / PREVIOUS_CHECKPOINT_NAME}: resuming at iteration 4 of")
    assert len(messages) == 2 and all("\n" not in m for m in messages)
    assert resumed.iteration == 4


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_the_good_previous_checkpoint_survives_a_fallback(hopper, tmp_path, damage):
    """After falling back from a damaged last checkpoint, the next checkpoint replaces the damaged file and
    leaves the good previous one in place; the run still ends with the files of an undisturbed run."""
    trainer_for(hopper, tmp_path / "full", "pearl").train()
    run = tmp_path / "run"
    killed_at(hopper, run, 7)
    good_previous = (run / PREVIOUS_CHECKPOINT_NAME).read_bytes()
    DAMAGES[damage](run / CHECKPOINT_NAME)

    resumed = trainer_for(hopper, run, "pearl")
    assert resumed.try_resume(lambda _: None) and resumed.iteration == 4

    def kill_after_the_next_checkpoint(iteration: int) -> None:
        if iteration == 6:
            raise Killed

    with pytest.raises(Killed):
        resumed.train(on_iteration=kill_after_the_next_checkpoint)
    assert (run / PREVIOUS_CHECKPOINT_NAME).read_bytes() == good_previous
    unseal_checkpoint((run / CHECKPOINT_NAME).read_bytes())  # the new one is intact

    DAMAGES[damage](run / CHECKPOINT_NAME)  # damaged again: the good previous one is still there to use
    again = trainer_for(hopper, run, "pearl")
    assert again.try_resume(lambda _: None) and again.iteration == 4
    again.train()
    assert run_files(run) == run_files(tmp_path / "full")


def test_a_checkpoint_that_reads_back_wrong_replaces_nothing(hopper, tmp_path, monkeypatch):
    killed_at(hopper, tmp_path, 7)
    before = run_files(tmp_path)
    trainer = trainer_for(hopper, tmp_path, "pearl")
    assert trainer.try_resume(lambda _: None)
    import benchmark.learning.training as training

    real_write = training.atomic_write_bytes
    monkeypatch.setattr(training, "atomic_write_bytes", lambda path, data: real_write(path, data[:-1]))
    with pytest.raises(DataIntegrityError, match="read back differs from what was written"):
        trainer.save_checkpoint()
    assert run_files(tmp_path) == before  # no rotation, no temporary file left


def test_a_kill_between_rotating_and_renaming_resumes_from_the_rotated_checkpoint(hopper, tmp_path, monkeypatch):
    trainer_for(hopper, tmp_path / "full", "pearl").train()
    run = tmp_path / "run"
    killed_at(hopper, run, 7)
    import benchmark.learning.training as training

    real_replace = training.os.replace

    def replace(source, target):
        if Path(target).name == CHECKPOINT_NAME:
            raise Killed  # the last checkpoint is already rotated, the new one not yet in place
        real_replace(source, target)

    trainer = trainer_for(hopper, run, "pearl")
    assert trainer.try_resume(lambda _: None) and trainer.iteration == 6
    monkeypatch.setattr(training.os, "replace", replace)
    with pytest.raises(Killed):
        trainer.save_checkpoint()
    monkeypatch.undo()
    assert not (run / CHECKPOINT_NAME).exists()
    messages: list[str] = []
    resumed = trainer_for(hopper, run, "pearl")
    assert resumed.try_resume(messages.append) and resumed.iteration == 6
    assert messages == [f"{run / PREVIOUS_CHECKPOINT_NAME}: resuming at iteration 6 of {resumed.total_iterations}"]
    resumed.train()
    assert run_files(run) == run_files(tmp_path / "full")


def test_evaluating_after_a_fallback_restores_the_checkpoint_and_says_so(hopper, tmp_path):
    run = tmp_path / "run"
    trainer = trainer_for(hopper, run)
    trainer.train()
    evaluate_run(trainer, *hopper, log=lambda _: None)
    intact = run_files(run)
    flip_byte(run / CHECKPOINT_NAME)
    assert damaged_files(run) == [f"{CHECKPOINT_NAME} does not match the checksum in {SCORE_NAME}"]

    notes: list[str] = []
    again = load_trained(trainer_for(hopper, run), log=notes.append)
    assert len(notes) == 1 and "unreadable checkpoint" in notes[0] and PREVIOUS_CHECKPOINT_NAME in notes[0]
    evaluate_run(again, *hopper, log=notes.append)
    assert notes[1] == f"{run}: restored {CHECKPOINT_NAME} from the final checkpoint's state"
    assert run_files(run) == intact and is_evaluated(trainer_for(hopper, run))


def test_evaluating_with_no_good_checkpoint_left_is_one_error_that_says_why(hopper, tmp_path):
    from benchmark.common.errors import CatalBenchError

    trainer = trainer_for(hopper, tmp_path)
    trainer.train()
    for name in (CHECKPOINT_NAME, PREVIOUS_CHECKPOINT_NAME):
        flip_byte(tmp_path / name)
    with pytest.raises(CatalBenchError) as error:
        load_trained(trainer_for(hopper, tmp_path), log=lambda line: pytest.fail(line))
    message = str(error.value)
    assert "\n" not in message and "no finished checkpoint of this run" in message
    assert f"{tmp_path / CHECKPOINT_NAME}: unreadable checkpoint" in message
    assert f"{PREVIOUS_CHECKPOINT_NAME}: unreadable checkpoint" in message
    assert message.endswith("nothing left to evaluate); run `train` first")


# ------------------------------------------------------------------------------ the commands and the cell
@pytest.fixture(scope="module")
def cell(hopper, tmp_path_factory):
    """A params file with a tiny smoke profile (one family, one method), a results root laid out as the cell
    expects, and one finished, evaluated run in it (``pristine``: copy it, never change it)."""
    import yaml
    from repo_paths import REPO

    from benchmark.pipeline.grid import RunSpec, run_one
    from benchmark.tasks.manifest import write_manifest

    tasks, store = hopper
    base = tmp_path_factory.mktemp("cell")
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    raw["families"], raw["methods"] = [FAMILY], [METHOD]
    raw["profiles"]["smoke"]["metatrain"].update(
        pretrain_steps=4, behaviour_steps=4, meta_steps=8, meta_batch_tasks=3, context_size=8, batch_per_task=8,
        eval_every=4, checkpoint_every=3, log_every=1, brac={"hidden_sizes": [16, 16]})
    raw["profiles"]["smoke"]["method_configs"][METHOD] = {"hidden_sizes": [16, 16]}
    params = base / "params.yaml"
    params.write_text(yaml.safe_dump(raw))
    root = base / "pristine"
    write_manifest(root / "tasks" / f"{FAMILY}.csv", tasks)
    (root / "datasets").mkdir()
    (root / "datasets" / FAMILY).symlink_to(store)
    spec = RunSpec(str(params), "smoke", FAMILY, METHOD, (0,), str(root))
    assert run_one(spec).endswith("seed0: trained and evaluated")
    return params, root


def copy_root(cell, tmp_path: Path) -> tuple[Path, Path]:
    params, pristine = cell
    root = tmp_path / "root"
    shutil.copytree(pristine, root, symlinks=True)
    return root, root / "runs" / FAMILY / METHOD / "seed0"


def run_cell(cell, root: Path, tensorboard: Path | None = None) -> str:
    from benchmark.pipeline.grid import RunSpec, run_one

    return run_one(RunSpec(str(cell[0]), "smoke", FAMILY, METHOD, (0,), str(root),
                           tensorboard_dir=None if tensorboard is None else str(tensorboard)))


def edit_score_value(path: Path) -> None:
    record = json.loads(path.read_text())
    record["scores"]["id"]["last"] += 100.0
    path.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


def edit_run_record(path: Path) -> None:
    record = json.loads(path.read_text())
    record["iterations"] += 1
    path.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


def truncate_csv(path: Path) -> None:
    path.write_text("".join(path.read_text().splitlines(keepends=True)[:2]))


# (case, damaged file, damage, what the cell and aggregate say about it). Each is redone from the final
# checkpoint, which a finished run keeps twice (checkpoint.pt and checkpoint.previous.pt hold the same state).
RUN_DAMAGES = [
    ("run.json-edited", RUN_NAME, edit_run_record, f"{RUN_NAME} does not match the checksum in {SCORE_NAME}"),
    ("run.json-missing", RUN_NAME, Path.unlink, f"{RUN_NAME} is missing"),
    ("checkpoint-flipped", CHECKPOINT_NAME, flip_byte,
     f"{CHECKPOINT_NAME} does not match the checksum in {SCORE_NAME}"),
    ("checkpoint-truncated", CHECKPOINT_NAME, DAMAGES["truncated"],
     f"{CHECKPOINT_NAME} does not match the checksum in {SCORE_NAME}"),
    ("score-value-edited", SCORE_NAME, edit_score_value, f"{SCORE_NAME}'s values do not match its checksum"),
    ("score-garbage", SCORE_NAME, lambda p: p.write_text("{not json"), f"{SCORE_NAME} is unreadable"),
    ("losses-truncated", LOSSES_NAME, truncate_csv, f"{LOSSES_NAME} does not match the checksum in {SCORE_NAME}"),
    ("curve-missing", CURVE_NAME, Path.unlink, f"{CURVE_NAME} is missing"),
    ("returns-truncated", RETURNS_NAME, truncate_csv,
     f"{RETURNS_NAME} does not match the checksum in {SCORE_NAME}"),
    ("codes-flipped", CODES_NAME, flip_byte, f"{CODES_NAME} does not match the checksum in {SCORE_NAME}"),
]


@pytest.mark.parametrize(("name", "damage", "problem"), [c[1:] for c in RUN_DAMAGES],
                         ids=[c[0] for c in RUN_DAMAGES])
def test_a_damaged_run_is_refused_by_aggregate_and_redone_by_its_cell(cell, tmp_path, name, damage, problem):
    root, run = copy_root(cell, tmp_path)
    intact = run_files(run)
    damage(run / name)

    with pytest.raises(DataIntegrityError) as error:
        gather(root / "runs", [FAMILY], [METHOD], seeds=1)
    assert str(error.value).startswith(f"{run}: {problem}") and "\n" not in str(error.value)

    outcome = run_cell(cell, root).splitlines()
    assert outcome[0] == f"{run}: damaged ({problem})"
    assert outcome[-1] == f"{run}: re-evaluated from the final checkpoint"
    assert run_files(run) == intact
    assert run_cell(cell, root) == f"{run}: up to date"
    gather(root / "runs", [FAMILY], [METHOD], seeds=1)


def test_a_run_without_a_good_checkpoint_is_retrained_and_the_cell_says_so(cell, tmp_path):
    root, run = copy_root(cell, tmp_path)
    intact = run_files(run)
    for name in (CHECKPOINT_NAME, PREVIOUS_CHECKPOINT_NAME):
        flip_byte(run / name)
    outcome = run_cell(cell, root).splitlines()
    assert outcome[0] == f"{run}: damaged ({CHECKPOINT_NAME} does not match the checksum in {SCORE_NAME})"
    assert outcome[1].startswith(f"{run / CHECKPOINT_NAME}: unreadable checkpoint (")
    assert outcome[2].startswith(f"{run / PREVIOUS_CHECKPOINT_NAME}: unreadable checkpoint (")
    assert outcome[2].endswith("; starting this run from scratch")
    assert outcome[-1] == f"{run}: trained and evaluated"
    assert run_files(run) == intact


def _cli_run(cell, root: Path) -> list[str]:
    return ["--params", str(cell[0]), "--profile", "smoke", "--method", METHOD, "--family", FAMILY,
            "--tasks-dir", str(root / "tasks"), "--store-dir", str(root / "datasets"), "--runs-dir",
            str(root / "runs")]


def test_evaluate_prints_its_fallback_and_repair_on_stderr(cell, tmp_path, capsys):
    from benchmark.cli import main

    root, run = copy_root(cell, tmp_path)
    intact = run_files(run)
    DAMAGES["garbage"](run / CHECKPOINT_NAME)
    capsys.readouterr()
    assert main(["evaluate", *_cli_run(cell, root)]) == 0
    err = capsys.readouterr().err.splitlines()
    fallback = [line for line in err if "unreadable checkpoint" in line]
    assert fallback == [f"{run / CHECKPOINT_NAME}: unreadable checkpoint (no checksum seal: truncated, or not a "
                        f"checkpoint of this suite); falling back to {PREVIOUS_CHECKPOINT_NAME}"]
    assert f"{run}: restored {CHECKPOINT_NAME} from the final checkpoint's state" in err
    assert run_files(run) == intact


def test_train_prints_its_fallback_on_stderr(cell, tmp_path, capsys):
    from benchmark.cli import main

    root, run = copy_root(cell, tmp_path)
    intact = run_files(run)
    flip_byte(run / CHECKPOINT_NAME)
    capsys.readouterr()
    assert main(["train", *_cli_run(cell, root)]) == 0
    captured = capsys.readouterr()
    assert [line for line in captured.err.splitlines() if "unreadable checkpoint" in line] == [
        f"{run / CHECKPOINT_NAME}: unreadable checkpoint (its bytes do not match its checksum: changed after it "
        f"was written); falling back to {PREVIOUS_CHECKPOINT_NAME}"]
    assert f"{run}: trained" in captured.out
    assert run_files(run) == intact


@pytest.mark.parametrize("with_score", [True, False], ids=["checksum", "unreadable"])
def test_a_damaged_codes_file_is_one_line_in_the_disentanglement_stage(cell, tmp_path, monkeypatch, capsys,
                                                                       with_score):
    from benchmark.cli import main

    project = tmp_path / "project"
    run = project / "results" / "smoke" / "runs" / FAMILY / METHOD / "seed0"
    shutil.copytree(cell[1] / "runs" / FAMILY / METHOD / "seed0", run)
    if not with_score:
        (run / SCORE_NAME).unlink()
    DAMAGES["truncated"](run / CODES_NAME)
    monkeypatch.chdir(project)
    capsys.readouterr()
    assert main(["disentanglement", "--params", str(cell[0]), "--profile", "smoke"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in err[0]
    if with_score:
        assert err[0] == (f"error: {Path('results/smoke/runs') / FAMILY / METHOD / 'seed0'}: {CODES_NAME} does "
                          f"not match the checksum in {SCORE_NAME}; rerun its cell to redo it")
    else:
        assert f"{Path('results/smoke/runs') / FAMILY / METHOD / 'seed0' / CODES_NAME}: cannot read task codes" \
            in err[0]


# ----------------------------------------------------------------------------------------- TensorBoard
def _scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(folder))
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def test_an_up_to_date_cell_writes_the_events_of_its_runs_from_their_files(cell, tmp_path):
    fresh, _ = copy_root(cell, tmp_path / "fresh")
    shutil.rmtree(fresh / "runs")
    assert run_cell(cell, fresh, tmp_path / "live").endswith("trained and evaluated")
    live = _scalars(tmp_path / "live" / FAMILY / METHOD / "seed0")

    root, run = copy_root(cell, tmp_path / "done")
    intact = run_files(run)
    for _ in range(2):  # a second call rewrites the run's events, it does not add to them
        outcome = run_cell(cell, root, tmp_path / "later")
        assert outcome == f"{run}: up to date (TensorBoard events written from its files)"
        assert _scalars(tmp_path / "later" / FAMILY / METHOD / "seed0") == live
    assert run_files(run) == intact
    meta_start = TINY_TRAIN.pretrain_steps + TINY_TRAIN.behaviour_steps  # focal: encoder, behaviour, meta
    assert [step for step, _ in live["return/id"]] == [meta_start + 4, meta_start + 8]


def test_torch_would_load_the_flipped_checkpoint_that_the_seal_refuses(hopper, tmp_path):
    """Why checkpoints carry their own sha256: torch.load checks no CRC, so a flipped byte in a tensor's
    storage loads as a silently different weight."""
    trainer = trainer_for(hopper, tmp_path)
    trainer.train()
    path = tmp_path / CHECKPOINT_NAME
    data = bytearray(path.read_bytes())
    marker = trainer.brac.actor.net[0].weight.detach().numpy().tobytes()[:16]
    at = bytes(data).index(marker)
    data[at] ^= 0x40
    path.write_bytes(bytes(data))
    loaded = torch.load(path, weights_only=False)
    assert not torch.equal(loaded["brac"]["actor.net.0.weight"], trainer.brac.actor.net[0].weight.detach())
    with pytest.raises(ValueError, match="do not match its checksum"):
        unseal_checkpoint(path.read_bytes())
