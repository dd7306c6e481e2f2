"""Method pilots: the methods under test on one family's pilot data, at a profile's training sizes.

The reference pilot (`benchmark.studies.reference_pilot`) asks whether a family needs task inference; these
studies ask how the protocol treats the methods' encoders (docs/protocol.md, "Reference settings and
departures"). Each is a fixed list of arms, so a study is rerun exactly by naming it:

- ``collector-channel``: the shared collector conditions one SAC agent on the true factors of every task,
  test tasks included, so the behaviour in a test context is a smooth function of the factors. Table 1's
  methods and the two references are trained on the shared collector's data and on per-task SAC agents' data
  of the same environment steps per task; each arm's gain over task-blind and decodability say whether the
  channel changes what the methods infer and how they rank.
- ``pearl-balance``: oyster scales rewards by 5 inside PEARL's own SAC, so its TD loss, which trains the
  encoder, weighs 25x more against the KL than under the shared BRAC's scale 1. The two ways to restore it,
  PEARL's KL weight divided by 25 or the shared BRAC's reward scale 5 for every method, are trained beside
  the current setting; the references at both reward scales show what a shared scale does to every method.
- ``encoder-convergence``: how far each method's encoder is from its own convergence at the profile's budget.
  One run per method and seed with ``CONVERGENCE_MULTIPLE`` times the encoder steps (and BRAC steps, where the
  encoder trains through the critic) is probed along the way: the logged losses and the decodability of the
  policy's code on the training and the test tasks. A probe draws nothing at random, so the first
  ``pretrain_steps`` encoder steps are those of a run at the profile's budget, except where a generator phase
  precedes them (CORRO's CVAE), which is stretched by the same multiple.

The data: the profile's split without probe sets (mini: 8 training and 4 + 4 + 4 test tasks) and its
collection config, with the arm's collector; each collector's store and the runs stay below ``work_dir``, so a
killed study resumes (finished tasks, runs and probe units are kept).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark.analysis.decodability import mean_decodability
from benchmark.common.io import atomic_write_text
from benchmark.data.collect import collect
from benchmark.learning.registry import parse_method_config
from benchmark.pipeline.config import ProfileConfig
from benchmark.pipeline.inference import policy_codes
from benchmark.pipeline.runs import build_trainer, evaluate_run, load_data, training_code_digest
from benchmark.tasks.manifest import TEST_SETS, TRAIN_SET, Task
from benchmark.tasks.splits import build_family_tasks

TABLE1_METHODS = ("pearl", "focal", "corro", "csro", "catal")
REFERENCE_POLICIES = ("task-blind", "oracle")


@dataclass(frozen=True)
class Arm:
    """One trained configuration of a study: a method, the data's collector, and what differs from the
    profile (the method's config fields, the shared BRAC's reward scale)."""

    label: str
    """The arm's name, also its runs' directory."""
    method: str
    collector: str = "shared"
    method_overrides: tuple[tuple[str, object], ...] = ()
    reward_scale: float = 1.0


PEARL_KL_SCALE = 25.0
"""How much more oyster's TD loss weighs against the KL: rewards x 5 scale the squared TD error by 25."""

STUDIES: dict[str, tuple[Arm, ...]] = {
    "collector-channel": tuple(Arm(m, m, collector) for collector in ("shared", "per-task")
                               for m in (*TABLE1_METHODS, *REFERENCE_POLICIES)),
    "pearl-balance": (
        Arm("pearl", "pearl"),
        Arm("pearl-kl-over-25", "pearl", method_overrides=(("kl_lambda", 0.1 / PEARL_KL_SCALE),)),
        Arm("pearl-reward-x5", "pearl", reward_scale=5.0),
        Arm("task-blind", "task-blind"), Arm("task-blind-reward-x5", "task-blind", reward_scale=5.0),
        Arm("oracle", "oracle"), Arm("oracle-reward-x5", "oracle", reward_scale=5.0),
    ),
}
"""The studies that train whole runs and score them (module docstring); ``encoder-convergence`` probes runs
instead (`encoder_convergence`)."""
CONVERGENCE_STUDY = "encoder-convergence"
STUDY_NAMES = (*STUDIES, CONVERGENCE_STUDY)

