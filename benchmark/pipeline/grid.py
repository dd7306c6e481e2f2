"""Grid cells: what one cell's runs are, and how one run is done.

A cell is one family: every method of the grid on it, every seed of the profile (one DVC stage per family).
Its units are independent tasks for an executor (`benchmark.common.executors`: the local process pool, one
torch thread per worker, Ray, or a Slurm array), so both cores stay busy even when the profile has one seed.
A unit is one run, or with ``metatrain.seed_batch`` = S > 1 up to S seeds of one method trained together
with stacked weights (`benchmark.learning.stacked_seeds`). A run is identified by its method, config, sizes,
tasks, seed and training code (`benchmark.pipeline.runs.build_trainer`):

- a run already evaluated under the same identity, with intact files, is skipped, so a changed method
  parameter retrains only that method's runs although DVC reruns the family's stage;
- a run whose checkpoint has the same identity resumes from it, so a killed cell continues where it stopped
  and a unit whose worker died can simply run again;
- anything else starts from scratch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from benchmark.common.progress import progress_bar
from benchmark.pipeline.config import Params, ProfileConfig
from benchmark.tasks.families import get_family
from benchmark.tasks.manifest import read_manifest


@dataclass(frozen=True)
class RunSpec:
    """Everything a worker process needs to train and evaluate one unit of a cell (all plain data)."""

    params_path: str
    profile: str
    family: str
    method: str
    seed_indices: tuple[int, ...]
    """The unit's seeds: one, or a group trained with stacked weights."""
    results_root: str
    bar_position: int = 1
    """The terminal line of the unit's per-iteration progress bar (one line per worker, under the cell's)."""
    tensorboard_dir: str | None = None
    """Where to mirror the runs' losses and evaluations as TensorBoard events (`TensorBoardLog`); None: off."""


def results_dir(profile: str) -> Path:
    return Path("results") / profile


def run_one(spec: RunSpec) -> str:
    """Train (resuming if possible) and evaluate one unit's runs, unless they are up to date; says which it did.

    A stacked group is trained again as a whole when any of its runs is not up to date (its runs are
    deterministic, so the others come out as they were).
    """
    from benchmark.common.run_files import run_directory
    from benchmark.learning.registry import parse_method_config
    from benchmark.learning.stacked_seeds import StackedSeedsTrainer
    from benchmark.pipeline.config import load_params
    from benchmark.pipeline.runs import build_trainer, evaluate_run, is_evaluated
    from benchmark.pipeline.tensorboard_log import TensorBoardLog

    params = load_params(spec.params_path)
    profile = params.selected(spec.profile)
    root = Path(spec.results_root)
    tasks = read_manifest(root / "tasks" / f"{spec.family}.csv")
    store = root / "datasets" / spec.family
    method_config = parse_method_config(spec.method, profile.method_configs.get(spec.method),
                                        where=f"profiles.{spec.profile}.method_configs.{spec.method}",
                                        source=params.source, family=spec.family)
    runs = [build_trainer(spec.method, method_config, tasks, store, profile.metatrain, profile.seed, seed,
                          run_directory(root / "runs", spec.family, spec.method, seed), profile.curve_sets)
            for seed in spec.seed_indices]
    where = ", ".join(str(run.run_dir) for run in runs)
    notes: list[str] = []  # why a run with a score is redone, what it falls back to, what is restored
    if all([is_evaluated(run, log=notes.append) for run in runs]):  # a list: every run reports its damage
        if spec.tensorboard_dir:  # the events of runs finished earlier, from their (verified) files
            for run in runs:
                with TensorBoardLog(spec.tensorboard_dir, run) as board:
                    board.write_run_files()
            return f"{where}: up to date (TensorBoard events written from its files)"
        return f"{where}: up to date"
    trainer = runs[0] if len(runs) == 1 else StackedSeedsTrainer(runs)
    trainer.try_resume(log=notes.append)
    finished = trainer.iteration == trainer.total_iterations
    seeds = ",".join(str(s) for s in spec.seed_indices)
    boards = [TensorBoardLog(spec.tensorboard_dir, run) for run in runs] if spec.tensorboard_dir else []

    def on_iteration(iteration: int) -> None:
        bar.update(iteration - bar.n)
        for board in boards:
            board.update()

    with progress_bar(total=trainer.total_iterations, initial=trainer.iteration, unit="it", leave=False,
                      desc=f"{spec.method} seed {seeds}", position=spec.bar_position) as bar:
        trainer.train(on_iteration=on_iteration)
    for board in boards:
        board.close()
    for run in runs:
        evaluate_run(run, tasks, store, log=notes.append)
    done = "re-evaluated from the final checkpoint" if finished else "trained and evaluated"
    stacked = f" ({len(runs)} stacked seeds)" if len(runs) > 1 else ""
    return "\n".join([*notes, f"{where}: {done}{stacked}"])


def cell_specs(params: Params, profile_name: str, family: str, methods: Sequence[str], workers: int = 1,
               tensorboard_dir: str | None = None) -> list[RunSpec]:
    """The units of ``methods`` on ``family``, method by method: every seed of the profile, in groups of
    ``metatrain.seed_batch`` consecutive seeds. ``workers`` spreads their progress bars over that many lines.
    """
    profile: ProfileConfig = params.selected(profile_name)
    get_family(family, where="--family")
    groups = seed_groups(profile.seeds, profile.metatrain.seed_batch)
    units = [(method, group) for method in methods for group in groups]
    slots = max(1, workers)
    return [RunSpec(params.source, profile_name, family, method, group, str(results_dir(profile_name)),
                    bar_position=1 + index % slots, tensorboard_dir=tensorboard_dir)
            for index, (method, group) in enumerate(units)]


def seed_groups(seeds: int, seed_batch: int) -> list[tuple[int, ...]]:
    """Seeds ``0 .. seeds - 1`` in groups of ``seed_batch`` consecutive ones (the last may be smaller): the
    units that are trained together with stacked weights."""
    return [tuple(range(start, min(start + seed_batch, seeds))) for start in range(0, seeds, seed_batch)]
