"""The scores of a trained encoder against known factors: the testbed's, or a real family's probe tasks.

- ``indicator_auroc``: AUROC of Î for "factor i changed within the pair", over every pair of distinct tasks
  and every factor, for methods that have an intervention indicator (`InterventionIndicating`; NaN
  otherwise). Î is per latent dimension and its dimensions are unlabelled, so each factor is matched to one
  gated dimension by the assignment (Hungarian, `scipy.optimize.linear_sum_assignment`) that maximises the
  summed squared correlation between the gated dimensions' task codes and the factors. The assignment looks
  at the codes only, never at Î, so it cannot favour the indicator; a factor that no gated dimension carries
  is still assigned one and its Î then scores near 0.5. Pairs where the factor changed are positives.
- ``code_difference_auroc``: the same AUROC for the plain normalised code difference |δ| (the difference of
  the two tasks' mean posterior means, over the dimension's within-task spread, which is what Î reads), on
  the same assigned dimensions, for every method (over all its dimensions where it has no indicator). Beside
  ``indicator_auroc`` it shows what Î adds over the code it is computed from.
- ``mig``, ``dci_d`` (disentanglement), ``dci_c``, ``dci_i``, ``sap``: `benchmark.analysis.disentanglement`
  scores of the task codes (every latent dimension) of ``eval_contexts`` contexts per task against θ, DCI
  split by task.
- Per latent dimension: ``between`` = std over tasks of the task's mean of the per-transition posterior means
  μ(x, y), ``within`` = root mean over tasks of the variance of μ(x, y) across that task's transitions. A
  dimension that carries the task and not the transition has between >> within; per-transition work (a code
  that auto-encodes y) shows as within >> between, a collapsed dimension as both near 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from sklearn.metrics import roc_auc_score
from torch import Tensor

from benchmark.analysis.disentanglement import (
    DisentanglementConfig,
    score_codes,
    squared_correlations,
    varying_factors,
)
from benchmark.common import seeding
from benchmark.learning.meta_batches import MultiTaskData
from benchmark.learning.task_encoder import TaskEncoder, TransitionBatch
from benchmark.testbed.mdp import SyntheticTestbed


@runtime_checkable
class InterventionIndicating(Protocol):
    """A task encoder with a soft intervention indicator (CATAL and its ablations that keep Î)."""

    @property
    def indicated_dims(self) -> slice:
        """The latent dimensions Î is defined on (CATAL: z_l)."""

    @property
    def uses_indicator(self) -> bool:
        """Whether Î enters the method's loss at all (not in CATAL-ICR)."""

    def pair_indicator(self, context: TransitionBatch, partner_rows: Tensor) -> Tensor:
        """Î ``[T, len(indicated_dims)]`` for every row of ``context`` paired with row ``partner_rows[t]``."""


@dataclass(frozen=True)
class IdentifiabilityScores:
    """The scores of one trained encoder (module docstring)."""

    indicator_auroc: float
    mig: float
    dci_d: float
    dci_c: float
    dci_i: float
    sap: float
    between: tuple[float, ...]
    """Per latent dimension: spread of the task means of μ(x, y) between tasks."""
    within: tuple[float, ...]
    """Per latent dimension: spread of μ(x, y) within a task."""
    indicated_dims: tuple[int, ...]
    """The latent dimensions Î gates (CATAL's z_l); empty without an indicator."""
    indicator_changed: float
    """Mean Î (over the assigned dimensions) where the factor changed; NaN without an indicator."""
    indicator_unchanged: float
    """Mean Î where it did not."""
    code_difference_auroc: float = math.nan
    """AUROC of the normalised |δ| for "factor changed" (module docstring)."""

    def used_indicated_dims(self, fraction: float = 0.1) -> tuple[int, ...]:
        """Gated dimensions the code uses: between-task spread at least ``fraction`` of the largest of any
        dimension (a scale-free threshold: the latent's scale is the method's own)."""
        top = max(self.between) if self.between else 0.0
        return tuple(d for d in self.indicated_dims if top > 0 and self.between[d] >= fraction * top)

    def min_spread_ratio(self) -> float:
        """Smallest between / within ratio over the used gated dimensions (NaN when none is used)."""
        ratios = [self.between[d] / max(self.within[d], 1e-12) for d in self.used_indicated_dims()]
        return min(ratios) if ratios else math.nan


