"""The report's signal, identifiability and reading sections, on hand-made tables."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark.analysis.null_report import mc_percent, sign_sentence
from benchmark.analysis.null_simulation import NullRule, null_summary
from benchmark.analysis.report import (
    _decided_sentence,
    _identifiability_section,
    _reading_section,
    _signal_section,
    _testability_section,
)
from benchmark.analysis.signal import SIGNAL_COLUMNS
from benchmark.analysis.testability import TESTABILITY_COLUMNS


def _signal(rows):
    return pd.DataFrame(rows, columns=list(SIGNAL_COLUMNS))


def test_the_signal_section_speaks_of_knowing_the_task_only_through_the_cells():
    signal = _signal([
        # data beats random and zero action by 2x noise, oracle beats task-blind by 3 noise units
        ("hopper-params", 10.0, 20.0, 80.0, 100.0, 130.0, 115.0, 10.0, 2.5, 10.0),
        # oracle close to task-blind over the family: its cells decide, not this row
        ("ant-dir", 0.0, 0.0, 50.0, 40.0, 41.0, 40.5, 5.0, 0.3, 5.0),
    ])
    cells = pd.DataFrame([("hopper-params", s, True, "", 30.0, 3.0) for s in ("recombination", "id", "ood")]
                         + [("ant-dir", "id", False, "below the bar", 0.5, 0.1),
                            ("ant-dir", "ood", True, "", 9.0, 1.8)], columns=list(TESTABILITY_COLUMNS))
    text = "\n".join(_signal_section(signal, cells))
    assert "| hopper | 10.0 | 20.0 | 80.0 | 100.0 | 130.0 | 115.0 | 10.0 | 2.5 | 3.0 |" in text
    assert "| ant | 0.0 | 0.0 | 50.0 | 40.0 | 41.0 | 40.5 | 5.0 | 0.3 | 0.2 |" in text
    # ant's family gap is 0.2 of its noise, yet its OOD cell passes the one rule: the summary says so.
    summary = next(line for line in text.splitlines() if line.startswith("- Where knowing the task pays"))
    assert "hopper: every test setting's cell can test a claim" in summary
    assert "ant: only the OOD cell can test a claim" in summary
    assert "do not test task inference" not in text and "oracle does not beat task-blind" not in text


def test_the_identifiability_section_pools_instances_by_role_and_leaves_out_methods_without_an_encoder_phase():
    frame = pd.DataFrame({
        "testbed": ["synthetic/plain-200", "synthetic/rotated-201", "synthetic/plain-200", "synthetic/plain-0",
                    "hopper-params"],
        "role": ["held-out", "held-out", "held-out", "tuning", "probe"],
        "method": ["catal", "catal", "pearl", "catal", "catal"],
        "seed": [0, 0, 0, 10, 0],
        "indicator_auroc": [0.8, 0.9, math.nan, 0.95, math.nan],
        "code_difference_auroc": [0.8, 0.8, math.nan, 0.9, 0.6],
        "mig": [0.4, 0.6, math.nan, 0.7, 0.1],
        "dci_d": [0.5, 0.5, math.nan, 0.6, 0.2],
        "sap": [0.1, 0.3, math.nan, 0.4, 0.05],
        "zl_min_spread_ratio": [2.0, 4.0, math.nan, 3.0, 0.5],
    })
    text = "\n".join(_identifiability_section(frame))
    assert "| synthetic, held-out instances | CATAL | 0.85 [0.80, 0.90] | 0.80 | 0.50 [0.40, 0.60] | 0.50 | " \
           "0.20 [0.10, 0.30] | 3.00 [2.00, 4.00] | 2 |" in text
    assert "| synthetic, tuning instances | CATAL | 0.95 | 0.90 | 0.70 | 0.60 | 0.40 | 3.00 | 1 |" in text
    assert "| hopper | CATAL | n/a | 0.60 | 0.10 | 0.20 | 0.05 | 0.50 | 1 |" in text
    assert "Offline PEARL" not in text
    header = next(line for line in text.splitlines() if line.startswith("| testbed |"))
    separator = text.splitlines()[text.splitlines().index(header) + 1]
    assert r"| \|δ\| AUROC |" in header and separator.count("---") == header.replace(r"\|", "").count("|") - 1
    assert "Held out, CATAL's Î AUROC is 0.85 against 0.80 for |δ| from the same codes: Î picks out changed " \
           "factors better" in text


def test_the_held_out_comparison_says_plainly_when_catal_is_not_above_its_ablation():
    frame = pd.DataFrame({
        "testbed": ["synthetic/plain-200"] * 4, "role": "held-out",
        "method": ["catal", "catal", "catal-icr", "catal-icr"],
        "seed": [0, 1, 0, 1], "indicator_auroc": [0.80, 0.82, math.nan, math.nan],
        "code_difference_auroc": [0.80, 0.81, 0.7, 0.7], "mig": [0.30, 0.34, 0.38, 0.36],
        "dci_d": 0.5, "sap": 0.1, "zl_min_spread_ratio": 2.0})
    text = "\n".join(_identifiability_section(frame))
    assert "CATAL's mean MIG is 0.32, not above CATAL-ICR's 0.37; CATAL is higher in 0 of 2" in text
    assert "Î adds nothing measurable over the code difference" in text


TESTABILITY = pd.DataFrame([("hopper-params", "id", True, "", 30.0, 3.0),
                            ("ant-dir", "id", False, "the oracle beats task-blind by 0.20 of their pooled seed std, "
                             "below 1.25: knowing the task does not measurably pay", 1.0, 0.2)],
                           columns=list(TESTABILITY_COLUMNS))
PRIMARY = NullRule("one family per cell", (0, 0))


def _null(observed=(1, 0), positive=1, claims=2, cells=(0, 0)):
    """The real null of ``claims`` claims (3 seeds, margin 0.5 seed std) under the primary rule."""
    return null_summary([3] * (max(cells, default=-1) + 1), list(cells)[:claims], [0.5] * claims,
                        [NullRule(PRIMARY.name, tuple(cells)[:claims])], [observed], positive, 0.05, 4000,
                        np.random.default_rng(0))


NULL = _null(cells=(0, 1))


def _claims(verdicts, families=("hopper-params", "hopper-params", "ant-dir")):
    return pd.DataFrame({"family": list(families), "setting": "id", "group": "Table 1", "source": "paper",
                         "verdict": list(verdicts), "difference": [3.0, -1.0, 0.5][:len(verdicts)],
                         "seeds_needed": [3.0, 12.0, float("nan")][:len(verdicts)],
                         "power_at_paper_effect": [0.9, 0.4, float("nan")][:len(verdicts)],
                         "power_at_paper_effect_if_se": [0.3, 0.1, float("nan")][:len(verdicts)],
                         "margin": 0.5, "equivalence_half_width": [4.0, 8.0, float("nan")][:len(verdicts)],
                         "seeds": 3})


def test_the_reading_speaks_of_testable_cells_and_sets_the_decided_claims_beside_the_null():
    claims = _claims(["held", "inconclusive", "untestable"])
    aggregate = pd.DataFrame({"setting": ["overall"], "other": ["focal"], "verdict": ["inconclusive"],
                              "n_families": [1]})
    text = "\n".join(_reading_section(claims, aggregate, TESTABILITY, NULL))
    assert "1 of 2 family x setting cells can test a claim: hopper id." in text
    held = NULL.primary.held
    odds = mc_percent(held.p_at_least, held.p_at_least_se)
    assert (f"Of the 2 testable claims, 1 held and 0 contradicted under one family of hypotheses per cell: no more "
            f"than identical methods give by chance (at least 1 held in {odds} of their draws)") in text
    assert held.p_at_least > 0.05 and "| one family per cell | paired t, Holm | 2 | 1 | 0 |" in text
    assert "CATAL > FOCAL: inconclusive" in text
    # The paper's effect sizes at our seeds, under both readings of its ±: 0.9 + 0.4 expected held, 1 observed.
    assert "so about 1.3 of these claims would be *held*" in text and "Of these 2, 1 is *held* here." in text
    assert "80 % power at the first reading: median 8" in text  # of 3 and 12


def test_the_power_sentence_names_both_readings_of_the_papers_plus_minus():
    claims = _claims(["held", "inconclusive"], families=("hopper-params",) * 2).assign(
        power_at_paper_effect_if_se=[0.3, 0.1])
    text = "\n".join(_reading_section(claims, pd.DataFrame(columns=["setting", "other", "verdict"]),
                                       TESTABILITY, NULL))
    assert "does not say is a standard deviation or a standard error" in text
    assert "Read as seed standard deviations" in text and "about 1.3 of these claims" in text
    assert "read as standard errors over 5 seeds (effects √5 times smaller), 0.20 and about 0.4" in text
    assert "no gain from pairing, not on the paired differences' own sd, which from 3 seeds" in text


def test_a_null_table_never_produces_held_language():
    """Claims that identical methods would give: nothing in the sentences says the paper held."""
    nothing = _decided_sentence(_claims(["inconclusive", "inconclusive", "untestable"]), NULL, 0.05)
    assert "0 held and 0 contradicted under one family of hypotheses per cell: nothing decided" in nothing
    one = _decided_sentence(_claims(["held", "inconclusive", "untestable"]), NULL, 0.05)
    assert "no more than identical methods give by chance" in one and "more than identical methods" not in \
        one.replace("no more than identical methods", "")
    # Only a count beyond the null's 95th percentile reads as more than chance.
    # Only a count that identical methods reach in under 5 % of draws reads as more than chance.
    many = _claims(["held", "held", "held"], families=("hopper-params",) * 3)
    three = _null(observed=(3, 0), positive=3, claims=3, cells=(0, 0, 0))
    assert three.primary.held.p_at_least < 0.05
    assert "more than identical methods give by chance (at least 3 held in" in _decided_sentence(many, three, 0.05)
    untested = _decided_sentence(_claims(["untestable"], families=("ant-dir",)), _null((0, 0), 0, 0, ()), 0.05)
    assert "No paper claim is testable here" in untested


def test_the_testability_section_states_each_gap_in_the_references_own_noise():
    text = "\n".join(_testability_section(TESTABILITY))
    assert "| hopper | id | 30.0 | 3.00 | yes | - |" in text
    assert "| ant | id | 1.0 | 0.20 | no | the oracle beats task-blind by 0.20" in text


def test_the_sign_count_is_set_beside_a_null_that_keeps_the_shared_runs():
    """Mini's structure (four cells of 8 claims, one of 4, two of 1): 27 of 38 is inside chance, although
    independent coins would put it outside."""
    cells = [c for c, size in enumerate((8, 8, 8, 8, 4, 1, 1)) for _ in range(size)]
    null = null_summary([3] * 7, cells, [0.5] * 38, [NullRule(PRIMARY.name, tuple(cells))], [(0, 0)], 27, 0.05,
                        20_000, np.random.default_rng(1))
    text = sign_sentence(null)
    assert "the paper's sign in 27 of the 38 testable paper claims" in text
    assert f"within {null.sign.q025} to {null.sign.q975}" in text and "27 is inside what chance gives" in text
    assert "As independent fair coins the range would be 13 to 25, too narrow" in text
    assert null.sign.q025 <= 10 and null.sign.q975 >= 28 and 0.06 < null.sign.p_at_least < 0.11


@pytest.mark.parametrize(("file", "column", "stage"), [("statistics/claims.csv", "reason", "statistics"),
                                                      ("figure_claims.csv", "verdict", "disentanglement")])
def test_a_stage_output_from_an_earlier_version_is_refused_in_one_line(tmp_path, monkeypatch, capsys, file, column,
                                                                        stage):
    """The committed mini results, with a column this version reads taken out of one stage's file."""
    import shutil

    from repo_paths import REPO

    from benchmark.cli import main

    shutil.copytree(REPO / "results" / "mini", tmp_path / "results" / "mini")
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    from benchmark.common.table_records import write_recorded_table

    path = tmp_path / "results" / "mini" / file
    old = pd.read_csv(path).drop(columns=[column])
    write_recorded_table(path, old.to_csv(index=False))  # as that earlier version's stage wrote it
    report = (tmp_path / "results" / "mini" / "REPORT.md").read_bytes()
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--profile", "mini"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{Path(file).name}: no column {column}" in err, err
    assert f"rerun its stage (dvc repro {stage})" in err
    assert (tmp_path / "results" / "mini" / "REPORT.md").read_bytes() == report, "nothing is overwritten"