ARM_COLUMNS = ("study", "family", "collector", "arm", "method", "method_overrides", "reward_scale", "seed",
               "score", *(f"score_{s}" for s in TEST_SETS), "decodability_test", "decodability_train",
               "data_return")
"""One row per arm and seed: ``score`` is the mean final return over the test sets (the profile's score rule),
``decodability_*`` the leave-one-task-out ridge R² of the true factors from the policy's code
(`benchmark.analysis.decodability`) on the test / training tasks' offline contexts, ``data_return`` the mean
return of the collector's kept trajectories over the training tasks."""

CONVERGENCE_MULTIPLE = 8
"""The probed run's encoder budget, in multiples of the profile's ``pretrain_steps`` (CORRO's generator's too)."""
META_MULTIPLE = 4
"""The probed run's BRAC budget, in multiples of ``meta_steps``, for an encoder that trains through the critic."""
ENCODER_PROBES = (0, 1 / 8, 1 / 4, 1 / 2, 1, 2, 4, 8)
META_PROBES = (0, 1 / 4, 1 / 2, 1, 2, 4)
"""Where a probed run is measured, in multiples of the profile's budget of the phase."""
LOSS_WINDOW = 50
"""Iterations over which a probe averages each logged loss (minibatch losses are noisy)."""
CONVERGENCE_COLUMNS = ("family", "method", "seed", "phase", "step", "budget_multiple", "quantity", "value")
"""One row per probe and quantity: ``decodability_train`` / ``decodability_test`` (as in `ARM_COLUMNS`) or
``loss:<name>`` (the mean of a logged loss over the last `LOSS_WINDOW` iterations; none at step 0)."""


def pilot_profile(profile: ProfileConfig) -> ProfileConfig:
    """The profile as a pilot runs it: no probe sets, one collection worker, and the learning curve evaluated
    only after the last iteration (the score rule reads the final evaluation)."""
    metatrain = dataclasses.replace(profile.metatrain, eval_every=profile.metatrain.meta_steps)
    return dataclasses.replace(profile, splits=dataclasses.replace(profile.splits, probes={}),
                               collect=dataclasses.replace(profile.collect, workers=1), metatrain=metatrain)


def pilot_tasks(family: str, profile: ProfileConfig) -> list[Task]:
    """The family's tasks of the profile's split (a pilot's profile has no probe sets)."""
    from benchmark.tasks.families import get_family
    return build_family_tasks(get_family(family, where="family"), profile.splits, seed=profile.seed)


def pilot_store(family: str, profile: ProfileConfig, collector: str, work_dir: Path, tasks: Sequence[Task],
           progress: Callable[[str], None]) -> tuple[Path, float]:
    """The collector's store (collected, or resumed, below ``work_dir``) and its data's mean training return."""
    store = work_dir / collector / "store"
    config = dataclasses.replace(profile.collect, collector=collector)
    progress(f"{family}: collecting with the {collector} collector into {store} (finished tasks are kept)")
    manifest = collect(tasks, config, seed=profile.seed, store=store, log=lambda _: None)
    train = [t for t in tasks if t.set == TRAIN_SET]
    return store, float(np.mean([manifest["tasks"][t.task_id]["mean_return"] for t in train]))


def policy_code_decodability(encoder: Any, data: Any, tasks: Sequence[Task], context_size: int) -> float:
    """The mean leave-one-task-out ridge R² of ``tasks``' raw factors (as ``disentanglement.csv`` reads them, not
    the inference stage's normalised axis) from the policy's code (`benchmark.pipeline.inference.policy_codes`);
    ``data`` holds the tasks' data in that order."""
    codes, rows = policy_codes(encoder, data, context_size)
    names = tasks[0].spec.factor_names
    factors = np.array([[tasks[r].factors[n] for n in names] for r in rows], dtype=np.float64)
    return mean_decodability(codes, factors, rows)


