"""What decides the statistics: `StatisticsConfig`, the statistics stage's parameters, and `Normalisation`, how
scores of different families are put on one scale.

Every part of the statistics reads them (`benchmark.analysis.intervals`, `.testability`, `.comparisons`,
`.across_families`, and the stage's assembly in `benchmark.analysis.statistics`), so they sit below all of them
in a module of their own, which imports none of them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from benchmark.analysis.claims import ORACLE, TASK_BLIND
from benchmark.common.errors import ConfigError

NORMALISATION_KINDS = ("min-max", "z-score", "none", "reference-policies")
FAMILYWISE_RULES = ("holm", "bh")


@dataclass(frozen=True)
class Normalisation:
    """How scores of different families are put on one scale before they are aggregated across families.

    Returns of halfcheetah (negative hundreds) and walker (positive hundreds) cannot be pooled as they are: an
    IQM of raw returns would be decided by the family with the largest scale. Every family ``f`` gets an
    ``offset_f`` and a ``scale_f`` and ``normalised = (score − offset_f) / scale_f``:

    - ``min-max`` (the class's default; the statistics stage uses ``reference-policies``): ``offset = low_f``,
      ``scale = high_f − low_f``, so ``low_f`` maps to 0 and ``high_f`` to 1. rliable and D4RL put the random
      policy at ``low``; this suite does not, because on some families the random policy beats every method
      (docs/statistics.md). Where a family has no entry the lowest run score of the family is used. ``high`` defaults to the highest run score
      of the family (the "best observed"). Observed bounds come from every run of the family in the frame, all
      methods and settings, so ID and OOD of one family share one scale.
    - ``z-score``: ``offset`` and ``scale`` are the mean and population standard deviation (ddof 0) of all runs
      of the family.
    - ``none``: raw scores. Only meaningful when every family is already on one scale.
    - ``reference-policies``: per (family, setting), 0 = the task-blind policy's mean and 1 = the oracle's
      (`benchmark.analysis.claims.REFERENCE_POLICIES`): the fraction of what knowing the task is worth that a
      method recovers. The statistics stage's scale; it stays put when methods are added. It exists only in a
      testable cell (`benchmark.analysis.testability.cell_testability`); elsewhere the offset and scale are
      NaN and the cell stays out of every aggregate: no scale is ever built from a random policy, which may
      beat every method.

    A zero scale (every run of a family scored the same) is replaced by 1, so those runs normalise to
    ``score − offset`` (0 for observed bounds) instead of dividing by zero. Observed bounds and z-scores depend
    on which methods are in the frame: adding a method can move every normalised score, never a ranking
    within a family. Give both ``low`` and ``high`` for numbers that stay put.

    Attributes:
        kind: ``min-max``, ``z-score`` or ``none``.
        low: family name (``FamilySpec.name``) -> the score that maps to 0 (``min-max`` only).
        high: family name -> the score that maps to 1 (``min-max`` only).
    """

    kind: Literal["min-max", "z-score", "none", "reference-policies"] = "min-max"
    low: Mapping[str, float] | None = None
    high: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in NORMALISATION_KINDS:
            raise ConfigError("normalisation.kind", "unknown normalisation", got=self.kind,
                              allowed=NORMALISATION_KINDS)
        if self.kind != "min-max" and (self.low or self.high):
            raise ConfigError("normalisation", f"low/high apply to min-max only, not to '{self.kind}'")

    def describe(self) -> str:
        """One sentence for reports."""
        if self.kind == "none":
            return "raw scores (no normalisation)"
        if self.kind == "reference-policies":
            return (f"per family and setting: 0 = the {TASK_BLIND} policy's mean, 1 = the {ORACLE} policy's "
                    "mean (the reference policies), in testable cells only; untestable cells have no scale and "
                    "stay out of the aggregates")
        if self.kind == "z-score":
            return "per-family z-score: (score − mean) / std over all runs of the family (ddof 0)"
        low = "the given low score (else the family's lowest run)" if self.low else "the family's lowest run"
        high = ("the given high score (else the family's highest run)" if self.high
                else "the family's highest run")
        return f"per-family min-max: 0 = {low}, 1 = {high}"


@dataclass(frozen=True)
class StatisticsConfig:
    """Everything that decides the statistics; part of the stage's parameters.

    Attributes:
        reference: the method every other method is compared with (the paper's claims are "CATAL > X").
        bootstrap_reps: bootstrap repetitions per interval (rliable uses 50 000; with 10 000 the Monte-Carlo
            error of a 95 % percentile bound is under 1 % of the interval's width, at a fraction of the cost).
        confidence: level of every confidence interval.
        alpha: family-wise error rate of the Holm correction, and the threshold of a held claim.
        seed: root seed of every bootstrap.
        holm_by: the columns whose every combination is one family of hypotheses for Holm's correction (the
            paper's claims and the beyond claims apart). The default, ``("family", "setting")``, corrects over
            every paper claim of one cell together (Tables 1 and 2 of a column: they compare the same runs of
            the reference); ``()`` corrects over every comparison of a source at once (stricter).
        normalisation: how scores are put on one scale across families (`Normalisation`; the reference policies
            by default, the statistics stage's one scale).
        margin_fraction: the practical margin as a fraction of oracle − task-blind
            (`benchmark.analysis.testability.practical_margins`): a difference whose interval reaches inside
            it is never "contradicted". 5 % of what the task code is
            worth is well below every effect the paper reports on its own scale.
        data_carries_behaviour: family -> whether its offline data beats both the random and the zero-action
            policy (``signal.csv``, `benchmark.analysis.signal.carries_behaviour`); a family whose data does not
            tests nothing. None: not checked (a caller without the signal table).
        fixed_policy_scores: (family, setting) -> the better of the random and the zero-action policy's mean return
            on that cell's test tasks (the rollout stages); a cell whose oracle does not beat it tests nothing
            (`benchmark.analysis.testability.cell_testability`). None: not checked.
        familywise: the second multiplicity rule, reported beside the per-group one: ``holm`` or ``bh``
            (Benjamini-Hochberg) over every testable paper claim at once (`FAMILYWISE_RULES`).
        null_reps: simulated replications of the claim set under identical methods
            (`benchmark.analysis.statistics.null_decisions`). 100 000 puts the Monte-Carlo standard error of a
            printed probability under 0.0016 and of a mean count of false decisions under 0.003 at mini (both
            printed beside them), in about 10 s; 4000 had left the second decimal of each to chance.
    """

    reference: str = "catal"
    bootstrap_reps: int = 10_000
    confidence: float = 0.95
    alpha: float = 0.05
    seed: int = 0
    holm_by: tuple[str, ...] = ("family", "setting")
    normalisation: Normalisation = field(default_factory=lambda: Normalisation(kind="reference-policies"))
    margin_fraction: float = 0.05
    data_carries_behaviour: Mapping[str, bool] | None = None
    fixed_policy_scores: Mapping[tuple[str, str], float] | None = None
    familywise: str = "holm"
    null_reps: int = 100_000

    def __post_init__(self) -> None:
        if isinstance(self.bootstrap_reps, bool) or not isinstance(self.bootstrap_reps, int) \
                or self.bootstrap_reps < 1:
            raise ConfigError("statistics.bootstrap_reps", "must be a positive integer",
                              got=self.bootstrap_reps)
        if not 0.0 < self.margin_fraction < 1.0:
            raise ConfigError("statistics.margin_fraction", "must lie strictly between 0 and 1",
                              got=self.margin_fraction)
        for name in ("confidence", "alpha"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ConfigError(f"statistics.{name}", "must lie strictly between 0 and 1", got=value)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("statistics.seed", "must be a non-negative integer", got=self.seed)
        if self.familywise not in FAMILYWISE_RULES:
            raise ConfigError("statistics.familywise", "unknown rule", got=self.familywise,
                              allowed=FAMILYWISE_RULES)
        if isinstance(self.null_reps, bool) or not isinstance(self.null_reps, int) or self.null_reps < 1:
            raise ConfigError("statistics.null_reps", "must be a positive integer", got=self.null_reps)
        unknown = sorted(set(self.holm_by) - {"family", "setting"})
        if unknown:
            raise ConfigError("statistics.holm_by", "unknown column", got=unknown[0],
                              allowed=("family", "setting"))
