"""The report's signal, identifiability and reading sections, on hand-made tables."""

from __future__ import annotations

import math

import pandas as pd

from benchmark.analysis.report import (
    _identifiability_section,
    _reading_section,
    _sign_agreements,
    _signal_section,
)
from benchmark.analysis.signal import SIGNAL_COLUMNS


def _signal(rows):
    return pd.DataFrame(rows, columns=list(SIGNAL_COLUMNS))


def test_the_signal_section_flags_a_family_where_knowing_the_task_does_not_pay():
    signal = _signal([
        # data beats random and zero action by 2x noise, oracle beats task-blind by 3 noise units
        ("hopper-params", 10.0, 20.0, 80.0, 100.0, 130.0, 115.0, 10.0, 2.5),
        # oracle = task-blind: this family does not test task inference
        ("ant-dir", 0.0, 0.0, 50.0, 40.0, 41.0, 40.5, 5.0, 0.3),
    ])
    text = "\n".join(_signal_section(signal))
    assert "| hopper | 10.0 | 20.0 | 80.0 | 100.0 | 130.0 | 115.0 | 10.0 | 3.0 | 2.5 |" in text
    assert "| ant | 0.0 | 0.0 | 50.0 | 40.0 | 41.0 | 40.5 | 5.0 | 0.2 | 0.3 |" in text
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


def test_the_reading_counts_decided_claims_on_families_that_do_not_test_task_inference():
    signal = _signal([("hopper-params", 10.0, 20.0, 80.0, 100.0, 130.0, 115.0, 10.0, 2.5),
                      ("ant-dir", 0.0, 0.0, 50.0, 40.0, 41.0, 40.5, 5.0, 0.3)])
    claims = pd.DataFrame({"family": ["hopper-params", "ant-dir", "ant-dir"], "group": "Table 1",
                           "verdict": ["held", "contradicted", "inconclusive"], "seeds_needed": [3, 4, 12],
                           "seeds": 3})
    aggregate = pd.DataFrame({"setting": ["overall"], "other": ["focal"], "verdict": ["inconclusive"]})
    text = "\n".join(_reading_section(claims, aggregate, signal))
    assert "Decided (held or contradicted): 2, of which 1 on families where the oracle does not" in text
    assert "knowing the task pays (oracle > task-blind by 2x the seed noise) on hopper." in text
    assert "CATAL > FOCAL: inconclusive" in text
    assert "median 12, and 0 need no more than the 3 run here" in text and "0 would need one seed more" in text


def test_sign_agreement_counts_only_the_papers_claims():
    claims = pd.DataFrame({"source": ["paper", "paper", "paper", "beyond", "paper"],
                           "difference": [3.0, -1.0, 2.0, 5.0, math.nan]})
    assert _sign_agreements(claims) == "2 of 3 claims"


def test_a_stage_output_from_an_earlier_version_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    """The committed mini results, with the columns this version added taken out of disentanglement.csv."""
    import shutil

    from repo_paths import REPO

    from benchmark.pipeline.cli import main

    shutil.copytree(REPO / "results" / "mini", tmp_path / "results" / "mini")
    shutil.copy(REPO / "params.yaml", tmp_path / "params.yaml")
    path = tmp_path / "results" / "mini" / "disentanglement.csv"
    old = pd.read_csv(path).drop(columns=["decodability", "random_decodability"], errors="ignore")
    old.to_csv(path, index=False)
    report = (tmp_path / "results" / "mini" / "REPORT.md").read_bytes()
    monkeypatch.chdir(tmp_path)
    assert main(["report", "--profile", "mini"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "disentanglement.csv: no column decodability" in err
    assert "rerun its stage (dvc repro disentanglement)" in err
    assert (tmp_path / "results" / "mini" / "REPORT.md").read_bytes() == report, "nothing is overwritten"
