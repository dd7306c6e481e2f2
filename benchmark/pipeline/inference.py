"""The inference stage's measurements of one run: does its code carry the task, and does its policy use it?

Task inference is a chain: the context must give a code that carries the task's factors (*decodability*), and
the policy must act on that code (*usage*); only then can knowing the task pay. For a finished run
(`benchmark.pipeline.runs`), `measure_run` gives both links (`run_columns`):

- **decodability**, factor by factor (`benchmark.analysis.factor_readout`): a read-out fitted on the training
  tasks' codes (the code the policy sees, `TaskEncoder.policy_input`, on each task's offline data cut into
  disjoint contexts), scored on the test tasks, and leave-one-task-out within the training tasks; a ridge and a
  kernel ridge probe, each against its task-permutation null, with an interval over test tasks;
- **usage**: the run's test score with its own codes (its final evaluation, ``score.json``), beside the same
  evaluation (the same episodes, resets and contexts) where every test task's policy is given another test
  task's code — a fixed derangement, each task of a set getting the code of the next task of that set, the same
  for every method — and where every task is given the mean code of all test episodes. The drops are how much
  the policy relies on its code; a policy that ignores it loses nothing;
- **what each factor is worth** (the oracle only, whose code entries are the factors): the same evaluation with
  one entry of its code set to the training tasks' mean of that entry, all else unchanged
  (``score_centred_<factor>``). What the oracle loses is what knowing that factor pays; it weighs the factors'
  decodability (`benchmark.analysis.inference`).

`benchmark.analysis.inference` puts the runs side by side and says per family how each link stands. Nothing here
draws at random except the read-out's null and bootstrap, from a stream of the run's own evaluation seed: the
evaluations reuse the run's evaluation seed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmark.analysis.factor_readout import measure_readout, readout_columns
from benchmark.common import seeding
from benchmark.common.run_files import SCORE_NAME
from benchmark.learning import registry
from benchmark.learning.evaluation import Evaluator, mean_return, offline_context_codes
from benchmark.learning.task_encoder import TaskEncoder
from benchmark.learning.training import MetaTrainer
from benchmark.pipeline.runs import load_data
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET, Task

CODE_SWAPS = ("own", "deranged", "mean")
"""What the policy is given in the usage evaluations: its own code, another test task's, or the mean code."""


def run_columns(factor_names: Sequence[str]) -> list[str]:
    """The columns of `measure_run`'s rows, after ``family, method, seed``."""
    return ["score_own", "score_deranged", "score_mean", *(f"score_centred_{n}" for n in factor_names),
            *readout_columns(factor_names)]


def policy_codes(encoder: TaskEncoder, data: Any, context_size: int) -> tuple[np.ndarray, np.ndarray]:
    """The code the policy sees (`TaskEncoder.policy_input`) of each task's offline data cut into disjoint
    contexts, ``[M, L]``, and each code's task row in ``data``, ``[M]``."""
    rows, z = offline_context_codes(encoder, data, context_size)
    return encoder.policy_input(z).detach().cpu().numpy(), np.asarray(rows)


class SwappedCodes:
    """The run's encoder, except that the policy is given other slots' codes: ``swap`` maps the evaluation's
    codes ``[slots, latent]`` (in slot order) to the ones the policy sees. Everything else is the encoder's."""

    def __init__(self, encoder: TaskEncoder, swap: Callable[[torch.Tensor], torch.Tensor]) -> None:
        self._encoder, self._swap = encoder, swap

    def __getattr__(self, name: str) -> Any:
        return getattr(self._encoder, name)

    def policy_input(self, codes: torch.Tensor) -> torch.Tensor:
        return self._encoder.policy_input(self._swap(codes))


def derangement(tasks: Sequence[Task]) -> list[int]:
    """Each task's donor: the next task of the same test set, cyclically (a set of one keeps its own code)."""
    donors = list(range(len(tasks)))
    for set_name in {t.set for t in tasks}:
        members = [i for i, t in enumerate(tasks) if t.set == set_name]
        for position, index in enumerate(members):
            donors[index] = members[(position + 1) % len(members)]
    return donors


def centred_entry(entry: int, centre: float) -> Callable[[torch.Tensor], torch.Tensor]:
    """The codes with entry ``entry`` set to ``centre`` on every slot, the other entries unchanged."""
    def swap(codes: torch.Tensor) -> torch.Tensor:
        out = codes.clone()
        out[:, entry] = centre
        return out
    return swap


