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
from benchmark.testbed.instances import TestbedInstance
from benchmark.testbed.scoring import score_tasks
from benchmark.testbed.table import score_row, testbed_row, unscored_row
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


FamilyUnit = tuple[str, str, str, str, str, str, int]
"""(params path, profile, family, manifest path, store, method, seed): one real-family row of the stage."""
SyntheticUnit = tuple[str, TestbedInstance, int, TestbedTraining, dict[str, object], int, tuple[str, ...],
                      str | None]
"""(method, held-out instance, seed, training sizes, the method's chosen setting, torch threads): one synthetic
row."""


def family_unit_row(unit: FamilyUnit) -> dict[str, object]:
    """One method x seed of one real family (an executor's unit: a module-level function of plain arguments), the
    row `family_rows` gives it. Each row seeds its own training and scoring, so the rows do not depend on which
    worker runs them or in what order."""
    from benchmark.pipeline.config import load_params
    from benchmark.tasks.manifest import read_manifest

    params_path, profile_name, family, manifest, store, name, seed = unit
    params = load_params(params_path)
    profile = params.selected(profile_name)
    return family_rows(family, [name], read_manifest(manifest), store, profile, profile_name, params.source,
                       [seed])[0]


def synthetic_unit_row(unit: SyntheticUnit) -> dict[str, object]:
    """One method x held-out instance x seed of the synthetic testbed (an executor's unit), trained and scored at
    the profile's torch threads, as the stage's own process would. The unit carries params.yaml's ``plugins``
    (and the file's name, for an error): a pool worker is a fresh process whose registry knows only the built-in
    methods until it imports them, as `family_unit_row` does by reading the params file."""
    import torch

    from benchmark.learning.registry import load_plugins

    name, instance, seed, training, overrides, threads, plugins, source = unit
    load_plugins(plugins, source)
    torch.set_num_threads(threads)
    return testbed_row(name, instance, seed, training, overrides)


def profile_training(profile: ProfileConfig) -> TestbedTraining:
    """The synthetic testbed's sizes under a profile: ``identifiability_steps`` encoder steps (2000, the
    testbed's own size, except in smoke); networks, meta-batches and contexts at the testbed's defaults."""
    return TestbedTraining(steps=profile.identifiability_steps)
