"""`vslam-bench reliability` on a few cases (the whole run is the command's): the typed result of
the experiment, the judge of a bad input's answer, and the report's lines."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.cli.main import main
from bench.experiments.reliability import (CORPUS, ERROR, FAULTS, CaseResult, ReliabilityResult,
                                           bad_input_problems, corpus_cases, run_reliability)
from bench.reports.reliability import CUT, markdown

CASES = ("dlr_nan.txt", "generated:g2d_megabyte_number.txt", "tum_empty.txt")
CHOSEN_FAULTS = ("a plug-in calling sys.exit", "two writers and a reader: run cache")


@pytest.fixture(scope="module")
def result() -> ReliabilityResult:
    return run_reliability(cases=CASES, faults=CHOSEN_FAULTS, workers=2)


def test_the_chosen_cases_run_and_keep_their_promise(result):
    """In the manifest's order, then FAULTS'."""
    nan, tum, megabyte, writers, exits = result.cases
    assert [c.name for c in result.cases] == [CASES[0], CASES[2], CASES[1], CHOSEN_FAULTS[1], CHOSEN_FAULTS[0]]
    assert [c.group for c in result.cases] == ["bad input"] * 3 + ["fault"] * 2
    assert result.broken == () and all(c.kept for c in result.cases)
    assert nan.exit_codes == (2,) and nan.line == "vslam-bench: error: CORPUS/dlr_nan.txt:3: LANDMARK_C: field pY is not finite: 'nan'"
    assert nan.command == ("vslam-bench run --dataset dlr:CORPUS/dlr_nan.txt --estimator ekf --no-rerun --progress "
                           "never --out TMP/out")
    assert megabyte.line.startswith("vslam-bench: error: TMP/g2d_megabyte_number.txt:2: ") and megabyte.command.count("TMP") == 2
    assert tum.exit_codes == (None,) and tum.line == "vslam-bench: error: CORPUS/tum_empty.txt: the file is empty"
    assert exits.exit_codes == (1,) and exits.line == "vslam-bench: reliability-exits failed: step 3: called sys.exit(3)"
    assert writers.exit_codes == (0, 0, 0) and "the reader failed 0 of 300 reads" in writers.line
    assert result.corpus == "tests/data/bad_inputs" or Path(result.corpus) == CORPUS


def test_the_judge_names_every_broken_promise():
    (case,) = [c for c in corpus_cases() if c.case == "dlr_nan.txt"]
    path, named = case.paths(CORPUS)
    good = f"{ERROR}{named}:3: LANDMARK_C: field pY is not finite: 'nan'\n"
    assert bad_input_problems(case, named, good) == ()
    assert bad_input_problems(case, named, "Traceback (most recent call last):\n  ...\nValueError: x\n", exit_code=3,
                              stdout="| ekf |", wrote=True) == (
        "exit 3, not 2", "wrote to stdout", "wrote its output folder", "3 lines on stderr, not one", "a traceback",
        "does not name the file and line", "does not say \"field pY is not finite: 'nan'\"")
    assert bad_input_problems(case, named, good.replace(":3:", ":4:")) == ("does not name the file and line",)


def test_the_report_has_a_row_per_case_and_says_what_broke(result):
    broken = CaseResult("fault", "SIGTERM during table2", "what", "vslam-bench table2 | x", (0,), "x" * 400,
                        "exit 143", ("exit 0, not 143", "wrote a table of half the runs"), 1.0)
    text = markdown(ReliabilityResult(result.corpus, (*result.cases, broken), 12.0), "vslam-bench reliability")
    lines = text.splitlines()
    assert lines[0] == "# Reliability: bad input and faults"
    assert "Command: `vslam-bench reliability` (12 s)  " in lines and any(line.startswith("Machine: ") for line in lines)
    assert "Kept their promise: 3 of 3 bad inputs, 2 of 3 faults." in text
    assert ("| `dlr_nan.txt` | a NaN | `vslam-bench run --dataset dlr:CORPUS/dlr_nan.txt --estimator ekf --no-rerun "
            "--progress never --out TMP/out` | 2 | `vslam-bench: error: CORPUS/dlr_nan.txt:3: LANDMARK_C: field pY is "
            "not finite: 'nan'` | yes |") in lines
    assert any(line.startswith("| `tum_empty.txt` |") and "| n/a |" in line for line in lines)
    (row,) = [line for line in lines if line.startswith("| SIGTERM during table2 |")]
    assert "`vslam-bench table2 \\| x`" in row and f"`{'x' * CUT}... (400 characters)`" in row
    assert row.endswith("| exit 143 | **no**: exit 0, not 143; wrote a table of half the runs |")
    assert any(line.startswith("| two writers and a reader: run cache |") and line.endswith("| yes |") for line in lines)


def test_every_fault_is_named_and_an_unknown_one_is_refused():
    assert len(FAULTS) == 13
    with pytest.raises(ValueError, match="unknown fault 'none'"):
        run_reliability(cases=(), faults=("none",))


def test_the_command_refuses_a_folder_without_a_corpus(tmp_path, capsys):
    assert main(["reliability", "--corpus", str(tmp_path), "--out", str(tmp_path / "r.md")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and f"--corpus {tmp_path}: no MANIFEST.csv there" in err