def _swap_for(kind: str, evaluator: Evaluator, tasks: Sequence[Task]) -> Callable[[torch.Tensor], torch.Tensor]:
    slots = evaluator.slots
    if kind == "mean":
        return lambda codes: codes.mean(dim=0, keepdim=True).expand_as(codes)
    donors = derangement(tasks)
    where = {slot: i for i, slot in enumerate(slots)}
    order = torch.tensor([where[(donors[row], episode)] for row, episode in slots])
    return lambda codes: codes[order.to(codes.device)]


def _set_score(episodes: Sequence[Any]) -> float:
    """The run's score rule: the mean over test sets of the set's mean episode return."""
    by_set = {s: [e for e in episodes if e.set == s] for s in TEST_SETS}
    return float(np.mean([mean_return(e) for e in by_set.values() if e]))


def measure_run(trainer: MetaTrainer, tasks: Sequence[Task], store: str | Path
                ) -> tuple[dict[str, float], list[tuple[object, ...]]]:
    """Usage, what each factor is worth (the oracle only) and decodability of a finished, evaluated run (module
    docstring): its `run_columns` and its read-out's prediction rows (`factor_readout.PREDICTION_COLUMNS`)."""
    config = trainer.config
    test = [t for t in tasks if t.set in TEST_SETS]
    train = [t for t in tasks if t.set == TRAIN_SET]
    method = trainer.identity["method"]
    recorded = json.loads((trainer.run_dir / SCORE_NAME).read_text(encoding="utf-8"))["scores"]
    row: dict[str, float] = {"score_own": float(np.mean([recorded[s]["last"] for s in TEST_SETS if s in recorded]))}
    evaluator = Evaluator(load_data(store, test, config.device, method), config.eval_episodes,
                          trainer.eval_seed, config.context_size, trainer.env_cache)
    for kind in CODE_SWAPS[1:]:
        swapped = SwappedCodes(trainer.encoder, _swap_for(kind, evaluator, test))
        row[f"score_{kind}"] = _set_score(evaluator.run(swapped, trainer.brac).episodes)
    train_codes, train_rows = policy_codes(trainer.encoder, trainer.train_data, config.context_size)
    factor_names = test[0].spec.factor_names
    for entry, name in enumerate(factor_names):
        row[f"score_centred_{name}"] = math.nan
        # Only a privileged entry (the oracle) has the task's factors as its code, entry by entry.
        if registry.method(method).privileged:
            centre = float(train_codes[:, entry].mean())
            swapped = SwappedCodes(trainer.encoder, centred_entry(entry, centre))
            row[f"score_centred_{name}"] = _set_score(evaluator.run(swapped, trainer.brac).episodes)
    test_codes, test_rows = policy_codes(trainer.encoder, evaluator.data, config.context_size)
    readout, predictions = measure_readout(train_codes, train_rows, train, test_codes, test_rows, test,
                                           seeding.rng(trainer.eval_seed, "readout"))
    return row | readout, predictions


def measure_unit(unit: tuple[str, str, str, str, str]
                 ) -> tuple[list[dict[str, object]], list[tuple[object, ...]]]:
    """Every seed of one (family, method) of a profile's grid (an executor's unit: a module-level function of
    plain arguments): ``(params path, profile, results root, family, method)`` -> (the rows of `measure_run`
    with ``family, method, seed`` in front, its prediction rows with the same three in front)."""
    from benchmark.common.run_files import run_directory
    from benchmark.learning.registry import parse_method_config
    from benchmark.pipeline.config import load_params
    from benchmark.pipeline.runs import build_trainer, load_trained
    from benchmark.tasks.manifest import read_manifest

    params_path, profile_name, root, family, method = unit
    params = load_params(params_path)
    profile = params.selected(profile_name)
    torch.set_num_threads(profile.metatrain.torch_threads)
    tasks = read_manifest(Path(root) / "tasks" / f"{family}.csv")
    store = Path(root) / "datasets" / family
    config = parse_method_config(method, profile.method_configs.get(method),
                                 where=f"profiles.{profile_name}.method_configs.{method}", source=params.source,
                                 family=family)
    rows, predictions = [], []
    for seed in range(profile.seeds):
        trainer = build_trainer(method, config, tasks, store, profile.metatrain, profile.seed, seed,
                                run_directory(Path(root) / "runs", family, method, seed), profile.curve_sets)
        load_trained(trainer, log=lambda _: None)
        measured, predicted = measure_run(trainer, tasks, store)
        rows.append({"family": family, "method": method, "seed": seed, **measured})
        predictions += [(family, method, seed, *p) for p in predicted]
    return rows, predictions