def _cut_mid_row(text: str) -> str:
    return text[: len(text) - 40]


def _drop_last_rows(text: str) -> str:
    return "".join(text.splitlines(keepends=True)[:-50])


def _drop_a_whole_run(text: str) -> str:
    lines = text.splitlines(keepends=True)
    return "".join(line for line in lines if line.split(",")[:4:3] != ["oracle", "2"]
                   or line.split(",")[1] != "dmc-cheetah-vel")


@pytest.mark.parametrize(("damage", "message"), [
    (_cut_mid_row, "scores.csv: line 8251: has empty fields (the file was cut short?)"),
    (_drop_last_rows, "dmc-cheetah-vel: run oracle seed 1 has 34 episodes where the family's other runs have 42"),
    (_drop_a_whole_run, "1 of params.yaml's runs have no episodes, the first oracle seed 2 on dmc-cheetah-vel"),
])
def test_a_short_scores_table_is_refused_by_every_analysis_command(tmp_path, monkeypatch, capsys, damage, message):
    """The committed mini scores.csv cut mid-row, short of its last rows, or without one whole run, as a stage
    would have written it (its record rewritten to match): statistics, tables and Fig. 3 refuse it in one line
    naming the file, and write nothing (they once gave wrong claims and tables with exit 0)."""
    import shutil

    from repo_paths import REPO

    from benchmark.cli import main
    from benchmark.common.table_records import write_recorded_table

    shutil.copytree(REPO / "results" / "mini", tmp_path / "results" / "mini")
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    path = tmp_path / "results" / "mini" / "scores.csv"
    write_recorded_table(path, damage(path.read_text(encoding="utf-8")))
    claims = (tmp_path / "results" / "mini" / "statistics" / "claims.csv").read_bytes()
    monkeypatch.chdir(tmp_path)
    for command in (["statistics"], ["tables"], ["figure", "fig3"]):
        assert main([*command, "--profile", "mini"]) == 2, command
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err and "dvc repro aggregate" in err, err
    assert (tmp_path / "results" / "mini" / "statistics" / "claims.csv").read_bytes() == claims