def pilot_method_config(family: str, profile: ProfileConfig, method: str, overrides: Mapping[str, object]) -> Any:
    """The method's config as the profile runs it on ``family`` (its reference settings there), with
    ``overrides``."""
    return parse_method_config(method, {**profile.method_configs.get(method, {}), **overrides},
                               where=f"method_configs.{method}", family=family)


def run_arms(study: str, family: str, profile: ProfileConfig, seeds: int, work_dir: str | Path,
             progress: Callable[[str], None] = print) -> pd.DataFrame:
    """Train and score every arm of ``study`` for ``seeds`` seeds (`ARM_COLUMNS`)."""
    work_dir, profile = Path(work_dir), pilot_profile(profile)
    tasks = pilot_tasks(family, profile)
    train = [t for t in tasks if t.set == TRAIN_SET]
    test = [t for t in tasks if t.set != TRAIN_SET]
    stores: dict[str, tuple[Path, float]] = {}
    rows = []
    for arm in STUDIES[study]:
        if arm.collector not in stores:
            stores[arm.collector] = pilot_store(family, profile, arm.collector, work_dir, tasks, progress)
        store, data_return = stores[arm.collector]
        overrides = dict(arm.method_overrides)
        method_config = pilot_method_config(family, profile, arm.method, overrides)
        config = dataclasses.replace(profile.metatrain, brac=dataclasses.replace(profile.metatrain.brac,
                                                                                 reward_scale=arm.reward_scale))
        for seed in range(seeds):
            run_dir = work_dir / arm.collector / "runs" / arm.label / f"seed{seed}"
            trainer = build_trainer(arm.method, method_config, tasks, store, config, profile.seed, seed, run_dir,
                                    profile.curve_sets)
            trainer.try_resume(log=lambda _: None)
            trainer.train()
            scores = evaluate_run(trainer, tasks, store, log=progress)
            test_data = load_data(store, test, config.device, arm.method)
            row = {"study": study, "family": family, "collector": arm.collector, "arm": arm.label,
                   "method": arm.method, "method_overrides": json.dumps(overrides, sort_keys=True),
                   "reward_scale": arm.reward_scale, "seed": seed,
                   "score": float(np.mean([scores[s]["last"] for s in TEST_SETS if s in scores])),
                   **{f"score_{s}": scores[s]["last"] if s in scores else math.nan for s in TEST_SETS},
                   "decodability_test": policy_code_decodability(trainer.encoder, test_data, test,
                                                                 config.context_size),
                   "decodability_train": policy_code_decodability(trainer.encoder, trainer.train_data, train,
                                                                  config.context_size),
                   "data_return": data_return}
            rows.append(row)
            progress(f"{study} {family} [{arm.collector}] {arm.label} seed {seed}: score {row['score']:.1f}, "
                     f"decodability {row['decodability_test']:.2f} (test) / {row['decodability_train']:.2f} (train)")
    return pd.DataFrame(rows, columns=list(ARM_COLUMNS))


def summarise_arms(frame: pd.DataFrame) -> pd.DataFrame:
    """Per collector and arm: the mean score, its seed std, the gain over task-blind (same collector and
    reward scale) in units of the noise of the difference, sqrt(s_arm^2 / n + s_blind^2 / n_blind), and the
    mean decodabilities."""
    out = []
    for (collector, arm), group in frame.groupby(["collector", "arm"], sort=False):
        blind = frame[(frame["collector"] == collector) & (frame["method"] == "task-blind")
                      & (frame["reward_scale"] == group["reward_scale"].iloc[0])]["score"]
        scores = group["score"]
        noise = math.sqrt(scores.var(ddof=1) / len(scores) + blind.var(ddof=1) / len(blind)) if len(blind) else math.nan
        gain = (scores.mean() - blind.mean()) / noise if noise and noise > 0 else math.nan
        out.append({"collector": collector, "arm": arm, "method": group["method"].iloc[0], "n": len(group),
                    "score_mean": scores.mean(), "score_std": scores.std(ddof=1),
                    "gain_over_blind_in_noise": gain,
                    "decodability_test": group["decodability_test"].mean(),
                    "decodability_train": group["decodability_train"].mean(),
                    "data_return": group["data_return"].iloc[0]})
    return pd.DataFrame(out)


