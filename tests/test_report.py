"""The report's signal, identifiability and reading sections, on hand-made tables."""

from __future__ import annotations

import math

import pandas as pd

from benchmark.analysis.report import (
    _decided_sentence,
    _identifiability_section,
    _reading_section,
    _sign_sentence,
    _signal_section,
    _testability_section,
)
from benchmark.analysis.signal import SIGNAL_COLUMNS
from benchmark.analysis.testability import TESTABILITY_COLUMNS
from benchmark.analysis.verdicts import NullDecisions


def _signal(rows):
    return pd.DataFrame(rows, columns=list(SIGNAL_COLUMNS))


def test_the_signal_section_flags_a_family_where_knowing_the_task_does_not_pay():
    signal = _signal([
        # data beats random and zero action by 2x noise, oracle beats task-blind by 3 noise units
        ("hopper-params", 10.0, 20.0, 80.0, 100.0, 130.0, 115.0, 10.0, 2.5, 10.0),
        # oracle = task-blind: this family does not test task inference
        ("ant-dir", 0.0, 0.0, 50.0, 40.0, 41.0, 40.5, 5.0, 0.3, 5.0),
    ])
    text = "\n".join(_signal_section(signal))
    assert "| hopper | 10.0 | 20.0 | 80.0 | 100.0 | 130.0 | 115.0 | 10.0 | 2.5 | 3.0 |" in text
    assert "| ant | 0.0 | 0.0 | 50.0 | 40.0 | 41.0 | 40.5 | 5.0 | 0.3 | 0.2 |" in text
    flag = next(line for line in text.splitlines() if "oracle does not beat task-blind" in line)
    assert flag.startswith("- ant:")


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
NULL = NullDecisions(claims=2, reps=4000, expected_held=0.09, expected_contradicted=0.08, p_any_held=0.09,
                     p_any_contradicted=0.08, held_95=1, contradicted_95=1)


def _claims(verdicts, families=("hopper-params", "hopper-params", "ant-dir")):
    return pd.DataFrame({"family": list(families), "setting": "id", "group": "Table 1", "source": "paper",
                         "verdict": list(verdicts), "difference": [3.0, -1.0, 0.5][:len(verdicts)],
                         "seeds_needed": [3.0, 12.0, float("nan")][:len(verdicts)],
                         "power_at_paper_effect": [0.9, 0.4, float("nan")][:len(verdicts)], "seeds": 3})


def test_the_reading_speaks_of_testable_cells_and_sets_the_decided_claims_beside_the_null():
    claims = _claims(["held", "inconclusive", "untestable"])
    aggregate = pd.DataFrame({"setting": ["overall"], "other": ["focal"], "verdict": ["inconclusive"]})
    text = "\n".join(_reading_section(claims, aggregate, TESTABILITY, NULL))
    assert "1 of 2 family x setting cells can test a claim: hopper id." in text
    assert "Of the 2 testable claims, 1 held and 0 contradicted: no more than identical methods give by chance" in text
    assert "on average 0.09 false *held*" in text
    assert "CATAL > FOCAL: inconclusive" in text
    # The paper's effect sizes at our seeds: 0.9 + 0.4 expected held, 1 observed.
    assert "about 1 of them would be *held*; here 1 is." in text and "median 7" in text


def test_a_null_table_never_produces_held_language():
    """Claims that identical methods would give: nothing in the sentences says the paper held."""
    for verdicts in (["inconclusive", "inconclusive", "untestable"], ["held", "inconclusive", "untestable"]):
        text = _decided_sentence(_claims(verdicts), NULL, 0.05)
        assert "no more than identical methods give by chance" in text and "more held" not in text
    # Only a count beyond the null's 95th percentile reads as more than chance.
    many = _claims(["held", "held", "held"], families=("hopper-params",) * 3)
    assert "more held claims than identical methods give in 95 % of draws" in _decided_sentence(many, NULL, 0.05)
    untested = _decided_sentence(_claims(["held"], families=("hopper-params",)), NullDecisions(0, 10, 0.0, 0.0, 0.0, 0.0), 0.05)
    assert "No paper claim is testable here" in untested


def test_the_testability_section_states_each_gap_in_the_references_own_noise():
    text = "\n".join(_testability_section(TESTABILITY))
    assert "| hopper | id | 30.0 | 3.00 | yes | - |" in text
    assert "| ant | id | 1.0 | 0.20 | no | the oracle beats task-blind by 0.20" in text


def test_the_sign_count_is_set_beside_what_coins_give():
    claims = pd.DataFrame({"source": ["paper", "paper", "paper", "beyond", "paper", "paper"],
                           "verdict": ["inconclusive", "inconclusive", "held", "held", "inconclusive", "untestable"],
                           "difference": [3.0, -1.0, 2.0, 5.0, math.nan, 4.0]})
    text = _sign_sentence(claims)
    assert "the paper's sign in 2 of the 3 testable paper claims" in text
    assert "identical methods give 0 to 3 of 3" in text and "inside what chance gives" in text


def test_a_stage_output_from_an_earlier_version_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    """The committed mini results, with a column this version added taken out of claims.csv."""
    import shutil

    from repo_paths import REPO

    from benchmark.cli import main

    shutil.copytree(REPO / "results" / "mini", tmp_path / "results" / "mini")
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    path = tmp_path / "results" / "mini" / "statistics" / "claims.csv"
    old = pd.read_csv(path).drop(columns=["reason"], errors="ignore")
    old.to_csv(path, index=False)
    report = (tmp_path / "results" / "mini" / "REPORT.md").read_bytes()
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--profile", "mini"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "claims.csv: no column reason" in err
    assert "rerun its stage (dvc repro statistics)" in err
    assert (tmp_path / "results" / "mini" / "REPORT.md").read_bytes() == report, "nothing is overwritten"