@pytest.mark.parametrize(("damage", "message"), [
    (lambda text: text.replace(",-277.", ",-177.", 1), "its content differs from what the stage wrote"),
    (_drop_last_rows, "8200 rows where the aggregate stage wrote 8250"),
])
def test_a_scores_table_edited_after_its_stage_is_refused_by_every_command_that_reads_it(
        tmp_path, monkeypatch, capsys, damage, message):
    """One return changed, the shape kept, or rows dropped, after the aggregate stage wrote scores.csv: its record
    (rows and sha256) refuses it in every command that reads it, the report included, and nothing is written."""
    import shutil

    from repo_paths import REPO

    from benchmark.cli import main

    shutil.copytree(REPO / "results" / "mini", tmp_path / "results" / "mini")
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    path = tmp_path / "results" / "mini" / "scores.csv"
    text = path.read_text(encoding="utf-8")
    assert damage(text) != text
    path.write_text(damage(text), encoding="utf-8")
    report = (tmp_path / "results" / "mini" / "REPORT.md").read_bytes()
    monkeypatch.chdir(tmp_path)
    for command in (["statistics"], ["tables"], ["figure", "fig3"], ["signal"], ["report"]):
        assert main([*command, "--profile", "mini"]) == 2, command
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err and "dvc repro aggregate" in err, (command, err)
    assert (tmp_path / "results" / "mini" / "REPORT.md").read_bytes() == report


@pytest.mark.parametrize(("file", "stage"), [("statistics/claims.csv", "statistics"), ("signal.csv", "signal"),
                                             ("figure_claims.csv", "disentanglement"),
                                             ("identifiability.csv", "identifiability")])
def test_every_table_the_report_reads_is_refused_once_edited_after_its_stage(tmp_path, monkeypatch, capsys, file,
                                                                             stage):
    import shutil

    from repo_paths import REPO

    from benchmark.cli import main

    shutil.copytree(REPO / "results" / "mini", tmp_path / "results" / "mini")
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    path = tmp_path / "results" / "mini" / file
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    path.write_text("".join(lines[:-1]), encoding="utf-8")  # its last row dropped, nothing else
    report = (tmp_path / "results" / "mini" / "REPORT.md").read_bytes()
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--profile", "mini"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{Path(file).name}: {len(lines) - 2} rows where the {stage} stage wrote" \
        in err and f"dvc repro {stage}" in err, err
    assert (tmp_path / "results" / "mini" / "REPORT.md").read_bytes() == report
