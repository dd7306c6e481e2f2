"""Grid cells: what one cell's runs are, and how one run is done.

A cell is one family: every method of the grid on it, every seed of the profile (one DVC stage per family).
Its runs are independent units for an executor (`benchmark.executors`: the local process pool, one torch
thread per worker, or Ray), so both cores stay busy even when the profile has one seed. A run is identified
by its method, config, sizes, tasks, seed and training code (`benchmark.runs.build_trainer`):

- a run already evaluated under the same identity is skipped, so a changed method parameter retrains only
  that method's runs although DVC reruns the family's stage;
- a run whose checkpoint has the same identity resumes from it, so a killed cell continues where it stopped
  and a unit whose worker died can simply run again;
- anything else starts from scratch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from benchmark.config import Params, ProfileConfig
from benchmark.families import get_family
from benchmark.tasks import read_manifest


@dataclass(frozen=True)
class RunSpec:
    """Everything a worker process needs to train and evaluate one seed of a cell (all plain data)."""

    params_path: str
    profile: str
    family: str
    method: str
    seed_index: int
    results_root: str


def results_dir(profile: str) -> Path:
    return Path("results") / profile


def run_one(spec: RunSpec) -> str:
    """Train (resuming if possible) and evaluate one run, unless it is up to date; says which it did."""
    from benchmark.config import load_params
    from benchmark.methods import parse_method_config
    from benchmark.runs import build_trainer, evaluate_run, is_evaluated, run_directory

    params = load_params(spec.params_path)
    profile = params.selected(spec.profile)
    root = Path(spec.results_root)
    tasks = read_manifest(root / "tasks" / f"{spec.family}.csv")
    store = root / "datasets" / spec.family
    method_config = parse_method_config(spec.method, profile.method_configs.get(spec.method),
                                        where=f"profiles.{spec.profile}.method_configs.{spec.method}",
                                        source=params.source)
    run_dir = run_directory(root / "runs", spec.family, spec.method, spec.seed_index)
    trainer = build_trainer(spec.method, method_config, tasks, store, profile.metatrain, profile.seed,
                            spec.seed_index, run_dir, profile.curve_sets)
    if is_evaluated(trainer):
        return f"{run_dir}: up to date"
    trainer.try_resume(log=lambda _: None)
    trainer.train()
    evaluate_run(trainer, tasks, store)
    return f"{run_dir}: trained and evaluated"


def cell_specs(params: Params, profile_name: str, family: str, methods: Sequence[str]) -> list[RunSpec]:
    """The runs of ``methods`` on ``family``, method by method, every seed of the profile."""
    profile: ProfileConfig = params.selected(profile_name)
    get_family(family, where="--family")
    return [RunSpec(params.source, profile_name, family, method, seed, str(results_dir(profile_name)))
            for method in methods for seed in range(profile.seeds)]
