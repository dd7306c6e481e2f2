"""Commands of the analysis layer, each one profile-level stage: ``aggregate``, ``signal``, ``tables``,
``statistics``, ``disentanglement``, ``figure`` and ``report``. None of them loads torch, except ``figure
fig4``, which draws the framework from the code."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path

from benchmark.common.errors import CatalBenchError, ConfigError
from benchmark.common.executors import add_executor_arguments
from benchmark.common.io import atomic_write_text
from benchmark.common.table_records import check_recorded_table
from benchmark.pipeline.commands.common import results_dir, selected_profile, with_profile
from benchmark.tasks.manifest import TEST_SETS


def _episode_scores(name: str, params, profile):
    """``scores.csv`` of profile ``name``: every evaluation episode of every run of params.yaml's grid, checked
    whole (`benchmark.analysis.tables.check_episode_grid`)."""
    import pandas as pd

    from benchmark.analysis.tables import check_episode_grid

    path = results_dir(name) / "scores.csv"
    if not path.exists():
        raise ConfigError("scores", "not found; run the aggregate stage first", source=str(path))
    check_recorded_table(path, "aggregate")
    episodes = pd.read_csv(path)
    check_episode_grid(episodes, str(path), [(m, f, seed) for m in params.methods for f in params.families
                                             for seed in range(profile.seeds)])
    return episodes


def _test_run_scores(name: str, params, profile):
    """One score per run and test setting (`benchmark.analysis.tables.run_scores`)."""
    from benchmark.analysis.tables import run_scores

    episodes = _episode_scores(name, params, profile)
    return run_scores(episodes[episodes["setting"].isin(TEST_SETS)], source=str(results_dir(name) / "scores.csv"))


def _codes_paths(params, name: str, profile, methods: Sequence[str] | None = None) -> dict:
    """Every run's ``codes.npz`` (of ``methods``, default all), keyed by (method, family, seed)."""
    from benchmark.common.run_files import CODES_NAME, run_directory

    runs = results_dir(name) / "runs"
    return {(method, family, seed): run_directory(runs, family, method, seed) / CODES_NAME
            for method in (params.methods if methods is None else methods) for family in params.families
            for seed in range(profile.seeds)}


def _run_codes(params, name: str, profile, methods: Sequence[str] | None = None):
    """Every run's evaluation codes (``codes.npz``) of ``methods`` (default all), keyed by (method, family, seed)."""
    from benchmark.analysis.run_codes import load_codes

    return load_codes(_codes_paths(params, name, profile, methods))


def cmd_aggregate(args: argparse.Namespace) -> int:
    from benchmark.analysis.aggregate import write_aggregates

    params, name, profile = selected_profile(args)
    root = results_dir(name)
    for path in write_aggregates(root / "runs", root, params.families, params.methods, profile.seeds):
        print(path)
    return 0


def cmd_signal(args: argparse.Namespace) -> int:
    from benchmark.analysis.signal import signal_flags, write_signal
    from benchmark.learning.registry import method

    params, name, _ = selected_profile(args)
    # A grid without the reference policies gets empty task_blind / oracle columns, and flags saying so.
    methods = [m for m in params.methods if not method(m).reference]
    path, signal = write_signal(results_dir(name), params.families, methods)
    print(path)
    for line in signal_flags(signal):
        print(f"- {line}")
    return 0


def cmd_tables(args: argparse.Namespace) -> int:
    from benchmark.analysis.tables import SCORE_RULE, TABLES, build_table, write_table
    from benchmark.learning.registry import method, reference_names

    params, name, profile = selected_profile(args)
    scores = _test_run_scores(name, params, profile)
    labels = {m: method(m).label for m in params.methods}
    for spec in TABLES.values():
        table = build_table(scores, spec.extended(params.methods, reference_names()), SCORE_RULE, labels=labels)
        for path in write_table(table, results_dir(name) / "tables"):
            print(path)
    return 0


