"""Running the testbed selection (`benchmark.testbed.selection`) and writing its result; the identifiability
stage reads it through `benchmark.pipeline.selection_files`.

Every trial's training on one tuning instance with one seed is a unit of work, written as one JSON file under
the work directory as soon as it is scored (atomically), so a killed selection resumes where it stopped and
a finished one reruns nothing. A unit records its trial, steps, whole config and a digest of the code that
trained and scored it; a unit that differs in any of them is refused, never reused. The result is two files,
committed: ``trials.csv``, every unit's row of the identifiability table with its ``trial`` label, and
``chosen.json``, with the procedure and, per method, its space, the winning trial (``chosen``: overrides of
the testbed defaults of the time, its label) and ``setting``: the winner's value of every field of the space,
which is what is applied, so that a later change of a method's defaults cannot change what the selection
chose. The ``identifiability`` stage reads both: the settings for its held-out rows, and the winning trial's
rows as its tuning rows.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import pandas as pd

from benchmark.common.errors import CatalBenchError
from benchmark.common.io import atomic_write_text
from benchmark.pipeline.selection_files import CHOSEN_FILE, TRIAL_COLUMNS, TRIALS_FILE
from benchmark.testbed.instances import TUNING_INSTANCES, TUNING_SEEDS, TestbedInstance
from benchmark.testbed.selection import CRITERION, SPACES, TRIALS, choose, trial_label, trials
from benchmark.testbed.table import testbed_row
from benchmark.testbed.training import TestbedTraining, config_for_testbed


def _unit_path(work_dir: Path, method: str, index: int, instance: str, seed: int) -> Path:
    return work_dir / method / f"trial{index}-{instance.replace('/', '_')}-seed{seed}.json"


def _code_digest(method: str) -> str:
    """sha256 of what a unit's numbers depend on: the method's own files, the harness's learning code and the
    testbed and its scores."""
    from benchmark.common.source_digest import files_digest, method_source_files
    from benchmark.learning.registry import method as method_spec

    root = Path(__file__).resolve().parents[1]
    shared = [*sorted((root / "learning").glob("*.py")), *sorted((root / "testbed").glob("*.py")),
              root / "analysis" / "disentanglement.py"]
    return files_digest([*method_source_files(method_spec(method).source_module), *shared], root.parent)


def _json_config(config: object) -> dict[str, object]:
    """A config as it reads back from JSON (tuples as lists)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))  # type: ignore[call-overload]


def run_selection(methods: Sequence[str], training: TestbedTraining, work_dir: Path,
                  progress: Callable[[str], None], instances: Sequence[TestbedInstance] = TUNING_INSTANCES,
                  seeds: Sequence[int] = TUNING_SEEDS) -> tuple[pd.DataFrame, dict[str, object]]:
    """Every trial of every method on every tuning instance and seed (resuming from ``work_dir``), and the
    chosen overrides: (the trials table, the content of ``chosen.json``). ``instances`` and ``seeds`` are
    the procedure's (a test may run fewer); the selection file records them."""
    rows: list[dict[str, object]] = []
    chosen: dict[str, dict[str, object]] = {}
    settings: dict[str, dict[str, object]] = {}
    for method in methods:
        base = config_for_testbed(method, training)
        defaults = dataclasses.asdict(base)
        points = trials(method, defaults)
        labels = [trial_label(p) for p in points]
        code = _code_digest(method)
        method_rows = []
        for index, (point, label) in enumerate(zip(points, labels, strict=True)):
            identity = {"trial": label, "steps": training.steps, "code": code,
                        "config": _json_config(dataclasses.replace(base, **point))}
            for instance in instances:
                for seed in seeds:
                    path = _unit_path(work_dir, method, index, instance.name, seed)
                    if path.exists():
                        row = json.loads(path.read_text())
                        differ = [k for k in identity if row.get(k) != identity[k]]
                        if differ:
                            raise CatalBenchError(f"{path}: a unit of another selection (it differs in "
                                                  f"{', '.join(differ)}); remove {work_dir} to start afresh")
                    else:
                        row = {**identity, **testbed_row(method, instance, seed, training, point)}
                        atomic_write_text(path, json.dumps(row, sort_keys=True) + "\n")
                        progress(f"{method} trial {index + 1}/{len(points)} {label} {instance.name} seed {seed}: "
                                 f"{CRITERION} {row[CRITERION]:.3f}")
                    method_rows.append(row)
        frame = pd.DataFrame(method_rows)
        winner = choose(frame.rename(columns={"trial": "variant"}), labels)
        chosen[method] = json.loads(winner)
        settings[method] = {name: chosen[method].get(name, defaults[name]) for name in SPACES.get(method, {})}
        rows += method_rows
    table = pd.DataFrame(rows, columns=list(TRIAL_COLUMNS))
    result: dict[str, object] = {
        "criterion": f"mean {CRITERION} over the tuning instances and seeds; ties to the earlier trial",
        "trials_per_method": TRIALS, "encoder_steps": training.steps,
        "tuning_instances": [i.name for i in instances], "tuning_seeds": list(seeds),
        "methods": {m: {"space": {k: list(v) for k, v in SPACES.get(m, {}).items()}, "chosen": chosen[m],
                        "setting": settings[m]} for m in methods},
    }
    return table, result


def write_selection(out_dir: Path, table: pd.DataFrame, result: Mapping[str, object]) -> None:
    """Write ``trials.csv`` and ``chosen.json``. Methods of an existing selection in ``out_dir`` that this one
    did not run are kept (a selection run per method, e.g. one per core, adds up), if it used the same
    procedure; otherwise it is an error."""
    from benchmark.analysis.csv_format import frame_csv

    chosen_path, trials_path = out_dir / CHOSEN_FILE, out_dir / TRIALS_FILE
    result = dict(result)
    if chosen_path.exists() and trials_path.exists():
        earlier = json.loads(chosen_path.read_text())
        procedure = [k for k in result if k != "methods"]
        if any(earlier.get(k) != result[k] for k in procedure):
            raise CatalBenchError(f"{chosen_path}: made by another procedure (steps, instances or seeds); "
                                  f"move it away to start a new selection")
        ran = set(result["methods"])  # type: ignore[arg-type]
        kept = {m: e for m, e in earlier["methods"].items() if m not in ran}
        result["methods"] = {**kept, **result["methods"]}  # type: ignore[dict-item]
        old = pd.read_csv(trials_path)
        table = pd.concat([old[~old["method"].isin(ran)], table], ignore_index=True)
        order = list(result["methods"])  # type: ignore[arg-type]
        table = table.sort_values("method", key=lambda c: c.map(order.index), kind="stable")
    atomic_write_text(trials_path, frame_csv(table))
    atomic_write_text(chosen_path, json.dumps(result, indent=2, sort_keys=True) + "\n")
