"""The testbed selection's published files (``results/testbed-selection/``), as the pipeline reads them.

``testbed-select`` (`benchmark.studies.testbed_selection`) writes ``trials.csv``, every unit's row of the
identifiability table with its ``trial`` label, and ``chosen.json``, each method's space, winning trial and
``setting``. The ``identifiability`` stage and the cost model read them here: the settings for the held-out rows,
and the winning trial's rows as the tuning rows. The reader sits in the pipeline because the stage depends on it;
the procedure that writes the files is a study, above the pipeline. Their default folder is
`benchmark.pipeline.commands.common.SELECTION_DIR`. The module loads the testbed (and so torch): commands import
it inside their functions.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pandas as pd

from benchmark.common.errors import CatalBenchError
from benchmark.testbed.selection import trial_label
from benchmark.testbed.table import TABLE_COLUMNS

TRIALS_FILE = "trials.csv"
CHOSEN_FILE = "chosen.json"
TRIAL_COLUMNS = ("trial", *TABLE_COLUMNS)


@dataclasses.dataclass(frozen=True)
class Selection:
    """A published selection: each method's chosen overrides, and its tuning rows (the winning trial's)."""

    settings: dict[str, dict[str, object]]
    """Per method, the chosen value of every field of its space (overrides of `config_for_testbed`)."""
    tuning_rows: pd.DataFrame


def read_selection(out_dir: Path) -> Selection:
    """The selection in ``out_dir``; a missing or malformed file is an error naming it."""
    chosen_path, trials_path = out_dir / CHOSEN_FILE, out_dir / TRIALS_FILE
    for path in (chosen_path, trials_path):
        if not path.exists():
            raise CatalBenchError(f"{path}: missing; run `python -m benchmark testbed-select` to make it")
    try:
        methods = json.loads(chosen_path.read_text())["methods"]
        settings = {name: dict(entry["setting"]) for name, entry in methods.items()}
        labels = {name: trial_label(entry["chosen"]) for name, entry in methods.items()}
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise CatalBenchError(f"{chosen_path}: not a selection file (expected methods.<name>.chosen and .setting; "
                              f"{exc!r})") from None
    text_columns = ("between_spread", "within_spread", "factors", "note")  # empty for unscored rows
    table = pd.read_csv(trials_path, dtype={column: str for column in text_columns})
    missing = [c for c in TRIAL_COLUMNS if c not in table.columns]
    if missing:
        raise CatalBenchError(f"{trials_path}: missing columns {', '.join(missing)}")
    winners = [table[(table["method"] == m) & (table["trial"] == labels[m])] for m in settings]
    tuning = pd.concat(winners, ignore_index=True) if winners else table.iloc[:0]
    for name, rows in zip(settings, winners, strict=True):
        if rows.empty:
            raise CatalBenchError(f"{trials_path}: no rows of {name}'s chosen trial {labels[name]}")
    tuning = tuning.drop(columns="trial")[list(TABLE_COLUMNS)]
    for column in text_columns:
        tuning[column] = tuning[column].fillna("")
    return Selection(settings, tuning)

