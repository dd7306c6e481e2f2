"""A synthetic identifiability testbed: does a method's task code recover known causal factors (issue 16)?

The real families cannot tell whether CATAL's mechanism works: their factors act through MuJoCo in entangled
ways and nothing guarantees the paper's assumptions. This testbed follows the paper's causal generative model
(Eq. 11-12) by construction, so CATAL's theorem applies and a failure is the method's, not the data's:

- **Factors.** ``n_factors`` causal factors θ, each on a grid of ``levels``; the tasks are the grid points
  within ``max_changed_factors`` interventions of a base task (default 4 factors x 3 levels, at most 2
  changed: 33 tasks).
- **Transitions.** x = (s, a) is random (s ~ N(0, I), a ~ U[-1, 1]), not a trajectory: the theorem needs
  x ~ p(x) independent of θ, and random x keeps a method from reading the task off the state distribution.
- **The generative function** y = g(x, θ) + noise, y = (s', r) (`SyntheticTestbed.outcome`). Factor k < F - 1
  moves only next-state coordinate k, s'_k = s_k + 0.1 (W a)_k + effect θ_k (1 + 0.5 tanh s_k); the last
  factor moves only the reward, r = -0.1 |a|^2 + effect θ_F (1 + 0.5 tanh a_0). Each coefficient of θ lies in
  [0.5, 1.5] effect, so g is continuously invertible in θ (assumption 2) and every factor acts on its own
  output, so a changed factor is identifiable from (x, y).
- **Intervention sets.** Two distinct tasks differ in a random subset I of the factors (1 to 4 of them, mostly
  2); each factor is the only unchanged one in some pairs, which is assumption (1) (p(S ∩ S' = {i}) > 0 for the complements S, S' of two intervention
  sets). The indicator is scored on every pair of distinct tasks.

The true factors never enter training: `train_encoder` hands a method only `TransitionBatch` meta-batches
(T tasks x N transitions, ``task_index`` = grid row) drawn as the suite's trainer draws them, and steps the
method's own `Phase.GENERATOR` and `Phase.ENCODER` objectives. Methods whose representation is trained through
the critic (Offline PEARL: `Phase.META_TRAINING`) have no critic here, so they are not scored (`train_encoder`
raises). θ is used only by `evaluate_encoder`, after training, on held-out transitions.

Scores (`evaluate_encoder`, one `IdentifiabilityScores` per method and seed):

- ``indicator_auroc``: AUROC of Î for "factor i changed within the pair", over every pair of distinct tasks
  and every factor, for methods that have an intervention indicator (`InterventionIndicating`; NaN
  otherwise). Î is per latent dimension and its dimensions are unlabelled, so each factor is matched to one
  gated dimension by the assignment (Hungarian, `scipy.optimize.linear_sum_assignment`) that maximises the
  summed squared correlation between the gated dimensions' task codes and the factors. The assignment looks
  at the codes only, never at Î, so it cannot favour the indicator; a factor that no gated dimension carries
  is still assigned one and its Î then scores near 0.5. Pairs where the factor changed are positives.
- ``mig``, ``dci_d`` (disentanglement), ``dci_c``, ``dci_i``, ``sap``: `benchmark.analysis.disentanglement` scores of
  the task codes (every latent dimension) of ``eval_contexts`` contexts per task against θ, DCI split by task.
- Per latent dimension: ``between`` = std over tasks of the task's mean of the per-transition posterior means
  μ(x, y), ``within`` = root mean over tasks of the variance of μ(x, y) across that task's transitions. A
  dimension that carries the task and not the transition has between >> within; per-transition work (a code
  that auto-encodes y) shows as within >> between, a collapsed dimension as both near 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import pandas as pd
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
from benchmark.analysis.statistics import frame_csv
from benchmark.common import seeding
from benchmark.common.errors import CatalBenchError
from benchmark.common.io import atomic_write_text
from benchmark.learning.meta_batches import MultiTaskData
from benchmark.learning.noise import NoiseSource, drawing_from
from benchmark.learning.optim import Adam
from benchmark.learning.registry import build_encoder, method, parse_method_config
from benchmark.learning.task_encoder import Objective, Phase, TaskEncoder, TransitionBatch
from benchmark.pipeline.config import ProfileConfig
from benchmark.pipeline.runs import build_trainer
from benchmark.tasks.manifest import PROBE_PREFIX, Task

TESTBED_NAME = "synthetic"
"""The ``testbed`` column of the synthetic testbed's rows."""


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
class SyntheticTestbedConfig:
    """The synthetic factored MDP (module docstring)."""

    n_factors: int = 4
    """Causal factors; the last acts on the reward, the others on one next-state coordinate each."""
    levels: tuple[float, ...] = (-1.0, 0.0, 1.0)
    """Values each factor takes; tasks are the full grid (levels ** n_factors of them)."""
    action_dim: int = 2
    effect: float = 0.5
    """Scale of a factor's effect on its output: moving a factor by one level moves the output by 0.25-0.75."""
    noise_std: float = 0.05
    """Std of the Gaussian noise on s' and r; the per-transition resolution with which θ can be read."""
    max_changed_factors: int | None = 2
    """Tasks are the grid points that differ from the base task (every factor at its middle level) in at most
    this many factors (default 2: 1 + 8 + 24 = 33 tasks); None: the full grid. Sparse interventions are the
    regime the paper's theorem is about (its Discussion: a factor that changes in every pair cannot be told
    apart from the others); on the full 3-level grid two tasks share a factor's value with probability 1/3
    only."""
    transitions_per_task: int = 512
    """Training transitions per task (a fixed offline dataset, as in the suite)."""
    eval_transitions_per_task: int = 256
    """Held-out transitions per task, for the scores only."""
    seed: int = 0
    """Seed of the data (not of the method): every method and seed is scored on the same MDP."""

    def __post_init__(self) -> None:
        if self.n_factors < 2:
            raise ValueError("the testbed needs at least two factors (one on the state, one on the reward)")
        if len(set(self.levels)) < 2:
            raise ValueError("each factor needs at least two distinct levels")
        if self.noise_std <= 0 or self.effect <= 0:
            raise ValueError("noise_std and effect must be positive")

    @property
    def obs_dim(self) -> int:
        return self.n_factors - 1


