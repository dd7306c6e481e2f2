"""The budget study: which resource buys task inference per core-minute, around a profile (mini by default).

One resource is varied at a time (`RESOURCES`), every other size kept at the profile's, on one family (a reduced
grid: the study says which). At each point every method of the grid is trained for the profile's seeds on the
point's own data (the shared collector at the point's split and sizes), evaluated, and measured link by link
(`benchmark.pipeline.inference.measure_run`). A point's row (`POINT_COLUMNS`) gives what the references say,
oracle − task-blind and the oracle's own seed spread, and what the mean over **all** grid methods says:
weighted decodability over the oracle's (kernel probe), the cost of a deranged code and the gain over
task-blind, in the references' pooled seed std. Never one method's rank. ``core_minutes`` is the CPU time of the
point's collection and runs (each recorded beside its store or run, so a resumed study still counts work done
earlier).

Stores are shared between points with the same data (split, collection and root seed), and runs between points
with the same sizes (every resource's own value at the profile's is one point, trained once); a killed study
resumes from both.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmark.analysis.inference import relative_columns
from benchmark.common.io import atomic_write_text
from benchmark.data.collect import collect, finished_tasks
from benchmark.data.store import read_store_manifest
from benchmark.pipeline.config import ProfileConfig
from benchmark.pipeline.inference import measure_run
from benchmark.pipeline.runs import build_trainer, evaluate_run, identity_digest, is_evaluated, load_trained
from benchmark.studies.method_pilot import pilot_method_config, pilot_profile, pilot_tasks

RESOURCES: dict[str, tuple[str, tuple[int, ...]]] = {
    "n_train": ("splits.n_train", (8, 16, 24)),
    "pretrain_steps": ("metatrain.pretrain_steps", (500, 2000, 8000)),
    "meta_steps": ("metatrain.meta_steps", (2500, 5000, 10000)),
    "n_trajectories": ("collect.n_trajectories", (10, 20, 50)),
    "context_size": ("metatrain.context_size", (64, 128, 256)),
    "data_draw": ("seed", (0, 1)),
}
"""Resource -> (the profile field it sets, its points). ``data_draw`` is the profile's root seed: every method
seed shares one dataset per family, so the draw is a source of variance no method seed samples. BRAC steps stop at
4x mini's: a mini run at 10x (25 000) costs about 10x the core-minutes, beyond any mini that fits its budget.
Trajectories stop at 50: a collector of mini's 12k steps per task completes 60 episodes of 200 steps, so 100 would
need more SAC steps, which is another resource (the data's quality)."""

POINT_COLUMNS = ("family", "resource", "value", "methods", "seeds", "core_minutes", "data_return",
                 "reference_gap", "oracle_std", "blind_std", "noise", "decodability_vs_oracle",
                 "usage_deranged", "gain")
"""One row per point: ``reference_gap`` = mean(oracle) − mean(task-blind) of the run score, ``noise`` the two
references' pooled seed std; the last three are means over every learning method's runs (relative columns of
`benchmark.analysis.inference`: test decodability weighted by what each factor is worth to the oracle, over the
oracle's (kernel probe), the cost of a deranged code and the gain over task-blind, both in ``noise``)."""
CPU_RECORD = "budget_cpu.json"
"""Beside each store and run: the CPU seconds its collection or training and evaluation took."""


def point_profile(profile: ProfileConfig, resource: str, value: int) -> ProfileConfig:
    """``profile`` with ``resource`` set to ``value`` (`RESOURCES`), as a pilot runs it (`pilot_profile`)."""
    path, _ = RESOURCES[resource]
    head, _, field = path.rpartition(".")
    if not head:
        changed = dataclasses.replace(profile, **{field: value})
    else:
        changed = dataclasses.replace(profile, **{head: dataclasses.replace(getattr(profile, head), **{field: value})})
    return pilot_profile(changed)


def _timed(path: Path, work: Callable[[], Any]) -> tuple[Any, float]:
    """Run ``work``; its CPU seconds are added to ``path``'s record (and returned, with earlier ones)."""
    before = json.loads(path.read_text(encoding="utf-8"))["cpu_seconds"] if path.exists() else 0.0
    start = time.process_time()
    result = work()
    spent = before + time.process_time() - start
    atomic_write_text(path, json.dumps({"cpu_seconds": spent}) + "\n")
    return result, spent


def _recorded(path: Path) -> float:
    """The CPU seconds a finished store or run recorded (NaN if it was made outside the study)."""
    return json.loads(path.read_text(encoding="utf-8"))["cpu_seconds"] if path.exists() else math.nan


def _data_key(profile: ProfileConfig) -> str:
    """What a point's data depends on: points that agree on it share one store."""
    return identity_digest({"splits": dataclasses.asdict(profile.splits),
                            "collect": dataclasses.asdict(profile.collect), "seed": profile.seed})[:12]


def _point_key(profile: ProfileConfig) -> str:
    """What a point's runs depend on beyond their method: points that agree on it (every resource's value at
    the profile's own) share their runs."""
    return identity_digest({"data": _data_key(profile), "metatrain": dataclasses.asdict(profile.metatrain),
                            "seeds": profile.seeds})[:12]


def run_point(family: str, profile: ProfileConfig, resource: str, value: int, methods: Sequence[str],
              work_dir: str | Path, progress: Callable[[str], None] = print) -> tuple[dict[str, object], pd.DataFrame]:
    """Train, evaluate and measure every method at one point; its `POINT_COLUMNS` row and its runs' rows."""
    work_dir = Path(work_dir)
    point = point_profile(profile, resource, value)
    tasks = pilot_tasks(family, point)
    store = work_dir / "stores" / f"{family}-{_data_key(point)}"
    store.mkdir(parents=True, exist_ok=True)
    if len(finished_tasks(store, point.collect, tasks, point.seed)) == len(tasks):  # collected earlier
        manifest, seconds = read_store_manifest(store), _recorded(store / CPU_RECORD)
    else:
        manifest, seconds = _timed(store / CPU_RECORD, lambda: collect(tasks, point.collect, seed=point.seed,
                                                                      store=store, log=lambda _: None))
    data_return = float(np.mean([manifest["tasks"][t.task_id]["mean_return"] for t in tasks if t.set == "train"]))
    rows = []
    for method in methods:
        config = pilot_method_config(family, point, method, {})
        for seed in range(point.seeds):
            run_dir = work_dir / "runs" / family / _point_key(point) / method / f"seed{seed}"
            trainer = build_trainer(method, config, tasks, store, point.metatrain, point.seed, seed, run_dir,
                                    point.curve_sets)
            if not is_evaluated(trainer):
                def train_and_evaluate(trainer=trainer) -> None:
                    trainer.try_resume(log=lambda _: None)
                    trainer.train()
                    evaluate_run(trainer, tasks, store, log=progress)
                _, spent = _timed(run_dir / CPU_RECORD, train_and_evaluate)
            else:
                load_trained(trainer, log=lambda _: None)
                spent = _recorded(run_dir / CPU_RECORD)
            seconds += spent
            measured, _ = measure_run(trainer, tasks, store)
            rows.append({"family": family, "method": method, "seed": seed, **measured})
            progress(f"budget {family} {resource}={value} {method} seed {seed}: score {rows[-1]['score_own']:.1f}")
    runs = relative_columns(pd.DataFrame(rows))
    learners = runs[~runs["method"].isin(["task-blind", "oracle"])]
    scores = {m: runs.loc[runs["method"] == m, "score_own"] for m in ("task-blind", "oracle")}
    row = {"family": family, "resource": resource, "value": value, "methods": len(methods), "seeds": point.seeds,
           "core_minutes": seconds / 60.0, "data_return": data_return,
           "reference_gap": float(scores["oracle"].mean() - scores["task-blind"].mean()),
           "oracle_std": float(scores["oracle"].std(ddof=1)), "blind_std": float(scores["task-blind"].std(ddof=1)),
           "noise": float(runs["noise"].iloc[0]),
           "decodability_vs_oracle": float(learners["decodability_kernel"].mean()),
           "usage_deranged": float(learners["usage_deranged"].mean()), "gain": float(learners["gain"].mean())}
    return row, runs.assign(resource=resource, value=value)


def budget_study(family: str, profile: ProfileConfig, resources: Sequence[str], methods: Sequence[str],
                 work_dir: str | Path, progress: Callable[[str], None] = print,
                 on_point: Callable[[pd.DataFrame, pd.DataFrame], None] | None = None
                 ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every point of ``resources`` (each resource's points, in `RESOURCES` order): (`POINT_COLUMNS` rows, run
    rows). The profile's own value of each resource is one of its points; those points are one set of runs,
    trained once and listed under every resource. ``on_point(row, runs)`` hears each point as it finishes, so
    that a study stopped part-way has published the points it finished."""
    points, runs = [], []
    for resource in resources:
        for value in RESOURCES[resource][1]:
            row, frame = run_point(family, profile, resource, value, methods, work_dir, progress)
            points.append(row)
            runs.append(frame)
            if on_point is not None:
                on_point(pd.DataFrame([row], columns=list(POINT_COLUMNS)), frame)
    return pd.DataFrame(points, columns=list(POINT_COLUMNS)), pd.concat(runs, ignore_index=True)
