"""Optional TensorBoard logging of a run's losses and evaluations, as training goes (``--tensorboard DIR``).

It mirrors the rows the trainer keeps for ``losses.csv`` and ``curve.csv`` into TensorBoard event files, one
folder per run (``DIR/<family>/<method>/seed<k>``). It reads the trainer's rows and never changes them, so it
is no part of a run's identity and leaves every result file as it is. Off by default.
"""

from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

from benchmark.common.errors import ConfigError
from benchmark.learning.training import MetaTrainer


class TensorBoardLog:
    """Writes the rows a `MetaTrainer` adds after each call of `update`; resumed runs continue their curves."""

    def __init__(self, log_dir: str | os.PathLike[str], trainer: MetaTrainer) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise ConfigError("--tensorboard", "needs the tensorboard package (pip install tensorboard)") from None
        identity = trainer.identity
        self.trainer = trainer
        self.writer = SummaryWriter(str(Path(log_dir) / identity["family"] / identity["method"] /
                                        f"seed{identity['seed_index']}"))
        self.losses_seen = self.curve_seen = 0

    def update(self) -> None:
        for iteration, phase, name, value in self.trainer.loss_rows[self.losses_seen:]:
            self.writer.add_scalar(f"loss/{phase}/{name}", value, iteration)
        self.losses_seen = len(self.trainer.loss_rows)
        new_rows = self.trainer.curve_rows[self.curve_seen:]
        if new_rows:
            returns: dict[tuple[int, str], list[float]] = defaultdict(list)
            for step, set_name, _task, _episode, episode_return, _length in new_rows:
                returns[(step, set_name)].append(episode_return)
            for (step, set_name), values in sorted(returns.items()):
                self.writer.add_scalar(f"return/{set_name}", sum(values) / len(values), step)
            self.curve_seen = len(self.trainer.curve_rows)

    def close(self) -> None:
        self.update()
        self.writer.close()
