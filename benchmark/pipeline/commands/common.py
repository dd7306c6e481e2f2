"""What every command group shares: the argument parser class, ``--params`` / ``--profile``, the family type,
the default locations of a profile's files, and the progress line a long command prints."""

from __future__ import annotations

import argparse
import sys
import typing
from collections.abc import Sequence
from pathlib import Path

from benchmark.common.errors import ConfigError, UsageError
from benchmark.pipeline.config import Params, ProfileConfig, load_params
from benchmark.tasks.families import FAMILIES
from benchmark.tasks.manifest import PROBE_PREFIX, TEST_SETS, TRAIN_SET, Task

DEFAULT_PARAMS = "params.yaml"
SELECTION_DIR = Path("results/testbed-selection")
"""Where ``testbed-select`` writes ``trials.csv`` and ``chosen.json``, and the ``identifiability`` stage reads
them (a dvc dependency of the stage; `benchmark.pipeline.selection_files`)."""

def progress_line(line: str) -> None:
    """One line of a long command's progress, on stderr at once (stdout holds the paths it wrote)."""
    print(line, file=sys.stderr, flush=True)


class OneLineParser(argparse.ArgumentParser):
    """argparse with a usage mistake as one line (``error: <command>: <what>; see --help``), not a usage block.

    Subcommand parsers inherit the class, so every command behaves the same."""

    def error(self, message: str) -> typing.NoReturn:
        raise UsageError(f"{self.prog}: {message}; see {self.prog} --help")


def family_name(value: str) -> str:
    """``--family``'s type: a known family, checked while parsing, so every command refuses an unknown one
    the same way (argparse lets a `ConfigError` through; it would swallow a ValueError into a usage block)."""
    if value not in FAMILIES:
        raise ConfigError("--family", "unknown family", got=value, allowed=sorted(FAMILIES))
    return value


def text_value(value: str) -> str:
    """The type of every name and path option: an empty value is refused, never read as "the default".
    (argparse turns `ArgumentTypeError` into ``argument --option: <message>``, one line through
    `OneLineParser.error`.)"""
    if not value.strip():
        raise argparse.ArgumentTypeError("must not be empty (leave the option out for its default)")
    return value


def _integer_at_least(value: str, low: int, what: str) -> int:
    try:
        number = int(value)
    except ValueError:
        number = low - 1
    if number < low:
        raise argparse.ArgumentTypeError(f"must be {what} (got {value!r})")
    return number


def positive_int(value: str) -> int:
    """The type of a count option (``--episodes``): an integer of at least 1."""
    return _integer_at_least(value, 1, "an integer of at least 1")


def non_negative_int(value: str) -> int:
    """The type of an index option (``--seed``): an integer of at least 0."""
    return _integer_at_least(value, 0, "a non-negative integer")


T = typing.TypeVar("T")


def given(value: T | None, default: T) -> T:
    """An option's value when it was given, else ``default``: "not given" is None only, so a given 0 or an
    empty list is never replaced (empty names and paths are refused by `text_value`)."""
    return default if value is None else value


def with_profile(sub: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``--params`` and ``--profile`` to a command that reads the params file."""
    sub.add_argument("--params", type=text_value, default=DEFAULT_PARAMS,
                     help="params file (default: %(default)s)")
    sub.add_argument("--profile", type=text_value, help="profile to use (default: the params file's 'profile')")
    return sub


def add_families_argument(sub: argparse.ArgumentParser, default: str = "every family in params.yaml") -> None:
    sub.add_argument("--family", type=family_name, action="append",
                     help=f"only this family (repeatable; default: {default})")


def selected_profile(args: argparse.Namespace) -> tuple[Params, str, ProfileConfig]:
    """The params file, the profile's name (``--profile`` or the file's ``profile``) and its config."""
    params = load_params(args.params)
    name = given(args.profile, params.profile)
    return params, name, params.selected(name)


def results_dir(profile_name: str) -> Path:
    """Where a profile's outputs live."""
    return Path("results") / profile_name


def manifest_path(directory: str | Path, family: str) -> Path:
    return Path(directory) / f"{family}.csv"


def tasks_dir(args: argparse.Namespace, profile_name: str) -> Path:
    """``--tasks-dir``, or the profile's task manifests."""
    return Path(given(args.tasks_dir, results_dir(profile_name) / "tasks"))


def store_dir(args: argparse.Namespace, profile_name: str) -> Path:
    """``--store-dir``, or the profile's dataset root (one store per family below it)."""
    return Path(given(args.store_dir, results_dir(profile_name) / "datasets"))


def set_order(tasks: Sequence[Task]) -> list[str]:
    """The sets present in ``tasks``: training, the test sets, then the probe sets by name."""
    present = {t.set for t in tasks}
    ordered = [s for s in (TRAIN_SET, *TEST_SETS) if s in present]
    return ordered + sorted(s for s in present if s.startswith(PROBE_PREFIX))


GPU_SHARE = 0.25
"""The share of a GPU a Ray unit reserves by default when the profile trains on one: the suite's networks
are small, so four units share a device (``--gpus-per-task`` overrides it)."""


def gpu_share(device: str) -> float:
    return GPU_SHARE if device.startswith("cuda") else 0.0
