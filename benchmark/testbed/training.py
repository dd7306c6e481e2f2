"""Training a method's encoder on the synthetic testbed, as the suite's trainer would, without the true factors.

`train_encoder` hands a method only `TransitionBatch` meta-batches (T tasks x N transitions, ``task_index`` =
grid row) drawn as the suite's trainer draws them, and steps the method's own `Phase.GENERATOR` and
`Phase.ENCODER` objectives. Methods whose representation is trained through the critic (Offline PEARL:
`Phase.META_TRAINING`) have no critic here, so they cannot be trained (`train_encoder` raises;
`has_encoder_phase` tells them apart). The factors θ are used only by `benchmark.testbed.scoring`, after
training, on held-out transitions.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch

from benchmark.common import seeding
from benchmark.learning.noise import NoiseSource, drawing_from
from benchmark.learning.optim import Adam
from benchmark.learning.registry import build_encoder, method
from benchmark.learning.task_encoder import Objective, Phase, TaskEncoder
from benchmark.testbed.mdp import SyntheticTestbed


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


def has_encoder_phase(name: str) -> bool:
    """Whether method ``name`` has a representation objective of its own (`Phase.ENCODER`), i.e. can be scored
    after pretraining; Offline PEARL trains its encoder through the critic and cannot."""
    encoder = build_encoder(name, 2, 1, config_for_testbed(name, TestbedTraining()))
    return any(o.name == "representation" for o in encoder.objectives_in(Phase.ENCODER))
