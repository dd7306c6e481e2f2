"""Optional TensorBoard logging of a run's losses and evaluations (``run-cell --tensorboard DIR``).

It mirrors the rows the trainer keeps for ``losses.csv`` and ``curve.csv`` into TensorBoard event files, one
folder per run (``DIR/<family>/<method>/seed<k>``), as training goes; a run that is already up to date gets
its events from those two files instead. Every scalar has one step axis, the training iteration: a loss at
the iteration that computed it (``losses.csv``'s ``iteration``), a mean return at the number of iterations
done when it was evaluated (the meta-training phase's first iteration plus ``curve.csv``'s ``step``). A run's
folder holds the events of its latest call only, so a resumed or repeated run never shows a point twice. It
reads the trainer's rows and files and never changes them, so it is no part of a run's identity and leaves
every result file as it is. Off by default.
"""

from __future__ import annotations

import csv
import os
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmark.common.errors import ConfigError
from benchmark.common.run_files import CURVE_NAME, LOSSES_NAME
from benchmark.learning.training import MetaTrainer

EVENT_FILES = "events.out.tfevents.*"
"""TensorBoard's event file names (`SummaryWriter`)."""


class TensorBoardLog:
    """Writes the rows a `MetaTrainer` adds after each call of `update` (resumed runs: from their first row), or
    a finished run's files (`write_run_files`)."""

    def __init__(self, log_dir: str | os.PathLike[str], trainer: MetaTrainer) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise ConfigError("--tensorboard", "needs the tensorboard package (pip install tensorboard)") from None
        identity = trainer.identity
        self.trainer = trainer
        self.meta_start = trainer.schedule[-1].start
        """The iteration at which the curve's step 0 lies."""
        folder = Path(log_dir) / identity["family"] / identity["method"] / f"seed{identity['seed_index']}"
        for old in folder.glob(EVENT_FILES):  # the run's earlier events: this call writes all of them again
            old.unlink()
        self.writer = SummaryWriter(str(folder))
        self.losses_seen = self.curve_seen = 0
        self._from_files = False

    def __enter__(self) -> TensorBoardLog:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def update(self) -> None:
        self._write(self.trainer.loss_rows, self.trainer.curve_rows)

    def write_run_files(self) -> None:
        """Write the events of a run from its ``losses.csv`` and ``curve.csv`` (a run finished earlier)."""
        self._from_files = True
        run_dir = self.trainer.run_dir
        losses = [(int(r["iteration"]), r["phase"], r["loss"], float(r["value"]))
                  for r in _rows(run_dir / LOSSES_NAME)]
        curve = [(int(r["step"]), r["set"], r["task_id"], int(r["episode"]), float(r["return"]), int(r["length"]))
                 for r in _rows(run_dir / CURVE_NAME)]
        self._write(losses, curve)

    def _write(self, loss_rows: Sequence[Sequence[Any]], curve_rows: Sequence[Sequence[Any]]) -> None:
        for iteration, phase, name, value in loss_rows[self.losses_seen:]:
            self.writer.add_scalar(f"loss/{phase}/{name}", value, iteration)
        self.losses_seen = len(loss_rows)
        new_rows = curve_rows[self.curve_seen:]
        if new_rows:
            returns: dict[tuple[int, str], list[float]] = defaultdict(list)
            for step, set_name, _task, _episode, episode_return, _length in new_rows:
                returns[(step, set_name)].append(episode_return)
            for (step, set_name), values in sorted(returns.items()):
                self.writer.add_scalar(f"return/{set_name}", sum(values) / len(values), self.meta_start + step)
            self.curve_seen = len(curve_rows)

    def close(self) -> None:
        if not self._from_files:
            self.update()
        self.writer.close()


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))