class SyntheticTestbed:
    """The tasks (the factor grid), their offline data and held-out data, all generated at construction."""

    def __init__(self, config: SyntheticTestbedConfig = SyntheticTestbedConfig()) -> None:
        self.config = config
        base = config.levels[len(config.levels) // 2]
        grid = [point for point in itertools.product(config.levels, repeat=config.n_factors)
                if config.max_changed_factors is None
                or sum(value != base for value in point) <= config.max_changed_factors]
        self.factors = torch.tensor(grid, dtype=torch.float32)  # [n_tasks, F], only for scoring
        generator = torch.Generator().manual_seed(config.seed)
        self.action_mixing = torch.randn(config.obs_dim, config.action_dim, generator=generator)
        self.train = self._dataset(config.transitions_per_task, generator)
        self.held_out = self._dataset(config.eval_transitions_per_task, generator)

    @property
    def n_tasks(self) -> int:
        return self.factors.shape[0]

    @property
    def obs_dim(self) -> int:
        return self.config.obs_dim

    @property
    def action_dim(self) -> int:
        return self.config.action_dim

    def outcome(self, obs: Tensor, actions: Tensor, factors: Tensor) -> tuple[Tensor, Tensor]:
        """The noise-free g(x, θ): (s', r) for ``obs [..., obs_dim]``, ``actions [..., A]``, ``factors [..., F]``."""
        effect = self.config.effect
        state_factors, reward_factor = factors[..., :-1], factors[..., -1:]
        next_obs = (obs + 0.1 * actions @ self.action_mixing.t()
                    + effect * state_factors * (1.0 + 0.5 * torch.tanh(obs)))
        rewards = (-0.1 * (actions ** 2).sum(dim=-1, keepdim=True)
                   + effect * reward_factor * (1.0 + 0.5 * torch.tanh(actions[..., :1])))
        return next_obs, rewards

    def _dataset(self, per_task: int, generator: torch.Generator) -> TransitionBatch:
        shape = (self.n_tasks, per_task)
        obs = torch.randn(*shape, self.obs_dim, generator=generator)
        actions = 2.0 * torch.rand(*shape, self.action_dim, generator=generator) - 1.0
        next_obs, rewards = self.outcome(obs, actions, self.factors[:, None, :])
        next_obs = next_obs + self.config.noise_std * torch.randn(next_obs.shape, generator=generator)
        rewards = rewards + self.config.noise_std * torch.randn(rewards.shape, generator=generator)
        return TransitionBatch(obs, actions, rewards, next_obs, torch.arange(self.n_tasks))

    def sample(self, rng: np.random.Generator, n_tasks: int, n_transitions: int, with_replacement: bool,
               data: TransitionBatch | None = None) -> TransitionBatch:
        """A meta-batch ``[n_tasks, n_transitions]`` of the training data (or ``data``), tasks drawn as the
        suite's trainer draws them for this method (`TaskEncoder.meta_batch_with_replacement`)."""
        data = self.train if data is None else data
        rows = (rng.integers(0, self.n_tasks, size=n_tasks) if with_replacement
                else rng.choice(self.n_tasks, size=n_tasks, replace=False))
        cols = rng.integers(0, data.n_transitions, size=(n_tasks, n_transitions))
        rows_t, cols_t = torch.from_numpy(rows)[:, None], torch.from_numpy(cols)
        return TransitionBatch(data.obs[rows_t, cols_t], data.actions[rows_t, cols_t],
                               data.rewards[rows_t, cols_t], data.next_obs[rows_t, cols_t],
                               torch.from_numpy(rows).long())

    def held_out_contexts(self, context_size: int, per_task: int) -> TransitionBatch:
        """``per_task`` disjoint contexts of ``context_size`` held-out transitions for every task, rows ordered
        task-major (row = task * per_task + k)."""
        needed = context_size * per_task
        if needed > self.held_out.n_transitions:
            raise ValueError(f"{per_task} contexts of {context_size} need {needed} held-out transitions per task; "
                             f"the testbed has {self.held_out.n_transitions}")

        def split(values: Tensor) -> Tensor:
            return values[:, :needed].reshape(self.n_tasks * per_task, context_size, values.shape[-1])

        h = self.held_out
        return TransitionBatch(split(h.obs), split(h.actions), split(h.rewards), split(h.next_obs),
                               torch.arange(self.n_tasks).repeat_interleave(per_task))


# ---------------------------------------------------------------------------------------------- training


@dataclass(frozen=True)
class TestbedTraining:
    """Sizes of encoder training on the testbed (the suite's defaults: 16 tasks x 64 transitions)."""

    __test__ = False  # not a pytest class

    steps: int = 2000
    """Optimiser steps of each `Phase.ENCODER` objective (a `Phase.GENERATOR` objective runs its own count,
    capped at this)."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    """Widths of every MLP of every method (each config field named ``*hidden_sizes``): the testbed's states
    have 3 dimensions, and the methods' 3 x 200 defaults would triple the run time without changing what is
    measured. The same for every method, so the comparison stays at equal capacity."""
    meta_batch_tasks: int = 16
    context_size: int = 64
    log_every: int = 100
    """Steps between rows of the training curve (`evaluate_curve_point`); 0: no curve."""
    eval_contexts: int = 4
    """Held-out contexts per task for the scores."""


def config_for_testbed(name: str, training: TestbedTraining) -> Any:
    """Method ``name``'s registered defaults with every ``*hidden_sizes`` field at ``training.hidden_sizes``."""
    config = method(name).default_config()
    sizes = {f.name: training.hidden_sizes for f in dataclasses.fields(config) if f.name.endswith("hidden_sizes")}
    return dataclasses.replace(config, **sizes)


def train_encoder(name: str, testbed: SyntheticTestbed, seed: int, training: TestbedTraining = TestbedTraining(),
                  config: Any = None,
                  on_log: Callable[[int, TaskEncoder], None] | None = None) -> TaskEncoder:
    """Build method ``name`` (`config_for_testbed`, or ``config``) with torch seeded from ``seed`` and train its
    generator and encoder objectives on the testbed's meta-batches; ``on_log(step, encoder)`` every
    ``training.log_every`` encoder steps. Raises ValueError for a method without an encoder-phase objective."""
    torch.manual_seed(seeding.int_seed(seed, "testbed", "init"))
    encoder = build_encoder(name, testbed.obs_dim, testbed.action_dim,
                            config_for_testbed(name, training) if config is None else config)
    encoder_objectives = list(encoder.objectives_in(Phase.ENCODER))
    if not any(o.name == "representation" for o in encoder_objectives):
        raise ValueError(f"method '{name}' trains its representation through the critic "
                         f"({encoder.representation_phase}); the testbed has no critic to train it")
    rng = seeding.rng(seed, "testbed", "batches")
    source = NoiseSource([torch.Generator().manual_seed(seeding.int_seed(seed, "testbed", "noise"))])
    with_replacement = encoder.meta_batch_with_replacement

    def run(objectives: Sequence[Objective], steps: int, log: bool) -> None:
        optimisers = [Adam(o.parameters, lr=o.learning_rate) for o in objectives]
        for step in range(steps):
            if log and on_log is not None and training.log_every and step % training.log_every == 0:
                on_log(step, encoder)
            batch = testbed.sample(rng, training.meta_batch_tasks, training.context_size, with_replacement)
            for objective, optimiser in zip(objectives, optimisers, strict=True):
                with drawing_from(source):
                    total = objective.total(objective.loss(batch))
                optimiser.zero_grad(set_to_none=True)
                total.backward()
                optimiser.step()
        if log and on_log is not None and training.log_every:
            on_log(steps, encoder)

    encoder.train()
    for generator in encoder.objectives_in(Phase.GENERATOR):
        run([generator], min(generator.steps or training.steps, training.steps), log=False)
    run(encoder_objectives, training.steps, log=True)
    encoder.eval()
    return encoder


# ---------------------------------------------------------------------------------------------- scoring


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


def _on_testbed(testbed: SyntheticTestbed, task_codes: np.ndarray) -> tuple[TransitionBatch, np.ndarray, np.ndarray, np.ndarray]:
    """The arguments of `indicator_scores` / `pair_indicators` after the encoder on the testbed: every task's
    held-out transitions as its context, the factors, the codes (task-major) and each code's task."""
    context = testbed.held_out_contexts(testbed.held_out.n_transitions, 1)
    code_tasks = np.repeat(np.arange(testbed.n_tasks), len(task_codes) // testbed.n_tasks)
    return context, testbed.factors.numpy(), task_codes, code_tasks


def testbed_pair_indicators(encoder: InterventionIndicating, testbed: SyntheticTestbed,
                            task_codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`pair_indicators` on the testbed's held-out data (`_on_testbed`)."""
    return pair_indicators(encoder, *_on_testbed(testbed, task_codes))


def _indicator_scores(encoder: InterventionIndicating, testbed: SyntheticTestbed, task_codes: np.ndarray) -> tuple[float, float, float]:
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
    return MechanismState(auroc, changed, unchanged, tuple(between.tolist()), tuple(within.tolist()), dims)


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
                                 state.indicator_unchanged)


# ---------------------------------------------------------------------------------------------- the table

TABLE_COLUMNS = ("testbed", "method", "seed", "indicator_auroc", "mig", "dci_d", "dci_c", "dci_i", "sap",
                 "indicator_changed", "indicator_unchanged", "zl_min_spread_ratio", "between_spread",
                 "within_spread", "n_tasks", "factors", "note")
"""The identifiability table: ``between_spread`` / ``within_spread`` list every latent dimension's spreads
(space-separated, in z's order), ``zl_min_spread_ratio`` is the smallest between / within over the used gated
dimensions (`IdentifiabilityScores.min_spread_ratio`), ``factors`` the varying factors scored, ``note`` why
a row has no scores."""

NO_ENCODER_PHASE = "n/a: trains its representation through the critic (no encoder phase to score)"


def _spread_text(values: Sequence[float]) -> str:
    return " ".join(f"{v:.4g}" for v in values)


def score_row(name: str, seed: int, scores: IdentifiabilityScores, testbed: str = TESTBED_NAME,
              n_tasks: int | None = None, factors: Sequence[str] = ()) -> dict[str, object]:
    """One row of the identifiability table."""
    return {"testbed": testbed, "method": name, "seed": seed, "indicator_auroc": scores.indicator_auroc,
            "mig": scores.mig, "dci_d": scores.dci_d, "dci_c": scores.dci_c, "dci_i": scores.dci_i,
            "sap": scores.sap, "indicator_changed": scores.indicator_changed,
            "indicator_unchanged": scores.indicator_unchanged, "zl_min_spread_ratio": scores.min_spread_ratio(),
            "between_spread": _spread_text(scores.between), "within_spread": _spread_text(scores.within),
            "n_tasks": n_tasks, "factors": ";".join(factors), "note": ""}


def unscored_row(name: str, seed: int, testbed: str, note: str = NO_ENCODER_PHASE) -> dict[str, object]:
    """A row for a method that cannot be scored (Offline PEARL): every score NaN, ``note`` says why."""
    row: dict[str, object] = dict.fromkeys(TABLE_COLUMNS, math.nan)
    return row | {"testbed": testbed, "method": name, "seed": seed, "between_spread": "", "within_spread": "",
                  "factors": "", "note": note}


def has_encoder_phase(name: str) -> bool:
    """Whether method ``name`` has a representation objective of its own (`Phase.ENCODER`), i.e. can be scored
    after pretraining; Offline PEARL trains its encoder through the critic and cannot."""
    encoder = build_encoder(name, 2, 1, config_for_testbed(name, TestbedTraining()))
    return any(o.name == "representation" for o in encoder.objectives_in(Phase.ENCODER))


def identifiability_table(methods: Sequence[str], seeds: Sequence[int], training: TestbedTraining = TestbedTraining(),
                          testbed: SyntheticTestbed | None = None,
                          progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Train and score every method x seed on the synthetic testbed (methods at their registered defaults,
    networks at ``training.hidden_sizes``); a method without an encoder phase gets `unscored_row`."""
    testbed = testbed or SyntheticTestbed()
    rows = []
    for name in methods:
        for seed in seeds:
            if not has_encoder_phase(name):
                rows.append(unscored_row(name, seed, TESTBED_NAME))
                continue
            encoder = train_encoder(name, testbed, seed, training)
            scores = evaluate_encoder(encoder, testbed, training.eval_contexts, training.context_size)
            rows.append(score_row(name, seed, scores, n_tasks=testbed.n_tasks,
                                  factors=[f"theta{k}" for k in range(testbed.config.n_factors)]))
            if progress is not None:
                progress(f"{name} seed {seed}: auroc {scores.indicator_auroc:.3f} mig {scores.mig:.3f} "
                         f"dci_d {scores.dci_d:.3f} sap {scores.sap:.3f} zl ratio {scores.min_spread_ratio():.2f}")
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS))


# ---------------------------------------------------------------------------------- the real families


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
        between, within = latent_spreads(encoder.encode(spread_context).mean.cpu())
    scores = score_codes(codes, factors[code_tasks], code_tasks, scores_config) if factors.shape[1] else \
        dict.fromkeys(("mig", "dci_disentanglement", "dci_completeness", "dci_informativeness", "sap"), math.nan)
    auroc = changed = unchanged = math.nan
    dims: tuple[int, ...] = ()
    if isinstance(encoder, InterventionIndicating) and encoder.uses_indicator:
        auroc, changed, unchanged = indicator_scores(encoder, spread_context, factors, codes, code_tasks)
        dims = tuple(range(encoder.latent_dim))[encoder.indicated_dims]
    result = IdentifiabilityScores(auroc, scores["mig"], scores["dci_disentanglement"], scores["dci_completeness"],
                                   scores["dci_informativeness"], scores["sap"], tuple(between.tolist()),
                                   tuple(within.tolist()), dims, changed, unchanged)
    return result, [n for n, v in zip(factor_names, varying, strict=True) if v]


def family_rows(family: str, methods: Sequence[str], tasks: Sequence[Task], store: str | Path,
                profile: ProfileConfig, profile_name: str, params_source: str, seeds: Sequence[int],
                progress: Callable[[str], None] | None = None) -> list[dict[str, object]]:
    """Rows for one real family: every method x seed pretrained on the family's training tasks exactly as the
    profile's runs pretrain (`benchmark.pipeline.runs.build_trainer`, `MetaTrainer.pretrain_only`), then scored on all of
    its probe tasks pooled (`score_tasks`)."""
    probe_sets = sorted({t.set for t in tasks if t.set.startswith(PROBE_PREFIX)})
    if not probe_sets:
        raise CatalBenchError(f"family '{family}' has no probe sets in its task manifest")
    spec = tasks[0].spec
    rows: list[dict[str, object]] = []
    for name in methods:
        method_config = parse_method_config(name, profile.method_configs.get(name),
                                            where=f"profiles.{profile_name}.method_configs.{name}",
                                            source=params_source, family=family)
        for seed in seeds:
            if not has_encoder_phase(name):
                rows.append(unscored_row(name, seed, family))
                continue
            with tempfile.TemporaryDirectory() as run_dir:
                trainer = build_trainer(name, method_config, tasks, store, profile.metatrain, profile.seed, seed,
                                        run_dir, probe_sets)
                encoder = trainer.pretrain_only()
                scores, factor_names = score_tasks(encoder, trainer.curve_data, spec.factor_names,
                                                   seeding.int_seed(profile.seed, "identifiability", family, seed),
                                                   profile.metatrain.context_size)
            rows.append(score_row(name, seed, scores, testbed=family, n_tasks=trainer.curve_data.n_tasks,
                                  factors=factor_names))
            if progress is not None:
                progress(f"{family} {name} seed {seed}: auroc {scores.indicator_auroc:.3f} mig {scores.mig:.3f} "
                         f"dci_d {scores.dci_d:.3f} zl ratio {scores.min_spread_ratio():.2f}")
    return rows


def profile_training(profile: ProfileConfig) -> TestbedTraining:
    """The synthetic testbed's sizes under a profile: ``identifiability_steps`` encoder steps (2000, the
    testbed's own size, except in smoke); networks, meta-batches and contexts at the testbed's defaults."""
    return TestbedTraining(steps=profile.identifiability_steps)


SYNTHETIC_SEEDS = 3
"""Seeds of the synthetic rows in every profile (the issue's acceptance is over 3 seeds)."""


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmark.pipeline.identifiability --methods catal,catal-icr --seeds 3 --out identifiability.csv``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default="catal,catal-i,catal-c,catal-r,catal-icr,focal,corro,csro,pearl")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--steps", type=int, default=TestbedTraining.steps)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for name in methods:
        method(name)  # unknown names fail before any training
    frame = identifiability_table(methods, range(args.seeds), TestbedTraining(steps=args.steps),
                                  progress=lambda line: print(line, file=sys.stderr, flush=True))
    text = frame_csv(frame)
    if args.out is None:
        sys.stdout.write(text)
    else:
        atomic_write_text(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