# ---------------------------------------------------------------------------------------------------------------
# Encoder convergence


def _probe_iterations(schedule: Sequence[Any], profile: ProfileConfig, trains_through_critic: bool
                      ) -> dict[int, tuple[str, int, float]]:
    """Iteration (after it) -> (phase, step within the phase, budget multiple) of every probe."""
    probes: dict[int, tuple[str, int, float]] = {}
    spans = {span.name: span for span in schedule}
    budgets = [("encoder", profile.metatrain.pretrain_steps, ENCODER_PROBES)]
    if trains_through_critic:
        budgets.append(("meta", profile.metatrain.meta_steps, META_PROBES))
    for phase, budget, multiples in budgets:
        if phase not in spans:
            continue
        for multiple in multiples:
            step = round(budget * multiple)
            probes[spans[phase].start + step] = (phase, step, multiple)
    return probes


def _convergence_profile(profile: ProfileConfig, method: str, trains_through_critic: bool) -> ProfileConfig:
    c = profile.metatrain
    if trains_through_critic:
        meta = {"behaviour_steps": c.behaviour_steps, "meta_steps": c.meta_steps * META_MULTIPLE,
                "eval_every": c.meta_steps * META_MULTIPLE}
    else:  # a frozen encoder: nothing after pretraining moves it
        meta = {"behaviour_steps": 1, "meta_steps": 1, "eval_every": 1}
    metatrain = dataclasses.replace(c, pretrain_steps=c.pretrain_steps * CONVERGENCE_MULTIPLE,
                                    checkpoint_every=10 ** 9, **meta)
    configs = dict(profile.method_configs)
    if "generator_steps" in configs.get(method, {}):
        generator = dict(configs[method])
        generator["generator_steps"] = int(generator["generator_steps"]) * CONVERGENCE_MULTIPLE
        configs[method] = generator
    return dataclasses.replace(profile, metatrain=metatrain, method_configs=configs)


def encoder_convergence(family: str, profile: ProfileConfig, seeds: int, work_dir: str | Path,
                        methods: Sequence[str] = TABLE1_METHODS,
                        progress: Callable[[str], None] = print) -> pd.DataFrame:
    """The probes of each method's long run (`CONVERGENCE_COLUMNS`; module docstring), on the shared
    collector's data. Each method and seed is a unit kept in ``work_dir/convergence`` under its identity."""
    work_dir, base = Path(work_dir), pilot_profile(profile)
    tasks = pilot_tasks(family, base)
    train = [t for t in tasks if t.set == TRAIN_SET]
    test = [t for t in tasks if t.set != TRAIN_SET]
    store, _ = pilot_store(family, base, "shared", work_dir, tasks, progress)
    rows: list[dict[str, object]] = []
    for method in methods:
        for seed in range(seeds):
            rows += _convergence_unit(family, base, method, seed, tasks, train, test, store, work_dir, progress)
    return pd.DataFrame(rows, columns=list(CONVERGENCE_COLUMNS))


