"""The inference stage's measurements of one run: does its code carry the task, and does its policy use it?

Task inference is a chain: the context must give a code that carries the task's factors (*decodability*), and
the policy must act on that code (*usage*); only then can knowing the task pay. For a finished run
(`benchmark.pipeline.runs`), `measure_run` gives both links (`RUN_COLUMNS`):

- **decodability**: the leave-one-task-out R² of the true factors (on the family's normalised axis, as the
  oracle's code has them) from the code the policy sees
  (`TaskEncoder.policy_input`), by a linear probe (ridge, `leave_task_out_r2`) and a non-linear one (k nearest
  neighbours, `leave_task_out_knn_r2`), on the test tasks' offline data cut into disjoint contexts and on the
  training tasks', per factor and as the mean over factors. The training tasks' figure minus the test tasks'
  is the generalisation gap.
- **usage**: the run's test score with its own codes (its final evaluation, ``score.json``), beside the same
  evaluation (the same episodes, resets and contexts) where every test task's policy is given another test
  task's code — a fixed derangement, each task of a set getting the code of the next task of that set, the same
  for every method — and where every task is given the mean code of all test episodes. The drops are how much
  the policy relies on its code; a policy that ignores it loses nothing.

`benchmark.analysis.inference` puts the runs side by side (relative to the oracle, gains in seed noise) and says
per family which link breaks. Nothing here draws at random: the evaluations reuse the run's own evaluation seed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmark.analysis.decodability import leave_task_out_knn_r2, leave_task_out_r2
from benchmark.common.run_files import SCORE_NAME
from benchmark.learning.evaluation import Evaluator, mean_return, offline_context_codes
from benchmark.learning.task_encoder import TaskEncoder
from benchmark.learning.training import MetaTrainer
from benchmark.pipeline.runs import load_data
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET, Task

PROBES = {"ridge": leave_task_out_r2, "knn": leave_task_out_knn_r2}
CONTEXTS = ("test", "train")
CODE_SWAPS = ("own", "deranged", "mean")
"""What the policy is given in the usage evaluations: its own code, another test task's, or the mean code."""


def decodability_columns(factor_names: Sequence[str]) -> list[str]:
    """``r2_<probe>_<contexts>_mean`` and ``r2_<probe>_<contexts>_<factor>`` for the given factors."""
    return [f"r2_{probe}_{contexts}_{name}" for probe in PROBES for contexts in CONTEXTS
            for name in ("mean", *factor_names)]


def normalised_factors(tasks: Sequence[Task], rows: Sequence[int]) -> np.ndarray:
    """Each row's task factors on the family's normalised axis, the oracle's code (`FactorSpec.normalised`: the
    training range on [-1, 1], a multiplicative factor on a log scale): the targets of the probes, so that the
    oracle's own code decodes to 1 and a method's figure reads as a share of it."""
    return np.array([[f.normalised(tasks[r].factors[f.name]) for f in tasks[r].spec.factors] for r in rows],
                    dtype=np.float64)


def policy_codes(encoder: TaskEncoder, data: Any, context_size: int) -> tuple[np.ndarray, np.ndarray]:
    """The code the policy sees (`TaskEncoder.policy_input`) of each task's offline data cut into disjoint
    contexts, ``[M, L]``, and each code's task row in ``data``, ``[M]``."""
    rows, z = offline_context_codes(encoder, data, context_size)
    return encoder.policy_input(z).detach().cpu().numpy(), np.asarray(rows)


def code_decodability(encoder: TaskEncoder, data: Any, tasks: Sequence[Task], context_size: int,
                      contexts: str) -> dict[str, float]:
    """`decodability_columns` of one set of tasks (``contexts``: ``test`` or ``train``), from the policy's code
    on each task's offline data cut into disjoint contexts."""
    codes, groups = policy_codes(encoder, data, context_size)
    factors = normalised_factors(tasks, groups)
    out = {}
    for probe, read_out in PROBES.items():
        r2 = read_out(codes, factors, groups)
        out[f"r2_{probe}_{contexts}_mean"] = float(np.nanmean(r2)) if np.isfinite(r2).any() else math.nan
        out |= {f"r2_{probe}_{contexts}_{name}": float(value)
                for name, value in zip(tasks[0].spec.factor_names, r2, strict=True)}
    return out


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


def measure_run(trainer: MetaTrainer, tasks: Sequence[Task], store: str | Path) -> dict[str, float]:
    """Decodability and usage of a finished, evaluated run (module docstring): ``score_own``,
    ``score_deranged``, ``score_mean`` and `decodability_columns`."""
    config = trainer.config
    test = [t for t in tasks if t.set in TEST_SETS]
    train = [t for t in tasks if t.set == TRAIN_SET]
    recorded = json.loads((trainer.run_dir / SCORE_NAME).read_text(encoding="utf-8"))["scores"]
    row: dict[str, float] = {"score_own": float(np.mean([recorded[s]["last"] for s in TEST_SETS if s in recorded]))}
    evaluator = Evaluator(load_data(store, test, config.device, trainer.identity["method"]), config.eval_episodes,
                          trainer.eval_seed, config.context_size, trainer.env_cache)
    for kind in CODE_SWAPS[1:]:
        swapped = SwappedCodes(trainer.encoder, _swap_for(kind, evaluator, test))
        row[f"score_{kind}"] = _set_score(evaluator.run(swapped, trainer.brac).episodes)
    row |= code_decodability(trainer.encoder, evaluator.data, test, config.context_size, "test")
    row |= code_decodability(trainer.encoder, trainer.train_data, train, config.context_size, "train")
    return row


def measure_unit(unit: tuple[str, str, str, str, str]) -> list[dict[str, object]]:
    """Every seed of one (family, method) of a profile's grid (an executor's unit: a module-level function of
    plain arguments): ``(params path, profile, results root, family, method)`` -> the rows of `measure_run`
    with ``family, method, seed`` in front."""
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
    rows = []
    for seed in range(profile.seeds):
        trainer = build_trainer(method, config, tasks, store, profile.metatrain, profile.seed, seed,
                                run_directory(Path(root) / "runs", family, method, seed), profile.curve_sets)
        load_trained(trainer, log=lambda _: None)
        rows.append({"family": family, "method": method, "seed": seed, **measure_run(trainer, tasks, store)})
    return rows
