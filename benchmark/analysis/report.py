"""REPORT.md: the paper's numbers beside ours, claim by claim, with the sizes and caveats of the profile.

A claim is "CATAL > X on <family> <setting>" for every baseline and ablation X the grid ran. The paper's side
says whether the paper's own table has CATAL's mean above X's (Tables 1-2 for ID and OOD); for the
recombination setting the paper shows curves only (Fig. 5) and states that CATAL outperforms every baseline,
so its side reads "yes (Fig. 5, text)". Our side is the difference of mean scores over seeds, its bootstrap
CI, the Holm-corrected Welch p-value and the verdict of `benchmark.analysis.statistics.claim_verdict`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from benchmark.analysis.statistics import HELD, INCONCLUSIVE, INCONCLUSIVE_SMALL_N, NOT_HELD
from benchmark.analysis.tables import (
    TABLE1,
    TABLE2,
    family_short_name,
    method_label,
    published_tables,
    render_markdown,
)
from benchmark.tasks.families import FAMILIES
from benchmark.tasks.manifest import TRAIN_SET

if TYPE_CHECKING:  # the profile is only read; importing the pipeline here would reverse the layers
    from benchmark.pipeline.config import ProfileConfig

CAVEAT_SIMULATOR = (
    "Our environments are gymnasium v5 on MuJoCo {mujoco}; the paper's baselines used mujoco-py 1.31/2.0 and "
    "older environment versions, and the paper does not publish its factor ranges, network sizes, step counts "
    "or loss weights (DESIGN.md records our choices). Absolute returns are therefore not comparable with the "
    "paper's: compare orderings and differences.")
CAVEAT_PROFILE = {
    "smoke": "This is the **smoke** profile: tiny sizes that exercise every code path in minutes. Its numbers "
             "say nothing about the methods; every verdict is expected to be inconclusive.",
    "mini": "This is the **mini** profile, sized for 2 CPU cores in about two hours: far fewer tasks, SAC steps, "
            "trajectories and BRAC steps than the paper. Verdicts are about these sizes only.",
    "paper": "This is the **paper** profile: the paper's task counts, trajectories and seeds.",
}


def _fmt(value: float, digits: int = 1) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _p(value: float) -> str:
    if value is None or math.isnan(value):
        return "n/a"
    return f"{value:.3g}" if value >= 1e-3 else "<0.001"


def paper_claim(published: pd.DataFrame, family: str, setting: str, other: str) -> str:
    """The paper's side of "CATAL > other": from its tables (ID/OOD) or its Fig. 5 text (recombination)."""
    if family not in FAMILIES or FAMILIES[family].short_name not in set(published["family"]):
        return "—"
    if setting == "recombination":
        return "yes (Fig. 5, text)"
    short = family_short_name(family)
    rows = published[(published["family"] == short) & (published["setting"] == setting)]
    means = dict(zip(rows["method"], rows["mean"], strict=True))
    if "catal" not in means or other not in means:
        return "—"
    return f"{'yes' if means['catal'] > means[other] else 'no'} ({means['catal']:.1f} vs {means[other]:.1f})"


def claims_frame(comparisons: pd.DataFrame) -> pd.DataFrame:
    """One row per claim from the statistics stage's comparisons (``stats_comparisons.csv``)."""
    published = published_tables()
    rows = []
    for r in comparisons.itertuples(index=False):
        rows.append({
            "claim": f"CATAL > {method_label(r.other)} on {family_short_name(r.family)} {r.setting}",
            "paper": paper_claim(published, r.family, r.setting, r.other),
            "difference": r.difference, "ci_low": r.ci_low, "ci_high": r.ci_high, "p_holm": r.welch_p_holm,
            "n": f"{r.n_method} vs {r.n_other}", "verdict": r.verdict,
        })
    return pd.DataFrame(rows)


