"""Which comparisons are the paper's claims, where the paper makes each, and what effect it published.

The paper's claims, each "CATAL > X" on one of its four MuJoCo families (``PAPER_FAMILIES``):

- Table 1: CATAL > each baseline (Offline PEARL, FOCAL, CORRO, CSRO), on ID and on OOD — 32 claims;
  text: "CATAL consistently outperforms the baselines" (Generalization Ability).
- Table 2: CATAL > each ablation (CATAL-ICR, -C, -I, -R), on ID and OOD — 32 claims; text: "the full CATAL model
  consistently outperforms all ablated variants across all evaluation metrics" (Ablation Study).
- Fig. 5: CATAL > each baseline in the recombination setting — 16 claims; caption: "Comparison of average
  returns between CATAL and baseline methods under the recombination generalization setting", text: "Across
  all settings, CATAL consistently outperforms the baselines". Fig. 5 has no ablations, so CATAL against an
  ablation on recombination is not a paper claim.
- Fig. 3: CATAL > CORRO on HalfCheetah as 1, 2 and 3 factors vary — 3 claims; caption: "Performance comparison
  under multi-factor task variations on the HalfCheetah benchmark. CATAL achieves higher performance than
  CORRO." (our probe sets ``probe-velocity-only``, ``-velocity-mass``, ``-velocity-mass-friction``).

Figs. 2 and 6 are claims about task codes, measured in `benchmark.analysis.figure_claims`.

Everything else the grid compares — the dm_control family, methods the paper does not have (plug-ins), extra
settings — is "beyond the paper". The reference policies (`REFERENCE_POLICIES`) are bounds, never claims.

One family of hypotheses for Holm's correction is every paper claim of one family and setting (a cell), e.g.
"hopper, OOD": Table 1's four and Table 2's four, which all compare the same runs of CATAL
(`benchmark.analysis.comparisons`). The claim group (`ClaimSource.group`) says where the paper makes a claim; the
old rule, one family per group and cell, is reported beside the primary one.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import pandas as pd

from benchmark.analysis.paper_tables import published_tables
from benchmark.analysis.tables import PAPER_FAMILIES, TABLE1, TABLE2, family_short_name

REFERENCE = "catal"
BASELINES = tuple(m for m in TABLE1.methods if m != REFERENCE)
ABLATIONS = tuple(m for m in TABLE2.methods if m != REFERENCE)

TASK_BLIND = "task-blind"
ORACLE = "oracle"
REFERENCE_POLICIES = (TASK_BLIND, ORACLE)
"""Bounds, not competitors: a policy that ignores the task (0 of the normalised score) and one that is told it
(1). They are never claims; they set the normalised score and the practical margin where present."""

PAPER = "paper"
BEYOND = "beyond"

FIG3_SETS = ("probe-velocity-only", "probe-velocity-mass", "probe-velocity-mass-friction")
FIG3_FAMILY = "halfcheetah-vel"

_TEXT_TABLE1 = "Table 1; text: \"CATAL consistently outperforms the baselines\""
_TEXT_TABLE2 = "Table 2; text: \"the full CATAL model consistently outperforms all ablated variants\""
_TEXT_FIG5 = ("Fig. 5 (recombination); text: \"Across all settings, CATAL consistently outperforms the "
              "baselines\"")
_TEXT_FIG3 = "Fig. 3; caption: \"CATAL achieves higher performance than CORRO\""


@dataclass(frozen=True)
class ClaimSource:
    """Where a comparison comes from.

    Attributes:
        source: `PAPER` or `BEYOND`.
        group: the claim group (``Table 1``, ``Table 2``, ``Fig. 5``, ``Fig. 3`` or ``beyond``): where the paper
            makes the claim.
        where: the paper's words and place for a paper claim; why it is beyond the paper otherwise.
    """

    source: str
    group: str
    where: str


def classify(family: str, setting: str, other: str) -> ClaimSource | None:
    """The `ClaimSource` of "CATAL > ``other``" on (``family``, ``setting``); None for a reference policy."""
    if other in REFERENCE_POLICIES or other == REFERENCE:
        return None
    short = family_short_name(family)
    if short in PAPER_FAMILIES:
        if setting in ("id", "ood") and other in BASELINES:
            return ClaimSource(PAPER, "Table 1", _TEXT_TABLE1)
        if setting in ("id", "ood") and other in ABLATIONS:
            return ClaimSource(PAPER, "Table 2", _TEXT_TABLE2)
        if setting == "recombination" and other in BASELINES:
            return ClaimSource(PAPER, "Fig. 5", _TEXT_FIG5)
    if family == FIG3_FAMILY and setting in FIG3_SETS and other == "corro":
        return ClaimSource(PAPER, "Fig. 3", _TEXT_FIG3)
    if short not in PAPER_FAMILIES:
        why = "a family the paper does not have"
    elif other not in BASELINES + ABLATIONS:
        why = "a method the paper does not have"
    elif setting == "recombination":
        why = "Fig. 5 shows baselines only, not ablations"
    else:
        why = "a setting the paper does not report"
    return ClaimSource(BEYOND, "beyond", why)


def paper_claim_keys(families: list[str]) -> list[tuple[str, str, str]]:
    """Every (family, setting, other) the paper claims "CATAL > other" on, for the families given (our names).

    The check that ``claims.csv`` holds exactly these under ``source = paper``.
    """
    keys = []
    for family in families:
        if family_short_name(family) in PAPER_FAMILIES:
            keys += [(family, s, m) for s in ("id", "ood") for m in BASELINES + ABLATIONS]
            keys += [(family, "recombination", m) for m in BASELINES]
        if family == FIG3_FAMILY:
            keys += [(family, s, "corro") for s in FIG3_SETS]
    return keys


_CELLS: dict[int, tuple[weakref.ref, dict]] = {}
"""id(published-tables frame) -> (a weak reference to it, its cells: (family, setting) -> method -> (mean,
std)), built once per frame: a claim set looks up hundreds of cells. (Frames are not hashable, and an id is
reused after its frame dies, hence the reference.)"""


def _published_cell(frame: pd.DataFrame, family: str, setting: str) -> dict[str, tuple[float, float]]:
    known = _CELLS.get(id(frame))
    if known is None or known[0]() is not frame:
        cells: dict[tuple[str, str], dict[str, tuple[float, float]]] = {}
        for row in frame.itertuples(index=False):
            cells.setdefault((row.family, row.setting), {})[row.method] = (float(row.mean), float(row.std))
        known = _CELLS[id(frame)] = (weakref.ref(frame), cells)
    return known[1].get((family_short_name(family), setting), {})


def published_effect(family: str, setting: str, other: str, published: pd.DataFrame | None = None) -> float:
    """The paper's ``mean(CATAL) − mean(other)`` in its Table 1/2 (its return units); NaN where the paper prints
    no number (Figs. 3 and 5 are curves and bars without a table)."""
    cell = _published_cell(published_tables() if published is None else published, family, setting)
    if REFERENCE not in cell or other not in cell:
        return math.nan
    return cell[REFERENCE][0] - cell[other][0]


def published_standardised_effect(family: str, setting: str, other: str,
                                  published: pd.DataFrame | None = None) -> float:
    """The paper's effect without its units: ``(mean(CATAL) − mean(other)) / sqrt((std_CATAL² + std_other²) / 2)``
    from its Table 1/2 (Cohen's d from the printed means and stds). Our returns are not in the paper's units,
    but this ratio carries over: applied to our seed spread it is the effect the paper would predict here. NaN
    where the paper prints no number or both stds are 0."""
    cell = _published_cell(published_tables() if published is None else published, family, setting)
    if REFERENCE not in cell or other not in cell:
        return math.nan
    pooled = math.sqrt((cell[REFERENCE][1] ** 2 + cell[other][1] ** 2) / 2)
    return (cell[REFERENCE][0] - cell[other][0]) / pooled if pooled > 0 else math.nan


SE_READING_SEEDS = 5
"""The paper prints "mean ± x" without saying whether x is a standard deviation or a standard error, nor over how
many seeds. `published_standardised_effect` reads x as a standard deviation; read as a standard error over this
many seeds (the paper profile's count: the paper states none), the standard deviation is x·√5 and every effect
size √5 times smaller. The report gives the power at both readings."""
