"""The task codes of finished runs, as the analyses read them: one run's ``codes.npz`` (written by
`benchmark.pipeline.runs.evaluate_run`) checked and held as `RunCodes`, and a grid's runs in report order.
`benchmark.analysis.disentanglement` scores them; the embedding figures (2 and 6) draw them."""

from __future__ import annotations

import os
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.analysis.tables import sort_families, sort_methods
from benchmark.common.errors import ConfigError, DataIntegrityError
from benchmark.common.run_files import CODES_NAME, damaged_files

CODES_ARRAYS = ("task_id", "set", "episode", "z", "policy_dims", "factor_names", "factors")
"""The arrays of a run's ``codes.npz`` (`benchmark.pipeline.runs.evaluate_run`)."""


@dataclass(frozen=True, eq=False)
class RunCodes:
    """The task codes of one run (its ``codes.npz``) under the run's key; one row per code: ``episode`` >= 0 is
    an evaluation episode's context, ``episode`` = -1 a disjoint context of the task's offline data (many codes
    per task, for embeddings and held-out DCI).

    Attributes:
        method, family, seed: the run (registry id, `FamilySpec.name`, seed index).
        task_id, set: str [M]; episode: int [M].
        z: float [M, L], the full task code of each episode.
        policy_dims: int [P], the dimensions of z the policy sees.
        factor_names: the family's factors, in column order of ``factors``.
        factors: float [M, F], the true factor values of each row's task.
    """

    method: str
    family: str
    seed: int
    task_id: np.ndarray
    set: np.ndarray
    episode: np.ndarray
    z: np.ndarray
    policy_dims: np.ndarray
    factor_names: tuple[str, ...]
    factors: np.ndarray

    @property
    def key(self) -> tuple[str, str, int]:
        return self.method, self.family, self.seed

    @property
    def sets(self) -> list[str]:
        """The sets that have rows, sorted."""
        return sorted(set(self.set.tolist()))

    def select(self, sets: Iterable[str]) -> RunCodes:
        """The rows whose set is one of ``sets`` (row order kept)."""
        mask = np.isin(self.set, list(sets))
        return RunCodes(self.method, self.family, self.seed, self.task_id[mask], self.set[mask],
                        self.episode[mask], self.z[mask], self.policy_dims, self.factor_names, self.factors[mask])

    def codes(self, code_dims: str = "all") -> np.ndarray:
        """z as float64, all columns or (``policy``) only `policy_dims`."""
        z = np.asarray(self.z, dtype=np.float64)
        return z if code_dims == "all" else z[:, np.asarray(self.policy_dims, dtype=np.int64)]

    def factor(self, name: str) -> np.ndarray:
        """The column of factor ``name``."""
        if name not in self.factor_names:
            raise ConfigError("factor", f"run {'/'.join(map(str, self.key))} has no factor '{name}'",
                              allowed=self.factor_names)
        return np.asarray(self.factors[:, self.factor_names.index(name)], dtype=np.float64)


def read_codes(path: str | os.PathLike[str], method: str, family: str, seed: int) -> RunCodes:
    """Read and check one run's ``codes.npz``.

    Raises:
        DataIntegrityError: an array is missing, shapes disagree, or a value is not finite.
    """
    source = str(path)
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:  # what a damaged archive raises
        detail = (str(exc).splitlines() or [""])[0][:100]
        raise DataIntegrityError(f"{source}: cannot read task codes ({type(exc).__name__}: {detail})") from None
    missing = [name for name in CODES_ARRAYS if name not in arrays]
    if missing:
        raise DataIntegrityError(f"{source}: missing array '{missing[0]}' (expected {', '.join(CODES_ARRAYS)})")
    z, factors = arrays["z"], arrays["factors"]
    rows = len(arrays["task_id"])
    names = tuple(str(n) for n in arrays["factor_names"].tolist())
    if z.ndim != 2 or factors.ndim != 2 or any(len(arrays[n]) != rows for n in ("set", "episode", "z", "factors")):
        raise DataIntegrityError(f"{source}: task_id, set, episode, z and factors must have one row per episode "
                                 f"(got {rows}, {len(arrays['set'])}, {len(arrays['episode'])}, {z.shape}, "
                                 f"{factors.shape})")
    if factors.shape[1] != len(names):
        raise DataIntegrityError(f"{source}: {factors.shape[1]} factor columns but {len(names)} factor names")
    policy_dims = arrays["policy_dims"].astype(np.int64).reshape(-1)
    if policy_dims.size and (policy_dims.min() < 0 or policy_dims.max() >= z.shape[1]):
        raise DataIntegrityError(f"{source}: policy_dims out of range for a {z.shape[1]}-dimensional code")
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(factors))):
        raise DataIntegrityError(f"{source}: z and factors must be finite")
    return RunCodes(method=str(method), family=str(family), seed=int(seed),
                    task_id=arrays["task_id"].astype(str), set=arrays["set"].astype(str),
                    episode=arrays["episode"].astype(np.int64), z=z, policy_dims=policy_dims,
                    factor_names=names, factors=factors.astype(np.float64))


def load_codes(paths_by_run: Mapping[tuple[str, str, int], str | os.PathLike[str]]) -> list[RunCodes]:
    """`read_codes` for every ``(method, family, seed) -> codes.npz``; in report order (family, method, seed).

    A ``codes.npz`` in a finished run's directory must match the checksum its ``score.json`` records
    (`benchmark.common.run_files.damaged_files`).

    Raises:
        DataIntegrityError: a file is unreadable, malformed or does not match its run's checksum (one line
            naming it).
    """
    for path in paths_by_run.values():
        if Path(path).name == CODES_NAME:
            problems = damaged_files(Path(path).parent, names=(CODES_NAME,))
            if problems:
                raise DataIntegrityError(f"{Path(path).parent}: {'; '.join(problems)}; rerun its cell to redo it")
    runs = [read_codes(path, method, family, seed) for (method, family, seed), path in paths_by_run.items()]
    return sort_runs(runs)


def sort_runs(runs: Iterable[RunCodes]) -> list[RunCodes]:
    """Runs in report order: families as the paper's columns, methods as its rows, then seeds."""
    runs = list(runs)
    families = sort_families(r.family for r in runs)
    methods = sort_methods(r.method for r in runs)
    return sorted(runs, key=lambda r: (families.index(r.family), methods.index(r.method), r.seed))