def _sign_agreements(claims: pd.DataFrame) -> str:
    """"k of n claims": how often our mean difference points the way the paper's side says (yes: > 0)."""
    stated = [(r.paper.startswith("yes"), r.difference) for r in claims.itertuples(index=False)
              if r.paper.startswith(("yes", "no")) and not math.isnan(r.difference)]
    agree = sum((difference > 0) == paper_yes for paper_yes, difference in stated)
    return f"{agree} of {len(stated)} claims"


def _paper_table_markdown(spec) -> str:
    published = published_tables()
    rows = published[published["table"] == spec.name]
    family_by_short = {f.short_name: f.name for f in FAMILIES.values()}
    cells = pd.DataFrame({"method": rows["method"], "family": rows["family"].map(family_by_short),
                          "setting": rows["setting"], "n_seeds": 5, "mean": rows["mean"], "std": rows["std"]})
    return render_markdown(cells, spec, score_rule="as published (the paper does not state its score rule)")


SIGNAL_SPREAD = 2.0
"""Below this (best − worst method mean) / seed std, the report flags a family's method differences as noise."""


def offline_data_returns(results_root: Path, families: Sequence[str]) -> dict[str, float]:
    """Per family, the mean return of the training tasks' kept trajectories (from the store's manifest)."""
    from benchmark.data.store import read_store_manifest

    returns = {}
    for family in families:
        train = [e["mean_return"] for e in read_store_manifest(results_root / "datasets" / family)["tasks"].values()
                 if e["set"] == TRAIN_SET]
        returns[family] = sum(train) / len(train)
    return returns


def learning_signal_frame(run_scores: pd.DataFrame, random_train: Mapping[str, float],
                          data_return: Mapping[str, float], random_test: Mapping[str, float],
                          families: Sequence[str]) -> pd.DataFrame:
    """Per family: is there something to learn, and did the methods learn it beyond seed noise?

    ``data_return``: the mean return of the training tasks' offline trajectories, against ``random_train``, the
    random policy's mean return on the same tasks; ``run_scores``: per-run scores on the test sets, against
    ``random_test``, the random policy's on the test tasks (returns depend on the task, so each comparison
    stays within one set of tasks). The methods' spread (best minus worst method mean) is set against the
    median over methods of the seeds' standard deviation: a ratio well above 1 means the sizes let methods
    differ beyond noise.
    """
    rows = []
    for family in families:
        row = {"family": family, "random_train": random_train.get(family, math.nan),
               "data": data_return.get(family, math.nan), "random": random_test.get(family, math.nan),
               "methods_mean": math.nan, "worst": math.nan, "worst_method": "", "best": math.nan,
               "best_method": "", "seed_std": math.nan, "spread_over_noise": math.nan}
        per_seed = run_scores[run_scores["family"] == family].groupby(["method", "seed"])["score"].mean()
        if len(per_seed):  # a run's score here is its mean over the test sets
            by_method = per_seed.groupby(level="method")
            means = by_method.mean()
            row.update(methods_mean=float(means.mean()), worst=float(means.min()), worst_method=means.idxmin(),
                       best=float(means.max()), best_method=means.idxmax())
            if len(per_seed) > len(means):  # some method has two seeds or more
                row["seed_std"] = float(by_method.std(ddof=1).median())
                if row["seed_std"] > 0:
                    row["spread_over_noise"] = (row["best"] - row["worst"]) / row["seed_std"]
        rows.append(row)
    return pd.DataFrame(rows)


