"""The data pilot at the paper's budget: does per-task SAC at the paper profile's 100k steps give data with
behaviour where mini's collector does not?

Five tasks: ant-dir's two opposite directions (0 and π), walker-params at its training range's two extremes (every
factor at the low end, every factor at the high end) and one halfcheetah-vel task (the middle of its velocity
range) as a control. Each family's tasks are collected twice at the same environment steps: by the paper's
per-task SAC (`train_sac`, the paper profile's SAC) and by the shared collector (`train_shared_sac`, one update per
environment step, so both make as many updates as steps). The learning curve is read from the experience itself:
the mean return of the episodes ending in each window of environment steps and, for ant-dir, the mean speed along
the target direction (its reward per step is that speed, `benchmark.tasks.envs.target_direction_reward`).

The six units (a family under a collector) are independent: they run on the suite's executors (`paper-pilot
--workers 2` runs two at once here; `--executor ray|slurm` elsewhere). Resumable by unit: a unit's rows are kept in
the work directory once it finishes, and the file is assembled from those in the units' order, so its bytes do not
depend on which worker finished first.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from benchmark.common import seeding
from benchmark.common.executors import Executor, LocalExecutor
from benchmark.common.io import atomic_write_text
from benchmark.common.progress import progress_bar
from benchmark.data.config import SACConfig
from benchmark.tasks.families import get_family
from benchmark.tasks.manifest import TRAIN_SET, Task, make_task

COLLECTORS = ("per-task", "shared")
COLUMNS = ("family", "task_id", "label", "collector", "env_steps", "episodes", "mean_return", "target_speed")
"""One row per task x collector x window: ``env_steps`` is the window's end, ``target_speed`` ant-dir's mean
speed along its direction per step (NaN elsewhere)."""


def pilot_tasks() -> list[tuple[Task, str]]:
    """The five tasks with a label each (module docstring)."""
    chosen: list[tuple[str, str, dict[str, float]]] = [
        ("ant-dir", "direction 0", {"direction": 0.0}), ("ant-dir", "direction pi", {"direction": math.pi})]
    walker = get_family("walker-params")
    for label, end in (("every factor low", "low"), ("every factor high", "high")):
        chosen.append(("walker-params", label, {f.name: getattr(f.train, end) for f in walker.factors}))
    cheetah = get_family("halfcheetah-vel")
    velocity = next(f for f in cheetah.factors if f.name == "velocity").train
    chosen.append(("halfcheetah-vel", "control", {"velocity": (velocity.low + velocity.high) / 2}))
    tasks = []
    for index, (family, label, factors) in enumerate(chosen):
        tasks.append((make_task(family, TRAIN_SET, index, {**get_family(family).defaults(), **factors}), label))
    return tasks


def learning_curve(experience: dict[str, np.ndarray], window: int, target_speed: bool) -> list[dict[str, float]]:
    """Per window of ``window`` environment steps: the complete episodes ending in it, their mean return and (for
    ant-dir) their mean reward per step, which is the speed along the target."""
    ends = np.flatnonzero(experience["terminated"] | experience["truncated"])
    starts = np.concatenate([[0], ends[:-1] + 1])
    rows = []
    for stop in range(window, len(experience["rewards"]) + 1, window):
        inside = [(s, e) for s, e in zip(starts, ends, strict=True) if stop - window <= e < stop]
        returns = [float(experience["rewards"][s:e + 1].sum()) for s, e in inside]
        speeds = [float(experience["rewards"][s:e + 1].mean()) for s, e in inside]
        rows.append({"env_steps": stop, "episodes": len(inside),
                     "mean_return": float(np.mean(returns)) if returns else math.nan,
                     "target_speed": float(np.mean(speeds)) if speeds and target_speed else math.nan})
    return rows


def run_unit(family: str, collector: str, tasks: Sequence[tuple[Task, str]], config: SACConfig, steps: int,
             warmup: int, window: int, seed: int, on_step: Callable[[int], None] | None = None) -> pd.DataFrame:
    """One family's tasks under one collector: their learning curves (`COLUMNS`). ``on_step``: the SAC loop's
    progress callback (environment steps per task done)."""
    from benchmark.data.sac_training import train_sac, train_shared_sac

    members = [task for task, _ in tasks]
    seeds = [seeding.int_seed(seed, "paper-pilot", task.task_id) for task in members]
    if collector == "per-task":
        experience = train_sac(members, config, steps, warmup, seeds, on_step=on_step)
    else:
        experience = train_shared_sac(members, config, steps, warmup, seeds,
                                      agent_seed=seeding.int_seed(seed, "paper-pilot", family, "shared"),
                                      updates_per_step=len(members), on_step=on_step)
    rows = []
    for (task, label), arrays in zip(tasks, experience, strict=True):
        for point in learning_curve(arrays, window, target_speed=family == "ant-dir"):
            rows.append({"family": family, "task_id": task.task_id, "label": label, "collector": collector, **point})
    return pd.DataFrame(rows, columns=list(COLUMNS))


END_WINDOWS = 4
"""Windows averaged for where a curve ends (`final_points`): one window holds a few episodes and is noisy."""


def final_points(rows: pd.DataFrame, windows: int = END_WINDOWS) -> pd.DataFrame:
    """Per task x collector, where its curve ends: the mean return and (ant-dir) target speed over its last
    ``windows`` windows, the numbers docs/protocol.md quotes."""
    curve = ["family", "task_id", "label", "collector"]
    tail = rows.groupby(curve, sort=False).tail(windows)
    return (tail.groupby(curve, sort=False)
            .agg(env_steps=("env_steps", "max"), mean_return=("mean_return", "mean"),
                 target_speed=("target_speed", "mean"))
            .reset_index())


class PilotUnit(NamedTuple):
    """One family's tasks under one collector, and the file its rows go to (an executor's unit: picklable)."""

    family: str
    collector: str
    tasks: tuple[tuple[Task, str], ...]
    config: SACConfig
    steps: int
    warmup: int
    window: int
    seed: int
    out: str
    position: int = 0
    """The line of its progress bar (a unit runs for tens of minutes at the paper's steps)."""


def run_pilot_unit(unit: PilotUnit) -> str:
    """Collect ``unit`` and write its rows atomically to ``unit.out`` (units communicate through files)."""
    from benchmark.analysis.csv_format import frame_csv

    with progress_bar(total=unit.steps, desc=f"{unit.family}, {unit.collector}", unit="step",
                      position=unit.position, leave=False) as bar:
        rows = run_unit(unit.family, unit.collector, unit.tasks, unit.config, unit.steps, unit.warmup,
                        unit.window, unit.seed, on_step=lambda done: bar.update(done - bar.n))
    atomic_write_text(unit.out, frame_csv(rows))
    return unit.out


def pilot_units(work_dir: Path, config: SACConfig, steps: int, warmup: int, window: int, seed: int
                ) -> list[PilotUnit]:
    """Every family x collector, in the order the file lists them."""
    tasks = pilot_tasks()
    units = []
    for family in dict.fromkeys(task.family for task, _ in tasks):
        members = tuple((task, label) for task, label in tasks if task.family == family)
        for collector in COLLECTORS:
            out = str(work_dir / f"{family}-{collector}-{steps}.csv")
            units.append(PilotUnit(family, collector, members, config, steps, warmup, window, seed, out))
    return units


def paper_pilot(work_dir: str | Path, config: SACConfig, steps: int, warmup: int, window: int, seed: int = 0,
                progress: Callable[[str], None] = print, executor: Executor | None = None) -> pd.DataFrame:
    """Every unit (family x collector), resumed from ``work_dir`` and the rest run on ``executor`` (default:
    one after another in this process): the pilot's rows."""
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    units = pilot_units(work_dir, config, steps, warmup, window, seed)
    pending = [unit._replace(position=i) for i, unit in enumerate(u for u in units if not Path(u.out).exists())]
    for unit in pending:
        progress(f"paper-pilot: {unit.family}, {unit.collector} collector, {steps} steps per task")
    if pending:
        for _, out in (executor or LocalExecutor(1)).imap_unordered(run_pilot_unit, pending):
            progress(f"paper-pilot: {out} written")
    # Every unit's rows as a resumed pilot reads them, in the units' order.
    return pd.concat([pd.read_csv(unit.out) for unit in units], ignore_index=True)
