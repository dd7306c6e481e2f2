"""The identifiability stage: the synthetic testbed's rows, and every real family's probe tasks scored after
pretraining each method exactly as the profile's runs pretrain it."""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from benchmark.common import seeding
from benchmark.common.errors import CatalBenchError
from benchmark.learning.registry import parse_method_config
from benchmark.pipeline.config import ProfileConfig
from benchmark.pipeline.runs import build_trainer
from benchmark.tasks.manifest import PROBE_PREFIX, Task
from benchmark.testbed.scoring import score_tasks
from benchmark.testbed.table import score_row, unscored_row
from benchmark.testbed.training import TestbedTraining, has_encoder_phase


def family_rows(family: str, methods: Sequence[str], tasks: Sequence[Task], store: str | Path,
                profile: ProfileConfig, profile_name: str, params_source: str, seeds: Sequence[int],
                progress: Callable[[str], None] | None = None) -> list[dict[str, object]]:
    """Rows for one real family: every method x seed pretrained on the family's training tasks exactly as the
    profile's runs pretrain (`benchmark.pipeline.runs.build_trainer`, `MetaTrainer.pretrain_only`), then
    scored on all of its probe tasks pooled (`benchmark.testbed.scoring.score_tasks`)."""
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