def _signal_section(signal: pd.DataFrame) -> list[str]:
    lines = ["## Do these sizes carry signal?", "",
             "The offline data must carry behaviour (SAC's trajectories above the random policy), meta-training "
             "must move returns away from the random policy's, and methods must differ by more than seed noise. "
             "The first two columns are mean returns on the training tasks (the offline data: its kept "
             "trajectories), the others on the recombination, ID and OOD test tasks; the last column is "
             "(best − worst method mean) / the median over methods of the seeds' standard deviation.", "",
             "| family | random policy, train | offline data, train | random policy, test | meta-trained, mean "
             "over methods | worst method | best method | seed std | spread / noise |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in signal.itertuples(index=False):
        lines.append(f"| {family_short_name(r.family)} | {_fmt(r.random_train)} | {_fmt(r.data)} | {_fmt(r.random)} | "
                     f"{_fmt(r.methods_mean)} | {method_label(r.worst_method) if r.worst_method else '—'} "
                     f"{_fmt(r.worst)} | {method_label(r.best_method) if r.best_method else '—'} {_fmt(r.best)} | "
                     f"{_fmt(r.seed_std)} | {_fmt(r.spread_over_noise)} |")
    lines.append("")
    no_behaviour = [family_short_name(r.family) for r in signal.itertuples(index=False)
                    if not r.data > r.random_train]
    no_learning = [family_short_name(r.family) for r in signal.itertuples(index=False)
                   if not r.methods_mean > r.random]
    no_spread = [family_short_name(r.family) for r in signal.itertuples(index=False)
                 if not r.spread_over_noise >= SIGNAL_SPREAD]
    for names, meaning in (
            (no_behaviour, "the offline data does not beat the random policy: SAC had too few steps to learn"),
            (no_learning, "meta-training does not beat the random policy"),
            (no_spread, f"the methods' spread is below {SIGNAL_SPREAD:g}x the seed noise (or there is one seed): "
                        "their differences there are not distinguishable from noise")):
        if names:
            lines.append(f"- {', '.join(names)}: {meaning}.")
    return lines + [""]


def report_markdown(profile_name: str, profile: ProfileConfig, families: Sequence[str], methods: Sequence[str],
                    tables_markdown: Mapping[str, str], comparisons: pd.DataFrame, versions: Mapping[str, str],
                    score_rule: str, disentanglement: pd.DataFrame, figure_claims: pd.DataFrame,
                    signal: pd.DataFrame) -> str:
    claims = claims_frame(comparisons)
    counts = claims["verdict"].value_counts() if len(claims) else pd.Series(dtype=int)
    splits, collect, meta = profile.splits, profile.collect, profile.metatrain
    lines = [
        f"# Replication report: profile `{profile_name}`",
        "",
        CAVEAT_PROFILE.get(profile_name, f"Profile `{profile_name}`."),
        "",
        CAVEAT_SIMULATOR.format(mujoco=versions.get("mujoco", "?")),
        "",
        "## Verdicts",
        "",
        f"{len(claims)} claims of the form \"CATAL > X\": "
        + ", ".join(f"**{int(counts.get(v, 0))} {v}**" for v in (HELD, NOT_HELD, INCONCLUSIVE, INCONCLUSIVE_SMALL_N)
                    if counts.get(v, 0)) + ".",
        "",
        "Rule: *held* if our difference is positive, its 95 % bootstrap CI excludes 0 and the Holm-corrected "
        "Welch p < 0.05; *not held* if the difference is ≤ 0 and the CI's upper end is ≤ 0; otherwise "
        "*inconclusive* (always with fewer than 2 seeds).",
        "",
        f"Direction alone, without any test: our mean difference has the paper's sign in "
        f"{_sign_agreements(claims)}.",
        "",
        "## What was run",
        "",
        f"- families: {', '.join(families)}; methods: {', '.join(method_label(m) for m in methods)}; "
        f"seeds: {profile.seeds}",
        f"- tasks per family: train {splits.n_train}, recombination {splits.n_recombination}, "
        f"ID {splits.n_id}, OOD {splits.n_ood} (+ probe sets for the figures)",
        f"- offline data per task: SAC for {collect.sac_steps} steps ({collect.warmup_steps} random), "
        f"{collect.n_trajectories} trajectories kept; SAC networks {list(collect.sac.hidden_sizes)}",
        f"- encoder pretraining {meta.pretrain_steps} steps, behaviour cloning {meta.behaviour_steps}, BRAC "
        f"{meta.meta_steps} steps (α = {meta.brac.alpha}, networks {list(meta.brac.hidden_sizes)}), meta-batch "
        f"{meta.meta_batch_tasks} tasks x {meta.batch_per_task} transitions, context {meta.context_size}",
        f"- evaluation: {meta.eval_episodes} deterministic episode(s) per test task, each conditioned on one "
        "trajectory of that task's offline data",
        f"- score: {score_rule}",
        "- library versions: " + ", ".join(f"{k} {v}" for k, v in sorted(versions.items())),
        "",
    ]
    lines += _signal_section(signal)
    for spec in (TABLE1, TABLE2):
        lines += [f"## {spec.title}", "", "Ours:", "", tables_markdown[spec.name].rstrip(), "",
                  "The paper's:", "", _paper_table_markdown(spec).rstrip(), ""]
    lines += ["## Claims", "", "| claim | paper | ours: difference [95 % CI] | p (Holm, Welch) | seeds | verdict |",
              "|---|---|---|---|---|---|"]
    for r in claims.itertuples(index=False):
        lines.append(f"| {r.claim} | {r.paper} | {_fmt(r.difference)} [{_fmt(r.ci_low)}, {_fmt(r.ci_high)}] | "
                     f"{_p(r.p_holm)} | {r.n} | {r.verdict} |")
    lines += ["", "Per-family statistics, effect sizes, Mann-Whitney tests, IQM and probability of improvement "
              "across families: [statistics/stats.md](statistics/stats.md).", ""]
    lines += _figures_section(profile_name, disentanglement, figure_claims)
    return "\n".join(lines)


FIGURES = (
    ("fig2", "Fig. 2: task-code embeddings on halfcheetah (CORRO vs CATAL under mass and friction variation; CORRO "
             "under velocity-only and mass-only variation), coloured by the true factors"),
    ("fig3", "Fig. 3: CATAL and CORRO returns on halfcheetah as the number of varying factors grows"),
    ("fig4", "Fig. 4: the CATAL framework, drawn from the implementation's own stages and losses"),
    ("fig5", "Fig. 5: learning curves in the recombination setting"),
    ("fig6", "Fig. 6: t-SNE of CATAL's task codes for mass 0.5x / 1.0x / 1.5x"),
)


def _figures_section(profile_name: str, disentanglement: pd.DataFrame, figure_claims: pd.DataFrame) -> list[str]:
    from benchmark.analysis.disentanglement import disentanglement_markdown, summarise_scores

    lines = ["## Figures", ""]
    for name, caption in FIGURES:
        lines += [f"![{caption}](../../paper_figures/{profile_name}/{name}.png)", "", f"*{caption}.*", ""]
    lines += ["## The figures' claims, measured", "",
              "Each qualitative claim of the paper as a number per seed (see `benchmark/analysis/figure_claims.py` for the "
              "measures); verdict as above, without a multiplicity correction (one hypothesis each).", "",
              "| figure | claim | measure | ours: difference [95 % CI] | p | seeds | verdict |",
              "|---|---|---|---|---|---|---|"]
    for r in figure_claims.itertuples(index=False):
        lines.append(f"| {r.figure} | {r.claim} | {r.measure} | {_fmt(r.difference, 3)} "
                     f"[{_fmt(r.ci_low, 3)}, {_fmt(r.ci_high, 3)}] | {_p(r.p)} | {r.n} | {r.verdict} |")
    lines += ["", "## Disentanglement of the task codes", "",
              "MIG, DCI (disentanglement, completeness, informativeness as test R²) and SAP of every method's "
              "task codes against the true factors, on the recombination, ID and OOD test tasks pooled "
              "(`benchmark/analysis/disentanglement.py` states the definitions). Compare methods within a family: with "
              "few tasks even a perfect code scores well below 1 on MIG.", "",
              disentanglement_markdown(summarise_scores(disentanglement)).rstrip(), ""]
    return lines