def _convergence_unit(family: str, base: ProfileConfig, method: str, seed: int, tasks: Sequence[Task],
                      train: Sequence[Task], test: Sequence[Task], store: Path, work_dir: Path,
                      progress: Callable[[str], None]) -> list[dict[str, object]]:
    probe_config = pilot_method_config(family, base, method, {})
    through_critic = _trains_through_critic(method, probe_config, train, store, base)
    profile = _convergence_profile(base, method, through_critic)
    method_config = pilot_method_config(family, profile, method, {})
    identity = {"method": method, "method_config": dataclasses.asdict(method_config) if method_config else None,
                "metatrain": dataclasses.asdict(profile.metatrain), "collect": dataclasses.asdict(profile.collect),
                "seed": seed, "probes": [ENCODER_PROBES, META_PROBES, LOSS_WINDOW],
                "code_sha256": training_code_digest(method)}
    unit = work_dir / "convergence" / method / f"seed{seed}.json"
    if unit.exists():
        record = json.loads(unit.read_text(encoding="utf-8"))
        if record.get("identity") == json.loads(json.dumps(identity)):
            return record["rows"]
    trainer = build_trainer(method, method_config, tasks, store, profile.metatrain, profile.seed, seed,
                            work_dir / "convergence" / method / f"seed{seed}-run", profile.curve_sets)
    probes = _probe_iterations(trainer.schedule, base, through_critic)
    test_data = load_data(store, test, profile.metatrain.device, method)
    context = profile.metatrain.context_size
    rows: list[dict[str, object]] = []

    def probe(iteration: int) -> None:
        if iteration not in probes:
            return
        phase, step, multiple = probes[iteration]
        values = {"decodability_train": policy_code_decodability(trainer.encoder, trainer.train_data, train, context),
                  "decodability_test": policy_code_decodability(trainer.encoder, test_data, test, context)}
        window: dict[str, list[float]] = {}
        for logged_at, logged_phase, name, value in trainer.loss_rows:
            if logged_phase == phase and iteration - LOSS_WINDOW <= logged_at < iteration:
                window.setdefault(f"loss:{name}", []).append(value)
        values |= {name: float(np.mean(v)) for name, v in sorted(window.items())}
        rows.extend({"family": family, "method": method, "seed": seed, "phase": phase, "step": step,
                     "budget_multiple": multiple, "quantity": q, "value": v} for q, v in values.items())
        if step and multiple in (1, CONVERGENCE_MULTIPLE if phase == "encoder" else META_MULTIPLE):
            progress(f"{CONVERGENCE_STUDY} {family} {method} seed {seed}: {phase} step {step}: decodability "
                     f"{values['decodability_test']:.2f} (test) / {values['decodability_train']:.2f} (train)")

    probe(0)
    trainer.train(on_iteration=probe)
    atomic_write_text(unit, json.dumps({"identity": identity, "rows": rows}, sort_keys=True) + "\n")
    return rows


def _trains_through_critic(method: str, method_config: Any, train: Sequence[Task], store: Path,
                           profile: ProfileConfig) -> bool:
    from benchmark.learning.registry import build_encoder
    data = load_data(store, train[:1], "cpu", method)
    return build_encoder(method, data.obs_dim, data.act_dim, method_config).trains_through_critic


def summarise_convergence(frame: pd.DataFrame) -> pd.DataFrame:
    """Per method and phase: the test decodability at the profile's budget (multiple 1) and at the longest,
    and, for each objective's total loss (or the critic's TD loss in the BRAC phase), its value at both and the
    fraction of the fall from the first probe to the last that had happened by the profile's budget."""
    out = []
    for (method, phase), group in frame.groupby(["method", "phase"], sort=False):
        by = group.groupby(["quantity", "budget_multiple"])["value"].mean()
        last = group["budget_multiple"].max()
        record: dict[str, object] = {"method": method, "phase": phase, "longest_multiple": last,
                                     "decodability_test_at_1": by.get(("decodability_test", 1.0), math.nan),
                                     "decodability_test_at_longest": by.get(("decodability_test", last), math.nan),
                                     "decodability_test_best": by.loc["decodability_test"].max()}
        losses = [q for q in by.index.get_level_values(0).unique()
                  if q.endswith("/total") or q == "loss:critic"]
        for name in losses:
            curve = by.loc[name]
            first, at_one, end = curve.iloc[0], curve.get(1.0, math.nan), curve.loc[last]
            record[f"{name} at 1"] = at_one
            record[f"{name} at longest"] = end
            record[f"{name} fall done at 1"] = (first - at_one) / (first - end) if first != end else math.nan
        out.append(record)
    return pd.DataFrame(out)
