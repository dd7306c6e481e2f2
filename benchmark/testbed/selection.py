"""Every method's testbed setting, chosen by one procedure with one budget, on the tuning instances only.

Each method gets the same number of trials (`TRIALS`): a small grid over the two settings that the suite,
not the method's authors, had to choose, or that decide the balance of its loss on the testbed. Its default
is always one of the grid's points. Every trial trains the method on every tuning instance
(`benchmark.testbed.instances.TUNING_INSTANCES`) with every tuning seed, and the trial with the highest mean
MIG wins (ties: the earlier trial, the default first). MIG is the criterion because it is defined for every
method; Î's AUROC exists only where there is an indicator and would favour CATAL's variants. The held-out
instances are never trained on here.

The spaces (the defaults in brackets):

- CATAL, CATAL-I, CATAL-C, CATAL-R: the prior p(z)'s weight ``lambda_kl`` {0.3, [0.6], 1.2} x the guard on Î
  ``lambda_indicator_prior`` {0, [0.3]}. Both are the suite's additions, and the guard's weight is what can
  make an ablation degenerate (without consistency it may pin Î at its prior); the guard at 0 is the reading
  without it.
- CATAL-ICR has no Î, so the guard is inert: ``lambda_kl`` on six points, {0.15, 0.3, [0.6], 1.2, 2.4, 4.8}.
- FOCAL: ``negative_epsilon`` {0.03, [0.1], 0.3} (the scale of its inverse-distance term, which sets the
  balance of its two terms; a weight on the whole loss is inert under Adam here, where it is the only loss)
  x the encoder's ``learning_rate`` {[3e-4], 1e-3}.
- CSRO: ``club_loss_weight`` {12.5, [25], 50} x ``learning_rate`` {[3e-4], 1e-3}.
- CORRO: the InfoNCE ``temperature`` {0.05, [0.1], 0.2} x ``learning_rate`` {[3e-4], 1e-3}.

Offline PEARL trains through the critic and has no testbed rows. A method without a space here (a plug-in)
is scored at its defaults, and the selection file says so.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping, Sequence

import pandas as pd

TRIALS = 6
"""Trials per method: the same for every method."""

CRITERION = "mig"

_LR = {"learning_rate": (3e-4, 1e-3)}
_GATED = {"lambda_kl": (0.3, 0.6, 1.2), "lambda_indicator_prior": (0.0, 0.3)}

SPACES: dict[str, dict[str, tuple[float, ...]]] = {
    "catal": _GATED, "catal-i": _GATED, "catal-c": _GATED, "catal-r": _GATED,
    "catal-icr": {"lambda_kl": (0.15, 0.3, 0.6, 1.2, 2.4, 4.8)},
    "focal": {"negative_epsilon": (0.03, 0.1, 0.3), **_LR},
    "csro": {"club_loss_weight": (12.5, 25.0, 50.0), **_LR},
    "corro": {"temperature": (0.05, 0.1, 0.2), **_LR},
}


def trials(method: str, defaults: Mapping[str, object]) -> list[dict[str, float]]:
    """The overrides of each of ``method``'s trials, its defaults' point first (`TRIALS` of them for every
    method with a space; ``[{}]`` for one without). ``defaults`` is the method's testbed config as a mapping."""
    space = SPACES.get(method)
    if space is None:
        return [{}]
    names = list(space)
    points = [dict(zip(names, values, strict=True)) for values in itertools.product(*space.values())]
    if len(points) != TRIALS:
        raise AssertionError(f"{method}'s space has {len(points)} points, not {TRIALS}")
    default = {name: defaults[name] for name in names}
    if default not in points:
        raise AssertionError(f"{method}'s defaults {default} are not a point of its space")
    points.sort(key=lambda point: point != default)  # stable: the default first, the rest in grid order
    return [{k: v for k, v in point.items() if v != default[k]} for point in points]


def trial_label(overrides: Mapping[str, object]) -> str:
    """A trial's ``variant`` label: its overrides as sorted JSON (``{}``: the defaults)."""
    return json.dumps(dict(overrides), sort_keys=True)


def choose(scores: pd.DataFrame, order: Sequence[str]) -> str:
    """The winning label among ``order`` (the trials' labels in trial order) from the tuning rows ``scores``
    (columns ``variant`` and `CRITERION`): the highest mean, ties to the earlier trial. A trial with a missing
    or non-finite score counts as the worst."""
    means = scores.groupby("variant")[CRITERION].mean()
    best, best_value = order[0], -math.inf
    for label in order:
        value = float(means.get(label, math.nan))
        if math.isfinite(value) and value > best_value:
            best, best_value = label, value
    return best