def latent_spreads(means: Tensor) -> tuple[Tensor, Tensor]:
    """(between, within) per dimension of per-transition means ``[tasks, transitions, L]`` (module docstring)."""
    between = means.mean(dim=1).std(dim=0)
    within = means.var(dim=1).mean(dim=0).sqrt()
    return between, within


def factor_assignment(codes: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """For every factor the column of ``codes [M, D]`` assigned to it: the one-to-one assignment maximising
    the summed squared correlation (with fewer columns than factors, columns are reused in a second round)."""
    score = squared_correlations(codes, factors)  # [D, F]
    assignment = np.empty(factors.shape[1], dtype=np.int64)
    remaining = np.arange(factors.shape[1])
    while remaining.size:
        rows, cols = linear_sum_assignment(-score[:, remaining])
        assignment[remaining[cols]] = rows
        remaining = np.delete(remaining, cols)
    return assignment


def code_difference_auroc(per_task_means: Tensor, factors: np.ndarray, dims: Sequence[int],
                          task_codes: np.ndarray, code_tasks: np.ndarray) -> float:
    """AUROC of the normalised code difference |δ| for "factor changed", over every pair of distinct tasks and
    every factor (module docstring). ``per_task_means [n_tasks, transitions, L]`` are the posterior means
    μ(x, y) of each task's transitions, ``factors [n_tasks, F]`` the varying factors, ``dims`` the dimensions
    the factors are assigned among (by ``task_codes`` of tasks ``code_tasks``, as for Î). NaN where fewer than
    two tasks, no factor, or one class of labels."""
    n_tasks = factors.shape[0]
    if n_tasks < 2 or factors.shape[1] == 0 or not dims:
        return math.nan
    dims = list(dims)
    assignment = factor_assignment(task_codes[:, dims], factors[code_tasks])
    _, within = latent_spreads(per_task_means)
    task_means = per_task_means.mean(dim=1).numpy()[:, dims]
    normalised = task_means / np.maximum(within.numpy()[dims], 1e-12)
    first, second = np.triu_indices(n_tasks, k=1)
    values = np.abs(normalised[first] - normalised[second])[:, assignment]
    labels = factors[first] != factors[second]
    if not 0 < labels.sum() < labels.size:
        return math.nan
    return float(roc_auc_score(labels.reshape(-1), values.reshape(-1)))


def indicator_scores(encoder: InterventionIndicating, context: TransitionBatch, factors: np.ndarray,
                     task_codes: np.ndarray, code_tasks: np.ndarray) -> tuple[float, float, float]:
    """(AUROC, mean Î changed, mean Î unchanged) over all pairs of distinct tasks (module docstring).

    ``context`` has one row per task (row t = task t), ``factors [n_tasks, F]`` their true factors (only the
    varying ones), ``task_codes [M, L]`` codes of held-out contexts of task ``code_tasks[m]``, from which each
    factor is assigned a gated dimension. NaN where fewer than two tasks or one class of labels."""
    if factors.shape[0] < 2 or factors.shape[1] == 0:
        return math.nan, math.nan, math.nan
    values, changed, _ = pair_indicators(encoder, context, factors, task_codes, code_tasks)
    labels, scores = changed.reshape(-1), values.reshape(-1)
    auroc = float(roc_auc_score(labels, scores)) if 0 < labels.sum() < labels.size else math.nan
    changed_mean = float(scores[labels].mean()) if labels.any() else math.nan
    unchanged_mean = float(scores[~labels].mean()) if (~labels).any() else math.nan
    return auroc, changed_mean, unchanged_mean


def pair_indicators(encoder: InterventionIndicating, context: TransitionBatch, factors: np.ndarray,
                    task_codes: np.ndarray, code_tasks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Over every pair of distinct tasks (arguments as `indicator_scores`): Î on each factor's assigned gated
    dimension ``[pairs, F]``, whether the factor changed within the pair ``[pairs, F]``, and the assignment
    (for each factor, its position among the gated dimensions)."""
    n_tasks = factors.shape[0]
    assignment = factor_assignment(task_codes[:, encoder.indicated_dims], factors[code_tasks])
    first, second = torch.triu_indices(n_tasks, n_tasks, offset=1)
    with torch.no_grad():
        indicator = torch.cat([encoder.pair_indicator(context, partners.to(context.obs.device))
                               for partners in _partner_sweeps(n_tasks)]).cpu()  # [sweeps * n_tasks, |dims|]
    values = indicator[_sweep_index(n_tasks)[first, second]][:, assignment].numpy()
    changed = factors[first.numpy()] != factors[second.numpy()]
    return values, changed, assignment


def _on_testbed(testbed: SyntheticTestbed,
                task_codes: np.ndarray) -> tuple[TransitionBatch, np.ndarray, np.ndarray, np.ndarray]:
    """The arguments of `indicator_scores` / `pair_indicators` after the encoder on the testbed: every task's
    held-out transitions as its context, the factors, the codes (task-major) and each code's task."""
    context = testbed.held_out_contexts(testbed.held_out.n_transitions, 1)
    return context, testbed.factors.numpy(), task_codes, _code_tasks(testbed, task_codes)


def _code_tasks(testbed: SyntheticTestbed, task_codes: np.ndarray) -> np.ndarray:
    """The task of each row of ``task_codes`` (task-major, as `held_out_codes` orders them)."""
    return np.repeat(np.arange(testbed.n_tasks), len(task_codes) // testbed.n_tasks)


def testbed_pair_indicators(encoder: InterventionIndicating, testbed: SyntheticTestbed,
                            task_codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`pair_indicators` on the testbed's held-out data (`_on_testbed`)."""
    return pair_indicators(encoder, *_on_testbed(testbed, task_codes))


def _indicator_scores(encoder: InterventionIndicating, testbed: SyntheticTestbed,
                      task_codes: np.ndarray) -> tuple[float, float, float]:
    """`indicator_scores` on the testbed's held-out data (`_on_testbed`)."""
    return indicator_scores(encoder, *_on_testbed(testbed, task_codes))


def _partner_sweeps(n_tasks: int) -> list[Tensor]:
    """Partner vectors whose union pairs every task with every other: sweep k pairs t with (t + k) mod n."""
    return [(torch.arange(n_tasks) + shift) % n_tasks for shift in range(1, n_tasks)]


def _sweep_index(n_tasks: int) -> Tensor:
    """Row of `_partner_sweeps`' concatenated output that holds the pair (t, u): (u - t - 1) mod n sweeps in."""
    t = torch.arange(n_tasks)[:, None]
    u = torch.arange(n_tasks)[None, :]
    return ((u - t) % n_tasks - 1) * n_tasks + t


@dataclass(frozen=True)
class MechanismState:
    """What the training curves follow: Î against the truth and the per-dimension spreads (no DCI fits)."""

    indicator_auroc: float
    indicator_changed: float
    indicator_unchanged: float
    between: tuple[float, ...]
    within: tuple[float, ...]
    indicated_dims: tuple[int, ...]
    code_difference_auroc: float = math.nan


def _compared_dims(encoder: TaskEncoder) -> list[int]:
    """The dimensions |δ| is scored on: Î's where the method uses an indicator, else every dimension."""
    dims = list(range(encoder.latent_dim))
    if isinstance(encoder, InterventionIndicating) and encoder.uses_indicator:
        return dims[encoder.indicated_dims]
    return dims


def mechanism_state(encoder: TaskEncoder, testbed: SyntheticTestbed, task_codes: np.ndarray) -> MechanismState:
    """Î's AUROC and means, and the spreads of μ(x, y) on the held-out transitions; ``task_codes`` are the
    codes of `SyntheticTestbed.held_out_contexts` (task-major), from which factors are assigned to Î's
    dimensions."""
    with torch.no_grad():
        per_task_means = encoder.encode(testbed.held_out).mean
    between, within = latent_spreads(per_task_means)
    auroc = changed = unchanged = math.nan
    dims: tuple[int, ...] = ()
    if isinstance(encoder, InterventionIndicating) and encoder.uses_indicator:
        auroc, changed, unchanged = _indicator_scores(encoder, testbed, task_codes)
        dims = tuple(range(encoder.latent_dim))[encoder.indicated_dims]
    delta_auroc = code_difference_auroc(per_task_means, testbed.factors.numpy(), _compared_dims(encoder),
                                        task_codes, _code_tasks(testbed, task_codes))
    return MechanismState(auroc, changed, unchanged, tuple(between.tolist()), tuple(within.tolist()), dims,
                          delta_auroc)


def held_out_codes(encoder: TaskEncoder, testbed: SyntheticTestbed, eval_contexts: int = 4,
                   context_size: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Task codes ``[n_tasks * eval_contexts, L]`` of held-out contexts and the task of each row."""
    contexts = testbed.held_out_contexts(context_size, eval_contexts)
    with torch.no_grad():
        return encoder.encode(contexts).z.numpy(), contexts.task_index.numpy()


def evaluate_encoder(encoder: TaskEncoder, testbed: SyntheticTestbed, eval_contexts: int = 4,
                     context_size: int = 64, scores_config: DisentanglementConfig | None = None
                     ) -> IdentifiabilityScores:
    """Every score of one trained encoder on the held-out transitions (module docstring)."""
    scores_config = scores_config or DisentanglementConfig(n_estimators=50)
    task_codes, tasks = held_out_codes(encoder, testbed, eval_contexts, context_size)
    scores = score_codes(task_codes, testbed.factors.numpy()[tasks], tasks, scores_config)
    state = mechanism_state(encoder, testbed, task_codes)
    return IdentifiabilityScores(state.indicator_auroc, scores["mig"], scores["dci_disentanglement"],
                                 scores["dci_completeness"], scores["dci_informativeness"], scores["sap"],
                                 state.between, state.within, state.indicated_dims, state.indicator_changed,
                                 state.indicator_unchanged, state.code_difference_auroc)


def score_tasks(encoder: TaskEncoder, data: MultiTaskData, factor_names: Sequence[str], seed: int,
                context_size: int, eval_contexts: int = 4, spread_transitions: int = 256,
                scores_config: DisentanglementConfig | None = None) -> tuple[IdentifiabilityScores, list[str]]:
    """`IdentifiabilityScores` of ``encoder`` on the tasks of ``data`` (a family's probe sets) against their
    true factors (the manifest's values; only the factors that vary among these tasks are scored): codes of
    ``eval_contexts`` contexts of ``context_size`` transitions per task, spreads and Î from
    ``spread_transitions`` transitions per task, all drawn from ``(seed, "identifiability")``."""
    scores_config = scores_config or DisentanglementConfig(n_estimators=50)
    rng = seeding.rng(seed, "identifiability")
    all_factors = np.array([[task.factors[n] for n in factor_names] for task in data.tasks], dtype=np.float64)
    varying = varying_factors(all_factors)
    factors = all_factors[:, varying]
    rows = np.arange(data.n_tasks)
    code_tasks = np.repeat(rows, eval_contexts)
    with torch.no_grad():
        contexts = data.sample(rng, code_tasks, context_size).transitions
        codes = encoder.encode(contexts).z.cpu().numpy()
        spread_context = data.sample(rng, rows, spread_transitions).transitions
        spread_means = encoder.encode(spread_context).mean.cpu()
        between, within = latent_spreads(spread_means)
    scores = score_codes(codes, factors[code_tasks], code_tasks, scores_config) if factors.shape[1] else \
        dict.fromkeys(("mig", "dci_disentanglement", "dci_completeness", "dci_informativeness", "sap"), math.nan)
    auroc = changed = unchanged = math.nan
    dims: tuple[int, ...] = ()
    if isinstance(encoder, InterventionIndicating) and encoder.uses_indicator:
        auroc, changed, unchanged = indicator_scores(encoder, spread_context, factors, codes, code_tasks)
        dims = tuple(range(encoder.latent_dim))[encoder.indicated_dims]
    result = IdentifiabilityScores(auroc, scores["mig"], scores["dci_disentanglement"], scores["dci_completeness"],
                                   scores["dci_informativeness"], scores["sap"], tuple(between.tolist()),
                                   tuple(within.tolist()), dims, changed, unchanged,
                                   code_difference_auroc(spread_means, factors, _compared_dims(encoder), codes,
                                                         code_tasks))
    return result, [n for n, v in zip(factor_names, varying, strict=True) if v]