def cmd_statistics(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis.claims import FIG3_SETS, REFERENCE_POLICIES
    from benchmark.analysis.signal import ROLLOUT_DIRS, carries_behaviour, rollout_mean
    from benchmark.analysis.statistics import compute_statistics
    from benchmark.analysis.statistics_config import Normalisation, StatisticsConfig
    from benchmark.analysis.statistics_report import iqm_metrics, write_statistics
    from benchmark.analysis.tables import run_scores

    params, name, profile = selected_profile(args)
    root = results_dir(name)
    episodes = _episode_scores(name, params, profile)
    # The test settings, plus Fig. 3's probe sets: its claims are return comparisons like the tables'.
    scores = run_scores(episodes[episodes["setting"].isin((*TEST_SETS, *FIG3_SETS))],
                        source=str(root / "scores.csv"))
    # Whether each family's data carries behaviour is the signal stage's finding (docs/statistics.md).
    signal_path = root / "signal.csv"
    if not signal_path.exists():
        raise ConfigError("signal", "not found; run the signal stage first", source=str(signal_path))
    check_recorded_table(signal_path, "signal")
    signal = pd.read_csv(signal_path)
    behaviour = {r.family: carries_behaviour(r) for r in signal.itertuples(index=False)}
    # The better fixed policy on each cell's own test tasks: an oracle below it shows no gait to infer.
    fixed: dict[tuple[str, str], float] = {}
    for family in params.families:
        paths = [root / directory / f"{family}.csv" for directory in ROLLOUT_DIRS.values()]
        missing = [p for p in paths if not p.exists()]
        if missing:
            raise ConfigError("rollouts", "not found; run the random-rollouts and zero-rollouts stages first",
                              source=str(missing[0]))
        for setting in TEST_SETS:
            fixed[(family, setting)] = max(rollout_mean(p, [setting]) for p in paths)
    # Without both reference policies no cell is testable, whatever the scale: every claim is untestable.
    kind = "reference-policies" if set(REFERENCE_POLICIES) <= set(scores["method"]) else "none"
    config = StatisticsConfig(seed=profile.seed, normalisation=Normalisation(kind=kind),
                              data_carries_behaviour=behaviour, fixed_policy_scores=fixed,
                              familywise=profile.familywise)
    result = compute_statistics(scores, config)
    for path in write_statistics(result, root / "statistics"):
        print(path)
    metrics = root / "aggregate_metrics.json"
    atomic_write_text(metrics, json.dumps(iqm_metrics(result), indent=1, sort_keys=True) + "\n")
    print(metrics)
    return 0


FIGURE_CLAIM_METHODS = ("catal", "corro")
"""The methods whose codes `benchmark.analysis.figure_claims` reads (Figs. 2 and 6): only their runs are loaded
for the claims, not the grid's 1.2 GB at the paper's shapes."""


def cmd_disentanglement(args: argparse.Namespace) -> int:
    from benchmark.analysis.csv_format import frame_csv
    from benchmark.analysis.disentanglement import DisentanglementConfig, write_disentanglement
    from benchmark.analysis.figure_claims import figure_claims, judge_figure_claims
    from benchmark.common.executors import executor_from_args
    from benchmark.common.table_records import write_recorded_table
    from benchmark.pipeline.code_scores import score_runs

    params, name, profile = selected_profile(args)
    root = results_dir(name)
    started = time.monotonic()
    with executor_from_args(args, profile.workers) as executor:
        scores = score_runs(_codes_paths(params, name, profile), DisentanglementConfig(seed=profile.seed), executor)
    write_disentanglement(scores, root / "disentanglement.csv")
    codes = _run_codes(params, name, profile, [m for m in params.methods if m in FIGURE_CLAIM_METHODS])
    claims = judge_figure_claims(figure_claims(codes, params.families))
    write_recorded_table(root / "figure_claims.csv", frame_csv(claims))
    print(f"scored {len(scores)} runs' codes in {(time.monotonic() - started) / 60:.1f} min")
    print(root / "disentanglement.csv")
    print(root / "figure_claims.csv")
    return 0


FIGURES = ("fig2", "fig3", "fig4", "fig5", "fig6", "aggregate", "inference")


def cmd_figure(args: argparse.Namespace) -> int:
    import pandas as pd

    params, name, profile = selected_profile(args)
    root = results_dir(name)
    out = Path("paper_figures") / name
    if args.name == "fig2":
        from benchmark.analysis.figures import fig2

        paths = fig2.figure2(_run_codes(params, name, profile), out)
    elif args.name == "fig3":
        from benchmark.analysis.figures import fig3

        paths = fig3.figure3(_episode_scores(name, params, profile), out)
    elif args.name == "fig4":
        from benchmark.analysis.figures import fig4
        from benchmark.learning.framework import (
            describe_method,  # drawn from the code: the one figure with torch
        )

        paths = fig4.figure4(fig4.FrameworkSpec.from_dict(describe_method("catal")), out)
    elif args.name == "fig5":
        from benchmark.analysis.figures import fig5

        curves = pd.read_csv(root / "curves.csv").rename(columns={"setting": "set"})
        paths = fig5.figure5(curves, out)
    elif args.name == "inference":
        from benchmark.analysis.figures import inference
        from benchmark.analysis.inference import relative_columns

        check_recorded_table(root / "inference.csv", "inference")
        paths = inference.figure_inference(relative_columns(pd.read_csv(root / "inference.csv")), out)
    elif args.name == "aggregate":
        from benchmark.analysis.figures import aggregate

        statistics = root / "statistics"
        paths = aggregate.figure_aggregate(pd.read_csv(statistics / "stats_iqm.csv"),
                                           pd.read_csv(statistics / "stats_normalised_runs.csv"), out)
    else:
        from benchmark.analysis.figures import fig6

        paths = fig6.figure6(_run_codes(params, name, profile), out)
    for path in paths:
        print(path)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    import pandas as pd

    from benchmark.analysis.disentanglement import RUN_SCORE_COLUMNS
    from benchmark.analysis.figure_claims import FIGURE_CLAIM_COLUMNS
    from benchmark.analysis.null_report import NULL_COLUMNS, SIGN_COLUMNS, null_summary_from_frames
    from benchmark.analysis.report import (
        IDENTIFIABILITY_COLUMNS,
        INFERENCE_COLUMNS,
        StatisticsOutputs,
        report_markdown,
    )
    from benchmark.analysis.signal import SIGNAL_COLUMNS
    from benchmark.analysis.statistics_report import CLAIMS_COLUMNS
    from benchmark.analysis.tables import SCORE_RULE
    from benchmark.analysis.testability import TESTABILITY_COLUMNS
    from benchmark.common.provenance import library_versions

    params, name, profile = selected_profile(args)
    root = results_dir(name)
    tables = {spec: (root / "tables" / f"{spec}.md").read_text(encoding="utf-8") for spec in ("table1", "table2")}

    def read(file: str, stage: str = "statistics", na_values: Sequence[str] = ("nan",)) -> pd.DataFrame:
        """A stage's table, refused in one line unless it is what the stage wrote (its record)."""
        check_recorded_table(root / file, stage)
        return pd.read_csv(root / file, keep_default_na=False, na_values=list(na_values))

    def read_current(file: str, columns: Sequence[str], stage: str, **kwargs) -> pd.DataFrame:
        """A stage's output with the columns this version reads; an older file is refused in one line."""
        frame = read(file, stage, **kwargs)
        missing = [c for c in columns if c not in frame.columns]
        if missing:
            raise CatalBenchError(f"{root / file}: no column {', '.join(missing)}; it was written by an earlier "
                                  f"version of the suite: rerun its stage (dvc repro {stage})")
        return frame

    claims = read_current("statistics/claims.csv", CLAIMS_COLUMNS, "statistics", na_values=("nan", ""))
    null = null_summary_from_frames(read_current("statistics/stats_null.csv", NULL_COLUMNS, "statistics"),
                                    read_current("statistics/stats_sign.csv", SIGN_COLUMNS, "statistics"))
    statistics = StatisticsOutputs(claims=claims, aggregate=read("statistics/stats_aggregate.csv"),
                                   improvement=read("statistics/stats_improvement.csv"),
                                   iqm=read("statistics/stats_iqm.csv"), seeds=read("statistics/stats_seeds.csv"),
                                   testability=read_current("statistics/stats_testability.csv",
                                                            TESTABILITY_COLUMNS, "statistics"),
                                   contributions=read("statistics/stats_contributions.csv"), null=null)
    check_recorded_table(root / "scores.csv", "aggregate")
    versions = pd.read_csv(root / "scores.csv", nrows=1).filter(like="_version").iloc[0]
    versions = {k.removesuffix("_version"): str(v) for k, v in versions.items()} or library_versions()
    text = report_markdown(name, profile, params.families, params.methods, tables, statistics, versions,
                           SCORE_RULE, read_current("disentanglement.csv", RUN_SCORE_COLUMNS, "disentanglement"),
                           read_current("figure_claims.csv", FIGURE_CLAIM_COLUMNS, "disentanglement"),
                           read_current("signal.csv", SIGNAL_COLUMNS, "signal"),
                           read_current("identifiability.csv", IDENTIFIABILITY_COLUMNS, "identifiability",
                                        na_values=("nan", "")),
                           read_current("inference.csv", INFERENCE_COLUMNS, "inference"))
    atomic_write_text(root / "REPORT.md", text)
    print(root / "REPORT.md")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    for command, function, text in (
            ("aggregate", cmd_aggregate, "gather every run into results/<profile>/scores.csv and curves.csv"),
            ("signal", cmd_signal, "write results/<profile>/signal.csv: per family the random, zero-action, "
                                   "data, task-blind and oracle returns beside the methods' and the seed noise"),
            ("tables", cmd_tables, "write Tables 1-2 (Markdown, LaTeX, CSV) to results/<profile>/tables/"),
            ("statistics", cmd_statistics, "write stats.md and its CSVs to results/<profile>/statistics/"),
            ("disentanglement", cmd_disentanglement,
             "write results/<profile>/disentanglement.csv (MIG, DCI, SAP) and figure_claims.csv"),
            ("report", cmd_report, "write results/<profile>/REPORT.md: the paper beside ours, claim by claim")):
        sub = with_profile(commands.add_parser(command, help=text, description=text[0].upper() + text[1:] + "."))
        if command == "disentanglement":  # one run per unit: the only analysis stage long enough to spread
            add_executor_arguments(sub)
        sub.set_defaults(run=function)

    sub = with_profile(commands.add_parser(
        "figure", help="draw one of the paper's figures into paper_figures/<profile>/ (PNG and PDF)",
        description="Draw Fig. 2 (task-code embeddings), 3 (returns vs number of varying factors), 4 (the "
                    "framework, from the code), 5 (recombination learning curves), 6 (t-SNE by mass) or the "
                    "aggregate IQM figure."))
    sub.add_argument("name", choices=FIGURES, help="which figure")
    sub.set_defaults(run=cmd_figure)
