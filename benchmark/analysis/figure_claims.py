"""The paper's claims about task codes (Figs. 2 and 6), each turned into a number per seed and decided by the
same rule as the tables (`benchmark.analysis.verdicts`: a t-test over seeds, paired by seed, Holm per direction
within a figure's claims, a practical margin):

- Fig. 2(a-b) "CATAL separates mass and friction; CORRO does not" (caption: "(a) CORRO produces entangled
  representations ... (b) CATAL successfully separates the underlying causal factors"): DCI disentanglement of
  the codes of the halfcheetah ``probe-mass-friction`` set (only mass and friction vary), CATAL > CORRO.
- Fig. 2(c-d) "CORRO captures the target velocity but not the mass" (caption: "(c) When only the target
  velocity changes, CORRO captures clear distinctions ... (d) When only body mass changes, the representations
  exhibit substantial overlap"): CORRO's DCI informativeness (held-out R²) on ``probe-velocity-only`` > on
  ``probe-mass-only``.
- Fig. 6 "CATAL yields clearly separated representation clusters for different mass settings" (text,
  Disentanglement Quality): per family and seed, the silhouette of CATAL's ``probe-mass-scale`` codes labelled
  by mass > 0 (0: no cluster structure). The four families are one family of hypotheses.

Fig. 3's claim, "CATAL achieves higher performance than CORRO", is about returns and is decided with the
tables' claims (`benchmark.analysis.claims`, ``FIG3_SETS``).

Enough data. DCI's informativeness is a held-out R² over tasks: with 2 training and 2 held-out tasks a perfect
and a random code both score about 0, so a DCI score needs at least `MIN_DCI_TASKS` distinct tasks in the probe
set, else it is NaN and the claim is inconclusive (the report says "too few probe tasks"). The silhouette needs
at least 2 codes per mass level. All measures lie in [0, 1] or below 1 (R²), so the practical margin is the
fixed `FIGURE_MARGIN`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from sklearn.metrics import silhouette_score

from benchmark.analysis.claims import PAPER
from benchmark.analysis.disentanglement import DisentanglementConfig, score_codes
from benchmark.analysis.run_codes import RunCodes
from benchmark.analysis.tables import family_short_name
from benchmark.analysis.verdicts import difference_test, judge_claims

HALFCHEETAH = "halfcheetah-vel"
MIN_DCI_TASKS = 8
"""The fewest distinct probe tasks a DCI score is computed on (about 6 to fit the regressors, 2 held out)."""
FIGURE_MARGIN = 0.05
"""Practical margin of the code measures (DCI, R², silhouette), on their own unit scale."""
ALPHA = 0.05

FIGURE_CLAIM_COLUMNS = ("figure", "claim", "source", "measure", "difference", "ci_low", "ci_high", "p_holm",
                        "verdict", "seeds", "margin", "note")


@dataclass(frozen=True)
class Claim:
    """One figure claim: per-seed measures of side A and of side B (None: against 0), seeds in order."""

    figure: str
    claim: str
    measure: str
    seeds: tuple[int, ...]
    values_a: tuple[float, ...]
    values_b: tuple[float, ...] | None
    note: str = ""


def judge_figure_claims(claims: Sequence[Claim], alpha: float = ALPHA) -> pd.DataFrame:
    """Decide the claims, one family of hypotheses per figure (`FIGURE_CLAIM_COLUMNS`)."""
    rows: list[dict[str, object]] = []
    for figure in dict.fromkeys(c.figure for c in claims):
        members = [c for c in claims if c.figure == figure]
        tests = []
        for claim in members:
            keep = [i for i in range(len(claim.seeds)) if math.isfinite(claim.values_a[i])
                    and (claim.values_b is None or math.isfinite(claim.values_b[i]))]
            seeds = [claim.seeds[i] for i in keep]
            a = [claim.values_a[i] for i in keep]
            b = None if claim.values_b is None else [claim.values_b[i] for i in keep]
            tests.append(difference_test(a, b, seeds, seeds))
        for claim, test, judgement in zip(members, tests, judge_claims(tests, [FIGURE_MARGIN] * len(tests), alpha),
                                          strict=True):
            rows.append({"figure": claim.figure, "claim": claim.claim, "source": PAPER, "measure": claim.measure,
                         "difference": test.difference, "ci_low": judgement.ci_low, "ci_high": judgement.ci_high,
                         "p_holm": judgement.p_holm, "verdict": judgement.verdict, "seeds": test.n,
                         "margin": FIGURE_MARGIN, "note": claim.note})
    return pd.DataFrame(rows, columns=list(FIGURE_CLAIM_COLUMNS))


def _runs(codes: Sequence[RunCodes], method: str, family: str) -> list[RunCodes]:
    return sorted((r for r in codes if r.method == method and r.family == family), key=lambda r: r.seed)


def _dci_score(run: RunCodes, set_name: str, score: str) -> float:
    rows = run.select([set_name])
    if np.unique(rows.task_id).size < MIN_DCI_TASKS:
        return math.nan
    return float(score_codes(rows.codes(), rows.factors, rows.task_id, DisentanglementConfig())[score])


def _silhouette(run: RunCodes, set_name: str, factor: str) -> float:
    rows = run.select([set_name])
    labels = rows.factor(factor)
    _, counts = np.unique(labels, return_counts=True)
    if len(counts) < 2 or counts.min() < 2:  # silhouette needs >= 2 clusters with >= 2 points each
        return math.nan
    return float(silhouette_score(rows.codes(), labels))


def _probe_note(runs: Sequence[RunCodes], set_names: Sequence[str]) -> str:
    sizes = sorted({int(np.unique(r.select([n]).task_id).size) for r in runs for n in set_names})
    if sizes and max(sizes) < MIN_DCI_TASKS:
        return f"too few probe tasks ({max(sizes)} < {MIN_DCI_TASKS}): DCI not computed"
    return ""


def figure_claims(codes: Sequence[RunCodes], families: Sequence[str]) -> list[Claim]:
    """Every code claim, with its per-seed measurements (NaN where a run lacks the needed codes)."""
    catal, corro = _runs(codes, "catal", HALFCHEETAH), _runs(codes, "corro", HALFCHEETAH)
    shared = sorted({r.seed for r in catal} & {r.seed for r in corro})
    catal_shared = [r for r in catal if r.seed in shared]
    corro_shared = [r for r in corro if r.seed in shared]
    claims = [
        Claim("Fig. 2a-b", "CATAL separates mass and friction; CORRO does not",
              "DCI-D on halfcheetah probe-mass-friction, CATAL vs CORRO", tuple(shared),
              tuple(_dci_score(r, "probe-mass-friction", "dci_disentanglement") for r in catal_shared),
              tuple(_dci_score(r, "probe-mass-friction", "dci_disentanglement") for r in corro_shared),
              _probe_note(catal_shared + corro_shared, ["probe-mass-friction"])),
        Claim("Fig. 2c-d", "CORRO captures the target velocity but not the mass",
              "CORRO's DCI informativeness (R²): probe-velocity-only vs probe-mass-only",
              tuple(r.seed for r in corro),
              tuple(_dci_score(r, "probe-velocity-only", "dci_informativeness") for r in corro),
              tuple(_dci_score(r, "probe-mass-only", "dci_informativeness") for r in corro),
              _probe_note(corro, ["probe-velocity-only", "probe-mass-only"])),
    ]
    for family in families:
        runs = _runs(codes, "catal", family)
        claims.append(Claim(
            "Fig. 6", f"CATAL's codes cluster by mass (0.5x / 1.0x / 1.5x) on {family_short_name(family)}",
            "silhouette of CATAL's probe-mass-scale codes labelled by mass, > 0", tuple(r.seed for r in runs),
            tuple(_silhouette(r, "probe-mass-scale", "mass") for r in runs), None))
    return claims
